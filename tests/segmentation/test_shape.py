"""Shape indicators on point sets whose shape is known exactly."""
import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from sensors.frame import RIPE, LEAF, DeviceInfo, GroundTruth, RGBDFrame
from sensors.geometry import Intrinsics
from segmentation.shape import (
    Ellipsoid, OutlierFilter, align_long_axis, berry_instances, complete_half_view, describe_berry, ellipsoid_radii,
    min_volume_ellipsoid, normal_change_rate, occluded_outline, radius_along, real_sph_harm, remove_outliers,
    roundness, sh_fit, sh_power, sh_spectrum, surface_band)

RADII = np.array([0.020, 0.015, 0.012])          # a berry-sized ellipsoid, metres
CENTRE = np.array([0.04, -0.03, 0.50])           # half a metre in front of the camera
ROTATION = Rotation.from_euler("xyz", [0.3, 0.5, 1.0]).as_matrix()


def ellipsoid_surface(n, radii=RADII, rotation=ROTATION, centre=CENTRE, seed=0):
    """n points on an ellipsoid's surface, and their outward normals."""
    d = np.random.default_rng(seed).normal(size=(n, 3))
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    return centre + (d * radii) @ rotation.T, (d / radii) @ rotation.T


def seen_from_origin(points, normals):
    """The part a camera at the origin sees: surface facing it."""
    return points[np.einsum("ni,ni->n", normals, points) < 0]


def test_enclosing_ellipsoid_matches_the_known_one_and_contains_all_points():
    pts, _ = ellipsoid_surface(3000)
    pts = np.vstack([pts, CENTRE + 0.5 * (pts - CENTRE)])       # interior points change nothing
    centre, radii, rotation = min_volume_ellipsoid(pts)
    np.testing.assert_allclose(centre, CENTRE, atol=2e-4)
    np.testing.assert_allclose(radii, RADII, rtol=0.01)
    # Axes match up to sign, in the same (largest-first) order.
    np.testing.assert_allclose(np.abs(np.sum(rotation * ROTATION, axis=0)), 1.0, atol=1e-3)
    assert np.isclose(np.linalg.det(rotation), 1.0)
    local = (pts - centre) @ rotation
    assert np.all(np.sum((local / radii) ** 2, axis=1) <= 1.0 + 1e-9)


def test_enclosing_ellipsoid_of_a_cube_is_its_circumsphere():
    corners = np.array([[x, y, z] for x in (0, 1) for y in (0, 1) for z in (0, 1)], float)
    centre, radii, _ = min_volume_ellipsoid(corners)
    np.testing.assert_allclose(centre, 0.5, atol=1e-3)
    np.testing.assert_allclose(radii, np.sqrt(3) / 2, rtol=1e-3)


def test_enclosing_ellipsoid_rejects_flat_or_too_few_points():
    with pytest.raises(ValueError, match="degenerate"):
        min_volume_ellipsoid(np.column_stack([np.random.rand(50, 2), np.zeros(50)]))
    with pytest.raises(ValueError, match="at least 4"):
        min_volume_ellipsoid(np.random.rand(3, 3))
    with pytest.raises(ValueError, match=r"\(N, 3\)"):
        min_volume_ellipsoid(np.random.rand(10, 2))


def test_roundness_of_an_exact_ellipsoid_is_one_and_falls_with_noise():
    pts, _ = ellipsoid_surface(2000)
    assert roundness(pts, margin=0.0) == pytest.approx(1.0, abs=1e-3)
    # Tolerance reading: every point lies within the 1 mm margin, so counts as on the surface.
    assert roundness(pts, reading="tolerance") == pytest.approx(1.0, abs=1e-9)
    # Grown reading (the default): every point lies 1 mm inside the grown ellipsoid along the axes,
    # so R falls short of 1 by about the margin over the mean radius.
    mean_radius = np.cbrt(np.prod(np.asarray(RADII) + 0.001))
    assert roundness(pts) == pytest.approx(1.0 - 0.001 / mean_radius, abs=0.01)
    with pytest.raises(ValueError, match="margin reading"):
        roundness(pts, reading="loose")
    rng = np.random.default_rng(1)
    values = [roundness(pts + rng.normal(0.0, sigma, pts.shape)) for sigma in (0.0005, 0.002, 0.005)]
    assert 1.0 > values[0] > values[1] > values[2]
    assert values[2] < 0.75


