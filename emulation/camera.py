"""EmulatedCamera: what every emulated DepthCamera shares (device clock, World pose, fault injection).

A subclass implements `_render_frame(number, timestamp)`; this base handles start/stop, frame numbers
and 30 fps device timestamps that keep increasing across restarts, and the fault options every
emulated camera takes (`drop`, `timeout_at`, `disconnect_after`).
"""
from __future__ import annotations

import abc
import functools
import time
from dataclasses import dataclass

import numpy as np

from sensors.camera import DepthCamera, name_for
from sensors.errors import CameraDisconnected, CameraTimeout
from sensors.frame import DeviceInfo, RGBDFrame
from sensors.geometry import Extrinsics, Intrinsics
from sensors.motion import ROW_LENGTH
from sensors.uri import DeviceURI
from emulation.sun import SUN
from emulation.world import World, looking_at_row, shared_world

FIRMWARE = "berrysense-emulator-1"


@functools.lru_cache(maxsize=8)
def unit_rays(intrinsics: Intrinsics) -> tuple[np.ndarray, np.ndarray]:
    """(unit rays (H, W, 3), ray length per metre of z (H, W)) float32 of a grid, cached per lens and
    read-only, as Intrinsics.rays() is: radial distance = depth · length, direction = unit rays."""
    rays = intrinsics.rays()
    length = np.linalg.norm(rays, axis=-1).astype(np.float32)
    unit = (rays / length[..., None]).astype(np.float32)
    for a in (unit, length):
        a.setflags(write=False)
    return unit, length


@dataclass(frozen=True)
class Faults:
    """Fault injection. drop: probability that a frame is lost (its number is skipped, as a real
    device's counter does); timeout_at: 0-based index of a capture() that raises CameraTimeout;
    disconnect_after: captures served before every later capture raises CameraDisconnected."""

    drop: float = 0.0
    timeout_at: int = -1
    disconnect_after: int = -1


@dataclass(frozen=True)
class CommonOptions:
    """Options every emulated camera takes: seed picks the farm (and the noise), at the platform position
    when no platform moves it, row the row length, sun the ambient level (0 indoor .. 1 full sun)."""

    seed: int
    at: float | None
    row: float
    sun: float
    serial: str
    name: str | None
    faults: Faults


def take_common_options(uri: DeviceURI) -> CommonOptions:
    seed = uri.take("seed", int, 0, low=0)
    sun = uri.take("sun", float, SUN, low=0.0, high=1.0)
    drop = uri.take("drop", float, 0.0)
    if not 0.0 <= drop < 1.0:
        raise ValueError(f"{uri.uri}: drop={drop} must be a probability in [0, 1)")
    row = uri.take("row", float, ROW_LENGTH)
    if not row > 0:
        raise ValueError(f"{uri.uri}: row={row} must be a positive length in metres")
    at = uri.take("at", float, None)
    if at is not None and not 0.0 <= at <= row:
        raise ValueError(f"{uri.uri}: at={at} must lie on the row, 0..{row} m")
    return CommonOptions(
        seed=seed, at=at, row=row, sun=sun,
        serial=uri.take("serial", str, f"EMU{seed:06d}"), name=uri.take("name", str, None),
        faults=Faults(drop=drop, timeout_at=uri.take("timeout_at", int, -1, low=0),
                      disconnect_after=uri.take("disconnect_after", int, -1, low=0)))


def world_for(options: CommonOptions) -> World:
    world = shared_world(options.seed, options.row)
    if options.at is not None:
        if world.platform is not None:
            raise ValueError(f"at={options.at}: an emulated platform moves the cameras of farm seed "
                             f"{options.seed}; leave out at= (the platform decides where they are)")
        world.position = options.at
    return world


class EmulatedCamera(DepthCamera):
    """Base of the emulated cameras. world: where the camera is; mount: camera-in-base_link pose (default
    looking_at_row()); name: recording namespace (default from the model)."""

    model = "emulated"
    fps = 30.0

    def __init__(self, world: World, serial: str, mount: Extrinsics | None = None,
                 faults: Faults = Faults(), seed: int = 0, name: str | None = None) -> None:
        super().__init__(name or name_for(self.model), mount if mount is not None else looking_at_row())
        self.world = world
        self.faults = faults
        self._info = DeviceInfo(model=self.model, serial=serial, firmware=FIRMWARE, emulated=True)
        self._seed = seed
        self._number = 0          # device frame counter, never reset
        self._captures = 0        # capture() calls served, for fault injection
        self._fault_rng = np.random.default_rng([seed, 7])

    @property
    def info(self) -> DeviceInfo:
        return self._info

    def noise_rng(self, number: int) -> np.random.Generator:
        """The noise generator of frame `number`: same seed and frame, same noise."""
        return np.random.default_rng([self._seed, number, 1])

    def pose(self) -> np.ndarray:
        """4x4 camera-to-world of the depth sensor now (its imager, as mounted)."""
        return self.world.camera_pose(self._mount)

    def _start(self) -> None:
        pass

    def _stop(self) -> None:
        pass

    def _capture(self, timeout: float) -> RGBDFrame:
        index = self._captures
        self._captures += 1
        f = self.faults
        if 0 <= f.disconnect_after <= index:
            raise CameraDisconnected(f"{self.model} {self.info.serial}: emulated disconnect after "
                                     f"{f.disconnect_after} captures (disconnect_after option)")
        if index == f.timeout_at:
            raise CameraTimeout(f"{self.model} {self.info.serial}: no frame within {timeout:.3f} s "
                                "(emulated timeout, timeout_at option)")
        self._number += 1
        while f.drop > 0 and self._fault_rng.random() < f.drop:
            self._number += 1     # a dropped frame: the device counter moves on
        return self._render_frame(self._number, self._number / self.fps)

    def _frame(self, number: int, timestamp: float, **fields) -> RGBDFrame:
        """An RGBDFrame stamped with this camera's identity and clocks."""
        return RGBDFrame(timestamp=timestamp, system_time=time.time(), frame_number=number,
                         device=self._info, **fields)

    @abc.abstractmethod
    def _render_frame(self, number: int, timestamp: float) -> RGBDFrame:
        """Render frame `number` at device time `timestamp` (s) from the World's current pose."""
