"""The active-stereo image formation alone, on synthetic arrays (no rendering)."""
from __future__ import annotations

import numpy as np
import pytest

from sensors.geometry import Intrinsics
from emulation.materials import RIPE_BERRY
from emulation.projector import dot_pattern
from emulation.stereo import (StereoParams, auto_exposure, depth_from_disparity, expose, laser_speckle,
                              projector_irradiance, speckle_contrast, speckle_texture, subsurface_scatter,
                              surface_radiance, visible_reflectance)

K = Intrinsics(212, 120, 107.0, 107.0, 105.5, 59.5)
PARAMS = StereoParams()
PATTERN = dot_pattern("TEST", dots=1500, pixels_per_radian=300.0)


def wall(distance: float, k: Intrinsics = K) -> tuple[np.ndarray, np.ndarray]:
    """Points and normals (H, W, 3) of a wall facing the camera at `distance` m."""
    points = k.rays() * np.float32(distance)
    normals = np.zeros_like(points)
    normals[..., 2] = -1.0
    return points, normals


def open_shadow_map(distance: float) -> tuple[np.ndarray, Intrinsics]:
    """A projector depth map that sees the wall itself everywhere (nothing casts a shadow)."""
    shadow_k = Intrinsics(212, 120, 106.0, 98.0, 105.5, 59.5)
    return np.full((120, 212), distance, np.float32), shadow_k


def test_projector_light_falls_off_with_distance_squared():
    means = []
    for d in (0.5, 1.0, 2.0):
        points, normals = wall(d)
        shadow, sk = open_shadow_map(d)
        sharp, smeared = projector_irradiance(points, normals, np.zeros(3), PATTERN, shadow, sk, PARAMS)
        centre = smeared[40:80, 70:140]        # on the axis: the cos of incidence is ~1
        means.append(centre.mean())
        assert sharp.max() > 5 * sharp.mean()   # dots, not a flat glow
    assert means[0] / means[1] == pytest.approx(4.0, rel=0.1)
    assert means[1] / means[2] == pytest.approx(4.0, rel=0.1)


def test_points_behind_an_occluder_get_no_projector_light():
    points, normals = wall(1.0)
    shadow, sk = open_shadow_map(1.0)
    shadow[:, :106] = 0.5          # the projector sees something at 0.5 m over its left half
    sharp, _ = projector_irradiance(points, normals, np.zeros(3), PATTERN, shadow, sk, PARAMS)
    assert sharp[:, :95].max() == 0.0
    assert sharp[:, 115:].max() > 0.0


def test_surfaces_turned_away_from_the_projector_get_less_light():
    points, normals = wall(1.0)
    shadow, sk = open_shadow_map(1.0)
    turned = np.zeros_like(normals)
    turned[..., 0], turned[..., 2] = -np.sin(np.radians(60)), -np.cos(np.radians(60))
    _, facing = projector_irradiance(points, normals, np.zeros(3), PATTERN, shadow, sk, PARAMS)
    _, oblique = projector_irradiance(points, turned, np.zeros(3), PATTERN, shadow, sk, PARAMS)
    ratio = oblique[40:80, 90:120].mean() / facing[40:80, 90:120].mean()
    assert ratio == pytest.approx(0.5, abs=0.08)


def _radiance(gloss: float, sun: float = 0.0, texture=None) -> np.ndarray:
    points, normals = wall(0.5)
    shadow, sk = open_shadow_map(0.5)
    sharp, smeared = projector_irradiance(points, normals, np.zeros(3), PATTERN, shadow, sk, PARAMS)
    shape = points.shape[:2]
    return surface_radiance(points, normals, np.full(shape, 0.7, np.float32), np.full(shape, gloss, np.float32),
                            np.full(shape, 60.0, np.float32), sharp, smeared, np.zeros(3, np.float32),
                            np.array([0.0, 0.0, -1.0], np.float32), sun, PARAMS, texture)


def test_glossy_surface_has_a_bright_featureless_highlight_facing_the_projector():
    matte, glossy = _radiance(0.0), _radiance(0.6)
    centre = (slice(50, 70), slice(95, 117))
    assert glossy[centre].mean() > 3 * matte[centre].mean()
    # In the highlight the dots drown in the smooth lobe: far less relative contrast than on matte.
    contrast = lambda r: r[centre].std() / r[centre].mean()
    assert contrast(glossy) < 0.5 * contrast(matte)