def test_roundness_of_a_box_is_low():
    faces = np.random.default_rng(6).uniform(-0.015, 0.015, (3000, 3))
    side = np.arange(3000) % 3
    faces[np.arange(3000), side] = np.sign(faces[np.arange(3000), side]) * 0.015   # onto the faces
    assert roundness(faces) < 0.85            # a perfect ellipsoid scores 1


def test_half_view_of_an_ellipsoid_is_round_with_its_radii():
    pts, normals = ellipsoid_surface(4000)
    seen = seen_from_origin(pts, normals)
    assert 0.4 < len(seen) / len(pts) < 0.6
    assert roundness(seen, half=True, margin=0.0) == pytest.approx(1.0, abs=0.005)
    # The same half measured as a closed shape is not an ellipsoid's full surface.
    assert roundness(seen, half=False, margin=0.0) < 0.95
    np.testing.assert_allclose(ellipsoid_radii(seen, half=True), ellipsoid_radii(pts), atol=0.01)
    noisy = seen + np.random.default_rng(2).normal(0.0, 0.003, seen.shape)
    assert roundness(noisy, half=True) < 0.85


def random_ellipsoids(count, seed=0):
    """Berry-sized ellipsoids (radii, rotation, centre) across the view of a camera at the origin."""
    rng = np.random.default_rng(seed)
    out = []
    for i in range(count):
        radii = np.sort(rng.uniform(0.010, 0.020, 3))[::-1]
        centre = np.array([(i % 4 - 1.5) * 0.07, (i // 4 - 1) * 0.07, rng.uniform(0.35, 0.8)])
        out.append((radii, Rotation.random(random_state=seed * 100 + i).as_matrix(), centre))
    return out


def hanging_ellipsoids(count, seed=0):
    """Ellipsoids shaped and hung as berries are (long axis about vertical, the camera's y, spun about
    it at random), across the view of a camera at the origin."""
    rng = np.random.default_rng(seed)
    out = []
    for i, (_, _, centre) in enumerate(random_ellipsoids(count, seed)):
        radii = np.array([rng.uniform(0.017, 0.022), rng.uniform(0.011, 0.016), rng.uniform(0.011, 0.016)])
        spin = rng.uniform(0, 2 * np.pi)
        axes = np.array([[0.0, np.cos(spin), -np.sin(spin)], [1.0, 0.0, 0.0], [0.0, np.sin(spin), np.cos(spin)]])
        tilt = Rotation.from_euler("xz", rng.normal(0.0, 0.25, 2)).as_matrix()   # columns: long axis ~ y
        out.append((radii, tilt @ axes, centre))
    return out


def test_single_views_of_exact_ellipsoids_score_as_the_whole_ellipsoids():
    """Half an ellipsoid, as one view sees it, gives the whole one's roundness and radii (the paper:
    roundness is "not affected by the partial visibility")."""
    for radii, rotation, centre in random_ellipsoids(8):
        pts, normals = ellipsoid_surface(4000, radii, rotation, centre)
        seen = seen_from_origin(pts, normals)
        assert roundness(seen, half=True) == pytest.approx(roundness(pts), abs=0.03)
        np.testing.assert_allclose(ellipsoid_radii(seen, half=True), ellipsoid_radii(pts), atol=0.03)


def test_surface_band_keeps_the_surface_out_of_the_noise_around_it():
    pts, normals = ellipsoid_surface(8000)
    facing = np.einsum("ni,ni->n", normals, pts) < 0
    seen, normals = pts[facing], normals[facing] / np.linalg.norm(normals[facing], axis=1, keepdims=True)
    assert surface_band(seen).all()                                 # noise-free: all on the surface
    rays = seen / np.linalg.norm(seen, axis=1, keepdims=True)
    noise = np.random.default_rng(9).normal(0.0, 0.005, len(seen))
    noisy = seen + noise[:, None] * rays                            # 5 mm along the rays, as a depth sensor
    on = surface_band(noisy)
    assert 0.1 < on.mean() < 0.5
    # What it keeps is the surface: the points' true offsets there are within the margin, mostly.
    cos = np.abs(np.einsum("ni,ni->n", normals, rays))
    offset = np.abs(noise * cos)
    assert np.percentile(offset[on], 90) < 0.002 < np.percentile(offset[~on], 50)


def test_half_view_needs_a_direction_for_centred_points():
    pts, _ = ellipsoid_surface(500, centre=np.zeros(3))
    with pytest.raises(ValueError, match="viewing direction"):
        roundness(pts - pts.mean(axis=0), half=True)


def test_normalised_radii_have_unit_length_smallest_first():
    pts, _ = ellipsoid_surface(2000)
    radii = ellipsoid_radii(pts)
    np.testing.assert_allclose(radii, np.sort(RADII) / np.linalg.norm(RADII), atol=2e-3)


def test_radius_along_a_direction_reaches_the_ellipsoid_surface():
    e = Ellipsoid(CENTRE, RADII, ROTATION)
    for axis, radius in zip(ROTATION.T, RADII):                  # along each axis: that radius
        assert radius_along(e, -3.0 * axis) == pytest.approx(radius)
    for direction in np.random.default_rng(1).normal(size=(20, 3)):
        reach = radius_along(e, direction) * direction / np.linalg.norm(direction)
        assert np.sum((ROTATION.T @ reach / RADII) ** 2) == pytest.approx(1.0)
    # Halfway between the largest and the smallest axis: 1 / sqrt((1/20² + 1/12²) / 2) mm, not either radius.
    oblique = ROTATION[:, 0] + ROTATION[:, 2]
    assert radius_along(e, oblique) == pytest.approx(0.0145521, rel=1e-5)
    for bad in (np.zeros(3), np.array([np.nan, 0.0, 1.0])):
        with pytest.raises(ValueError, match="non-zero"):
            radius_along(e, bad)


def test_described_berry_gives_its_radius_along_the_view_and_a_flattened_face_shortens_it():
    centre = np.array([0.0, 0.0, 0.5])
    # Seen along its shortest axis (z), then turned so that its longest one lies along the view: the
    # radius along the view follows the pose, the smallest radius does not.
    for rotation, radius in ((np.eye(3), RADII[2]), (np.eye(3)[:, [2, 0, 1]], RADII[0])):
        pts, normals = ellipsoid_surface(4000, rotation=rotation, centre=centre)
        shape = describe_berry(seen_from_origin(pts, normals), half=True, margin=0.0)
        assert shape.along == pytest.approx(radius / np.linalg.norm(RADII), abs=0.015)
        assert shape.radii[0] == pytest.approx(RADII[2] / np.linalg.norm(RADII), abs=0.015)
    # Off the optical axis the view is the ray to the berry, not the axis: turned to face that ray with
    # its shortest axis, the berry shows that radius along it.
    centre_off = np.array([0.3, 0.0, 0.5])
    ray = centre_off / np.linalg.norm(centre_off)
    facing = np.column_stack([np.cross([0.0, 1.0, 0.0], ray), [0.0, 1.0, 0.0], ray])
    pts, normals = ellipsoid_surface(4000, rotation=facing, centre=centre_off)
    assert describe_berry(seen_from_origin(pts, normals), half=True, margin=0.0).along == pytest.approx(
        RADII[2] / np.linalg.norm(RADII), abs=0.015)
    # The face moved back halfway to the rim plane: half the depth along the view.
    pts, normals = ellipsoid_surface(4000, rotation=np.eye(3), centre=centre)
    flat = seen_from_origin(pts, normals)
    flat[:, 2] = centre[2] - 0.5 * (centre[2] - flat[:, 2])
    halved = RADII * [1.0, 1.0, 0.5]
    assert describe_berry(flat, half=True, margin=0.0).along == pytest.approx(halved[2] / np.linalg.norm(halved),
                                                                              abs=0.015)


def test_spherical_harmonics_fit_reproduces_a_known_function():
    rng = np.random.default_rng(3)
    polar = np.arccos(rng.uniform(-1, 1, 3000))
    azimuth = rng.uniform(-np.pi, np.pi, 3000)
    values = (2.0 * real_sph_harm(0, 0, polar, azimuth) + 0.5 * real_sph_harm(2, 0, polar, azimuth) - 0.3 * real_sph_harm(3, -2, polar, azimuth)
              + 0.1 * real_sph_harm(7, 5, polar, azimuth))
    coefficients = sh_fit(polar, azimuth, values, degree=8)
    expected = np.zeros(81)
    expected[0], expected[4 + 2], expected[9 + 3 - 2], expected[49 + 7 + 5] = 2.0, 0.5, -0.3, 0.1
    np.testing.assert_allclose(coefficients, expected, atol=1e-3)
    power = sh_power(coefficients)
    np.testing.assert_allclose(power[[0, 2, 3, 7]], [4.0, 0.25, 0.09, 0.01], atol=2e-3)
    assert np.all(power[[1, 4, 5, 6, 8]] < 1e-6)


def test_spectrum_of_a_sphere_has_only_degree_zero_and_noise_raises_high_degrees():
    sphere, normals = ellipsoid_surface(3000, radii=np.full(3, 0.015))
    spectrum = sh_spectrum(sphere, degree=10)
    assert spectrum.shape == (11,)
    assert spectrum[0] == pytest.approx(4 * np.pi, rel=1e-3)       # r / mean r = 1 = sqrt(4π)·Y00
    assert spectrum[1] < 0.01                 # the centroid of random samples is slightly off centre
    assert spectrum[2:].sum() < 1e-6
    elongated, _ = ellipsoid_surface(3000)
    assert sh_spectrum(elongated)[2] > 100 * spectrum[2]
    noisy = sphere + np.random.default_rng(4).normal(0, 0.002, sphere.shape)
    assert sh_spectrum(noisy)[5:].sum() > 100 * spectrum[5:].sum()
    half = sh_spectrum(seen_from_origin(sphere, normals), half=True)
    assert half[1] < 0.01 and half[2:].sum() < 1e-3


def grid(h=40, w=60):
    x, y = np.meshgrid(np.linspace(-0.1, 0.1, w), np.linspace(-0.07, 0.07, h))
    return x, y


def test_normal_change_rate_is_zero_on_a_plane_and_high_at_an_edge():
    x, y = grid()
    plane = np.stack([x, y, 1.0 + 0.3 * x - 0.2 * y], axis=-1)
    assert np.nanmax(normal_change_rate(plane)) < 1e-9
    roof = np.stack([x, y, 1.0 + np.abs(x)], axis=-1)              # a fold down the middle column
    rate = normal_change_rate(roof)
    assert rate[20, 30] > 0.02
    assert np.nanmax(rate[:, :25]) < 1e-9 and np.nanmax(rate[:, 35:]) < 1e-9
    corner = np.stack([x, y, 1.0 + np.abs(x) + np.abs(y)], axis=-1)
    assert normal_change_rate(corner)[20, 30] > rate[20, 30]


def test_normal_change_rate_marks_holes_and_honours_the_radius():
    x, y = grid()
    step = np.stack([x, y, np.where(x > 0, 1.2, 1.0)], axis=-1)     # a depth jump of 20 cm
    step[5, 5] = np.nan
    rate = normal_change_rate(step)
    assert np.isnan(rate[5, 5]) and np.isfinite(rate[5, 6])
    assert np.nanmax(rate[:, 28:32]) > 1e-4                         # the window straddles the jump
    assert np.nanmax(normal_change_rate(step, radius=0.05)) < 1e-9   # ... unless far points are left out
    with pytest.raises(ValueError, match="odd"):
        normal_change_rate(step, window=4)
    with pytest.raises(ValueError, match=r"\(H, W, 3\)"):
        normal_change_rate(step[..., :2])


def test_remove_outliers_drops_spikes_and_keeps_the_berry():
    pts, _ = ellipsoid_surface(1000)
    spikes = CENTRE + np.array([[0, 0, 0.3], [0.01, 0, -0.06], [0.035, 0.0, 0.0]])
    kept = remove_outliers(np.vstack([pts, spikes]))
    assert len(kept) > 0.9 * len(pts)
    assert not any(np.any(np.all(np.isclose(kept, s), axis=1)) for s in spikes)


def berry_frame(noise=0.0):
    """A 64x48 frame of a spherical berry (instance 3) in front of a leaf wall, seen from the origin."""
    intr = Intrinsics.from_fov(64, 48, 20.0)
    rays = intr.rays().astype(np.float64)
    unit = rays / np.linalg.norm(rays, axis=2, keepdims=True)
    centre, radius = np.array([0.0, 0.0, 0.4]), 0.02
    b = unit @ centre
    disc = b * b - (centre @ centre - radius ** 2)
    t = np.where(disc > 0, b - np.sqrt(np.clip(disc, 0, None)), np.nan)
    on_berry = disc > 0
    depth = np.where(on_berry, t * unit[..., 2], 0.6).astype(np.float32)
    labels = np.where(on_berry, RIPE, LEAF).astype(np.uint8)
    instances = np.where(on_berry, 3, 9).astype(np.uint16)
    measured = depth + np.random.default_rng(5).normal(0, noise, depth.shape)
    truth = GroundTruth(depth=depth, labels=labels, instances=instances,
                        normals=np.zeros(depth.shape + (3,), np.float32))
    return RGBDFrame(depth=np.round(measured * 1000).astype(np.uint16), depth_scale=0.001,
                     depth_intrinsics=intr, timestamp=0.0, system_time=0.0, frame_number=1,
                     device=DeviceInfo("test", "0", emulated=True), truth=truth)


def test_berry_instances_from_truth_and_from_a_mask():
    frame = berry_frame(noise=0.002)
    berries = berry_instances(frame, params=OutlierFilter(min_points=20))
    assert list(berries) == [3]                                     # the leaf is not a berry
    truth = berry_instances(frame, truth_depth=True, params=OutlierFilter(min_points=20))[3]
    assert np.all(np.abs(np.linalg.norm(truth.points - [0, 0, 0.4], axis=1) - 0.02) < 1e-3)
    assert truth.occluded == 0.0                                    # nothing in front of it
    # The silhouette is the whole mask's rays (before erosion), unit length.
    assert len(truth.silhouette) == int((frame.truth.instances == 3).sum()) > len(truth.points)
    np.testing.assert_allclose(np.linalg.norm(truth.silhouette, axis=1), 1.0, atol=1e-6)
    mask = frame.truth.labels == RIPE
    from_mask = berry_instances(frame, mask=mask, params=OutlierFilter(min_points=20))
    assert len(from_mask) == 1 and len(next(iter(from_mask.values())).points) == len(berries[3].points)
    assert berry_instances(frame, params=OutlierFilter(min_points=10 ** 6)) == {}
    # A noise-free sphere is all within the margin under the tolerance reading; the grown reading
    # takes about the margin over the radius (1/20) off it.
    assert describe_berry(truth, half=True, reading="tolerance").roundness > 0.95
    shape = describe_berry(truth, half=True)
    assert 0.85 < shape.roundness < 0.96 and shape.spectrum.shape == (11,)
    assert shape.distance == pytest.approx(np.median(truth.points[:, 2])) and 0.38 < shape.distance < 0.40
    np.testing.assert_allclose(shape.radii, np.full(3, 1 / np.sqrt(3)), atol=0.03)   # a sphere
    assert describe_berry(berries[3], half=True).roundness < shape.roundness


def test_berries_something_hides_are_skipped():
    frame = berry_frame()
    depth = frame.truth.depth.copy()
    hidden = np.zeros(depth.shape, bool)
    hidden[:, 34:] = True                                          # a leaf in front of the right side
    hidden &= frame.truth.instances == 3
    depth[hidden] = 0.3
    labels = np.where(hidden, LEAF, frame.truth.labels).astype(np.uint8)
    instances = np.where(hidden, 9, frame.truth.instances).astype(np.uint16)
    truth = GroundTruth(depth=depth, labels=labels, instances=instances, normals=frame.truth.normals)
    covered = RGBDFrame(depth=np.round(depth * 1000).astype(np.uint16), depth_scale=0.001,
                        depth_intrinsics=frame.depth_intrinsics, timestamp=0.0, system_time=0.0, frame_number=1,
                        device=frame.device, truth=truth)
    whole = berry_instances(frame, params=OutlierFilter(min_points=20))[3]
    assert whole.occluded == 0.0
    assert berry_instances(covered, params=OutlierFilter(min_points=20)) == {}
    kept = berry_instances(covered, params=OutlierFilter(min_points=20, max_occluded=1.0))[3]
    assert 0.25 < kept.occluded < 0.6
    # The outline against the image edge counts as hidden too; against what lies behind it does not.
    region = np.zeros((10, 10), bool)
    region[0:4, 3:7] = True
    assert occluded_outline(region, np.full((10, 10), 0.5)) == pytest.approx(4 / 12)
    assert occluded_outline(region, np.where(region, 0.5, 0.9)) == pytest.approx(4 / 12)
    assert occluded_outline(region, np.where(region, 0.5, 0.4)) == 1.0
    # A sensor's hole at the berry's own rim is no sign of anything in front of it.
    inner = np.zeros((10, 10), bool)
    inner[3:7, 3:7] = True
    holed = np.where(inner, 0.5, 0.9)
    holed[3, 3:7] = 0.0
    assert occluded_outline(inner, holed) == 0.0
    holed[4, 2] = 0.3                                  # but a leaf in front still hides it
    assert occluded_outline(inner, holed) > 0.0
    ringed = np.where(inner, 0.5, 0.9)                 # a whole rim of holes around a measured inside
    ringed[3, 3:7] = ringed[6, 3:7] = ringed[3:7, 3] = ringed[3:7, 6] = 0.0
    assert occluded_outline(inner, ringed) == 0.0
    assert occluded_outline(inner, np.zeros((10, 10))) == 1.0      # no depth at all: nothing to judge by


def test_the_spectrum_of_a_view_can_use_the_shape_table_s_rim_plane():
    sphere, normals = ellipsoid_surface(1500, radii=np.array([0.012, 0.015, 0.02]))
    seen = seen_from_origin(sphere, normals)
    noisy = seen + np.random.default_rng(3).normal(0, 0.001, seen.shape)
    np.testing.assert_allclose(sh_spectrum(noisy, degree=6, half=True, surface=True),
                               describe_berry(noisy, degree=6).spectrum)


def test_berry_instances_needs_truth_or_a_mask():
    frame = berry_frame()
    bare = RGBDFrame(depth=frame.depth, depth_scale=0.001, depth_intrinsics=frame.depth_intrinsics,
                     timestamp=0.0, system_time=0.0, frame_number=1, device=frame.device)
    with pytest.raises(ValueError, match="mask"):
        berry_instances(bare)
    with pytest.raises(ValueError, match="does not match"):
        berry_instances(bare, mask=np.ones((3, 3), bool))


def test_half_view_of_an_egg_keeps_its_shape_spectrum():
    """An egg hanging across the view (long axis along y, image down): the hidden half is the mirror of
    the seen one, so the half view's spectrum matches the whole egg's, odd degrees included."""
    rng = np.random.default_rng(7)
    d = rng.normal(size=(6000, 3))
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    radius = 0.015 * (1.0 + 0.25 * d[:, 1] + 0.1 * d[:, 1] ** 2)        # wider at the top (y < 0)
    centre = np.array([0.02, 0.01, 0.45])
    egg = centre + d * radius[:, None]
    seen = egg[np.einsum("ni,ni->n", d, egg) < 0]                        # roughly the camera-facing half
    whole, half = sh_spectrum(egg, degree=6), sh_spectrum(seen, degree=6, half=True)
    assert whole[1] > 1e-2 and whole[3] > 1e-5                           # an egg is not centrally symmetric
    np.testing.assert_allclose(half[1:3], whole[1:3], rtol=0.3)
    assert half[3] > 1e-5


def test_spectrum_of_a_noisy_partial_view_stays_bounded():
    """A noisy single view with its top half hidden (as a leaf hides it) leaves directions without
    samples; the roughness penalty keeps the fit from swinging there."""
    sphere, normals = ellipsoid_surface(1500, radii=np.full(3, 0.015))
    seen = seen_from_origin(sphere, normals)
    seen = seen[seen[:, 1] < CENTRE[1]]
    noisy = seen + np.random.default_rng(8).normal(0, 0.003, seen.shape)
    # White noise of 3 mm on a 15 mm radius: about (0.2)²·4π ≈ 0.5 of power over all 120 coefficients.
    assert sh_spectrum(noisy, half=True)[1:].sum() < 1.5
    full = complete_half_view(noisy)
    p = align_long_axis(full)
    r = np.linalg.norm(p, axis=1)
    plain = sh_power(sh_fit(np.arccos(p[:, 2] / r), np.arctan2(p[:, 1], p[:, 0]), r / r.mean(), smoothing=0.0))
    assert plain[1:].sum() > 10 * sh_spectrum(noisy, half=True)[1:].sum()


# --- the instrument on rendered single views: emulated://paper's pipeline on exact ellipsoids ---------

@pytest.fixture(scope="module")
def rendered_ellipsoids():
    """Shapes (roundness, radii) of 8 exact ellipsoids in front of a wall, seen by the paper's sensor
    (871x530, 60°): noise-free truth, σ = 5 mm without reflectance, σ = 5 mm with ΔP (rendered normals);
    and the whole ellipsoids' own figures."""
    import trimesh
    from emulation.materials import LEAF_MAT, RIPE_BERRY
    from emulation.paper import PaperCamera, PaperParams
    from emulation.scene import Scene, SceneObject
    from emulation.world import World
    from sensors.geometry import Extrinsics
    from threadpoolctl import threadpool_limits

    objects, whole = [], {}
    for i, (radii, rotation, centre) in enumerate(hanging_ellipsoids(8)):
        mesh = trimesh.creation.icosphere(4, 1.0)
        mesh.vertices = (mesh.vertices * radii) @ rotation.T + centre
        objects.append(SceneObject(mesh, RIPE_BERRY, i + 1))
        pts, _ = ellipsoid_surface(4000, radii, rotation, centre)
        whole[i + 1] = (roundness(pts), ellipsoid_radii(pts))
    wall = trimesh.Trimesh([[-3, -3, 1.0], [3, -3, 1.0], [3, 3, 1.0], [-3, 3, 1.0]], [[0, 1, 2], [0, 2, 3]])
    world = World(scene=Scene(objects + [SceneObject(wall, LEAF_MAT)]))
    views = {}
    with threadpool_limits(1):
        for name, truth, params in (("truth", True, PaperParams(reflectance=False)),
                                    ("noisy", False, PaperParams(reflectance=False)),
                                    ("reflectance", False, PaperParams(reflectance=True, normals="true"))):
            with PaperCamera(world, params, mount=Extrinsics()) as camera:
                frame = camera.capture()
            berries = berry_instances(frame, truth_depth=truth, params=OutlierFilter(min_points=30))
            views[name] = {k: describe_berry(b, degree=0) for k, b in berries.items()}
    return whole, views


def test_rendered_single_views_of_exact_ellipsoids_score_as_the_whole_ellipsoids(rendered_ellipsoids):
    whole, views = rendered_ellipsoids
    assert sorted(views["truth"]) == sorted(whole)                 # none hidden, none lost
    for k, shape in views["truth"].items():
        assert shape.roundness == pytest.approx(whole[k][0], abs=0.03)
        np.testing.assert_allclose(shape.radii, whole[k][1], atol=0.03)


def test_depth_noise_alone_barely_thickens_the_smallest_radius(rendered_ellipsoids):
    _, views = rendered_ellipsoids
    common = sorted(set(views["truth"]) & set(views["noisy"]))
    assert len(common) >= 6
    smallest = {n: np.mean([views[n][k].radii[0] for k in common]) for n in ("truth", "noisy")}
    assert abs(smallest["noisy"] - smallest["truth"]) < 0.03
    # Noise does show in roundness: the points scatter about the ellipsoid the surface fits.
    assert np.mean([views["noisy"][k].roundness for k in common]) < \
        np.mean([views["truth"][k].roundness for k in common]) - 0.05


def test_reflectance_flattening_shows_through_5mm_of_noise(rendered_ellipsoids):
    """ΔP pushes surfaces facing the camera back by up to 7 mm: the view axis shrinks, and so the
    smallest normalised radius, beside the same σ = 5 mm noise without it."""
    _, views = rendered_ellipsoids
    common = sorted(set(views["noisy"]) & set(views["reflectance"]))
    assert len(common) >= 6
    without = np.mean([views["noisy"][k].radii[0] for k in common])
    flattened = np.mean([views["reflectance"][k].radii[0] for k in common])
    assert flattened < 0.9 * without


def front_view(depth_scale=1.0, plateau=None, radii=(0.015, 0.017, 0.015), distance=0.45, pixel=0.00105):
    """Points (N, 3), metres: the front of a berry-sized ellipsoid (x, y, z radii; z along the view)
    seen straight on from the origin on a pixel grid (pixel: metres at the berry, by default the
    D435's 848x480 pixel at 0.45 m), its relief scaled by depth_scale about its rim, or cut flat at
    `plateau` of the relief: a plate with rounded shoulders."""
    a, b, c = radii
    x, y = (g.ravel() for g in np.meshgrid(np.arange(-a, a, pixel), np.arange(-b, b, pixel)))
    inside = (x / a) ** 2 + (y / b) ** 2 < 1
    x, y = x[inside], y[inside]
    relief = c * np.sqrt(1 - (x / a) ** 2 - (y / b) ** 2) * depth_scale
    if plateau is not None:
        relief = np.minimum(relief, plateau * c)
    return np.column_stack([x, y, distance - relief])


def test_roundness_tells_a_flat_faced_plate_from_a_smoothly_flattened_berry():
    """Both flatten a single view (the smallest radius falls), but only the plate's flat face leaves
    its points away from the enclosing ellipsoid: a berry whose relief is scaled down is still an
    ellipsoid and keeps its roundness. A front cut flat at 35 % of its relief scores about as the
    paper's stereo berries did (0.30 and 0.14 here; the paper 0.23 and 0.15)."""
    exact, compressed, plate = (describe_berry(front_view(**kw)) for kw in
                                ({}, {"depth_scale": 0.3}, {"plateau": 0.35}))
    assert exact.roundness > 0.9
    for flat in (compressed, plate):
        assert flat.radii[0] < 0.5 * exact.radii[0]
    assert compressed.roundness > exact.roundness - 0.1
    assert plate.roundness < exact.roundness - 0.4
    assert plate.roundness < 0.4 and plate.radii[0] < 0.2
