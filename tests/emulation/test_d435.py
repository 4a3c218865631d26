"""The emulated D435 on small synthetic scenes: the contract, and the failures of real active stereo.

Scenes: the camera stands at (0, 0, 0.9) looking along +y (a level mount), planes face it at a given
distance, spheres stand for berries. Every expected figure follows from the D435's geometry
(fx·B/d) and could be missed by a wrong matcher or image formation.
"""
from __future__ import annotations

import numpy as np
import pytest
import trimesh

from sensors import check_camera
from sensors.registry import open_camera
from sensors.realsense_filters import FilterSettings
from emulation.d4 import PRESETS, D4Matcher, D4Params
from emulation.d435 import D435Camera, offset_pose
from emulation.sgbm import SGBMMatcher, SGBMParams
from emulation.materials import GLOSSY, GROUND_MAT, MATTE_GREY, Material
from emulation.scene import Scene, SceneObject
from emulation.stereo import StereoParams, laser_speckle, speckle_contrast, speckle_texture, visible_reflectance
from emulation.world import World, looking_at_row
from sensors.frame import RIPE

HEIGHT = 0.9
MOUNT = looking_at_row(height=HEIGHT, tilt_deg=0.0)
MATTE_BERRY = Material("matte_berry", GLOSSY.albedo, GLOSSY.nir, 0.0, 1.0, RIPE)


def plane(distance: float, yaw_deg: float = 0.0, material: Material = MATTE_GREY, size: float = 6.0) -> SceneObject:
    """A plane facing the camera `distance` m ahead, turned by yaw_deg about the vertical axis."""
    box = trimesh.creation.box((size, 0.01, size))
    box.apply_translation((0.0, 0.005, 0.0))
    box.apply_transform(trimesh.transformations.rotation_matrix(np.radians(yaw_deg), (0, 0, 1)))
    box.apply_translation((0.0, distance, HEIGHT))
    return SceneObject(box, material)


def camera(objects, size=(424, 240), **kwargs) -> D435Camera:
    kwargs.setdefault("color_size", None)
    kwargs.setdefault("sun", 0.0)
    return D435Camera(World(scene=Scene(list(objects))), "EMU000042", mount=MOUNT, depth_size=size, **kwargs)


def one_frame(cam: D435Camera):
    with cam:
        return cam.capture()


def middle_rms(err: np.ndarray) -> float:
    """RMS of the middle 90 % of errors (NaN ignored): without the few isolated gross mismatches, tens
    of pixels off, that would otherwise set it."""
    err = err[np.isfinite(err)]
    low, high = np.percentile(err, [5, 95])
    return float(np.sqrt(np.mean(err[(err >= low) & (err <= high)] ** 2)))


def centre(a: np.ndarray, frac: float = 0.5) -> np.ndarray:
    """The central `frac` of an image in each direction, clear of the left band and the plane's edges."""
    h, w = a.shape[:2]
    dh, dw = int(h * (1 - frac) / 2), int(w * (1 - frac) / 2)
    return a[dh:h - dh, dw:w - dw]


@pytest.mark.parametrize("size,color", [((848, 480), (640, 480)), ((1280, 720), (1280, 720))])
def test_check_camera_passes(size, color):
    ball = trimesh.creation.icosphere(2, 0.05)
    ball.apply_translation((0.05, 0.5, HEIGHT))
    cam = camera([plane(0.8), SceneObject(ball, GLOSSY, 1)], size=size, color_size=color, sun=0.3)
    check_camera(cam, frames=2)
    frame = one_frame(cam)
    assert frame.device.model == "D435"
    assert frame.depth_intrinsics.fx == pytest.approx({848: 427.0, 1280: 645.0}[size[0]])
    assert frame.ir.dtype == np.uint8 and frame.ir_right.dtype == np.uint8
    assert frame.extras["disparity"].dtype == np.float32
    assert frame.color.shape == (color[1], color[0], 3)
    aligned = frame.aligned_color()
    assert aligned.shape == size[::-1] + (3,) and aligned[frame.depth > 0].any()


