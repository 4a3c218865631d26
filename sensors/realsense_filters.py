"""librealsense's depth post-processing, for the D435 driver and for any depth image.

The same URI options everywhere a D435 is opened, real or emulated: `decimation=N` (1..8),
`spatial=1`, `temporal=1`, `hole_filling=0|1|2`; all off by default, as realsense-ros streams depth.
`Filters` chains librealsense's own filters in the order Intel recommends (decimation; depth to
disparity, spatial, temporal, back to depth; hole filling). `DepthPostProcessing` runs that chain on a
numpy depth image through an `rs.software_device`, so an emulated camera's depth goes through exactly
the code a real camera's does.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Optional

import numpy as np

from sensors.geometry import Intrinsics
from sensors.realsense_sdk import add_video_stream, import_sdk, send_video_frame
from sensors.uri import DeviceURI


@dataclass(frozen=True)
class FilterSettings:
    """Which post-processing filters run. decimation: 1 (off) to 8; hole_filling: None (off) or the
    filter's mode 0 (fill from the left), 1 (farthest neighbour), 2 (nearest neighbour)."""

    decimation: int = 1
    spatial: bool = False
    temporal: bool = False
    hole_filling: Optional[int] = None

    def __post_init__(self) -> None:
        if not 1 <= self.decimation <= 8:
            raise ValueError(f"decimation={self.decimation} must lie in 1..8")
        if self.hole_filling not in (None, 0, 1, 2):
            raise ValueError(f"hole_filling={self.hole_filling} must be 0, 1 or 2")

    @property
    def any(self) -> bool:
        return self.decimation > 1 or self.spatial or self.temporal or self.hole_filling is not None


def take_filter_options(uri: DeviceURI) -> FilterSettings:
    """The post-processing options of a D435 URI (decimation, spatial, temporal, hole_filling)."""
    # take() checks the ranges FilterSettings holds to, so that a bad value names the URI and its option.
    hole_filling = uri.take("hole_filling", int, None, choices=(0, 1, 2))
    decimation = uri.take("decimation", int, 1, low=1, high=8)
    return FilterSettings(decimation, uri.take("spatial", bool, False), uri.take("temporal", bool, False),
                          hole_filling)


class Filters:
    """The librealsense post-processing chain chosen by `settings`, in Intel's recommended order."""

    def __init__(self, rs, settings: FilterSettings) -> None:
        self.chain = []
        self.ir_decimation = None
        if settings.decimation > 1:
            self.chain.append(rs.decimation_filter(settings.decimation))
            self.ir_decimation = rs.decimation_filter(settings.decimation)   # keeps IR on the decimated grid
        if settings.spatial or settings.temporal:
            self.chain.append(rs.disparity_transform(True))
            if settings.spatial:
                self.chain.append(rs.spatial_filter())
            if settings.temporal:
                self.chain.append(rs.temporal_filter())
            self.chain.append(rs.disparity_transform(False))
        if settings.hole_filling is not None:
            self.chain.append(rs.hole_filling_filter(settings.hole_filling))

    def depth(self, frame):
        return self.frames(frame).as_depth_frame()

    def frames(self, frames):
        """The chain over a frame or a frameset (librealsense's filters process its depth, pass the rest)."""
        for f in self.chain:
            frames = f.process(frames)
        return frames

    def ir(self, frame):
        return self.ir_decimation.process(frame) if self.ir_decimation else frame


class DepthPostProcessing:
    """librealsense's filters over numpy depth images of one stream (one instance per camera: the
    temporal filter remembers earlier frames).

    intrinsics: the depth grid's; depth_scale: metres per unit; baseline: metres between the imagers
    (the disparity transform of the spatial and temporal filters needs it)."""

    def __init__(self, settings: FilterSettings, intrinsics: Intrinsics, depth_scale: float,
                 baseline: float) -> None:
        rs = self._rs = import_sdk()
        self.settings = settings
        self._filters = Filters(rs, settings)
        self._device = rs.software_device()
        sensor = self._sensor = self._device.add_sensor("Stereo Module")
        self._profile = add_video_stream(rs, sensor, rs.stream.depth, 0, intrinsics, rs.format.z16, 2)
        sensor.add_read_only_option(rs.option.depth_units, float(depth_scale))
        sensor.add_read_only_option(rs.option.stereo_baseline, float(baseline * 1000.0))   # mm
        self._queue = rs.frame_queue(2)
        sensor.open(self._profile)
        sensor.start(self._queue)

    def __call__(self, depth: np.ndarray, number: int, timestamp: float) -> tuple[np.ndarray, Intrinsics]:
        """Filter one depth image. depth: (H, W) uint16 in depth_scale units (0 = no measurement) on the
        grid of the intrinsics given at construction; number: its frame number; timestamp: its device
        time, s. Returns the filtered depth (h, w) uint16 in the same units and its intrinsics (smaller
        under decimation)."""
        send_video_frame(self._rs, self._sensor, self._profile, np.asarray(depth, np.uint16), number,
                         timestamp * 1000.0)
        frame = self._queue.wait_for_frame(5000)
        out = self._filters.depth(frame)
        i = out.profile.as_video_stream_profile().intrinsics
        return (np.asanyarray(out.get_data()).copy(),
                Intrinsics(i.width, i.height, i.fx, i.fy, i.ppx, i.ppy))

    def close(self) -> None:
        self._sensor.stop()
        self._sensor.close()
