"""The `d435://` camera: an Intel RealSense D435 (or its librealsense recording) through pyrealsense2.

URI: `d435://` opens the first connected RealSense; options:
  serial=…                 the device's serial number
  file=PATH.db3|PATH.bag   play a librealsense recording instead of a device (same pipeline code)
  depth=WxH@FPS            depth stream, default 848x480@30 (a recording: what it holds)
  color=WxH@FPS|off        colour stream (RGB8), default 1280x720@30
  ir=1                     also stream the left infrared imager (Y8, on the depth grid)
  depth_units=M            metres per depth unit, default 0.001
  preset=NAME              visual preset: default, hand, high_accuracy, high_density, medium_density, …
  emitter=0|1              IR projector off/on;  laser_power=MW  projector power in milliwatts (0–360)
  decimation=N, spatial=1, temporal=1, hole_filling=0|1|2
                           librealsense post-processing filters, applied in the order Intel recommends
  align=color|off          depth aligned to the colour stream by rs.align after the filters, as
                           realsense-ros's aligned_depth_to_color (needs colour; not with ir=1)
  realtime=0|1             playback of a file only: 1 plays at recorded speed (may skip frames), default 0 (every frame)
  name=…                   the camera's name in recordings (default d435)

Timestamps are the device's hardware clock (ms → s). A capture with no frame in time raises CameraTimeout;
an unplugged device, and the end of a recording, raise CameraDisconnected.
"""
from __future__ import annotations

import os
import tempfile
import time
from pathlib import Path
from typing import Optional

import cv2
import numpy as np

from sensors.camera import DepthCamera
from sensors.errors import BackendUnavailable, CameraDisconnected, CameraError, CameraNotFound, CameraTimeout
from sensors.frame import DeviceInfo, RGBDFrame
from sensors.geometry import Extrinsics, Intrinsics
from sensors.realsense_align import take_align_option
from sensors.realsense_filters import Filters, take_filter_options
from sensors.realsense_sdk import import_sdk
from sensors.uri import DeviceURI, parse_size

DEFAULT_DEPTH = (848, 480, 30)
DEFAULT_COLOR = (1280, 720, 30)
LIVE_ONLY = ("depth_units", "preset", "emitter", "laser_power", "serial")


def intrinsics_from(rs, i) -> Intrinsics:
    """berrysense Intrinsics from rs.intrinsics.

    Brown-Conrady is OpenCV's model: plumb_bob with the same (k1, k2, p1, p2, k3). The 'modified' and
    'inverse' variants (D400 colour) apply the tangential terms after the radial ones, so an equivalent
    plumb_bob is fitted to librealsense's own projection over the image. All-zero coefficients are 'none'.
    """
    coeffs = tuple(float(c) for c in i.coeffs[:5])
    if not any(coeffs) or i.model == rs.distortion.none:
        return Intrinsics(i.width, i.height, i.fx, i.fy, i.ppx, i.ppy)
    if i.model == rs.distortion.brown_conrady:
        return Intrinsics(i.width, i.height, i.fx, i.fy, i.ppx, i.ppy, "plumb_bob", coeffs)
    if i.model in (rs.distortion.modified_brown_conrady, rs.distortion.inverse_brown_conrady):
        return Intrinsics(i.width, i.height, i.fx, i.fy, i.ppx, i.ppy, "plumb_bob", fitted_plumb_bob(rs, i))
    raise CameraError(f"unsupported lens model {i.model} for a {i.width}x{i.height} stream; berrysense handles "
                      "none and the Brown-Conrady family (the D400 cameras' models)")


