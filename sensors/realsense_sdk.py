"""Loading pyrealsense2, the one heavy optional SDK of the D435 backends: imported only when a d435://
camera or librealsense's filters are used, so `import sensors` loads no SDK; and the few conversions
that hand numpy images to librealsense through an rs.software_device."""
from __future__ import annotations

import numpy as np

from sensors.errors import BackendUnavailable
from sensors.geometry import Extrinsics, Intrinsics


def import_sdk():
    """pyrealsense2, or BackendUnavailable naming what to install."""
    try:
        import pyrealsense2 as rs       # the SDK: only when a backend needs it
    except (ImportError, OSError) as e:
        if "libusb" in str(e):   # the wheel's extension module is there but its system library is not
            raise BackendUnavailable(f"pyrealsense2 is installed but cannot load ({e}); install libusb: "
                                     "`apt-get install libusb-1.0-0`") from None
        raise BackendUnavailable(f"d435:// needs pyrealsense2 ({e}); install it with `pip install pyrealsense2` "
                                 "(Intel RealSense SDK 2.0 Python wrapper)") from None
    return rs


def rs_intrinsics(rs, k: Intrinsics):
    """Intrinsics as rs.intrinsics: plumb_bob is librealsense's Brown-Conrady, with the same coefficients."""
    out = rs.intrinsics()
    out.width, out.height, out.fx, out.fy, out.ppx, out.ppy = k.width, k.height, k.fx, k.fy, k.cx, k.cy
    distorted = k.model == "plumb_bob"
    out.model = rs.distortion.brown_conrady if distorted else rs.distortion.none
    out.coeffs = [float(c) for c in k.coeffs[:5]] if distorted else [0.0] * 5
    return out


def rs_extrinsics(rs, e: Extrinsics):
    """Extrinsics as rs.extrinsics (metres; librealsense stores the rotation column-major)."""
    out = rs.extrinsics()
    out.rotation = np.asarray(e.rotation, np.float64).T.ravel().tolist()
    out.translation = np.asarray(e.translation, np.float64).tolist()
    return out


def add_video_stream(rs, sensor, kind, uid: int, k: Intrinsics, fmt, bpp: int):
    """A 30 fps video stream of `kind` (rs.stream), index 0, on an rs.software_device's sensor; its profile."""
    stream = rs.video_stream()
    stream.type, stream.index, stream.uid = kind, 0, uid
    stream.width, stream.height, stream.fps, stream.bpp, stream.fmt = k.width, k.height, 30, bpp, fmt
    stream.intrinsics = rs_intrinsics(rs, k)
    return sensor.add_video_stream(stream).as_video_stream_profile()


def send_video_frame(rs, sensor, profile, image: np.ndarray, number: int, timestamp_ms: float) -> None:
    """Hand one numpy image (H, W) or (H, W, C), of the profile's size and format, to a software sensor."""
    pixels = np.ascontiguousarray(image)
    f = rs.software_video_frame()
    f.pixels = pixels
    f.bpp = pixels.itemsize * (pixels.shape[2] if pixels.ndim == 3 else 1)
    f.stride = f.bpp * pixels.shape[1]
    f.timestamp, f.domain, f.frame_number = timestamp_ms, rs.timestamp_domain.hardware_clock, number
    f.profile = profile
    sensor.on_video_frame(f)