def test_uri_options_reach_the_camera():
    cam = open_camera("emulated://d435?depth=1280x720@15&color=off&emitter=0&sun=0.6&serial=ABC")
    assert (cam.depth_intrinsics.width, cam.depth_intrinsics.height) == (1280, 720)
    assert cam.color_intrinsics is None and not cam.emitter and cam.sun == 0.6 and cam.fps == 15
    assert cam.info.serial == "ABC" and cam.min_z == pytest.approx(645 * 0.05 / 126)
    assert isinstance(cam.matcher, D4Matcher) and cam.matcher.params == PRESETS["default"]
    assert not cam.filters.any
    tuned = open_camera("emulated://d435?preset=high_accuracy&decimation=2&spatial=1&temporal=1&hole_filling=2")
    assert tuned.matcher.params == PRESETS["high_accuracy"]
    assert tuned.filters == FilterSettings(decimation=2, spatial=True, temporal=True, hole_filling=2)
    assert isinstance(open_camera("emulated://d435?matcher=sgbm").matcher, SGBMMatcher)
    assert cam.params.ae_rule == "percentile" and open_camera("emulated://d435?ae=mean").params.ae_rule == "mean"
    assert cam.params.visible_share == 0 and open_camera("emulated://d435?visible=0.67").params.visible_share == 0.67
    for bad in ("depth=800x600", "color=100x100", "depth=848x480@25", "emitter=maybe", "colour=off", "preset=hand",
                "matcher=bm", "decimation=9", "hole_filling=3", "matcher=sgbm&preset=high_density", "ae=p50",
                "visible=1", "visible=-0.2"):
        with pytest.raises(ValueError, match=bad.split("=")[0]):
            open_camera(f"emulated://d435?{bad}")


