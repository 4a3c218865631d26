"""Active stereo physics of the D435: infrared image formation, as pure functions.

Pipeline (composed by emulation.d435): render G-buffers at the left and right imagers and a depth map
at the projector → `projector_irradiance` (dot pattern, projector shadows, inverse-square fall-off,
incidence) → `laser_speckle` (each imager's own speckle on the dots) → `subsurface_scatter` (dots
spread under the fruit's skin, which comes back without speckle) → `surface_radiance` (diffuse
NIR reflectance with the surfaces' natural texture, glossy specular highlights that smear the dots,
ambient sun IR) → `auto_exposure` + `expose` (photon and read noise, 8-bit quantisation with
clipping) → a matcher (emulation.d4, the D4-style default, or emulation.sgbm) →
`depth_from_disparity` (z16).

Frames: every point and normal is in the imager's optical frame (x right, y down, z forward, metres).
The projector and both imagers share one orientation; the projector sits at `projector_position` in
the imager's frame. Radiance is in relative units: a white (reflectance 1) Lambertian card 1 m in
front of the projector, lit by its mean irradiance, has radiance 1/π.
"""
from __future__ import annotations

import functools
from dataclasses import dataclass
from typing import Callable, Optional

import cv2
import numba
import numpy as np
import scipy.special

from sensors.frame import depth_units
from sensors.geometry import Intrinsics
from emulation import flesh
from emulation.projector import DotPattern
from emulation.sun import daylight, diffuse_share

# A per-point NIR reflectance factor in [0, 1]: world points (N, 3) metres -> (N,) factors. It is a
# property of the surface (printed texture, mottling), so both imagers see the same texture.
Texture = Callable[[np.ndarray], np.ndarray]
AE_RULES = ("percentile", "mean")