def fitted_plumb_bob(rs, i) -> tuple:
    """plumb_bob (k1, k2, p1, p2, k3) reproducing rs2_project_point_to_pixel for `i` (least squares)."""
    v, u = np.meshgrid(np.linspace(0, i.height - 1, 13), np.linspace(0, i.width - 1, 13), indexing="ij")
    x, y = ((u - i.ppx) / i.fx).ravel(), ((v - i.ppy) / i.fy).ravel()
    pixels = np.array([rs.rs2_project_point_to_pixel(i, [float(a), float(b), 1.0]) for a, b in zip(x, y)])
    xd, yd = (pixels[:, 0] - i.ppx) / i.fx, (pixels[:, 1] - i.ppy) / i.fy
    r2 = x * x + y * y
    # plumb_bob: xd - x = x (k1 r2 + k2 r2^2 + k3 r2^3) + 2 p1 x y + p2 (r2 + 2 x^2), likewise y: linear in coeffs.
    ax = np.stack([x * r2, x * r2 ** 2, 2 * x * y, r2 + 2 * x * x, x * r2 ** 3], axis=1)
    ay = np.stack([y * r2, y * r2 ** 2, r2 + 2 * y * y, 2 * x * y, y * r2 ** 3], axis=1)
    solution = np.linalg.lstsq(np.concatenate([ax, ay]), np.concatenate([xd - x, yd - y]), rcond=None)[0]
    return tuple(float(c) for c in solution)


def extrinsics_from(e) -> Extrinsics:
    """rs.extrinsics (rotation column-major, metres) as Extrinsics."""
    return Extrinsics(np.asarray(e.rotation, dtype=np.float64).reshape(3, 3).T, np.asarray(e.translation))


def color_array(rs, frame) -> np.ndarray:
    """A colour frame as (H, W, 3) uint8 RGB, whatever the format it was streamed or recorded in."""
    data = np.asanyarray(frame.get_data())
    fmt = frame.profile.format()
    if fmt == rs.format.rgb8:
        return data.copy()
    if fmt == rs.format.bgr8:
        return np.ascontiguousarray(data[..., ::-1])
    if fmt in (rs.format.rgba8, rs.format.bgra8):
        rgb = data[..., :3] if fmt == rs.format.rgba8 else data[..., 2::-1]
        return np.ascontiguousarray(rgb)
    if fmt == rs.format.yuyv:
        return cv2.cvtColor(data.reshape(frame.get_height(), frame.get_width(), 2), cv2.COLOR_YUV2RGB_YUYV)
    raise CameraError(f"colour format {fmt} is not supported; stream rgb8, bgr8 or yuyv")


def apply_settings(rs, device, settings: dict) -> None:
    """Set depth-sensor options before streaming: hardware-clock timestamps, then `settings`
    (depth_units m, preset name, emitter bool, laser_power mW), each checked against the device's range."""
    sensor = device.first_depth_sensor()
    options = {"depth_units": rs.option.depth_units, "preset": rs.option.visual_preset,
               "emitter": rs.option.emitter_enabled, "laser_power": rs.option.laser_power}
    if sensor.supports(rs.option.global_time_enabled):
        sensor.set_option(rs.option.global_time_enabled, 0)   # timestamps on the device's own clock
    for key, value in settings.items():
        option = options[key]
        if not sensor.supports(option):
            raise CameraError(f"{device.get_info(rs.camera_info.name)}: option {key} is not supported by this device")
        number = float(getattr(rs.rs400_visual_preset, value)) if key == "preset" else float(value)
        r = sensor.get_option_range(option)
        if not r.min <= number <= r.max:
            raise ValueError(f"d435://: {key}={value} is outside the device's range {r.min:g}..{r.max:g}")
        try:
            sensor.set_option(option, number)
        except RuntimeError as e:
            raise ValueError(f"d435://: {key}={value} was refused ({e}); the device takes {r.min:g}..{r.max:g} "
                             f"in steps of {r.step:g}") from None