def test_sun_raises_the_floor_under_the_dots():
    indoor, sunny = _radiance(0.0, sun=0.0), _radiance(0.0, sun=1.0)
    assert np.percentile(indoor, 5) < 0.01 * indoor.max()
    assert sunny.min() > 0.5 * (sunny.max() - sunny.min())     # pattern contrast washed out


def test_gloss_mirrors_an_even_sky_back_from_every_facing():
    rng = np.random.default_rng(2)
    normals = rng.standard_normal((1, 50, 3)).astype(np.float32)
    normals[..., 2] = -np.abs(normals[..., 2])                          # facing the camera
    normals /= np.linalg.norm(normals, axis=-1, keepdims=True)
    points = np.tile(np.array([0.0, 0.0, 0.5], np.float32), (1, 50, 1))
    shape = (1, 50)

    def radiance(gloss: float) -> np.ndarray:
        dark = np.zeros(shape, np.float32)                              # no projector light
        return surface_radiance(points, normals, np.full(shape, 0.7, np.float32), np.full(shape, gloss, np.float32),
                                np.full(shape, 60.0, np.float32), dark, dark, np.zeros(3, np.float32),
                                np.array([0.0, 0.0, -1.0], np.float32), 0.5, StereoParams(sky_fraction=1.0))
    sky = 0.5 * StereoParams().sun_irradiance / np.pi                   # the even sky's light, per π
    np.testing.assert_allclose(radiance(0.0), 0.7 * sky, rtol=1e-5)
    # Wet fruit under a dull sky: what the gloss takes from the diffuse light comes back mirrored.
    np.testing.assert_allclose(radiance(0.35), (0.65 * 0.7 + 0.35) * sky, rtol=1e-5)


def test_the_suns_glint_is_the_gloss_lobe_times_the_suns_irradiance():
    # A glossy point 0.5 m ahead, the sun 60° off the view up the image: where the normal halves the
    # angle between the sun and the view the glint is the normalised lobe (m + 8)/(8π) times the sun's
    # irradiance there, sun_e·(1 − sky)·cos 30°; a face towards the camera gets almost none of it.
    s = np.array([0.0, -np.sin(np.pi / 3), -np.cos(np.pi / 3)], np.float32)
    view = np.array([0.0, 0.0, -1.0], np.float32)                      # from the point towards the camera
    half = (s + view) / np.linalg.norm(s + view)
    normals = np.array([[half, view]], np.float32)
    points = np.tile(np.array([0.0, 0.0, 0.5], np.float32), (1, 2, 1))
    shape, m, sky, sun = (1, 2), 60.0, 0.2, 1.0

    def radiance(gloss: float) -> np.ndarray:
        dark = np.zeros(shape, np.float32)                              # no projector light
        return surface_radiance(points, normals, np.full(shape, 0.7, np.float32), np.full(shape, gloss, np.float32),
                                np.full(shape, m, np.float32), dark, dark, np.zeros(3, np.float32), s, sun,
                                StereoParams(sky_fraction=sky))[0]
    sun_e = sun * StereoParams().sun_irradiance
    glint = (m + 8) / (8 * np.pi) * sun_e * (1 - sky) * np.cos(np.pi / 6)
    even_sky = sun_e * sky / np.pi
    # All gloss: the glint and the mirrored even sky at the half vector; the even sky alone facing the
    # camera (cos^60 30° ≈ 2e-4 of the peak lobe is left there, half a per cent of the sky).
    all_gloss = radiance(1.0)
    np.testing.assert_allclose(all_gloss[0], glint + even_sky, rtol=2e-3)
    np.testing.assert_allclose(all_gloss[1], even_sky, rtol=1e-2)