@dataclass(frozen=True)
class StereoParams:
    """The D435's optics, light and sensor (Intel RealSense D400 Series datasheet where noted; the rest
    are modelling choices, said so). Matching has its own parameters (emulation.d4, emulation.sgbm)."""

    baseline: float = 0.050               # m between the IR imagers (datasheet)
    projector_offset: float = 0.025       # m: the projector sits between the imagers (module drawing)
    dots: int = 5000                      # the D4xx pattern's design figure
    projector_hfov_deg: float = 90.0      # the D435's wide projector, wider than the imagers' 87°x58°
    projector_vfov_deg: float = 63.0
    spot_sigma_rad: float = 0.0022        # blur spot: dots a couple of pixels wide at 848x480 (choice)
    dot_intensity_spread: float = 0.25    # ± brightness of single dots (choice)
    projector_power: float = 1.0          # mean projector irradiance at 1 m: the unit of radiance
    # Ambient IR at sun = 1 in the same unit (with visible_share > 0: a white surface's whole daylight
    # signal, of which 1 − visible_share is near-infrared light, taken to reflect as 850 nm light does).
    # Real full sun in the imagers' band is thousands of times the projector at 1 m; the scale is a
    # choice: at sun = 1 a plain surface 1 m away keeps about a quarter of its depth, so sun in [0, 1]
    # spans indoor to a bright polytunnel.
    sun_irradiance: float = 400.0
    # Share of the ambient from the whole sky rather than the sun's direction; None: the day's, from the
    # sun level (emulation.sun.diffuse_share: 0.98 at the default overcast sun, 0.18 in full sun). The
    # sky's light reaches a surface alike whatever its facing: the aisle's white ground cover (0.8 in
    # NIR) sends up from below nearly what the sky sends down.
    sky_fraction: Optional[float] = None
    sky_radiance: float = 0.5             # radiance of a view into the distance, per unit sun
    shadow_tolerance: float = 0.004       # m, plus 1 % of range: depth-test slack of the projector shadow map
    # Auto exposure (on by default in the D435): the ae_percentile radiance reaches ae_target of full
    # scale, the gain limited to what a level of ae_min_radiance needs (longest exposure, highest gain).
    # ae_rule "mean" is the D4's own rule instead (Intel, "Tuning depth cameras for best performance"):
    # the image's mean held at a set point, the D435's 1536 (librealsense default_430 preset), read on
    # a 12-bit scale (the unit is not published); the same gain limit. Not the default: with no light
    # but the projector's (sun 0), it saturates the dots on near surfaces, and the emulator does not
    # model the room light a real indoor scene adds.
    ae_target: float = 0.75
    ae_percentile: float = 98.0
    ae_min_radiance: float = 0.3
    ae_rule: str = "percentile"
    ae_setpoint: float = 1536 / 4095
    full_scale_electrons: float = 4000.0  # e- at DN 255 (photon noise); OV9282-class pixel (choice)
    read_noise_electrons: float = 8.0
    # Fruit flesh scatters 850 nm light (emulation.flesh): a dot entering a berry comes back out spread
    # by the diffusion length (flesh.diffusion_length(), 3.3 mm, here rounded to 3 mm); the share of the
    # diffusely reflected projector light that travels under the skin, on the labels that are flesh.
    subsurface_length: float = 0.003
    subsurface_fraction: float = flesh.UNDER_SKIN
    translucent_labels: tuple[int, ...] = flesh.LABELS
    # The projector is a laser (a VCSEL array): each imager sees its own speckle on the dots (see
    # laser_speckle, speckle_contrast). False: incoherent dots.
    speckle: bool = True
    # The imagers have no infrared-cut filter (D400 Series datasheet: "Visible and IR"), so daylight
    # reaches them in the visible band too: visible_share is the share of a white surface's daylight
    # signal that is visible light; that share reflects with the surface's visible reflectance
    # (visible_reflectance), the rest with its 850 nm one, and the natural texture scales both alike.
    # 0 (the default): the 850 nm band alone. The imagers' spectral response is not published;
    # DAYLIGHT_VISIBLE_SHARE is an estimate.
    visible_share: float = 0.0
    # True: glossy surfaces mirror the daylit surroundings (emulation.surroundings: the open sky, the
    # aisle's white floor, the table, the leaves), each imager from its own view direction. False (the
    # default): they mirror an even sky, alike from every facing. Off by default: six more views a
    # frame (about 0.15 s here), and its effect hangs on the gloss share and lobe, not measured.
    surroundings: bool = False

    def __post_init__(self) -> None:
        if self.baseline <= 0:
            raise ValueError(f"baseline={self.baseline} m must be positive")
        if self.ae_rule not in AE_RULES:
            raise ValueError(f"ae_rule={self.ae_rule!r}: use one of {', '.join(AE_RULES)}")
        if not 0.0 < self.ae_setpoint <= 1.0:
            raise ValueError(f"ae_setpoint={self.ae_setpoint} must lie in (0, 1] of full scale")
        if not 0.0 <= self.visible_share < 1.0:
            raise ValueError(f"visible_share={self.visible_share} must lie in [0, 1): daylight always has a "
                             "near-infrared part")
        if self.sky_fraction is not None and not 0.0 <= self.sky_fraction <= 1.0:
            raise ValueError(f"sky_fraction={self.sky_fraction} must lie in [0, 1], or be None for the day's")


# The optics that set the projector's speckle as the imagers see it (D400 Series datasheet).
WAVELENGTH = 850e-9        # m: the projector's laser
F_NUMBER = 2.0             # the IR imagers' lens
PIXEL_PITCH = 3e-6         # m: the imagers' native pixel (the 1280x720 depth mode's)


# Daylight in an imager without an infrared-cut filter, for StereoParams.visible_share: the AM1.5G
# solar spectrum (ASTM G-173, read every 50 nm) times a front-side-illuminated silicon pixel's quantum
# efficiency (about 0.6 at 550 nm, 0.28 at 850 nm, 0.05 at 1000 nm; the imagers' own curve is not
# published), counted in photo-electrons over 400-1000 nm, puts 0.67 of the signal in 400-700 nm. The
# same product over 600-700, 500-600 and 400-500 nm weighs a surface's red, green and blue albedo.
DAYLIGHT_VISIBLE_SHARE = 0.67
VISIBLE_BAND_WEIGHTS = (0.37, 0.38, 0.25)     # red, green, blue


def visible_reflectance(albedo: np.ndarray) -> np.ndarray:
    """Reflectance (...,) of linear visible RGB albedo (..., 3) in [0, 1] (Material.linear_albedo) as the
    imagers see it, weighted by VISIBLE_BAND_WEIGHTS."""
    return (np.asarray(albedo, np.float32) @ np.asarray(VISIBLE_BAND_WEIGHTS, np.float32)).astype(np.float32)