def test_daylight_in_the_visible_band_darkens_a_green_surface_against_a_white_one():
    # Two matte halves of one wall with the same 850 nm reflectance: alike in the 850 nm band alone; with
    # the visible band the green one (a leaf's colour) comes out as dark as its mixed reflectance says.
    green = Material("green", (0.16, 0.38, 0.10), 0.5, 0.0, 1.0, RIPE)
    white = Material("white", (0.9, 0.9, 0.9), 0.5, 0.0, 1.0, RIPE)

    def half(material: Material, side: float) -> SceneObject:
        box = trimesh.creation.box((3.0, 0.01, 3.0))
        box.apply_translation((side * 1.5, 0.8, HEIGHT))
        return SceneObject(box, material)

    def ratio(share: float) -> float:
        cam = camera([half(green, -1), half(white, 1)], sun=0.3, emitter=False,
                     params=StereoParams(visible_share=share), texture=lambda p: np.ones(len(p), np.float32))
        ir = one_frame(cam).ir.astype(np.float64)
        w = ir.shape[1]
        return ir[60:180, w // 8:w * 3 // 8].mean() / ir[60:180, w * 5 // 8:w * 7 // 8].mean()

    mixed = lambda m: 0.33 * 0.5 + 0.67 * float(visible_reflectance(m.linear_albedo()))   # noqa: E731
    assert ratio(0.0) == pytest.approx(1.0, abs=0.03)
    assert ratio(0.67) == pytest.approx(mixed(green) / mixed(white), rel=0.05)


def test_textured_matte_plane_at_half_a_metre_within_one_percent():
    cam = camera([plane(0.5)], size=(848, 480), sun=0.3, texture=speckle_texture(seed=1))
    frame = one_frame(cam)
    z = centre(frame.depth_m())
    assert np.isfinite(z).mean() > 0.9
    assert np.nanmedian(np.abs(z - 0.5)) / 0.5 < 0.01


@pytest.mark.parametrize("distance", [0.5, 1.0])
def test_a_matte_wall_lit_by_the_dots_indoors_is_dense(distance):
    # About one dot per 9x9 window: the D4-style matcher fills the gaps, as the device does on a
    # large matte surface; an accurate block matcher with a texture threshold leaves them empty.
    d4 = one_frame(camera([plane(distance)], size=(848, 480)))
    sgbm = one_frame(camera([plane(distance)], size=(848, 480), matching=SGBMParams()))
    assert (centre(d4.depth) > 0).mean() > 0.95
    assert (centre(sgbm.depth) > 0).mean() < 0.9
    z = centre(d4.depth_m())
    assert np.nanmedian(np.abs(z - distance)) < 0.01 * distance


def test_laser_speckle_adds_noise_on_a_wall_facing_the_camera():
    # Each imager's own speckle on the dots makes their matches disagree, as on the device (most of the
    # facing wall's noise variance); without it only photon and read noise move its disparities. It
    # stays where the camera stays, so averaging frames does not remove it.
    def spread(cam: D435Camera) -> float:
        """px: the disparity's spread about its median."""
        d = centre(one_frame(cam).extras["disparity"])
        return middle_rms(d[d > 0] - np.median(d[d > 0]))
    speckled = spread(camera([plane(0.5)], size=(848, 480)))
    incoherent = spread(camera([plane(0.5)], size=(848, 480), params=StereoParams(speckle=False)))
    assert speckled > 1.4 * incoherent, (speckled, incoherent)     # 0.056 against 0.034 px
    cam = camera([plane(0.5)])
    pose = cam.pose()
    gbuffer = cam.world.render(cam.depth_intrinsics, pose, color=False)
    shadow = cam.world.render(cam.shadow_intrinsics, offset_pose(pose, cam.params.projector_offset), color=False,
                              geometry=False).depth
    first, again = (cam._radiance(gbuffer, pose, cam.params.projector_offset, shadow) for _ in range(2))
    assert np.array_equal(first, again)                                 # a camera that stays sees the same
    right = offset_pose(pose, cam.params.baseline)
    left_field, right_field = (laser_speckle((40, 60), 0.3, cam.speckle_rng(p)) for p in (pose, right))
    assert not np.allclose(left_field, right_field)                     # each imager its own pattern
    # The mode's pixel, from its focal length (640x480 is a crop of the native 1280x800, not a scaling).
    for size in [(1280, 720), (848, 480), (640, 480)]:
        mode = camera([], size=size)
        assert mode.speckle_contrast == pytest.approx(speckle_contrast(3e-6 * 645.0 / mode.depth_intrinsics.fx))
    assert not open_camera("emulated://d435?speckle=0").params.speckle and open_camera("emulated://d435").params.speckle


def test_sub_pixel_noise_on_a_wall_does_not_depend_on_its_turn():
    # Intel gives one sub-pixel RMS (0.08 px) for its planes. A fit that locks to whole pixels gives a
    # wall facing the camera less than that and one turned by 20°, whose disparities sweep every
    # sub-pixel phase, far more; the default fit gives both alike.
    def subpixel_rms(yaw_deg: float, matching: D4Params = D4Params()) -> float:
        """px: the disparity's middle-90 % RMS about the truth's, without its median offset."""
        cam = camera([plane(1.0, yaw_deg)], size=(848, 480), matching=matching)
        frame = one_frame(cam)
        d, truth = (centre(a) for a in (frame.extras["disparity"], frame.truth.depth))
        ok = (d > 0) & (truth > 0)
        err = d[ok] - cam.depth_intrinsics.fx * cam.params.baseline / truth[ok]
        return middle_rms(err - np.median(err))
    facing, turned = subpixel_rms(0.0), subpixel_rms(20.0)
    assert 0.7 < turned / facing < 1.4, (facing, turned)                # 0.058 and 0.055 px
    locking = D4Params(subpixel="parabola", subpixel_from="paths")
    assert subpixel_rms(20.0, locking) > 2 * subpixel_rms(0.0, locking)   # 0.111 against 0.046 px


def test_presets_fill_the_farm_in_the_order_intel_gives_them():
    # Intel's preset guide: High Density has the "higher fill factor", High Accuracy the "lower" one,
    # Medium Density balances the two. On the farm's leaves and berries, not only on a matte wall.
    world = World(seed=1, row_length=4.0)
    world.position = 2.0
    frame = one_frame(D435Camera(world, "EMU000001", seed=1, color_size=None, sun=0.0))
    near = (frame.truth.depth > 0) & (frame.truth.depth < 1.2)
    fill = {name: (D4Matcher(p)(frame.ir, frame.ir_right)[near] > 0).mean() for name, p in PRESETS.items()}
    assert fill["high_density"] > fill["default"] > fill["high_accuracy"], fill
    assert fill["high_density"] > fill["medium_density"] > fill["high_accuracy"], fill


def test_emitter_off_without_texture_gives_mostly_no_depth():
    on = one_frame(camera([plane(0.6)], sun=0.3))
    off = one_frame(camera([plane(0.6)], sun=0.3, emitter=False))
    assert (centre(on.depth) > 0).mean() > 0.8          # the dots alone make the plane measurable
    assert (off.depth > 0).mean() < 0.1


def test_rms_error_grows_with_distance_squared():
    distances = np.array([0.5, 1.0, 2.0])
    rms = []
    for z in distances:
        # A turned plane, so that disparities cover all sub-pixel phases (SGBM's sub-pixel bias
        # depends on the fractional disparity).
        frame = one_frame(camera([plane(z, yaw_deg=20.0)], size=(848, 480)))
        err = centre(frame.depth_m() - frame.truth.depth)
        rms.append(middle_rms(err))
        assert (np.abs(err[np.isfinite(err)]) > 10 * rms[-1]).mean() < 1e-3       # the gross mismatches stay few
    slope = np.polyfit(np.log(distances), np.log(rms), 1)[0]
    assert 1.4 < slope < 2.6, f"RMS {rms} m grows as distance^{slope:.2f}, expected ~2"


def test_more_sun_gives_fewer_valid_pixels_on_a_plain_surface():
    valid = [(centre(one_frame(camera([plane(1.0)], sun=s)).depth) > 0).mean() for s in (0.0, 0.5, 1.0)]
    assert valid[0] > 0.8
    assert valid[0] > valid[1] > valid[2], f"valid fractions at sun 0, 0.5, 1: {valid}"
    assert valid[2] < 0.5 * valid[0]


def test_nothing_closer_than_min_z():
    cam = camera([plane(0.12)], size=(848, 480), texture=speckle_texture(seed=2, grain=0.002))
    assert cam.min_z == pytest.approx(427 * 0.05 / 126)
    too_close = one_frame(cam).depth_m()
    assert np.nanmin(too_close, initial=np.inf) >= cam.min_z - 0.001
    near = one_frame(camera([plane(0.2)], size=(848, 480), texture=speckle_texture(seed=2, grain=0.002)))
    z = centre(near.depth_m())
    assert np.isfinite(z).mean() > 0.5 and abs(np.nanmedian(z) - 0.2) < 0.004


@pytest.mark.parametrize("distance", [0.4, 1.0])
def test_left_invalid_band_is_the_scene_disparity_wide(distance):
    frame = one_frame(camera([plane(distance)], size=(848, 480), sun=0.3, texture=speckle_texture(seed=3)))
    band = int(np.argmax((frame.depth > 0).mean(axis=0) > 0.5))
    # The scene's disparity, plus half a matching block whose window still reaches off the right image.
    expected = 427 * 0.05 / distance + 7 // 2
    assert abs(band - expected) <= 2, (band, expected)


def test_projector_shadow_has_no_dots():
    # A post 0.25 m in front of a wall at 0.5 m: the projector, right of the left imager, casts its
    # shadow on the wall to the post's left as the left imager sees it.
    post = trimesh.creation.box((0.04, 0.02, 1.0))
    post.apply_translation((0.0, 0.25, HEIGHT))
    frame = one_frame(camera([plane(0.5), SceneObject(post, MATTE_GREY, 1)], size=(848, 480)))
    rows = slice(200, 280)
    on_post = np.nonzero(frame.truth.instances[240] == 1)[0]
    left_edge, right_edge = on_post.min(), on_post.max()
    shadow = frame.ir[rows, left_edge - 13:left_edge - 3]
    lit = frame.ir[rows, right_edge + 3:right_edge + 12]
    assert shadow.max() < 10 and np.percentile(lit, 95) > 100


def _berry_field(material: Material, sun: float):
    """Six spheres of 2 cm radius 0.3 m away in front of a wall at 0.5 m."""
    objects = [plane(0.5)]
    for i, (x, z) in enumerate([(x, z) for x in (-0.09, 0.0, 0.09) for z in (-0.05, 0.05)]):
        ball = trimesh.creation.icosphere(3, 0.02)
        ball.apply_translation((x, 0.3, HEIGHT + z))
        objects.append(SceneObject(ball, material, i + 1))
    return one_frame(camera(objects, size=(848, 480), sun=sun))


def _berry_stats(frame):
    """(valid fraction, relief ratio) over the berries. Relief is how far a berry's middle stands out
    of its rim: median depth on the ring at 0.55-0.85 of its radius minus median depth inside 0.45 of
    it, measured over truth (1 for a perfect sphere, 0 for a flat disc)."""
    valid, relief = [], []
    z = frame.depth_m()
    v, u = np.mgrid[0:z.shape[0], 0:z.shape[1]]
    for i in range(1, 7):
        mask = frame.truth.instances == i
        cu, cv = u[mask].mean(), v[mask].mean()
        r = np.hypot(u - cu, v - cv) / np.sqrt(mask.sum() / np.pi)
        truth = frame.truth.depth
        on_berry = mask & (r < 0.85) & np.isfinite(z) & (np.abs(z - truth[mask].mean()) < 0.03)
        valid.append(on_berry.sum() / (mask & (r < 0.85)).sum())
        inner, ring = on_berry & (r < 0.45), on_berry & (r > 0.55)
        if inner.sum() < 5 or ring.sum() < 5:
            relief.append(0.0)          # nothing left to show a shape
            continue
        true_relief = np.median(truth[mask & (r > 0.55) & (r < 0.85)]) - np.median(truth[mask & (r < 0.45)])
        relief.append((np.median(z[ring]) - np.median(z[inner])) / true_relief)
    return float(np.mean(valid)), float(np.mean(relief))


@pytest.mark.parametrize("sun", [0.0, 0.2])
def test_glossy_berries_lose_more_depth_than_matte_ones(sun):
    matte = _berry_field(MATTE_BERRY, sun)
    glossy = _berry_field(GLOSSY, sun)
    matte_valid, matte_relief = _berry_stats(matte)
    glossy_valid, glossy_relief = _berry_stats(glossy)
    assert glossy_valid < matte_valid - 0.01, (glossy_valid, matte_valid)
    # 0.69 at sun 0.2, whose even light gives no shading (0.63 without the laser's speckle, speckle=0)
    assert matte_relief > 0.65, matte_relief
    if sun == 0.0:
        # Indoors the projector's highlight on each glossy berry saturates into a blob far larger
        # than a dot; on matte berries only single dots clip. What depth is left is flat.
        assert _largest_saturated_blobs(glossy)[5] > 3 * _largest_saturated_blobs(matte)[0]
        assert glossy_relief < 0.7 * matte_relief, (glossy_relief, matte_relief)
    else:
        # On a dull day glossy fruit mirrors the sky all over, which drowns the dots: mostly holes
        # (0.15 of the berry against 0.45 of matte ones here), too few to show a shape.
        assert glossy_valid < 0.5 * matte_valid, (glossy_valid, matte_valid)


def _largest_saturated_blobs(frame) -> np.ndarray:
    """Areas (px) of the saturated IR regions on the berries, largest first."""
    import cv2
    saturated = ((frame.ir == 255) & (frame.truth.instances > 0)).astype(np.uint8)
    stats = cv2.connectedComponentsWithStats(saturated, connectivity=8)[2]
    return np.sort(np.append(stats[1:, cv2.CC_STAT_AREA], np.zeros(6, int)))[::-1]


def test_same_seed_same_frame_and_patterns_differ_by_serial():
    a = one_frame(camera([plane(0.7)]))
    b = one_frame(camera([plane(0.7)]))
    assert np.array_equal(a.depth, b.depth) and np.array_equal(a.ir, b.ir)
    other = D435Camera(World(scene=Scene([plane(0.7)])), "EMU999999", mount=MOUNT, depth_size=(424, 240),
                       color_size=None, sun=0.0)
    assert not np.array_equal(one_frame(other).ir, a.ir)


def test_with_params_keeps_every_other_setting():
    cam = open_camera("emulated://d435?depth=640x480@15&color=424x240&emitter=0&sun=0.6&serial=ABC&name=left"
                      "&preset=high_density&spatial=1&drop=0.25&seed=5")
    same = cam.with_params(cam.params)
    for attribute in ("world", "mount", "faults", "name", "fps", "sun", "emitter", "texture", "filters",
                      "depth_intrinsics", "color_intrinsics", "params"):
        assert getattr(same, attribute) == getattr(cam, attribute), attribute
    assert same.info == cam.info and same.matcher.params == PRESETS["high_density"]
    a, b = one_frame(camera([plane(0.7)])), one_frame(camera([plane(0.7)]).with_params(StereoParams()))
    assert np.array_equal(a.depth, b.depth) and np.array_equal(a.ir, b.ir)
    plain = camera([plane(0.7)]).with_params(StereoParams(speckle=False))
    assert not plain.params.speckle and not np.array_equal(one_frame(plain).ir, a.ir)


def test_fault_options_of_the_emulated_cameras():
    from sensors.errors import CameraDisconnected, CameraTimeout
    from emulation.camera import Faults
    cam = camera([plane(0.7)], faults=Faults(timeout_at=1, disconnect_after=2))
    with cam:
        first = cam.capture()
        with pytest.raises(CameraTimeout):
            cam.capture()
        with pytest.raises(CameraDisconnected):
            cam.capture()
    assert first.frame_number == 1 and first.timestamp == pytest.approx(1 / 30)


def test_natural_texture_gives_depth_in_sunlight_without_the_dots():
    # Outdoors the sun washes out the dots; the device then matches what texture the surface has.
    soil = centre(one_frame(camera([plane(0.6, material=GROUND_MAT)], sun=1.0, emitter=False)).depth)
    plain = centre(one_frame(camera([plane(0.6)], sun=1.0, emitter=False)).depth)
    assert (soil > 0).mean() > 0.5 and (plain > 0).mean() < 0.05


def test_librealsense_filters_run_on_the_emulated_depth():
    objects = [plane(0.6, yaw_deg=20.0)] + [SceneObject(_post(0.05 * i), MATTE_GREY, i + 1) for i in range(-3, 4)]
    raw = one_frame(camera(objects, size=(848, 480)))
    filled = one_frame(camera(objects, size=(848, 480), filters=FilterSettings(hole_filling=1)))
    assert (filled.depth > 0).mean() > (raw.depth > 0).mean() + 0.05
    assert np.array_equal(filled.depth[raw.depth > 0], raw.depth[raw.depth > 0])       # holes filled, nothing moved
    cam = camera(objects, size=(848, 480), filters=FilterSettings(decimation=2, spatial=True))
    check_camera(cam, frames=2)
    small = one_frame(cam)
    assert small.depth.shape == (240, 424) and small.depth_intrinsics.fx == pytest.approx(213.5)
    assert small.truth.depth.shape == small.ir.shape == small.extras["disparity"].shape == (240, 424)
    truth = small.truth.depth
    z = small.depth_m()
    assert np.nanmedian(np.abs(z - truth)[np.isfinite(z) & (truth > 0)]) < 0.005
    d = small.extras["disparity"]                          # in pixels of the decimated grid
    # fx·B/d with the decimated intrinsics gives the depth the filters kept (compared with the depth,
    # not the truth, so that the matcher's errors at the posts' edges do not enter).
    seen = (d > 0) & np.isfinite(z)
    np.testing.assert_allclose(np.median(small.depth_intrinsics.fx * StereoParams().baseline / d[seen]),
                               np.median(z[seen]), rtol=0.02)


def _post(x: float) -> trimesh.Trimesh:
    """A thin post 0.3 m from the camera, x m across: it casts holes (occlusion, shadow) on the plane."""
    post = trimesh.creation.box((0.01, 0.01, 1.0))
    post.apply_translation((x, 0.3, HEIGHT))
    return post


def test_depth_aligned_to_colour_lies_on_the_colour_grid_where_the_colour_camera_sees_it():
    # Posts 0.3 m away before a wall 0.6 m away: aligned to the colour camera (15 mm to the left of the
    # depth imager), each post's depth lands where the colour camera's own view shows the post.
    objects = [plane(0.6, material=GROUND_MAT)] + [SceneObject(_post(0.05 * i), MATTE_GREY, i + 1)
                                                   for i in range(-3, 4)]
    cam = camera(objects, size=(848, 480), color_size=(640, 480), align=True)
    check_camera(cam, frames=2)
    frame = one_frame(cam)
    assert frame.depth.shape == frame.truth.depth.shape == frame.color.shape[:2] == (480, 640)
    assert frame.depth_intrinsics == frame.color_intrinsics and frame.depth_intrinsics.fx == pytest.approx(615.5)
    assert np.allclose(frame.depth_to_color.translation, 0) and frame.ir is None and frame.ir_right is None
    z, truth = frame.depth_m(), frame.truth.depth
    # The posts' depth where the colour camera sees the posts: with the 15 mm between the cameras the
    # wrong way round, a post would land 2·fx·0.015/0.3 ≈ 62 colour pixels off, on the wall.
    posts = (truth > 0) & (truth < 0.4)
    measured = posts & np.isfinite(z)
    assert measured.sum() > 0.6 * posts.sum() and (np.abs(z[measured] - 0.3) < 0.02).mean() > 0.85
    # Recordings place the depth optical frame by the mount: the colour camera's, 15 mm to the left;
    # the imagers render from where they are.
    plain = camera(objects, size=(848, 480), color_size=(640, 480))
    np.testing.assert_allclose(cam.mount.translation - plain.mount.translation,
                               plain.mount.rotation @ np.array([-0.015, 0.0, 0.0]), atol=1e-12)
    np.testing.assert_array_equal(cam.mount.rotation, plain.mount.rotation)
    np.testing.assert_array_equal(cam.pose(), plain.pose())
    with pytest.raises(ValueError, match="colour"):
        camera(objects, color_size=None, align=True)
    with pytest.raises(ValueError, match="align"):
        open_camera("emulated://d435?color=off&align=color")
    assert open_camera("emulated://d435?color=640x480&align=color").align
    with pytest.raises(ValueError, match="align"):
        open_camera("emulated://d435?align=depth")