def test_daylight_in_the_visible_band_reflects_with_the_visible_albedo_and_the_dots_do_not():
    points, normals = wall(0.5)
    shadow, sk = open_shadow_map(0.5)
    sharp, smeared = projector_irradiance(points, normals, np.zeros(3), PATTERN, shadow, sk, PARAMS)
    shape = points.shape[:2]
    berry = visible_reflectance(RIPE_BERRY.linear_albedo())  # red in the visible, 0.75 at 850 nm
    assert 0.15 < berry < 0.22

    def radiance(sun: float, share: float, gloss: float = 0.0, dots: bool = True) -> np.ndarray:
        light = sharp if dots else np.zeros_like(sharp)
        return surface_radiance(points, normals, np.full(shape, 0.75, np.float32), np.full(shape, gloss, np.float32),
                                np.full(shape, 60.0, np.float32), light, smeared * dots, np.zeros(3, np.float32),
                                np.array([0.0, 0.0, -1.0], np.float32), sun, StereoParams(visible_share=share),
                                visible=np.full(shape, berry, np.float32))
    # Indoors (no daylight) the share changes nothing: the dots are 850 nm light.
    np.testing.assert_allclose(radiance(0.0, 0.67), radiance(0.0, 0.0), rtol=1e-5)
    # Daylight alone reflects with the mixed reflectance; the dots on top stay as they were.
    mixed = 0.33 * 0.75 + 0.67 * berry
    np.testing.assert_allclose(radiance(0.5, 0.67, dots=False), radiance(0.5, 0.0, dots=False) * mixed / 0.75,
                               rtol=1e-5)
    np.testing.assert_allclose(radiance(0.5, 0.67) - radiance(0.5, 0.67, dots=False), radiance(0.0, 0.0),
                               rtol=1e-4, atol=1e-4)   # the difference of two sums each 30 or more
    # The gloss mirrors the sky and the sun in every band alike: only its diffuse part, 1 − gloss, darkens.
    darkening = lambda gloss: radiance(0.5, 0.0, gloss, False) - radiance(0.5, 0.67, gloss, False)  # noqa: E731
    assert darkening(0.0).min() > 0
    np.testing.assert_allclose(darkening(0.35), 0.65 * darkening(0.0), rtol=1e-4)
    # ... and the dots, whether diffuse or in the projector's highlight, are what they were indoors.
    np.testing.assert_allclose(radiance(0.5, 0.67, 0.35) - radiance(0.5, 0.67, 0.35, dots=False),
                               radiance(0.0, 0.0, 0.35), rtol=1e-4, atol=1e-4)
    with pytest.raises(ValueError, match="visible"):
        surface_radiance(points, normals, np.full(shape, 0.75, np.float32), np.zeros(shape, np.float32),
                         np.ones(shape, np.float32), sharp, smeared, np.zeros(3, np.float32),
                         np.array([0.0, 0.0, -1.0], np.float32), 0.5, StereoParams(visible_share=0.5))


def test_texture_scales_the_diffuse_reflection():
    points, _ = wall(0.5)
    factor = speckle_texture(seed=4)(points.reshape(-1, 3)).reshape(points.shape[:2])
    assert 0.05 <= factor.min() and factor.max() <= 1.0 and factor.std() > 0.1
    np.testing.assert_allclose(_radiance(0.0, 1.0, factor), _radiance(0.0, 1.0) * factor, rtol=1e-5)


def test_exposure_noise_clipping_and_auto_exposure():
    rng = np.random.default_rng(0)
    level = np.full((200, 200), 1.0, np.float32)
    gain = auto_exposure(level, PARAMS)
    image = expose(level, gain, PARAMS, rng)
    assert image.dtype == np.uint8
    assert image.mean() == pytest.approx(PARAMS.ae_target * 255, abs=1.0)
    electrons = PARAMS.ae_target * PARAMS.full_scale_electrons
    expected_sigma = np.sqrt(electrons + PARAMS.read_noise_electrons ** 2) * 255 / PARAMS.full_scale_electrons
    assert image.std() == pytest.approx(expected_sigma, rel=0.1)
    assert (expose(level * 3, gain, PARAMS, rng) == 255).all()               # clipped, no wrap-around
    dark = np.zeros((50, 50), np.float32)
    assert auto_exposure(dark, PARAMS) == pytest.approx(
        PARAMS.ae_target * PARAMS.full_scale_electrons / PARAMS.ae_min_radiance)   # gain limit