class RealSenseCamera(DepthCamera):
    """A RealSense D435 or a librealsense recording, through one rs.pipeline."""

    def __init__(self, rs, serial: Optional[str], file: Optional[str], depth, color, ir: bool, settings: dict,
                 filters: Filters, realtime: bool, name: Optional[str], align: bool = False) -> None:
        super().__init__(name or "d435")
        self.rs = rs
        self.file = file
        self._depth, self._color, self._ir = depth, color, ir
        self._settings, self._filters, self._realtime = settings, filters, realtime
        self._align = rs.align(rs.stream.color) if align else None
        self._pipeline = None
        self._device = None
        self._last_number: Optional[int] = None
        self.dropped = 0   # frames the device counter skipped since opening (USB bandwidth, CPU load)
        self._info, self.serial = self._find_device(serial)

    # --- device discovery -------------------------------------------------------------------------------
    def _find_device(self, serial: Optional[str]) -> tuple[DeviceInfo, str]:
        rs = self.rs
        if self.file:
            ctx = rs.context()
            try:
                device = ctx.load_device(self.file)
            except RuntimeError as e:
                raise CameraNotFound(f"d435://: cannot read recording {self.file}: {e}") from None
            try:
                return self._device_info(device), device.get_info(rs.camera_info.serial_number)
            finally:
                ctx.unload_device(self.file)
        try:
            devices = list(rs.context().query_devices())
        except RuntimeError as e:
            raise BackendUnavailable(f"librealsense cannot enumerate USB devices ({e}); install libusb "
                                     "(`apt-get install libusb-1.0-0`) and the udev rules "
                                     "99-realsense-libusb.rules") from None
        if not devices:
            raise CameraNotFound("d435://: no RealSense camera connected; check the USB 3 cable and the udev rules "
                                 "(99-realsense-libusb.rules), or play a recording with d435://?file=PATH.db3")
        serials = [d.get_info(rs.camera_info.serial_number) for d in devices]
        if serial is None:
            return self._device_info(devices[0]), serials[0]
        if serial not in serials:
            raise CameraNotFound(f"d435://: no RealSense with serial {serial}; connected: {', '.join(serials)}")
        return self._device_info(devices[serials.index(serial)]), serial

    def _device_info(self, device) -> DeviceInfo:
        rs = self.rs
        name = device.get_info(rs.camera_info.name) if device.supports(rs.camera_info.name) else "RealSense"
        firmware = (device.get_info(rs.camera_info.firmware_version)
                    if device.supports(rs.camera_info.firmware_version) else "")
        return DeviceInfo(model=name.replace("Intel RealSense ", ""),
                          serial=device.get_info(rs.camera_info.serial_number), firmware=firmware, emulated=False)

    @property
    def info(self) -> DeviceInfo:
        return self._info

    # --- streaming --------------------------------------------------------------------------------------
    def _config(self):
        rs = self.rs
        config = rs.config()
        if self.file:
            config.enable_device_from_file(self.file, repeat_playback=False)
        else:
            config.enable_device(self.serial)
        if self.file and self._depth is None and self._color is None:
            config.enable_all_streams()
            return config
        depth = self._depth or (None if self.file else DEFAULT_DEPTH)
        config.enable_stream(rs.stream.depth, *_wh(depth), rs.format.z16, _fps(depth))
        if self._ir:
            config.enable_stream(rs.stream.infrared, 1, *_wh(depth), rs.format.y8, _fps(depth))
        if self._color is not False:
            color = self._color or (None if self.file else DEFAULT_COLOR)
            config.enable_stream(rs.stream.color, *_wh(color), rs.format.rgb8, _fps(color))
        return config

    def _start(self) -> None:
        rs = self.rs
        pipeline = rs.pipeline()
        config = self._config()
        try:
            if not self.file:
                apply_settings(rs, config.resolve(rs.pipeline_wrapper(pipeline)).get_device(), self._settings)
            profile = pipeline.start(config)
        except RuntimeError as e:
            raise self._error("cannot start streaming", e) from None
        self._pipeline = pipeline
        self._device = profile.get_device()
        if self.file:
            self._device.as_playback().set_real_time(self._realtime)
        self.depth_scale = self._device.first_depth_sensor().get_depth_scale()
        depth_profile = profile.get_stream(rs.stream.depth)
        self._color_profile = next((s for s in profile.get_streams() if s.stream_type() == rs.stream.color), None)
        self.depth_to_color = (extrinsics_from(depth_profile.get_extrinsics_to(self._color_profile))
                               if self._color_profile is not None else None)
        self._has_ir = any(s.stream_type() == rs.stream.infrared and s.stream_index() in (0, 1)
                           for s in profile.get_streams())
        if self._align is not None and self._color_profile is None:
            self._stop()
            raise CameraError(f"{self._info.model} {self.serial}: align=color, but the "
                              f"{'recording' if self.file else 'device'} streams no colour")
        self._intrinsics: dict = {}
        self._last_number = None   # a recording starts again from its first frame

    def _stop(self) -> None:
        pipeline, self._pipeline = self._pipeline, None
        if pipeline is not None:
            try:
                pipeline.stop()
            except RuntimeError:
                pass   # a removed device has stopped already

    def _capture(self, timeout: float) -> RGBDFrame:
        deadline = time.monotonic() + timeout
        while True:
            wait_ms = max(1, int(round((deadline - time.monotonic()) * 1000)))
            if self.file:
                wait_ms = min(wait_ms, 100)   # look at the playback status often: its end is a disconnect
            try:
                ok, frames = self._pipeline.try_wait_for_frames(wait_ms)
            except RuntimeError as e:
                raise self._error("lost the stream", e) from None
            if not ok:
                if time.monotonic() < deadline and self.file and not self._playback_ended():
                    continue
                self._raise_missing(timeout)
            depth = frames.get_depth_frame()
            # The syncer may hand out a depth frame again, paired with the next colour frame: skip it.
            # Aligned depth needs its colour frame.
            if depth and (self._last_number is None or depth.get_frame_number() > self._last_number) \
                    and (self._align is None or frames.get_color_frame()):
                return self._frame(frames)
            if time.monotonic() >= deadline:
                self._raise_missing(timeout)

    def _raise_missing(self, timeout: float) -> None:
        who = f"{self._info.model} {self.serial}"
        if self.file:
            if self._playback_ended():
                raise CameraDisconnected(f"{who}: end of recording {self.file}")
        elif not self._device.is_connected():
            raise CameraDisconnected(f"{who}: device removed; reconnect it and open the camera again")
        raise CameraTimeout(f"{who}: no frame within {timeout:.3f} s")

    def _playback_ended(self) -> bool:
        return self._device.as_playback().current_status() == self.rs.playback_status.stopped

    def _error(self, what: str, e: RuntimeError) -> CameraError:
        who = f"{self._info.model} {self.serial}"
        if "disconnect" in str(e).lower() or (self._device is not None and not self.file
                                               and not self._device.is_connected()):
            return CameraDisconnected(f"{who}: {what}: device removed ({e})")
        return CameraError(f"{who}: {what}: {e}")

    def _frame(self, frames) -> RGBDFrame:
        rs = self.rs
        raw = frames.get_depth_frame()
        if self._align is not None:     # the filters, then the alignment, as realsense-ros runs them
            depth_frame = self._align.process(self._filters.frames(frames).as_frameset()).get_depth_frame()
        else:
            depth_frame = self._filters.depth(raw)
        number = raw.get_frame_number()
        if self._last_number is not None and number > self._last_number + 1:
            self.dropped += number - self._last_number - 1
        self._last_number = number
        depth = np.asanyarray(depth_frame.get_data()).copy()
        color = color_k = ir = None
        if self._color_profile is not None:
            c = frames.get_color_frame()
            if c:
                color = color_array(rs, c)
                color_k = self._intrinsics_of(c.profile)
        if self._has_ir and self._align is None:     # a recording plays its IR even without ir=1
            f = frames.get_infrared_frame(1) or frames.get_infrared_frame(0)
            if f:
                ir = np.asanyarray(self._filters.ir(f).get_data()).copy()
        return RGBDFrame(depth=depth, depth_scale=self.depth_scale,
                         depth_intrinsics=self._intrinsics_of(depth_frame.profile),
                         timestamp=raw.get_timestamp() / 1000.0, system_time=time.time(), frame_number=number,
                         device=self._info, color=color, color_intrinsics=color_k,
                         depth_to_color=(Extrinsics() if self._align is not None else self.depth_to_color)
                         if color is not None else None,
                         ir=ir if ir is not None and ir.shape == depth.shape else None)

    def _intrinsics_of(self, profile) -> Intrinsics:
        v = profile.as_video_stream_profile()
        key = (v.stream_type(), v.stream_index(), v.width(), v.height())
        if key not in self._intrinsics:
            self._intrinsics[key] = intrinsics_from(self.rs, v.get_intrinsics())
        return self._intrinsics[key]


