"""d435:// through the real librealsense SDK, without a camera.

An rs.software_device laid out as a D435 (Stereo Module with depth Z16 and left/right IR Y8, RGB Camera with
RGB8, D435 intrinsics, depth-to-colour extrinsics, depth units) serves analytic frames; rs.recorder writes
them to a .db3; the driver then plays that recording through its normal rs.pipeline code.
"""
import sys
import time

import numpy as np
import pytest

from sensors import (BackendUnavailable, CameraDisconnected, CameraNotFound, CameraTimeout, Intrinsics,
                     check_camera, open_camera)

rs = pytest.importorskip("pyrealsense2")

W, H = 424, 240                       # a D435 depth/colour mode, small enough for quick tests
SERIAL, FIRMWARE = "943222071234", "5.16.0.1"
DEPTH_K = dict(fx=213.6, fy=213.6, ppx=211.2, ppy=119.4)       # a D435 at 424x240 (fx ≈ 427 at 848x480)
COLOR_K = dict(fx=308.1, fy=308.4, ppx=213.9, ppy=121.7)
COLOR_COEFFS = [0.02, -0.03, 0.001, -0.0005, 0.01]              # inverse Brown-Conrady, as D435 colour
# Depth-to-colour: a rotation with distinct off-diagonal terms (so column- vs row-major matters), 15 mm x.
ANGLE = 0.03
ROTATION = np.array([[np.cos(ANGLE), -np.sin(ANGLE), 0], [np.sin(ANGLE), np.cos(ANGLE), 0], [0, 0, 1]])
TRANSLATION = np.array([0.0148, 0.0001, -0.0003])
FRAMES = 12


def rs_intrinsics(k, model=None, coeffs=None):
    i = rs.intrinsics()
    i.width, i.height, i.fx, i.fy, i.ppx, i.ppy = W, H, k["fx"], k["fy"], k["ppx"], k["ppy"]
    i.model = model or rs.distortion.brown_conrady
    i.coeffs = coeffs or [0.0] * 5
    return i


def scene_depth(number):
    """A table plane at ~0.6 m with a berry-sized sphere moving across it, z16 mm; the stereo dead band left."""
    k = Intrinsics(W, H, DEPTH_K["fx"], DEPTH_K["fy"], DEPTH_K["ppx"], DEPTH_K["ppy"])
    rays = k.rays().reshape(-1, 3).astype(np.float64)
    z = 0.6 + 0.2 * rays[:, 1]                                   # tilted plane
    centre, r = np.array([0.02 * np.sin(number * 0.3), 0.0, 0.45]), 0.02
    d = rays / np.linalg.norm(rays, axis=1, keepdims=True)
    b = d @ centre
    disc = b * b - (centre @ centre - r * r)
    hit = disc > 0
    t = np.where(hit, b - np.sqrt(np.where(hit, disc, 0)), np.inf)
    z = np.where(hit, np.minimum(z, t * d[:, 2]), z)
    depth = np.round(z * 1000).astype(np.uint16).reshape(H, W)
    depth[:, :30] = 0                                            # left band the right imager cannot see
    depth[100:104, 200:210] = 0                                  # a patch the matcher found no texture in
    return depth


