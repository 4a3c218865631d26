"""The ToF pixel physics, function by function, on small arrays."""
import numpy as np
import pytest

from emulation import tof

ToFParams = tof.ToFParams
P = ToFParams()
NEAR = tof.RANGES["near"]


def _flat(value, shape=(4, 4)):
    return np.full(shape, value, np.float32)


def test_range_modes_are_the_devices():
    assert [(r.min_m, r.max_m) for r in tof.RANGES.values()] == [(0.35, 1.5), (0.5, 2.8), (0.8, 4.4)]
    for r in tof.RANGES.values():
        # Each mode's far limit lies inside its unambiguous range c / 2f.
        assert tof.SPEED_OF_LIGHT / (2 * r.modulation_hz) > r.max_m


def test_incidence_cosine_is_one_facing_and_zero_without_normal():
    rays = np.zeros((1, 2, 3), np.float32)
    rays[..., 2] = 1.0
    normals = np.array([[[0, 0, -1], [0, 0, 0]]], np.float32)
    np.testing.assert_allclose(tof.incidence_cosine(normals, rays), [[1.0, 0.0]])
    tilted = np.array([[[np.sin(0.5), 0, -np.cos(0.5)]] * 2], np.float32)
    np.testing.assert_allclose(tof.incidence_cosine(tilted, rays), np.cos(0.5), rtol=1e-5)


def test_active_return_falls_with_distance_squared_and_rises_with_gloss_facing():
    args = dict(nir=_flat(0.5), cos_incidence=_flat(1.0), shininess=_flat(40.0), params=P, mode=NEAR)
    at_1 = tof.active_return(gloss=_flat(0.0), distance=_flat(1.0), **args)
    at_2 = tof.active_return(gloss=_flat(0.0), distance=_flat(2.0), **args)
    np.testing.assert_allclose(at_1, 4 * at_2, rtol=1e-5)
    np.testing.assert_allclose(at_1, 0.5 * P.reference_signal, rtol=1e-5)
    glossy = tof.active_return(gloss=_flat(0.4), distance=_flat(1.0), **args)
    assert (glossy > 2.5 * at_1).all()         # the gloss lobe points back at the co-located illuminator
    grazing = tof.active_return(nir=_flat(0.5), cos_incidence=_flat(0.3), gloss=_flat(0.4),
                                shininess=_flat(40.0), distance=_flat(1.0), params=P, mode=NEAR)
    assert (grazing < 0.3 * at_1).all()       # ... and misses it at grazing incidence
    assert (tof.active_return(gloss=_flat(0.0), distance=_flat(0.0), **args) == 0).all()


def test_gloss_mirrors_the_sky_and_glints_where_it_mirrors_the_sun_into_the_lens():
    # The camera looks down +z; the sun lies 60° off the view, up the image (−y), s = (0, −sin 60°, −cos 60°).
    s = np.array([0.0, -np.sin(np.pi / 3), -np.cos(np.pi / 3)], np.float32)
    ray = np.array([0.0, 0.0, 1.0], np.float32)
    half = (s - ray) / np.linalg.norm(s - ray)                 # the normal that mirrors the sun into the lens
    facing = np.array([0.0, 0.0, -1.0], np.float32)            # faces the camera: 30° off the half vector
    away = np.array([0.0, np.sin(0.3), -np.cos(0.3)], np.float32)   # tilted down, away from the sun
    normals = np.array([[half, facing, away]], np.float32)
    rays = np.broadcast_to(ray, normals.shape)
    sky, nir, m = 0.18, 0.75, 60.0

    def daylit(gloss):
        return tof.reflected_daylight(_flat(nir, (1, 3)), normals, rays, _flat(gloss, (1, 3)), _flat(m, (1, 3)),
                                      s, sky)[0]

    cos_sun = np.maximum(normals[0] @ s, 0.0)
    lit = (1 - sky) * cos_sun + sky
    np.testing.assert_allclose(daylit(0.0), nir * lit, rtol=1e-5)            # matte: sun and sky by facing
    # All gloss: the even sky's share, and at the half vector the glint, (m + 8)/8 × the sun's incidence.
    glint = (1 - sky) * (m + 8) / 8 * np.cos(np.pi / 6)
    # (The face towards the camera keeps a trace of the glint, 30° off its peak: cos^60 30° ≈ 2e-4.)
    np.testing.assert_allclose(daylit(1.0), nir * np.array([sky + glint, sky, sky]), rtol=1e-4, atol=1e-3)
    np.testing.assert_allclose(daylit(0.35), 0.65 * daylit(0.0) + 0.35 * daylit(1.0), rtol=1e-5)
    # No surface, no daylight back; indoors-like even light (sky 1) reaches every facing alike.
    none = tof.reflected_daylight(_flat(0.0, (1, 1)), np.zeros((1, 1, 3), np.float32), rays[:, :1], _flat(0.0, (1, 1)),
                                  _flat(m, (1, 1)), s, sky)
    assert none[0, 0] == 0.0
    even = tof.reflected_daylight(_flat(nir, (1, 3)), normals, rays, _flat(0.35, (1, 3)), _flat(m, (1, 3)), s, 1.0)
    np.testing.assert_allclose(even, nir, rtol=1e-5)


