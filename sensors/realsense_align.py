"""Depth aligned to the colour camera, as librealsense's `rs.align` makes it: realsense-ros's
`aligned_depth_to_color` stream, the depth most RGB-D data sets annotated on colour are made from.

The same URI option wherever a D435 is opened, real or emulated: `align=color` (default `off`). Each
depth pixel is taken to the colour camera with its depth and the depth-to-colour extrinsics and written
over the colour pixels its footprint covers; the result is on the colour grid, in the depth's units,
with the colour intrinsics, 0 where no depth pixel lands. It runs after the post-processing filters,
as in realsense-ros. The IR images stay on the depth imager's grid, so an aligned frame carries none.
`ColorAlignment` runs librealsense's own `rs.align` on numpy images through an `rs.software_device`,
so an emulated camera's depth is aligned by exactly the code a real camera's is.
"""
from __future__ import annotations

import numpy as np

from sensors.geometry import Extrinsics, Intrinsics
from sensors.realsense_sdk import import_sdk
from sensors.uri import DeviceURI

ALIGN_CHOICES = ("off", "color")


def take_align_option(uri: DeviceURI) -> bool:
    """True where a D435 URI asks for depth aligned to colour (`align=color`)."""
    return uri.take("align", str, "off", choices=ALIGN_CHOICES) == "color"


def rs_intrinsics(rs, k: Intrinsics):
    """Intrinsics as rs.intrinsics: plumb_bob is librealsense's Brown-Conrady, with the same coefficients."""
    out = rs.intrinsics()
    out.width, out.height, out.fx, out.fy, out.ppx, out.ppy = k.width, k.height, k.fx, k.fy, k.cx, k.cy
    distorted = k.model == "plumb_bob"
    out.model = rs.distortion.brown_conrady if distorted else rs.distortion.none
    out.coeffs = [float(c) for c in k.coeffs[:5]] if distorted else [0.0] * 5
    return out


class ColorAlignment:
    """librealsense's alignment of depth to colour over numpy images of one camera.

    depth_intrinsics, color_intrinsics: the two grids; depth_to_color: metres, depth frame to colour
    frame; depth_scale: metres per depth unit."""

    def __init__(self, depth_intrinsics: Intrinsics, color_intrinsics: Intrinsics, depth_to_color: Extrinsics,
                 depth_scale: float) -> None:
        rs = self._rs = import_sdk()
        self._device = rs.software_device()
        self._sensors, self._profiles = [], []
        for name, kind, k, fmt, bpp in (("Stereo Module", rs.stream.depth, depth_intrinsics, rs.format.z16, 2),
                                        ("RGB Camera", rs.stream.color, color_intrinsics, rs.format.rgb8, 3)):
            stream = rs.video_stream()
            stream.type, stream.index, stream.uid = kind, 0, len(self._sensors)
            stream.width, stream.height, stream.fps, stream.bpp, stream.fmt = k.width, k.height, 30, bpp, fmt
            stream.intrinsics = rs_intrinsics(rs, k)
            sensor = self._device.add_sensor(name)
            self._profiles.append(sensor.add_video_stream(stream).as_video_stream_profile())
            self._sensors.append(sensor)
        self._sensors[0].add_read_only_option(rs.option.depth_units, float(depth_scale))
        e = rs.extrinsics()
        e.rotation = np.asarray(depth_to_color.rotation, np.float64).T.ravel().tolist()   # column-major
        e.translation = np.asarray(depth_to_color.translation, np.float64).tolist()
        self._profiles[0].register_extrinsics_to(self._profiles[1], e)
        self._syncer = rs.syncer()
        for sensor, profile in zip(self._sensors, self._profiles):
            sensor.open(profile)
            sensor.start(self._syncer)
        self._align = rs.align(rs.stream.color)
        self._sizes = [(k.width, k.height) for k in (depth_intrinsics, color_intrinsics)]
        self._count = 0
        # The syncer hands out the first depth frame alone, before it has seen the colour stream: send
        # it a blank pair first, and let it go.
        blank = [np.zeros((h, w) + shape, dtype) for (w, h), shape, dtype in zip(self._sizes, ((), (3,)),
                                                                                  (np.uint16, np.uint8))]
        self._send(*blank)
        while self._syncer.poll_for_frames():
            pass

    def __call__(self, depth: np.ndarray, color: np.ndarray) -> np.ndarray:
        """The depth (H, W) uint16 of the depth grid aligned to the colour grid: (h, w) uint16, same units;
        color: (h, w, 3) uint8, the colour image taken with it."""
        number = self._send(depth, color)
        for _ in range(3):
            frames = self._syncer.wait_for_frames(5000)
            if frames.size() == 2 and frames.get_depth_frame().get_frame_number() == number:
                aligned = self._align.process(frames).get_depth_frame()
                return np.asanyarray(aligned.get_data()).copy()
        raise RuntimeError(f"librealsense did not pair depth and colour frame {number} for alignment")

    def _send(self, depth: np.ndarray, color: np.ndarray) -> int:
        """Hand one depth and colour pair to the software device, numbered and timed on its own clock
        (the alignment does not depend on either); returns its frame number."""
        rs = self._rs
        self._count += 1
        for sensor, profile, image, (width, _), bpp in zip(self._sensors, self._profiles, (depth, color), self._sizes,
                                                           (2, 3)):
            f = rs.software_video_frame()
            f.pixels = np.ascontiguousarray(image, np.uint16 if bpp == 2 else np.uint8)
            f.bpp, f.stride = bpp, bpp * width
            f.timestamp, f.domain, f.frame_number = self._count * 1000.0 / 30, rs.timestamp_domain.hardware_clock, \
                self._count
            f.profile = profile
            sensor.on_video_frame(f)
        return self._count

    def close(self) -> None:
        for sensor in self._sensors:
            sensor.stop()
            sensor.close()
