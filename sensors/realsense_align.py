"""Depth aligned to the colour camera, as librealsense's `rs.align` makes it: realsense-ros's
`aligned_depth_to_color` stream, the depth most RGB-D data sets annotated on colour are made from.

The same URI option wherever a D435 is opened, real or emulated: `align=color` (default `off`). Each
depth pixel is taken to the colour camera with its depth and the depth-to-colour extrinsics and written
over the colour pixels its footprint covers; the result is on the colour grid, in the depth's units,
with the colour intrinsics, 0 where no depth pixel lands. librealsense writes each pixel's depth as
the depth camera measured it (its z, not the colour camera's), exact where the cameras share an
orientation, as the D435's do to within a fraction of a degree. It runs after the post-processing
filters, as in realsense-ros. The IR images and the disparity stay on the depth imager's grid, so an
aligned frame carries neither. `ColorAlignment` runs librealsense's own `rs.align` on numpy images
through an `rs.software_device`, so an emulated camera's depth is aligned by exactly the code a real
camera's is.
"""
from __future__ import annotations

import numpy as np

from sensors.geometry import Extrinsics, Intrinsics
from sensors.realsense_sdk import add_video_stream, import_sdk, rs_extrinsics, send_video_frame
from sensors.uri import DeviceURI

ALIGN_CHOICES = ("off", "color")


def take_align_option(uri: DeviceURI, color: bool, ir: bool = False) -> bool:
    """True where a D435 URI asks for depth aligned to colour (`align=color`); a ValueError naming the
    URI where it also turns the colour stream off (color False) or asks for IR (ir True), which stays
    on the depth imager's grid."""
    align = uri.take("align", str, "off", choices=ALIGN_CHOICES) == "color"
    if align and not color:
        raise ValueError(f"{uri.uri}: align=color aligns depth to the colour stream; leave color=off out")
    if align and ir:
        raise ValueError(f"{uri.uri}: align=color leaves no IR on the aligned grid; leave ir=1 or align out")
    return align


class ColorAlignment:
    """librealsense's alignment of depth to colour over numpy images of one camera.

    depth_intrinsics, color_intrinsics: the two grids; depth_to_color: metres, depth frame to colour
    frame; depth_scale: metres per depth unit. close() (or leaving a `with` block) stops its device."""

    def __init__(self, depth_intrinsics: Intrinsics, color_intrinsics: Intrinsics, depth_to_color: Extrinsics,
                 depth_scale: float) -> None:
        rs = self._rs = import_sdk()
        self._device = rs.software_device()
        self._shapes = ((depth_intrinsics.height, depth_intrinsics.width),
                        (color_intrinsics.height, color_intrinsics.width, 3))
        self._sensors = [self._device.add_sensor("Stereo Module"), self._device.add_sensor("RGB Camera")]
        self._profiles = [
            add_video_stream(rs, self._sensors[0], rs.stream.depth, 0, depth_intrinsics, rs.format.z16, 2),
            add_video_stream(rs, self._sensors[1], rs.stream.color, 1, color_intrinsics, rs.format.rgb8, 3)]
        self._sensors[0].add_read_only_option(rs.option.depth_units, float(depth_scale))
        self._profiles[0].register_extrinsics_to(self._profiles[1], rs_extrinsics(rs, depth_to_color))
        self._syncer = rs.syncer()
        self._align = rs.align(rs.stream.color)
        self._count = 0
        self._started = []
        try:
            for sensor, profile in zip(self._sensors, self._profiles):
                sensor.open(profile)
                self._started.append(sensor)
                sensor.start(self._syncer)
            # The syncer hands out the first depth frame alone, before it has seen the colour stream:
            # send it a blank pair first, and let it go.
            self._send(np.zeros(self._shapes[0], np.uint16), np.zeros(self._shapes[1], np.uint8))
            while self._syncer.poll_for_frames():
                pass
        except BaseException:
            self.close()
            raise

    def __call__(self, depth: np.ndarray, color: np.ndarray) -> np.ndarray:
        """The depth (H, W) uint16 of the depth grid aligned to the colour grid: (h, w) uint16, same units,
        0 where no depth pixel lands; color: (h, w, 3) uint8, the colour image taken with it."""
        for image, shape, what in zip((depth, color), self._shapes, ("depth", "colour")):
            if np.shape(image) != shape:
                raise ValueError(f"{what} image of shape {np.shape(image)}; this alignment takes {shape}")
        number = self._send(np.asarray(depth, np.uint16), np.asarray(color, np.uint8))
        try:
            for _ in range(3):
                frames = self._syncer.wait_for_frames(5000)
                if frames.size() == 2 and frames.get_depth_frame().get_frame_number() == number:
                    aligned = self._align.process(frames).get_depth_frame()
                    return np.asanyarray(aligned.get_data()).copy()
        except RuntimeError as e:
            raise RuntimeError(f"librealsense did not pair depth and colour frame {number} for alignment: "
                               f"{e}") from None
        raise RuntimeError(f"librealsense did not pair depth and colour frame {number} for alignment")

    def _send(self, depth: np.ndarray, color: np.ndarray) -> int:
        """Hand one depth and colour pair to the software device, numbered and timed on its own clock
        (the alignment depends on neither); returns its frame number."""
        self._count += 1
        for sensor, profile, image in zip(self._sensors, self._profiles, (depth, color)):
            send_video_frame(self._rs, sensor, profile, image, self._count, self._count * 1000.0 / 30)
        return self._count

    def close(self) -> None:
        """Stop and close the software device's sensors (again: nothing)."""
        started, self._started = self._started, []
        for sensor in started:
            for step in (sensor.stop, sensor.close):
                try:
                    step()
                except RuntimeError:
                    pass            # opened but not started: nothing to stop

    def __enter__(self) -> "ColorAlignment":
        return self

    def __exit__(self, *exc) -> None:
        self.close()