def test_depth_noise_grows_with_distance_and_sunlight_and_falls_with_signal():
    nir = _flat(0.5, (1, 1))
    signal = {d: tof.active_return(nir, _flat(1.0, (1, 1)), _flat(0.0, (1, 1)), _flat(1.0, (1, 1)),
                                   _flat(d, (1, 1)), P, NEAR) for d in (0.5, 1.0, 1.4)}

    def sigma(d, sun):
        b = tof.ambient(nir, sun, P, NEAR)
        return float(tof.depth_sigma(signal[d], signal[d], b, P, NEAR)[0, 0])

    assert sigma(0.5, 0.0) < sigma(1.0, 0.0) < sigma(1.4, 0.0)
    assert sigma(1.0, 0.0) < sigma(1.0, 0.5) < sigma(1.0, 1.0)
    # Calibrated to the paper's simulated sensor: σ ≈ 5 mm at 1 m on a 50 % target indoors.
    assert 0.004 < sigma(1.0, 0.0) < 0.007
    assert np.isinf(tof.depth_sigma(_flat(0.0), _flat(0.0), _flat(0.0), P, NEAR)).all()
    # Returns of other phases that cancel add their shot noise but no signal: noisier.
    s = signal[1.0]
    assert tof.depth_sigma(s, 3 * s, _flat(0.0, (1, 1)), P, NEAR)[0, 0] > 1.5 * sigma(1.0, 0.0)


def test_shot_noise_spread_follows_signal_and_ambient():
    rng = np.random.default_rng(0)
    s = _flat(5000.0, (200, 200))
    quiet = tof.shot_noise(s, s, _flat(0.0, s.shape), P, rng)
    sunny = tof.shot_noise(s, s, _flat(20000.0, s.shape), P, rng)
    expect = np.sqrt(5000.0 + P.read_noise ** 2) / (np.sqrt(2) * P.demodulation_contrast)
    assert abs(quiet.std() - expect) < 0.05 * expect
    assert sunny.std() > 1.8 * quiet.std()
    assert abs(quiet.mean() - 5000.0) < 5 * expect / 200
    assert tof.shot_noise(_flat(1e6), _flat(1e6), _flat(0.0), P, rng).max() <= P.full_well


def test_the_well_holds_any_diffuse_surface_in_range_and_overflows_on_gloss_facing_the_camera():
    """full_well is a white matte target at the near mode's near limit (0.35 m): inside a mode's range
    only surfaces brighter than white paper (a gloss lobe facing the illuminator) saturate."""
    def ratio(nir, gloss, shininess, distance, cos=1.0, sun=0.0):
        s = tof.active_return(_flat(nir, (1, 1)), _flat(cos, (1, 1)), _flat(gloss, (1, 1)), _flat(shininess, (1, 1)),
                              _flat(distance, (1, 1)), P, NEAR)
        return float(tof.over_exposure(s, tof.ambient(_flat(nir, (1, 1)), sun, P, NEAR), P)[0, 0])

    assert ratio(1.0, 0.0, 1.0, 0.35) == pytest.approx(1.0, rel=1e-4)
    assert ratio(1.0, 0.0, 1.0, 0.36) < 1.0 and ratio(0.5, 0.12, 20.0, 0.35) < 1.0     # white card, a leaf
    for mode in tof.RANGES.values():                    # each mode's exposure suits its near limit
        s = tof.active_return(_flat(1.0, (1, 1)), _flat(1.0, (1, 1)), _flat(0.0, (1, 1)), _flat(1.0, (1, 1)),
                              _flat(mode.min_m, (1, 1)), P, mode)
        assert float(tof.over_exposure(s, _flat(0.0, (1, 1)), P)[0, 0]) == pytest.approx(1.0, rel=1e-4)
    assert ratio(0.85, 0.45, 80.0, 0.55) > 1.5          # new white plastic facing the camera
    assert ratio(0.85, 0.45, 80.0, 0.55, cos=0.9) < 1.0  # ... but not 26° off its gloss lobe
    assert ratio(0.75, 0.35, 60.0, 0.45) > 1.0 > ratio(0.75, 0.35, 60.0, 0.65)   # a wet berry, close / farther
    assert ratio(1.0, 0.0, 1.0, 0.4, sun=1.0) > ratio(1.0, 0.0, 1.0, 0.4)        # sunlight fills it too