@functools.lru_cache(maxsize=16)
def speckle_contrast(pixel: float, polarisations: int = 2) -> float:
    """Contrast (std / mean) of laser speckle as a square pixel `pixel` m wide on the sensor integrates
    it (Goodman, "Speckle Phenomena in Optics", 2007): 1/√(polarisations·M), with M the speckle
    correlation cells a pixel holds, M⁻¹ = (1/L²)∬(1 − |x|/L)(1 − |y|/L)|µ(x, y)|² dx dy over
    |x|, |y| < L, and µ = 2J₁(v)/v, v = π·r/(λ·F#), the correlation of speckle seen through the lens'
    circular pupil: 0.34 for the 3 µm native pixel, 0.25 for 848x480's. For fully coherent light,
    an upper bound: the laser's spectral width, its modes and emitters would lower it, by figures
    that are not published. A matte surface scatters the light into two polarisations, each with its
    own pattern (assumed of every surface)."""
    x = np.linspace(-pixel, pixel, 301)
    r = np.hypot(*np.meshgrid(x, x))
    v = np.maximum(np.pi * r / (WAVELENGTH * F_NUMBER), 1e-9)
    correlation = (2.0 * scipy.special.j1(v) / v) ** 2
    weight = np.outer(1.0 - np.abs(x) / pixel, 1.0 - np.abs(x) / pixel)
    cells = pixel ** 2 / float((weight * correlation).sum() * (x[1] - x[0]) ** 2)
    return float(1.0 / np.sqrt(polarisations * cells))


def laser_speckle(shape: tuple[int, int], contrast: float, rng: np.random.Generator) -> np.ndarray:
    """Speckle factor (H, W) float32 of one imager on the projector's light: mean 1, std `contrast`,
    gamma-distributed with M = 1/contrast² degrees of freedom, as integrated speckle is (Goodman);
    contrast 0: ones. Pixels are independent: the speckle grain, 2.44·λ·F# = 4.1 µm, is about one
    pixel. The two imagers, 50 mm apart, see unrelated patterns: a speckle pattern stays the same only
    over about the lens' 1 mm pupil. Applied before `subsurface_scatter`, whose spread averages it out
    of the light that travels under a fruit's skin: that stands for the light losing its coherence
    there, its paths spreading over millimetres against a coherence length under a millimetre (an
    assumption: a line width of about 1 nm; the datasheet gives only 850 ± 10 nm)."""
    if contrast <= 0:
        return np.ones(shape, np.float32)
    m = 1.0 / contrast ** 2
    return rng.standard_gamma(m, shape, dtype=np.float32) * np.float32(1.0 / m)


def speckle_texture(seed: int = 0, grain: float = 0.004, contrast: float = 0.3, waves: int = 16) -> Texture:
    """A printed random-speckle target as a Texture: reflectance factor 0.55 ± contrast·N(0, 1), clipped
    to [0.05, 1], from `waves` random plane waves with wavelengths of grain..3·grain metres (seeded)."""
    rng = np.random.default_rng(seed)
    directions = _unit(rng.standard_normal((waves, 3)))
    k = (directions * (2 * np.pi / (grain * rng.uniform(1.0, 3.0, (waves, 1))))).astype(np.float32)
    phase = rng.uniform(0, 2 * np.pi, waves).astype(np.float32)

    def texture(points: np.ndarray) -> np.ndarray:
        f = np.cos(np.asarray(points, np.float32) @ k.T + phase).sum(axis=-1) / np.float32(np.sqrt(waves / 2))
        return np.clip(0.55 + contrast * f, 0.05, 1.0)
    return texture


def _unit(v: np.ndarray) -> np.ndarray:
    return v / np.maximum(np.linalg.norm(v, axis=-1, keepdims=True), 1e-9)