def _wh(mode) -> tuple[int, int]:
    return (mode[0], mode[1]) if mode else (0, 0)


def _fps(mode) -> int:
    return (mode[2] or 30) if mode else 0


def _stream(uri: DeviceURI, name: str):
    text = uri.take(name, str, None)
    if text is None:
        return None
    if text.lower() in ("off", "0", "none", "false"):
        return False
    try:
        return parse_size(text)
    except ValueError as e:
        raise ValueError(f"{uri.uri}: option {name}={text!r}: {e}") from None


def playable(path: str) -> str:
    """A file librealsense plays: .db3 as is; a ROS1 .bag converted to a .db3 (cached next to the temp dir)."""
    if not os.path.exists(path):
        raise CameraNotFound(f"d435://: no recording at {path}")
    if not path.endswith(".bag"):
        return path
    rs = import_sdk()
    stat = os.stat(path)
    out = Path(tempfile.gettempdir()) / f"berrysense-{Path(path).stem}-{stat.st_size}-{int(stat.st_mtime)}.db3"
    if not out.exists():
        try:
            rs.context().convert_bag_to_db3(path, str(out))
        except RuntimeError as e:
            raise CameraNotFound(f"d435://: cannot convert the ROS1 recording {path} for librealsense: {e}") from None
    return str(out)