def test_confidence_falls_for_weak_returns_and_in_sunlight():
    s = np.array([[100.0, 1000.0, 10000.0]], np.float32)
    c = tof.confidence(s, s, np.zeros_like(s), P)
    assert (np.diff(c[0]) > 0).all() and c.max() <= 1.0
    assert (tof.confidence(s, s, np.full_like(s, 20000.0), P) < c).all()


def _measure(r):
    return tof.measured(r, NEAR)


def test_lens_blur_mixes_phasors_at_an_edge_between_foreground_and_background():
    signal = np.full((5, 8), 4000.0, np.float32)
    distance = np.full((5, 8), 1.0, np.float32)
    distance[:, :4] = 0.5
    signal[:, :4] = 16000.0
    amplitude, mixed_d = _measure(tof.lens_blur(tof.returns(signal, distance, NEAR), P))
    np.testing.assert_allclose(mixed_d[:, :3], 0.5, atol=1e-4)    # away from the edge: unchanged
    np.testing.assert_allclose(mixed_d[:, 5:], 1.0, atol=1e-4)
    assert (0.5 + 0.01 < mixed_d[:, 3:5]).all() and (mixed_d[:, 3:5] < 1.0 - 0.01).all()
    assert mixed_d[2, 3] < mixed_d[2, 4]                            # pulled towards its own surface
    # The phasors of two surfaces partly cancel: less modulated amplitude than light collected.
    r = tof.lens_blur(tof.returns(signal, distance, NEAR), P)
    assert (amplitude[:, 3:5] < 0.999 * r.light[:, 3:5]).all()
    # A pixel with nothing of its own but a neighbour's light measures the neighbour, weakly.
    lone = np.zeros((3, 3), np.float32)
    lone[1, 0] = 1000.0
    s, d = _measure(tof.lens_blur(tof.returns(lone, np.where(lone > 0, 0.8, 0).astype(np.float32), NEAR), P))
    assert 0 < s[1, 1] < 0.2 * 1000.0 and abs(d[1, 1] - 0.8) < 1e-3
    assert s[1, 2] == pytest.approx(0.0, abs=1e-3)


def test_a_pixels_footprint_mixes_its_surfaces_by_the_area_each_covers():
    """Three samples per pixel side across an edge at a third of a pixel: two thirds background."""
    signal = np.full((3, 12), 5000.0, np.float32)
    distance = np.full((3, 12), 1.0, np.float32)
    distance[:, :4] = 0.9                  # sub-pixel columns 0-3: foreground; the edge inside pixel 1
    r = tof.returns(signal, distance, NEAR)
    amplitude, d = _measure(tof.footprint_sum(r, 3))
    assert d.shape == (1, 4)
    assert d[0, 0] == pytest.approx(0.9, abs=1e-4) and d[0, 2] == pytest.approx(1.0, abs=1e-4)
    assert d[0, 1] == pytest.approx(0.9 + 2 / 3 * 0.1, abs=0.004)    # equal brightness: by area
    assert tof.footprint_sum(r, 1) is r


def test_stray_light_pulls_dim_pixels_towards_a_bright_surface_beside_them():
    signal = np.full((64, 128), 2000.0, np.float32)            # a dim far surface ...
    distance = np.full((64, 128), 1.2, np.float32)
    signal[:, :64], distance[:, :64] = 400000.0, 0.5            # ... beside a glossy one, saturating
    r = tof.returns(signal, distance, NEAR)
    _, d = _measure(tof.stray_light(r, P))
    assert d[32, 70] < 1.2 - 0.1                                # next to it: pulled far towards it
    assert d[32, 70] < d[32, 90] < d[32, 127]                   # less so farther off
    assert d[32, 10] == pytest.approx(0.5, abs=1e-3)            # the bright one keeps its depth
    _, off = _measure(tof.stray_light(r, ToFParams(stray_fraction=0.0)))
    np.testing.assert_allclose(off[:, 64:], 1.2, atol=1e-4)
    scattered = tof.stray_light(r, P)
    assert scattered.light.sum() == pytest.approx(r.light.sum(), rel=0.03)   # light moves, none is made