def projector_irradiance(points: np.ndarray, normals: np.ndarray, projector_position: np.ndarray,
                         pattern: DotPattern, shadow_depth: np.ndarray, shadow_intrinsics: Intrinsics,
                         params: StereoParams) -> tuple[np.ndarray, np.ndarray]:
    """Irradiance the projector puts on each pixel's surface point: (sharp, smeared), both (H, W) float32.

    points, normals: (H, W, 3) float32 in the imager frame (points 0 where nothing was hit).
    projector_position: (3,) metres in the imager frame. shadow_depth: (h, w) float32 depth (m, along
    the axis) rendered from the projector with `shadow_intrinsics`; a point farther from the projector
    than the surface it sees there is in the projector's shadow and gets no light.
    sharp carries the dots, smeared the same light blurred over a few dots (for glossy lobes).
    """
    shape = points.shape[:2]
    sharp, smeared = np.empty(shape, np.float32), np.empty(shape, np.float32)
    k, sk = pattern.intrinsics, shadow_intrinsics
    f32 = np.float32
    _projector(np.ascontiguousarray(points, np.float32), np.ascontiguousarray(normals, np.float32),
               np.asarray(projector_position, np.float32), pattern.sharp, pattern.smeared,
               f32(k.fx), f32(k.fy), f32(k.cx), f32(k.cy), np.ascontiguousarray(shadow_depth, np.float32),
               f32(sk.fx), f32(sk.fy), f32(sk.cx), f32(sk.cy), f32(params.shadow_tolerance),
               f32(params.projector_power), numba.get_num_threads(), sharp, smeared)
    return sharp, smeared


@numba.njit(parallel=True, cache=True)
def _projector(points, normals, projector, sharp_map, smeared_map, fx, fy, cx, cy, shadow, sfx, sfy, scx, scy,
               tolerance, power, threads, sharp, smeared):
    h = points.shape[0]
    band = (h + threads - 1) // threads
    for t in numba.prange(threads):
        _projector_rows(t * band, min(h, (t + 1) * band), points, normals, projector, sharp_map, smeared_map,
                        fx, fy, cx, cy, shadow, sfx, sfy, scx, scy, tolerance, power, sharp, smeared)


@numba.njit(cache=True, fastmath=True)
def _projector_rows(first, stop, points, normals, projector, sharp_map, smeared_map, fx, fy, cx, cy, shadow,
                    sfx, sfy, scx, scy, tolerance, power, sharp, smeared):
    """Rows first..stop−1 of projector_irradiance: each point seen from the projector, its pattern
    sampled bilinearly, its shadow map by the nearest texel."""
    zero = np.float32(0)
    for v in range(first, stop):
        for u in range(points.shape[1]):
            sharp[v, u] = zero
            smeared[v, u] = zero
            x, y, z = points[v, u, 0] - projector[0], points[v, u, 1] - projector[1], points[v, u, 2] - projector[2]
            if points[v, u, 2] <= 0 or z <= np.float32(1e-4):
                continue
            xn, yn = x / z, y / z
            su, sv = int(np.floor(xn * sfx + scx + np.float32(0.5))), int(np.floor(yn * sfy + scy + np.float32(0.5)))
            if su < 0 or sv < 0 or su >= shadow.shape[1] or sv >= shadow.shape[0]:
                continue
            seen = shadow[sv, su]
            if seen <= 0 or z > seen * np.float32(1.01) + tolerance:
                continue                                   # the projector's shadow
            r2 = max(x * x + y * y + z * z, np.float32(1e-6))
            towards = -(normals[v, u, 0] * x + normals[v, u, 1] * y + normals[v, u, 2] * z)   # r·cos(incidence)
            if towards <= 0:
                continue
            scale = power * towards / (r2 * np.sqrt(r2))
            a, b = _bilinear(sharp_map, smeared_map, xn * fx + cx, yn * fy + cy)
            sharp[v, u] = a * scale
            smeared[v, u] = b * scale


@numba.njit(inline="always")
def _bilinear(first, second, mx, my):
    """Two maps of one grid sampled at (mx, my) between texel centres; 0 off the grid."""
    x0, y0 = np.floor(mx), np.floor(my)
    fx, fy = mx - x0, my - y0
    i, j = int(x0), int(y0)
    h, w = first.shape
    a = np.float32(0)
    b = np.float32(0)
    for dj in range(2):
        for di in range(2):
            ii, jj = i + di, j + dj
            if 0 <= ii < w and 0 <= jj < h:
                weight = (fx if di else np.float32(1) - fx) * (fy if dj else np.float32(1) - fy)
                a += weight * first[jj, ii]
                b += weight * second[jj, ii]
    return a, b


def subsurface_scatter(irradiance: np.ndarray, translucent: np.ndarray, sigma_px: float,
                       fraction: float) -> np.ndarray:
    """Projector irradiance (H, W) float32 as a translucent surface gives it back: on `translucent`
    pixels (H, W) bool, `fraction` of it is spread by a Gaussian of sigma_px pixels within the
    translucent region (light under the skin stays in the fruit); the rest, and other pixels, as is."""
    if sigma_px <= 0 or fraction <= 0 or not translucent.any():
        return irradiance
    mask = translucent.astype(np.float32)
    spread = cv2.GaussianBlur(irradiance * mask, (0, 0), sigma_px)
    weight = cv2.GaussianBlur(mask, (0, 0), sigma_px)
    spread = np.divide(spread, weight, out=np.zeros_like(spread), where=weight > 1e-6)
    out = irradiance.copy()
    f = np.float32(fraction)
    out[translucent] = (1 - f) * irradiance[translucent] + f * spread[translucent]
    return out