def test_the_d4s_mean_rule_holds_the_mean_and_saturates_sparse_dots():
    mean_rule = StereoParams(ae_rule="mean")
    rng = np.random.default_rng(1)
    scene = rng.uniform(0.5, 1.5, (200, 200)).astype(np.float32)          # a lit scene
    image = expose(scene, auto_exposure(scene, mean_rule), mean_rule, rng)
    assert image.mean() == pytest.approx(mean_rule.ae_setpoint * 255, abs=2.0)
    dots = np.zeros((200, 200), np.float32)                                 # dots alone, 4 % of the pixels
    dots[::5, ::5] = 1.0
    assert (expose(dots, auto_exposure(dots, mean_rule), mean_rule, rng)[::5, ::5] == 255).all()
    limit = mean_rule.ae_target * mean_rule.full_scale_electrons / mean_rule.ae_min_radiance
    assert auto_exposure(dots, mean_rule) == pytest.approx(limit)          # the set point wants more gain
    assert auto_exposure(np.zeros((8, 8), np.float32), mean_rule) == pytest.approx(limit)
    assert (expose(dots, auto_exposure(dots, PARAMS), PARAMS, rng)[::5, ::5] < 255).all()
    with pytest.raises(ValueError, match="ae_rule"):
        StereoParams(ae_rule="median")


def test_depth_from_disparity():
    d = np.array([[0.0, 42.7, 10.0, 1 / 16]], np.float32)
    z = depth_from_disparity(d, 427.0, PARAMS)
    assert z.dtype == np.uint16
    assert z[0, 0] == 0 and z[0, 1] == 500 and z[0, 2] == 2135
    assert z[0, 3] == 0          # 341 m does not fit z16: no measurement rather than 0xFFFF


def test_params_are_checked():
    with pytest.raises(ValueError, match="baseline"):
        StereoParams(baseline=0.0)
    with pytest.raises(ValueError, match="sky_fraction"):
        StereoParams(sky_fraction=1.2)
    for share in (-0.1, 1.0):
        with pytest.raises(ValueError, match="visible_share"):
            StereoParams(visible_share=share)


def test_subsurface_scattering_spreads_the_dots_on_fruit_only():
    rng = np.random.default_rng(0)
    irradiance = (rng.random((60, 80)) > 0.97).astype(np.float32) * 10.0      # sparse bright dots
    fruit = np.zeros((60, 80), bool)
    fruit[15:45, 20:60] = True
    out = subsurface_scatter(irradiance, fruit, sigma_px=3.0, fraction=0.8)
    np.testing.assert_array_equal(out[~fruit], irradiance[~fruit])            # leaves keep their dots
    inner = fruit.copy()
    inner[:, :] = False
    inner[20:40, 25:55] = True
    assert out[inner].std() < 0.4 * irradiance[inner].std()                    # contrast lost under the skin
    assert out[fruit].mean() == pytest.approx(irradiance[fruit].mean(), rel=0.15)   # light is kept
    np.testing.assert_array_equal(subsurface_scatter(irradiance, fruit, 0.0, 0.8), irradiance)


def test_laser_speckle_follows_the_imagers_optics():
    # A larger pixel holds more of the speckle's correlation cells (Goodman's integral): 0.34 for the
    # 3 µm native pixel; each polarisation a matte surface scatters into adds its own pattern.
    pixels = [3e-6, 4.5e-6, 6e-6, 9e-6]
    contrasts = [speckle_contrast(p) for p in pixels]
    assert contrasts[0] == pytest.approx(0.34, abs=0.01) and contrasts[1] == pytest.approx(0.25, abs=0.01)
    assert all(a > b for a, b in zip(contrasts, contrasts[1:]))
    assert speckle_contrast(3e-6, polarisations=1) == pytest.approx(contrasts[0] * np.sqrt(2))
    field = laser_speckle((480, 848), 0.25, np.random.default_rng(0))
    assert field.dtype == np.float32 and field.min() >= 0
    assert field.mean() == pytest.approx(1.0, abs=0.01) and field.std() == pytest.approx(0.25, abs=0.01)
    assert (laser_speckle((4, 5), 0.0, np.random.default_rng(0)) == 1).all()