def test_single_bounce_between_two_walls_lights_the_corner_and_delays_it():
    """Two walls meeting at a right angle, seen into the corner: each lights the other, most near the
    corner, and the longer path reads as farther; a lone wall lights nothing."""
    h, w = 96, 128
    k = 1.0 / np.tan(np.radians(35.0))
    u = (np.arange(w) - (w - 1) / 2) / (w / 2) / k
    v = (np.arange(h) - (h - 1) / 2) / (w / 2) / k
    rays = np.stack(np.broadcast_arrays(u[None, :], v[:, None], np.ones((h, w))), axis=-1)
    # Walls x = -(z - 1) (left) and x = z - 1 (right), meeting at z = 1 on the axis.
    t = 1.0 / (1.0 + np.abs(rays[..., 0]))
    points = (rays * t[..., None]).astype(np.float32)
    normals = np.where((rays[..., 0] < 0)[..., None], [0.7071, 0, -0.7071], [-0.7071, 0, -0.7071]).astype(np.float32)
    distance = np.linalg.norm(points, axis=-1).astype(np.float32)
    albedo = np.full((h, w), 0.5, np.float32)
    fx = w / 2 * k
    corner = tof.single_bounce(points, normals, albedo, distance, (fx, fx), ToFParams(multipath_cell=8), NEAR)
    cos = np.abs(np.einsum("ijk,ijk->ij", normals, points)) / distance
    direct = tof.returns(tof.active_return(albedo, cos.astype(np.float32), _flat(0.0, (h, w)), _flat(1.0, (h, w)),
                                           distance, P, NEAR), distance, NEAR)
    share = corner.light / direct.light
    assert 0.01 < share[48, 60] < 1.0 and share[48, 60] > share[48, 8]      # most near the corner
    _, with_bounce = _measure(direct + corner)
    _, without = _measure(direct)
    assert (with_bounce - without)[40:56, 56:72].mean() > 0.002             # the longer path reads farther
    flat = np.zeros_like(points)
    flat[..., :] = rays * (1.0 / rays[..., 2:3])
    lone = tof.single_bounce(flat.astype(np.float32), np.tile([0, 0, -1.0], (h, w, 1)).astype(np.float32), albedo,
                             np.linalg.norm(flat, axis=-1).astype(np.float32), (fx, fx), ToFParams(multipath_cell=8), NEAR)
    assert lone.light.max() == pytest.approx(0.0, abs=1e-6)


def test_range_gate_and_depth_units():
    z = np.array([0.2, 0.35, 1.0, 1.5, 1.6], np.float32)
    np.testing.assert_array_equal(tof.range_gate(z, NEAR), [False, True, True, True, False])
    units = tof.to_depth_units(z, tof.range_gate(z, NEAR))
    assert units.dtype == np.uint16
    np.testing.assert_array_equal(units, [0, 350, 1000, 1500, 0])


def test_ir_image_is_full_scale_at_the_full_well():
    ir = tof.ir_image(np.array([0.0, P.full_well / 2, P.full_well], np.float32), P)
    assert ir.dtype == np.uint16
    np.testing.assert_allclose(ir, [0, P.ir_full_scale / 2, P.ir_full_scale], atol=1)


def test_light_from_under_the_skin_comes_back_late_on_flesh_alone():
    """subsurface_returns: on flesh, the diffuse share that travelled under the skin is measured
    subsurface_range farther; the pixel measures the mean of its returns, weighted by their light,
    and no light is lost; off flesh, and where there is no surface, nothing changes."""
    distance = np.array([[0.6, 0.6, 0.6, 0.0]], np.float32)
    signal = np.array([[1000.0, 1000.0, 1000.0, 0.0]], np.float32)
    diffuse = np.array([[1000.0, 250.0, 1000.0, 0.0]], np.float32)     # the second one mostly gloss
    flesh_mask = np.array([[True, True, False, True]])
    r = tof.subsurface_returns(signal, diffuse, distance, flesh_mask, P, NEAR)
    _, measured = tof.measured(r, NEAR)
    late = P.subsurface_fraction * P.subsurface_range
    np.testing.assert_allclose(measured[0, :3] - 0.6, [late, late / 4, 0.0], atol=1e-5)
    np.testing.assert_allclose(r.light, signal, rtol=1e-6)
    assert measured[0, 3] == 0 and r.light[0, 3] == 0
    with pytest.raises(ValueError, match="subsurface_fraction"):
        ToFParams(subsurface_fraction=1.5)