def surface_radiance(points: np.ndarray, normals: np.ndarray, nir: np.ndarray, gloss: np.ndarray,
                     shininess: np.ndarray, projector_sharp: np.ndarray, projector_smeared: np.ndarray,
                     projector_position: np.ndarray, to_sun: np.ndarray, sun: float,
                     params: StereoParams, texture: Optional[np.ndarray] = None,
                     visible: Optional[np.ndarray] = None,
                     mirror: Optional[tuple[np.ndarray, np.ndarray]] = None) -> np.ndarray:
    """Radiance (H, W) float32 each pixel's imager receives, in the module's relative units.

    Diffuse: nir·(1 − gloss)·texture/π times (projector dots + sun + sky; sun against sky as
    params.sky_fraction says, by default as the day's brightness gives it). Specular (normalised
    Blinn-Phong, gloss fraction, shininess exponent) of the projector's light and of the sun: the
    highlight sits at a different place on the surface for each imager; and the gloss fraction of the
    daylight the surface mirrors from the direction the imager sees mirrored there: `mirror` = (maps
    (M, 6, S, S), shininess (M,)), the surroundings blurred by each exponent's lobe
    (emulation.surroundings.mirror_maps, in the imager's orientation), or without them an even sky,
    mirrored back alike from every facing (wet fruit shines all over on a dull day).
    In the projector's highlight the dots are smeared (the smeared pattern, a few dot spacings wide): a
    modelling choice standing for what a point-source BRDF leaves out, the wet cuticle's micro-structure
    and the light scattered under a berry's skin, which spread each dot's light, so highlights are
    bright and featureless and clip.
    Pixels with no surface see the distance at sky_radiance·sun. texture: optional (H, W) reflectance
    factor (natural texture, or a printed target). visible: (H, W) visible reflectance, needed when
    params.visible_share > 0: the sun's and sky's diffuse light then reflects with
    (1 − share)·nir + share·visible; the projector's 850 nm dots and the gloss, which mirrors every band
    alike, are as before.
    """
    shape = points.shape[:2]
    sky = sky_share(sun, params)
    factor = np.ones(shape, np.float32) if texture is None else np.ascontiguousarray(texture, np.float32)
    share = params.visible_share
    if share > 0:
        if visible is None:
            raise ValueError("visible_share > 0 needs the surfaces' visible reflectance (visible=)")
        # The kernel reflects the dots and the daylight with one reflectance: give it the daylight's and
        # scale the dots by nir over it, so that they still reflect with nir (daylit >= (1 − share)·nir,
        # so it is 0 only where nir is).
        nir = np.asarray(nir, np.float32)
        daylit = ((1 - share) * nir + share * np.asarray(visible, np.float32)).astype(np.float32)
        projector_sharp = np.divide(projector_sharp * nir, daylit, out=np.zeros(shape, np.float32),
                                    where=daylit > 0)
        nir = daylit
    out = np.empty(shape, np.float32)
    f32 = np.float32
    if mirror is None:      # no maps: the even sky
        maps, exponents = np.zeros((0, 6, 2, 2), np.float32), np.zeros(0, np.float32)
    else:
        maps, exponents = (np.ascontiguousarray(a, np.float32) for a in mirror)
    _radiance(*(np.ascontiguousarray(a, np.float32) for a in (points, normals, nir, gloss, shininess, projector_sharp,
                                                             projector_smeared, projector_position, to_sun)),
              factor, f32(sun * params.sun_irradiance), f32(sky), f32(sun * params.sky_radiance), maps, exponents,
              numba.get_num_threads(), out)
    return out


def sky_share(sun: float, params: StereoParams) -> float:
    """Share of the daylight from the whole sky: params.sky_fraction, or the day's (diffuse_share)."""
    return diffuse_share(sun) if params.sky_fraction is None else params.sky_fraction