def open_camera(uri: DeviceURI) -> RealSenseCamera:
    """Open the RealSense (or recording) a `d435://` URI names (not started)."""
    rs = import_sdk()
    file = uri.take("file", str, None)
    depth, color = _stream(uri, "depth"), _stream(uri, "color")
    if depth is False:
        raise ValueError(f"{uri.uri}: depth=off is not possible; a depth camera streams depth")
    settings = {}
    for key, kind in (("depth_units", float), ("preset", str), ("emitter", bool), ("laser_power", float)):
        value = uri.take(key, kind, None)
        if value is not None:
            settings[key] = value
    if "preset" in settings and settings["preset"] not in rs.rs400_visual_preset.__members__:
        raise ValueError(f"{uri.uri}: preset={settings['preset']!r} is not a visual preset; use one of "
                         + ", ".join(rs.rs400_visual_preset.__members__))
    filters = Filters(rs, take_filter_options(uri))
    serial = uri.take("serial", str, None)
    realtime = uri.take("realtime", bool, False)
    name = uri.take("name", str, None)
    ir = uri.take("ir", bool, False)
    align = take_align_option(uri, color is not False, ir)
    uri.done()
    if file:
        live = [k for k in LIVE_ONLY if k in settings or (k == "serial" and serial)]
        if live:
            raise ValueError(f"{uri.uri}: option(s) {', '.join(live)} set a live device; a recording plays "
                             "as it was recorded")
        file = playable(file)
    return RealSenseCamera(rs, serial, file, depth, color, ir, settings, filters, realtime, name, align)