def record_d435(path, frames=FRAMES, skip=()):
    """Write a D435-like recording of `frames` analytic frames to path (.db3) with rs.recorder; the frame
    numbers in `skip` are never sent, as frames a USB link dropped."""
    dev = rs.software_device()
    stereo, rgb = dev.add_sensor("Stereo Module"), dev.add_sensor("RGB Camera")

    def stream(kind, index, uid, fmt, bpp, intr):
        s = rs.video_stream()
        s.type, s.index, s.uid, s.width, s.height, s.fps, s.bpp, s.fmt, s.intrinsics = (
            kind, index, uid, W, H, 30, bpp, fmt, intr)
        return s

    depth = stereo.add_video_stream(stream(rs.stream.depth, 0, 0, rs.format.z16, 2, rs_intrinsics(DEPTH_K)))
    ir1 = stereo.add_video_stream(stream(rs.stream.infrared, 1, 1, rs.format.y8, 1, rs_intrinsics(DEPTH_K)))
    color = rgb.add_video_stream(stream(rs.stream.color, 0, 2, rs.format.rgb8, 3,
                                        rs_intrinsics(COLOR_K, rs.distortion.inverse_brown_conrady, COLOR_COEFFS)))
    stereo.add_read_only_option(rs.option.depth_units, 0.001)
    e = rs.extrinsics()
    e.rotation = ROTATION.flatten(order="F").tolist()            # librealsense stores rotations column-major
    e.translation = TRANSLATION.tolist()
    depth.register_extrinsics_to(color, e)
    identity = rs.extrinsics()
    identity.rotation, identity.translation = [1, 0, 0, 0, 1, 0, 0, 0, 1], [0, 0, 0]
    depth.register_extrinsics_to(ir1, identity)
    dev.register_info(rs.camera_info.name, "Intel RealSense D435")
    dev.register_info(rs.camera_info.serial_number, SERIAL)
    dev.register_info(rs.camera_info.firmware_version, FIRMWARE)
    recorder = rs.recorder(str(path), dev)
    s_rec, c_rec = recorder.query_sensors()
    s_rec.open([p for p in s_rec.get_stream_profiles()])
    c_rec.open(c_rec.get_stream_profiles()[0])
    s_rec.start(lambda f: None)
    c_rec.start(lambda f: None)
    for n in (n for n in range(1, frames + 1) if n not in skip):
        images = [(stereo, depth, scene_depth(n), 2), (stereo, ir1, (scene_depth(n) // 4 % 256).astype(np.uint8), 1),
                  (rgb, color, np.full((H, W, 3), (n * 7 % 256, 90, 30), np.uint8), 3)]
        for sensor, profile, pixels, bpp in images:
            f = rs.software_video_frame()
            f.pixels, f.bpp, f.stride = np.ascontiguousarray(pixels), bpp, bpp * W
            f.timestamp, f.domain, f.frame_number = 1.0e6 + n * 1000.0 / 30, rs.timestamp_domain.hardware_clock, n
            f.profile = profile.as_video_stream_profile()
            sensor.on_video_frame(f)
        time.sleep(0.005)
    s_rec.stop(), c_rec.stop()
    s_rec.close(), c_rec.close()
    del recorder, s_rec, c_rec                                   # the file is complete once the recorder is gone
    return path


@pytest.fixture(scope="module")
def recording(tmp_path_factory):
    return record_d435(tmp_path_factory.mktemp("d435") / "session.db3")


def test_check_camera_passes_on_a_playback(recording):
    check_camera(open_camera(f"d435://?file={recording}"))


def test_frames_intrinsics_and_extrinsics_match_what_was_recorded(recording):
    cam = open_camera(f"d435://?file={recording}&ir=1")
    assert (cam.info.model, cam.info.serial, cam.info.firmware, cam.info.emulated) == ("D435", SERIAL, FIRMWARE, False)
    with cam:
        frames = [cam.capture() for _ in range(4)]
    for f in frames:
        assert np.array_equal(f.depth, scene_depth(f.frame_number))
        assert f.depth_scale == pytest.approx(0.001)
        assert f.timestamp == pytest.approx((1.0e6 + f.frame_number * 1000.0 / 30) / 1000.0)   # ms -> s
        # librealsense's syncer pairs depth with the colour frame nearest in time: this one or the one before.
        assert f.color[0, 0].tolist() in ([f.frame_number * 7 % 256, 90, 30], [(f.frame_number - 1) * 7 % 256, 90, 30])
        assert f.ir.dtype == np.uint8 and f.ir.shape == f.depth.shape
    numbers = [f.frame_number for f in frames]    # in order, none twice (playback may skip the first few)
    assert numbers == list(range(numbers[0], numbers[0] + 4))
    f = frames[0]
    k = f.depth_intrinsics
    assert (k.width, k.height, k.fx, k.fy, k.cx, k.cy) == pytest.approx((W, H, 213.6, 213.6, 211.2, 119.4))
    assert k.model == "none"
    assert np.allclose(f.depth_to_color.rotation, ROTATION, atol=1e-6)
    assert np.allclose(f.depth_to_color.translation, TRANSLATION, atol=1e-6)
    assert f.color_intrinsics.model == "plumb_bob"


def test_inverse_brown_conrady_colour_lens_projects_as_librealsense(recording):
    with open_camera(f"d435://?file={recording}") as cam:
        k = cam.capture().color_intrinsics
    intr = rs_intrinsics(COLOR_K, rs.distortion.inverse_brown_conrady, COLOR_COEFFS)
    points = np.array([[x, y, 1.0] for x in (-0.5, -0.2, 0.0, 0.3, 0.6) for y in (-0.35, 0.0, 0.3)])
    ours = k.project(points)
    theirs = np.array([rs.rs2_project_point_to_pixel(intr, p.tolist()) for p in points])
    assert np.abs(ours - theirs).max() < 0.05   # pixels


def test_brown_conrady_maps_to_plumb_bob_unchanged():
    from sensors.realsense import intrinsics_from
    intr = rs_intrinsics(DEPTH_K, rs.distortion.brown_conrady, [0.05, -0.02, 0.001, 0.002, 0.003])
    k = intrinsics_from(rs, intr)
    assert k.model == "plumb_bob" and k.coeffs == pytest.approx((0.05, -0.02, 0.001, 0.002, 0.003))
    for p in ([0.3, -0.2, 1.0], [-0.4, 0.25, 1.5]):
        assert k.project(np.array(p)) == pytest.approx(rs.rs2_project_point_to_pixel(intr, p), abs=1e-3)


def test_end_of_playback_is_a_disconnect(tmp_path):
    path = record_d435(tmp_path / "short.db3", frames=5)
    with open_camera(f"d435://?file={path}") as cam:
        got = list(cam)                           # iteration stops at CameraDisconnected
        with pytest.raises(CameraDisconnected, match="end of recording"):
            cam.capture(timeout=0.5)
    numbers = [f.frame_number for f in got]
    assert numbers and numbers[-1] == 5 and numbers == sorted(set(numbers))   # up to the last frame, in order


def test_dropped_frames_are_counted(tmp_path):
    path = record_d435(tmp_path / "drops.db3", frames=9, skip=(5, 6))
    with open_camera(f"d435://?file={path}") as cam:
        numbers = [f.frame_number for f in cam]
    assert 5 not in numbers and 6 not in numbers and numbers[-1] == 9
    assert cam.dropped == 2


def test_device_settings_are_applied_within_the_device_ranges():
    from sensors.realsense import apply_settings
    dev = rs.software_device()
    dev.register_info(rs.camera_info.name, "Intel RealSense D435")
    stereo = dev.add_sensor("Stereo Module")
    stereo.add_option(rs.option.depth_units, rs.option_range(0, 0.01, 0.00025, 0.00025), True)
    stereo.add_option(rs.option.laser_power, rs.option_range(0, 360, 30, 30), True)
    stereo.add_option(rs.option.emitter_enabled, rs.option_range(0, 1, 1, 1), True)
    stereo.add_option(rs.option.visual_preset, rs.option_range(0, 7, 1, 1), True)
    stereo.add_option(rs.option.global_time_enabled, rs.option_range(0, 1, 1, 1), True)
    stereo.add_video_stream(rs.video_stream())
    apply_settings(rs, dev, {"depth_units": 0.0005, "laser_power": 210.0, "emitter": False, "preset": "high_accuracy"})
    sensor = dev.first_depth_sensor()
    assert sensor.get_option(rs.option.depth_units) == pytest.approx(0.0005)
    assert sensor.get_option(rs.option.laser_power) == 210
    assert sensor.get_option(rs.option.emitter_enabled) == 0
    assert sensor.get_option(rs.option.visual_preset) == float(rs.rs400_visual_preset.high_accuracy)
    assert sensor.get_option(rs.option.global_time_enabled) == 0      # hardware clock timestamps
    with pytest.raises(ValueError, match="outside the device's range 0..360"):
        apply_settings(rs, dev, {"laser_power": 400.0})
    with pytest.raises(ValueError, match="steps of 30"):
        apply_settings(rs, dev, {"laser_power": 200.0})


def test_post_processing_filters(recording):
    with open_camera(f"d435://?file={recording}&decimation=2") as cam:
        f = cam.capture()
    assert f.depth.shape == (H // 2, W // 2)
    assert f.depth_intrinsics.width == W // 2 and f.depth_intrinsics.fx == pytest.approx(DEPTH_K["fx"] / 2, rel=0.01)
    with open_camera(f"d435://?file={recording}&hole_filling=1&spatial=1&temporal=1") as cam:
        f = cam.capture()
    assert (f.depth[100:104, 200:210] > 0).all()                 # the interior hole is filled


def test_depth_aligned_to_colour_lands_where_the_extrinsics_take_it(recording):
    check_camera(open_camera(f"d435://?file={recording}&align=color"), frames=2)
    with open_camera(f"d435://?file={recording}") as cam:
        unaligned = {f.frame_number: f for f in (cam.capture() for _ in range(5))}
    with open_camera(f"d435://?file={recording}&align=color") as cam:
        aligned = cam.capture()
        while aligned.frame_number not in unaligned:     # a playback may start a frame later
            aligned = cam.capture()
    raw = unaligned[aligned.frame_number]
    assert aligned.depth.shape == aligned.color.shape[:2] and aligned.depth_intrinsics == aligned.color_intrinsics
    assert np.allclose(aligned.depth_to_color.matrix, np.eye(4))
    assert aligned.ir is None                                    # the IR stays on the depth imager's grid
    # Each depth pixel taken to the colour camera (the recording's rotated, shifted extrinsics and its
    # inverse Brown-Conrady lens) finds its own depth there, as librealsense's rs.align writes it.
    pts = raw.points().reshape(-1, 3)
    ok = np.isfinite(pts).all(axis=1)
    uv = np.round(raw.color_intrinsics.project(raw.depth_to_color.apply(pts[ok]))).astype(int)
    inside = (uv[:, 0] >= 0) & (uv[:, 0] < W) & (uv[:, 1] >= 0) & (uv[:, 1] < H)
    landed = aligned.depth[uv[inside, 1], uv[inside, 0]].astype(int)
    own = raw.depth.reshape(-1)[ok][inside].astype(int)
    assert inside.sum() > 0.3 * ok.size and (np.abs(landed - own) <= 2).mean() > 0.95
    with pytest.raises(ValueError, match="align"):
        open_camera(f"d435://?file={recording}&align=color&color=off")
    for bad in ("align=infrared", "align=color&ir=1"):
        with pytest.raises(ValueError, match="align"):
            open_camera(f"d435://?file={recording}&{bad}")


def test_numpy_depth_aligned_by_librealsense_moves_by_the_parallax_between_the_cameras():
    from sensors import Extrinsics
    from sensors.realsense import extrinsics_from
    from sensors.realsense_align import ColorAlignment
    from sensors.realsense_sdk import rs_extrinsics
    depth_k = Intrinsics(848, 480, 427.0, 427.0, 423.5, 239.5)
    color_k = Intrinsics(640, 480, 615.5, 615.5, 319.5, 239.5)
    shifted = Extrinsics(np.eye(3), np.array([0.015, 0.0, 0.0]))
    with ColorAlignment(depth_k, color_k, shifted, 0.001) as align:
        for n in range(3):                                      # every call gives its own frame's depth
            depth = np.full((480, 848), 600 + n, np.uint16)
            depth[200:280, 400:450] = 400                       # a box 0.4 m away, depth columns 400..449
            out = align(depth, np.zeros((480, 640, 3), np.uint8))
            assert out.shape == (480, 640) and out.max() == 600 + n
            # Its left edge: x = (400 − 0.5 − 423.5)·0.4/427 m, +15 mm in the colour frame, projected.
            edge = 615.5 * ((400 - 0.5 - 423.5) * 0.4 / 427.0 + 0.015) / 0.4 + 319.5
            assert abs(np.flatnonzero(out[240] == 400)[0] - edge) <= 1.0
        with pytest.raises(ValueError, match="shape"):
            align(depth[:, :640], np.zeros((480, 640, 3), np.uint8))
    # Turned cameras: the rotation reaches librealsense the right way round (column-major).
    turned = Extrinsics(ROTATION, TRANSLATION)
    assert np.allclose(extrinsics_from(rs_extrinsics(rs, turned)).rotation, ROTATION, atol=1e-6)
    rows = np.broadcast_to((500 + np.arange(480) // 2).astype(np.uint16)[:, None], (480, 848))   # a tilted floor
    with ColorAlignment(depth_k, color_k, turned, 0.001) as align:
        out = align(rows, np.zeros((480, 640, 3), np.uint8))
    points = depth_k.rays().reshape(-1, 3) * (rows.reshape(-1, 1) * 0.001)
    uv = np.round(color_k.project(turned.apply(points))).astype(int)
    inside = (uv[:, 0] >= 0) & (uv[:, 0] < 640) & (uv[:, 1] >= 0) & (uv[:, 1] < 480)
    landed = out[uv[inside, 1], uv[inside, 0]].astype(int)
    assert (np.abs(landed - rows.reshape(-1)[inside]) <= 1).mean() > 0.9


def test_a_short_timeout_is_camera_timeout_or_a_frame(recording):
    with open_camera(f"d435://?file={recording}&realtime=1") as cam:
        cam.capture()
        try:
            cam.capture(timeout=0.001)
        except CameraTimeout as e:
            assert "no frame within" in str(e)


def test_no_device_is_camera_not_found():
    if len(rs.context().query_devices()):
        pytest.skip("a RealSense is connected")
    with pytest.raises(CameraNotFound, match="no RealSense camera connected"):
        open_camera("d435://")
    with pytest.raises(CameraNotFound, match="no recording"):
        open_camera("d435://?file=/nonexistent/run.db3")


def test_missing_pyrealsense2_names_what_to_install(monkeypatch):
    monkeypatch.setitem(sys.modules, "pyrealsense2", None)      # import pyrealsense2 -> ImportError
    with pytest.raises(BackendUnavailable, match="pip install pyrealsense2"):
        open_camera("d435://")


def test_missing_libusb_names_the_system_package(monkeypatch):
    class NoLibusb:
        """An import hook that fails as pyrealsense2 does on a system without libusb."""
        def find_spec(self, name, path=None, target=None):
            if name == "pyrealsense2":
                raise ImportError("libusb-1.0.so.0: cannot open shared object file: No such file or directory")

    monkeypatch.delitem(sys.modules, "pyrealsense2")
    monkeypatch.setattr(sys, "meta_path", [NoLibusb()] + sys.meta_path)
    with pytest.raises(BackendUnavailable, match="apt-get install libusb-1.0-0"):
        open_camera("d435://")


def test_bad_options_are_value_errors(recording):
    with pytest.raises(ValueError, match="preset"):
        open_camera("d435://?preset=sharpest")
    with pytest.raises(ValueError, match="live device"):
        open_camera(f"d435://?file={recording}&laser_power=150")
    with pytest.raises(ValueError, match="unknown option"):
        open_camera(f"d435://?file={recording}&colour=640x480")


def record_rgbd(path, frames):
    """Write RGBDFrames (e.g. from emulated://d435) through a D435-shaped software device into a .db3."""
    first = frames[0]
    dk, ck = first.depth_intrinsics, first.color_intrinsics
    dev = rs.software_device()
    stereo, rgb = dev.add_sensor("Stereo Module"), dev.add_sensor("RGB Camera")

    def stream(kind, uid, fmt, bpp, k):
        i = rs.intrinsics()
        i.width, i.height, i.fx, i.fy, i.ppx, i.ppy = k.width, k.height, k.fx, k.fy, k.cx, k.cy
        i.model = rs.distortion.brown_conrady if k.model == "plumb_bob" else rs.distortion.none
        i.coeffs = list(k.coeffs)
        s = rs.video_stream()
        s.type, s.index, s.uid, s.width, s.height, s.fps, s.bpp, s.fmt, s.intrinsics = (
            kind, 0, uid, k.width, k.height, 30, bpp, fmt, i)
        return s

    depth = stereo.add_video_stream(stream(rs.stream.depth, 0, rs.format.z16, 2, dk))
    color = rgb.add_video_stream(stream(rs.stream.color, 1, rs.format.rgb8, 3, ck))
    stereo.add_read_only_option(rs.option.depth_units, first.depth_scale)
    e = rs.extrinsics()
    e.rotation = first.depth_to_color.rotation.flatten(order="F").tolist()
    e.translation = first.depth_to_color.translation.tolist()
    depth.register_extrinsics_to(color, e)
    dev.register_info(rs.camera_info.name, "Intel RealSense D435")
    dev.register_info(rs.camera_info.serial_number, first.device.serial)
    recorder = rs.recorder(str(path), dev)
    s_rec, c_rec = recorder.query_sensors()
    s_rec.open(s_rec.get_stream_profiles()[0])
    c_rec.open(c_rec.get_stream_profiles()[0])
    s_rec.start(lambda f: None)
    c_rec.start(lambda f: None)
    for n, frame in enumerate(frames, start=1):
        for sensor, profile, pixels, bpp in ((stereo, depth, frame.depth, 2), (rgb, color, frame.color, 3)):
            f = rs.software_video_frame()
            f.pixels, f.bpp, f.stride = np.ascontiguousarray(pixels), bpp, bpp * pixels.shape[1]
            f.timestamp, f.domain, f.frame_number = frame.timestamp * 1000.0, rs.timestamp_domain.hardware_clock, n
            f.profile = profile.as_video_stream_profile()
            sensor.on_video_frame(f)
        time.sleep(0.005)
    s_rec.stop(), c_rec.stop()
    s_rec.close(), c_rec.close()
    del recorder, s_rec, c_rec
    return path


def test_playback_of_emulated_d435_frames(tmp_path):
    with open_camera("emulated://d435?seed=0&at=3.2&depth=424x240&color=424x240") as emulated:
        frames = [emulated.capture() for _ in range(8)]
    path = record_rgbd(tmp_path / "emulated.db3", frames)
    cam = open_camera(f"d435://?file={path}")
    check_camera(cam)
    with cam:
        played = cam.capture()
    source = frames[played.frame_number - 1]
    assert np.array_equal(played.depth, source.depth)
    assert played.depth_intrinsics.fx == pytest.approx(source.depth_intrinsics.fx, rel=1e-6)
    assert np.allclose(played.depth_to_color.rotation, source.depth_to_color.rotation, atol=1e-6)
    assert np.allclose(played.depth_to_color.translation, source.depth_to_color.translation, atol=1e-6)