def even_sky_radiance(sun: float, params: StereoParams) -> float:
    """Radiance of the even sky that lights every surface (its share of the daylight, over π)."""
    return sun * params.sun_irradiance * sky_share(sun, params) / np.pi


def daylight_radiance(normals: np.ndarray, reflectance: np.ndarray, gloss: np.ndarray, to_sun: np.ndarray,
                      sun: float, params: StereoParams) -> np.ndarray:
    """Radiance (...) float32 of surfaces under daylight alone, as surface_radiance forms it without the
    projector, the natural texture and the sun's glint: the diffuse reflection of sun and sky (with
    the daylight `reflectance`, nir or its visible-band blend) and the gloss's even sky. normals
    (..., 3) and to_sun (3,) in one frame. What the surroundings' maps hold."""
    sun_e = sun * params.sun_irradiance
    g = np.asarray(gloss, np.float32)
    lit = daylight(normals, to_sun, sky_share(sun, params))
    diffuse = np.asarray(reflectance, np.float32) * (1 - g) * sun_e * lit / np.pi
    return (diffuse + g * even_sky_radiance(sun, params)).astype(np.float32)


@numba.njit(parallel=True, cache=True)
def _radiance(points, normals, nir, gloss, shininess, sharp, smeared, projector, to_sun, texture, sun_e, sky,
              distance, maps, exponents, threads, out):
    h = points.shape[0]
    band = (h + threads - 1) // threads
    for t in numba.prange(threads):
        _radiance_rows(t * band, min(h, (t + 1) * band), points, normals, nir, gloss, shininess, sharp, smeared,
                       projector, to_sun, texture, sun_e, sky, distance, maps, exponents, out)


@numba.njit(cache=True, fastmath=True)
def _radiance_rows(first, stop, points, normals, nir, gloss, shininess, sharp, smeared, projector, to_sun,
                   texture, sun_e, sky, distance, maps, exponents, out):
    """Rows first..stop−1 of surface_radiance, pixel by pixel (its docstring has the model)."""
    one, tiny = np.float32(1), np.float32(1e-12)
    for y in range(first, stop):
        for x in range(points.shape[1]):
            pz = points[y, x, 2]
            if pz <= 0:
                out[y, x] = distance
                continue
            px, py = points[y, x, 0], points[y, x, 1]
            nx, ny, nz = normals[y, x, 0], normals[y, x, 1], normals[y, x, 2]
            cos_sun = nx * to_sun[0] + ny * to_sun[1] + nz * to_sun[2]
            ambient = sun_e * ((one - sky) * max(cos_sun, np.float32(0)) + sky)    # emulation.sun.daylight
            g = gloss[y, x]
            radiance = nir[y, x] * (one - g) * texture[y, x] * np.float32(1 / np.pi) * (sharp[y, x] + ambient)
            if g > 0:
                n = shininess[y, x]
                inv = one / np.sqrt(px * px + py * py + pz * pz + tiny)
                vx, vy, vz = -px * inv, -py * inv, -pz * inv
                lx, ly, lz = projector[0] - px, projector[1] - py, projector[2] - pz
                inv_l = one / np.sqrt(lx * lx + ly * ly + lz * lz + tiny)
                spec = _lobe(nx, ny, nz, lx * inv_l + vx, ly * inv_l + vy, lz * inv_l + vz, n) * smeared[y, x]
                if sun_e > 0 and cos_sun > 0:
                    glint = _lobe(nx, ny, nz, to_sun[0] + vx, to_sun[1] + vy, to_sun[2] + vz, n)
                    spec += glint * sun_e * (one - sky) * cos_sun       # the lobe times the irradiance
                # The gloss mirrors the daylight from the mirror direction r = 2(n·v)n − v too, through
                # the map of the nearest exponent; without maps an even sky of radiance sky_e/π.
                around = sun_e * sky * np.float32(1 / np.pi)
                if exponents.shape[0] > 0:
                    e = 0
                    for i in range(1, exponents.shape[0]):
                        if abs(exponents[i] - n) < abs(exponents[e] - n):
                            e = i
                    twice = np.float32(2) * (nx * vx + ny * vy + nz * vz)
                    around = mirrored(maps, e, twice * nx - vx, twice * ny - vy, twice * nz - vz)
                radiance += g * ((n + np.float32(8)) * np.float32(1 / (8 * np.pi)) * spec + around)
            out[y, x] = radiance


@numba.njit(inline="always", fastmath=True)
def mirrored(maps, index, rx, ry, rz):
    """Radiance maps[index] (M, 6, S, S) (emulation.surroundings.mirror_maps) mirrors towards direction
    (rx, ry, rz) (camera frame, any length): the face its largest component points into (per
    emulation.surroundings.FACES), sampled bilinearly (clamped at the face's edge; the maps are smooth
    across edges, being blurred on the sphere). Here beside the kernel that inlines it, so that
    numba's cache of that kernel follows its changes."""
    ax, ay, az = abs(rx), abs(ry), abs(rz)
    # (face, the face's right and down coordinates over its forward one), per FACES
    if ax >= ay and ax >= az:
        if rx > 0:
            face, a, b, f = 0, -rz, ry, ax
        else:
            face, a, b, f = 1, rz, ry, ax
    elif ay >= az:
        if ry < 0:
            face, a, b, f = 2, rx, rz, ay
        else:
            face, a, b, f = 3, rx, -rz, ay
    else:
        if rz > 0:
            face, a, b, f = 4, rx, ry, az
        else:
            face, a, b, f = 5, -rx, ry, az
    size = maps.shape[2]
    half = np.float32(size / 2)
    u = min(max(a / f * half + half - np.float32(0.5), np.float32(0)), np.float32(size - 1))
    v = min(max(b / f * half + half - np.float32(0.5), np.float32(0)), np.float32(size - 1))
    i, j = min(int(u), size - 2), min(int(v), size - 2)
    fu, fv = u - np.float32(i), v - np.float32(j)
    m = maps[index, face]
    return ((np.float32(1) - fv) * ((np.float32(1) - fu) * m[j, i] + fu * m[j, i + 1])
            + fv * ((np.float32(1) - fu) * m[j + 1, i] + fu * m[j + 1, i + 1]))


@numba.njit(inline="always", fastmath=True)
def _lobe(nx, ny, nz, hx, hy, hz, shininess):
    """Blinn-Phong lobe max(n·h, 0)^shininess of an unnormalised half vector h."""
    cos_h = (nx * hx + ny * hy + nz * hz) / np.sqrt(hx * hx + hy * hy + hz * hz + np.float32(1e-12))
    return max(cos_h, np.float32(0)) ** shininess


def auto_exposure(radiance: np.ndarray, params: StereoParams) -> float:
    """Electrons per unit radiance that bring the ae_percentile of the image to ae_target of full scale
    (the dots' peaks indoors, the sunlit scene outdoors; small highlights above it saturate), or with
    ae_rule "mean" the image's mean to ae_setpoint; limited to the gain a level of ae_min_radiance
    needs to reach ae_target."""
    limit = params.ae_target * params.full_scale_electrons / params.ae_min_radiance
    if params.ae_rule == "mean":
        mean = float(np.mean(radiance[::4, ::4], dtype=np.float64))
        return min(params.ae_setpoint * params.full_scale_electrons / mean, limit) if mean > 0 else limit
    level = float(np.percentile(radiance[::4, ::4], params.ae_percentile))
    return params.ae_target * params.full_scale_electrons / max(level, params.ae_min_radiance)


def expose(radiance: np.ndarray, electrons_per_radiance: float, params: StereoParams,
           rng: np.random.Generator) -> np.ndarray:
    """8-bit IR image (H, W) uint8: photon noise (Gaussian approximation of Poisson) and read noise on
    the collected electrons, then quantisation to DN with clipping at 0 and 255."""
    electrons = radiance.astype(np.float32) * np.float32(electrons_per_radiance)
    sigma = np.sqrt(electrons + np.float32(params.read_noise_electrons ** 2))
    electrons += sigma * rng.standard_normal(radiance.shape, dtype=np.float32)
    dn = electrons * np.float32(255.0 / params.full_scale_electrons)
    return np.clip(np.rint(dn), 0, 255).astype(np.uint8)


def depth_from_disparity(disparity: np.ndarray, fx: float, params: StereoParams = StereoParams(),
                         depth_scale: float = 0.001) -> np.ndarray:
    """z16 depth (H, W) uint16 in units of depth_scale metres: z = fx·B / d, 0 where d is 0 and where
    z would not fit 16 bits (sensors.frame.depth_units)."""
    with np.errstate(divide="ignore"):
        z = np.where(disparity > 0, fx * params.baseline / disparity.astype(np.float64), 0.0)
    return depth_units(z, depth_scale)
