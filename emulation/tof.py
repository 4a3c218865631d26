"""Time-of-flight sensor physics (continuous-wave, four-phase, as the Pico Zense DCAM710).

Each effect is a pure function over per-pixel arrays (+ `ToFParams`, the depth range mode, and a
`numpy.random.Generator`), composed in `emulation.dcam710.DCAM710Camera`:

    active_return → Returns (phasors; subsurface_returns in fruit) → single_bounce (multipath)
    → footprint_sum → lens_blur → stray_light → measured (demodulation)
    → reflected_daylight → footprint_mean → ambient
    → over_exposure (saturation) → depth_sigma, shot_noise → confidence → range_gate → to_depth_units

A pixel does not measure a depth, it measures the phase of the sum of the phasors of all the light it
collects, S·e^{iφ}, φ = 4πf·d/c; so everything that mixes light (a pixel's footprint straddling an
edge, the lens's blur, light scattered inside the camera, light bounced between surfaces) mixes
phasors, amplitude-weighted, never depths (Keller & Kolb, "Real-time simulation of time-of-flight
sensors", Simulation Modelling Practice and Theory 17(5), 2009).

Signals are photo-electrons collected in one frame's integration; distances are radial (along the
pixel's ray, what a ToF pixel measures) unless named `z` (along the optical axis). Images are (H, W)
float32 unless noted.
"""
from __future__ import annotations

from dataclasses import dataclass

import cv2
import numba
import numpy as np

from sensors.frame import depth_units
from emulation import flesh

SPEED_OF_LIGHT = 299_792_458.0  # m/s


@dataclass(frozen=True)
class DepthRange:
    """One of the device's depth range modes. min_m, max_m: the depth the SDK reports (metres, along the
    optical axis); modulation_hz: the modulation frequency assumed for the mode; exposure: integration
    relative to the near mode."""

    name: str
    min_m: float
    max_m: float
    modulation_hz: float
    exposure: float

    @property
    def phase_per_metre(self) -> float:
        """Phase (rad) per metre of radial distance: the light travels there and back."""
        return 4.0 * np.pi * self.modulation_hz / SPEED_OF_LIGHT


def _range(name: str, lo: float, hi: float, modulation_hz: float) -> DepthRange:
    # Longer ranges integrate longer; the exposure scales with the square of the near limit so that a
    # white matte target at each mode's near limit collects the same signal.
    return DepthRange(name, lo, hi, modulation_hz, exposure=(lo / 0.35) ** 2)


# Depth limits are the DCAM710's Near / Mid / Far modes (the SDK's PsDepthRange 0, 1, 2). The modulation
# frequencies are assumed: 60 / 40 / 30 MHz, typical of CW-ToF sensors of this class, with unambiguous
# ranges of 2.5 / 3.7 / 5.0 m beyond each mode's far limit. They set the per-mode noise scale and the
# phase mixing of flying pixels; phase wrapping of surfaces beyond the unambiguous range is not emulated.
RANGES: dict[str, DepthRange] = {
    "near": _range("near", 0.35, 1.5, 60e6),
    "mid": _range("mid", 0.5, 2.8, 40e6),
    "far": _range("far", 0.8, 4.4, 30e6),
}
NEAR_LIMIT = 0.35   # m, the near mode's closest depth (DCAM710 datasheet)
REFERENCE_SIGNAL = 25_400.0


@dataclass(frozen=True)
class ToFParams:
    """Parameters of the ToF pixel model, with where each default comes from.

    reference_signal: e- from a white (NIR reflectance 1) matte target at 1 m, normal incidence, near
      mode. Chosen so that depth noise on a 50 % target at 1 m indoors is ≈ 5 mm, the paper's simulated
      sensor noise σ = 0.5 cm (Le Louëdec & Cielniak, "3D shape sensing and deep learning-based
      segmentation of strawberries", experiments section).
    full_well: e- a pixel holds before it clips: what a white matte target facing the camera returns
      at the near mode's near limit (0.35 m, the datasheet's), reference_signal / 0.35². Each range mode
      is the device's exposure for its distances, so a diffuse surface inside a mode's range never
      saturates it; what does is brighter than white paper: the gloss lobe of wet fruit and new plastic
      facing the illuminator, and anything in sunlight close to the camera (Kolb et al., "Time-of-Flight
      Cameras in Computer Graphics", Computer Graphics Forum 29(1), 2010: over-reflective material
      saturates, low-reflective material gives low signal).
    saturation_invalid: a pixel whose well overflowed has clipped correlation samples and no
      trustworthy phase; the SDK reports it as no measurement (0xFFFF, which the driver maps to 0).
      False keeps the phase such a pixel measured (a device that does not flag saturation).
    ambient_full_sun: e- of sunlight in the illuminator's band from a white matte surface facing the
      sun in full sun (sun=1), near-mode integration. An assumption: the active return of a white
      target at about 1.1 m, so that full sun makes outdoor ToF visibly noisier, fills wells sooner and
      drops distant dark surfaces, as the paper found in the field. A surface facing elsewhere gets less
      (emulation.sun.daylight: the matte share of fruit facing the camera about 0.6 of it in full sun,
      the sky's 0.18 facing away); on the default overcast day, almost all sky, every facing gets nearly
      all of it. The gloss share mirrors the sky instead, and glints where it mirrors the sun into the
      lens (reflected_daylight).
    demodulation_contrast: fraction of the signal that is modulated (typical CW-ToF pixels: 0.4-0.6).
    read_noise: e- rms of the readout, added to the shot noise (typical CMOS ToF pixels: tens of e-).
    footprint: samples per pixel side over which a pixel's returns are summed as phasors (Keller & Kolb
      2009 supersample each pixel's area): where an edge crosses the footprint the pixel measures a
      phase between foreground and background, weighted by their returns: a flying pixel. 1 takes one
      sample per pixel (its centre); 2 and 3 render the view at 2x / 3x and cost that much more.
    psf_sigma_px: Gaussian spread (pixels) of the lens blur and pixel cross-talk that mix the phasors
      of neighbouring pixels (Keller & Kolb 2009); with footprint 1 it alone makes the flying pixels.
    stray_fraction, stray_sigma_px: light scattered inside the camera (lens, filter, sensor cover): a
      fraction of every pixel's light lands spread over a wide area of the sensor (Mure-Dubois &
      Hügli, "Real-time scattering compensation for time-of-flight camera", ICVS 2007; Kavli et al.,
      "Modelling and compensating measurement errors caused by scattering in time-of-flight cameras",
      Proc. SPIE 7066, 2008: a few per cent over tens of pixels). Next to very bright surfaces (glossy
      plastic, fruit highlights, anything close) the scattered phasor outweighs a dim pixel's own and
      pulls its depth towards the bright surface's: bright things blend with their surroundings, as
      the paper saw on plastics. Both assumptions of that order; 0 turns it off.
    multipath: single-bounce indirect light, the illuminator's light reflected by one surface onto
      another before it reaches the pixel (Bulczak et al., "Quantified, interactive simulation of AMCW
      ToF camera including multipath effects", Sensors 18(1), 2018): leaves and fruit light each other,
      and the longer path pushes depth back. Computed between coarse patches of the view (every
      multipath_cell sensor pixels, whatever the footprint), without occlusion between them.
    subsurface, subsurface_fraction, subsurface_range: fruit flesh sends subsurface_fraction of its
      diffuse return back from under the skin, late: as if from subsurface_range (m, radial) farther,
      half the mean optical path of diffusely reflected light in the flesh (emulation.flesh, the same
      flesh that spreads the D435's dots). The gloss and the rest come from the skin, so a berry's
      depth sinks most where the gloss lobe, facing the illuminator, does not hold it at its skin.
      False: every return from the surface.
    snr_full_confidence: phase SNR (1/σ_φ) at which the confidence reaches 100 %.
    threshold: confidence below which the device drops a pixel (the SDK's Ps2_SetThreshold); 20 % by
      default.
    ir_full_scale: IR amplitude value of a pixel at the full well (12-bit amplitude output).
    """

    reference_signal: float = REFERENCE_SIGNAL
    full_well: float = REFERENCE_SIGNAL / NEAR_LIMIT ** 2
    saturation_invalid: bool = True
    ambient_full_sun: float = 20_000.0
    demodulation_contrast: float = 0.5
    read_noise: float = 50.0
    footprint: int = 1
    psf_sigma_px: float = 0.5
    stray_fraction: float = 0.02
    stray_sigma_px: float = 24.0
    multipath: bool = False
    multipath_cell: int = 16
    subsurface: bool = True
    subsurface_fraction: float = flesh.UNDER_SKIN
    subsurface_range: float = flesh.late_range()
    snr_full_confidence: float = 60.0
    threshold: float = 0.20
    ir_full_scale: float = 4095.0

    def __post_init__(self) -> None:
        if self.footprint not in (1, 2, 3):
            raise ValueError(f"footprint={self.footprint}: samples per pixel side must be 1, 2 or 3")
        if not 0.0 <= self.stray_fraction < 1.0:
            raise ValueError(f"stray_fraction={self.stray_fraction} must lie in [0, 1)")
        if self.multipath_cell < 2:
            raise ValueError(f"multipath_cell={self.multipath_cell} must be at least 2 pixels")
        if not 0.0 <= self.subsurface_fraction <= 1.0 or self.subsurface_range < 0.0:
            raise ValueError(f"subsurface_fraction={self.subsurface_fraction} must lie in [0, 1] and "
                             f"subsurface_range={self.subsurface_range} m must not be negative")


def incidence_cosine(normals: np.ndarray, unit_rays: np.ndarray) -> np.ndarray:
    """cos θ between surface normals (H, W, 3), facing the camera, and the unit pixel rays (H, W, 3);
    0 where there is no normal."""
    n, r = normals, unit_rays
    dot = n[..., 0] * r[..., 0] + n[..., 1] * r[..., 1] + n[..., 2] * r[..., 2]
    return np.clip(-dot, 0.0, 1.0).astype(np.float32, copy=False)


def active_return(nir: np.ndarray, cos_incidence: np.ndarray, gloss: np.ndarray, shininess: np.ndarray,
                  distance: np.ndarray, params: ToFParams, mode: DepthRange) -> np.ndarray:
    """Signal e- of the camera's own modulated light returned to each pixel.

    ∝ NIR reflectance × (diffuse cos θ + gloss lobe) / d². The illuminator sits next to the lens, so the
    half vector of the gloss lobe is the viewing ray: a normalised Blinn-Phong lobe (n + 8)/8 · cos^n θ
    (Akenine-Möller et al., Real-Time Rendering), times the irradiance cos θ. Glossy surfaces facing the
    camera return many times what a matte one does. distance: radial metres (0 = no surface).
    """
    cos = cos_incidence.astype(np.float32)
    n = shininess.astype(np.float32)
    lobe = (n + 8.0) / 8.0 * np.power(cos, n + 1.0)
    brdf = _diffuse(cos, gloss) + gloss * lobe
    return _over_distance(nir, brdf, distance, params, mode)


def diffuse_return(nir: np.ndarray, cos_incidence: np.ndarray, gloss: np.ndarray, distance: np.ndarray,
                   params: ToFParams, mode: DepthRange) -> np.ndarray:
    """The diffuse part (e-) of active_return: NIR reflectance × (1 − gloss) cos θ / d²."""
    return _over_distance(nir, _diffuse(cos_incidence.astype(np.float32), gloss), distance, params, mode)


def _diffuse(cos: np.ndarray, gloss: np.ndarray) -> np.ndarray:
    return (1.0 - gloss) * cos


def _over_distance(nir: np.ndarray, brdf: np.ndarray, distance: np.ndarray, params: ToFParams,
                   mode: DepthRange) -> np.ndarray:
    with np.errstate(divide="ignore", invalid="ignore"):
        signal = params.reference_signal * mode.exposure * nir * brdf / np.square(distance)
    return np.where(distance > 0, signal, 0.0).astype(np.float32)


def reflected_daylight(nir: np.ndarray, normals: np.ndarray, unit_rays: np.ndarray, gloss: np.ndarray,
                       shininess: np.ndarray, to_sun: np.ndarray, sky: float) -> np.ndarray:
    """The daylight each surface sends back along its pixel's ray, as a share of what a white matte
    surface facing the sun sends (the unit of ToFParams.ambient_full_sun), split as active_return
    splits the camera's own light: the diffuse part nir·(1 − gloss)·daylight (emulation.sun.daylight,
    the sky's share `sky` whatever the facing and the sun's by its incidence), and the gloss part
    nir·gloss·(sky + (1 − sky)·(m + 8)/8·max(n·h, 0)^m·max(n·s, 0)): the even sky that the gloss
    mirrors, and the sun's glint, active_return's lobe about the half vector h between the sun s and
    the view. The same sun and sky light the D435 and the colour pass (emulation.stereo).

    nir, gloss, shininess (m) (H, W); normals (H, W, 3) facing the camera and unit_rays (H, W, 3) towards
    the scene, in the camera frame; to_sun (3,) unit, in the same frame; sky in [0, 1]."""
    f32 = lambda a: np.ascontiguousarray(a, np.float32)           # noqa: E731
    out = np.empty(np.shape(nir), np.float32)
    _reflected_daylight(f32(nir), f32(normals), f32(np.broadcast_to(unit_rays, np.shape(normals))), f32(gloss),
                        f32(shininess), f32(to_sun), np.float32(sky), out)
    return out


@numba.njit(parallel=True, cache=True, fastmath=True)
def _reflected_daylight(nir, normals, rays, gloss, shininess, s, sky, out):
    one, zero = np.float32(1), np.float32(0)
    for y in numba.prange(nir.shape[0]):
        for x in range(nir.shape[1]):
            nx, ny, nz = normals[y, x, 0], normals[y, x, 1], normals[y, x, 2]
            cos_sun = max(nx * s[0] + ny * s[1] + nz * s[2], zero)
            g = gloss[y, x]
            value = (one - g) * ((one - sky) * cos_sun + sky) + g * sky      # emulation.sun.daylight
            if g > 0 and cos_sun > 0 and sky < 1:
                hx, hy, hz = s[0] - rays[y, x, 0], s[1] - rays[y, x, 1], s[2] - rays[y, x, 2]
                cos_half = (nx * hx + ny * hy + nz * hz) / max(np.sqrt(hx * hx + hy * hy + hz * hz), np.float32(1e-12))
                if cos_half > 0:
                    m = shininess[y, x]
                    value += g * (one - sky) * (m + np.float32(8)) / np.float32(8) * cos_half ** m * cos_sun
            out[y, x] = nir[y, x] * value


def ambient(daylit: np.ndarray, sun: float, params: ToFParams, mode: DepthRange) -> np.ndarray:
    """Unmodulated sunlight e- collected by each pixel: sun (0 indoor .. 1 full sun) × daylit, the
    daylight its surface sends back (reflected_daylight: 1 for a white matte surface facing the sun).

    An extended source: the radiance a pixel sees does not fall with distance."""
    return (params.ambient_full_sun * mode.exposure * float(sun) * daylit).astype(np.float32)


@dataclass(frozen=True, eq=False)
class Returns:
    """The light reaching each pixel, as phasors. re, im: the returns summed with their phases
    (e-); light: all the returned light, whatever its phase (e-: what fills the well); reference:
    radial distance (m) about which the pixel's phase is unwrapped (its own surface where it has one)."""

    re: np.ndarray
    im: np.ndarray
    light: np.ndarray
    reference: np.ndarray

    def __add__(self, other: "Returns") -> "Returns":
        return Returns(self.re + other.re, self.im + other.im, self.light + other.light, self.reference)

    def _map(self, fn) -> "Returns":
        """The same linear operation on every light image; the reference follows the light."""
        re, im, light = fn(self.re), fn(self.im), fn(self.light)
        own = self.light > 0
        if own.shape != light.shape:           # resampled: take the reference of the light that went in
            with np.errstate(divide="ignore", invalid="ignore"):
                reference = np.nan_to_num(fn(self.light * self.reference) / light).astype(np.float32)
            return Returns(re, im, light, reference)
        reference = self.reference
        spill = ~own & (light > 0)
        if spill.any():                        # light in a pixel that had none: unwrap about its source
            with np.errstate(divide="ignore", invalid="ignore"):
                mean = fn(self.light * self.reference)[spill] / light[spill]
            reference = reference.copy()
            reference[spill] = np.nan_to_num(mean)
        return Returns(re, im, light, reference)


def returns(signal: np.ndarray, distance: np.ndarray, mode: DepthRange) -> Returns:
    """Phasors of single returns: signal (e-) from surfaces at radial `distance` (m)."""
    phase = np.float32(mode.phase_per_metre) * distance
    s = signal.astype(np.float32)
    return Returns(s * np.cos(phase), s * np.sin(phase), s, distance.astype(np.float32))


def subsurface_returns(signal: np.ndarray, diffuse: np.ndarray, distance: np.ndarray, flesh_mask: np.ndarray,
                       params: ToFParams, mode: DepthRange) -> Returns:
    """Phasors of single returns (signal e- from radial `distance` m) where, on `flesh_mask` (H, W) bool,
    params.subsurface_fraction of the `diffuse` part (e-) travelled under the skin and comes back as if
    from params.subsurface_range farther; the pixel still unwraps about its skin."""
    share = np.float32(params.subsurface_fraction)
    late = np.where(flesh_mask, share * diffuse, np.float32(0.0)).astype(np.float32)
    deeper = np.where(distance > 0, distance + np.float32(params.subsurface_range), np.float32(0.0))
    return returns(signal - late, distance, mode) + returns(late, deeper.astype(np.float32), mode)


def footprint_mean(image: np.ndarray, samples: int) -> np.ndarray:
    """The mean (H, W) of each pixel's samples × samples sub-pixel values (H·s, W·s)."""
    if samples == 1:
        return image
    h, w = image.shape[0] // samples, image.shape[1] // samples
    return image[:h * samples, :w * samples].reshape(h, samples, w, samples).mean(axis=(1, 3)).astype(np.float32)


def footprint_sum(r: Returns, samples: int) -> Returns:
    """Each pixel's light: the mean of its samples × samples sub-pixel returns (images (H·s, W·s) →
    (H, W)), summed as phasors: where an edge crosses a pixel, foreground and background mix by how
    much of the footprint each covers and how bright each is (Keller & Kolb 2009)."""
    return r if samples == 1 else r._map(lambda image: footprint_mean(image, samples))


def _psf(params: ToFParams) -> np.ndarray:
    x = np.arange(-1, 2, dtype=np.float64)
    g = np.exp(-x ** 2 / (2.0 * max(params.psf_sigma_px, 1e-6) ** 2))
    k = np.outer(g, g)
    return (k / k.sum()).astype(np.float32)


def lens_blur(r: Returns, params: ToFParams) -> Returns:
    """The lens's blur and the pixels' cross-talk: each pixel collects a little of its neighbours'
    light (a Gaussian of params.psf_sigma_px), phasors and all, so depth edges get flying pixels."""
    kernel = _psf(params)
    return r._map(lambda image: cv2.filter2D(image, -1, kernel, borderType=cv2.BORDER_REPLICATE))


def stray_light(r: Returns, params: ToFParams) -> Returns:
    """Light scattered inside the camera: params.stray_fraction of every pixel's light is spread over
    the sensor by a Gaussian of params.stray_sigma_px (computed at a quarter of the resolution, the
    spread being wide). A dim pixel beside a bright surface measures partly the bright surface's phase."""
    f = np.float32(params.stray_fraction)
    if f == 0:
        return r
    h, w = r.light.shape
    small = (max(w // 4, 1), max(h // 4, 1))
    sigma = params.stray_sigma_px / 4.0

    def scatter(image: np.ndarray) -> np.ndarray:
        low = cv2.GaussianBlur(cv2.resize(image, small, interpolation=cv2.INTER_AREA), (0, 0), sigma,
                               borderType=cv2.BORDER_CONSTANT)
        return (1 - f) * image + f * cv2.resize(low, (w, h), interpolation=cv2.INTER_LINEAR)

    return r._map(scatter)


def single_bounce(points: np.ndarray, normals: np.ndarray, albedo: np.ndarray, distance: np.ndarray,
                  intrinsics_f: tuple[float, float], params: ToFParams, mode: DepthRange) -> Returns:
    """Indirect returns of light that bounced once between two surfaces of the view (Bulczak et al.
    2018), (H, W) like the inputs. points, normals: (H, W, 3) camera frame (m; unit, facing the camera);
    albedo: diffuse NIR reflectance; distance: radial (m, 0 = nothing); intrinsics_f: (fx, fy) px.

    The view is cut into patches of params.multipath_cell sensor pixels (of the render's samples,
    footprint² per pixel); each patch, lit by the illuminator as
    the direct return is (cos θ / d²), reflects diffusely onto every other patch it faces (form factor
    cos θ_j cos θ_i A_j / (π r²), no occlusion between them), which returns the light to the camera as
    a diffuse surface does, with a phase for the whole path d_j + r + d_i. The patch sums are spread back
    over the pixels and weighted by each pixel's own albedo and distance.
    """
    c = params.multipath_cell * params.footprint      # the view is rendered footprint² samples per pixel
    h, w = distance.shape
    hc, wc = h // c, w // c
    fx, fy = intrinsics_f
    hit = (distance > 0).astype(np.float32)

    def block(image: np.ndarray) -> np.ndarray:
        return image[:hc * c, :wc * c].reshape(hc, c, wc, c, *image.shape[2:]).sum(axis=(1, 3))

    count = block(hit)
    seen = count > 0
    with np.errstate(divide="ignore", invalid="ignore"):
        x = block(points * hit[..., None]) / count[..., None]
        rho = block(albedo * hit) / count
    n = block(normals * hit[..., None])
    n /= np.maximum(np.linalg.norm(n, axis=-1, keepdims=True), 1e-9)
    d = np.linalg.norm(x, axis=-1)
    cos = np.clip(-np.einsum("ijk,ijk->ij", n, x) / np.maximum(d, 1e-9), 0.0, 1.0)
    # A pixel's patch of surface: its footprint at its distance, over the cosine (capped at grazing).
    pixel_cos = np.clip(-np.einsum("ijk,ijk->ij", normals, points) / np.maximum(distance, 1e-9), 0.2, 1.0)
    area = block(hit * (distance / fx) * (distance / fy) / pixel_cos)
    emit = np.where(seen, rho * cos / np.maximum(d, 1e-9) ** 2 * area / np.pi, 0.0)   # per patch
    xs, ns, ds, es = (a[seen].astype(np.float32) for a in (x, n, d, emit))
    k = np.float32(mode.phase_per_metre / 2.0)              # phase per metre of a one-way path
    near = np.float32((2.0 * c * np.median(ds) / fx) ** 2 if len(ds) else 0.0)   # within two patches: itself
    # Every pair (receiver i, emitter j) through matrix products: |xi − xj|², nj·(xi − xj), ni·(xj − xi).
    r2 = np.maximum(np.sum(xs * xs, 1)[:, None] + np.sum(xs * xs, 1)[None, :] - 2.0 * xs @ xs.T, 0.0)
    out = xs @ ns.T - np.sum(ns * xs, 1)[None, :]          # emitter normal towards the receiver (×r)
    into = (ns @ xs.T) - np.sum(ns * xs, 1)[:, None]        # receiver normal towards the emitter (×r)
    form = np.where(r2 > near, es[None, :] * np.maximum(out, 0) * np.maximum(into, 0) / np.maximum(r2, 1e-12) ** 2, 0.0)
    phase = k * (ds[None, :] + np.sqrt(r2))
    re = np.zeros((hc, wc), np.float32)
    im = np.zeros((hc, wc), np.float32)
    total = np.zeros((hc, wc), np.float32)
    re[seen] = np.sum(form * np.cos(phase), axis=1)
    im[seen] = np.sum(form * np.sin(phase), axis=1)
    total[seen] = np.sum(form, axis=1)
    size = (wc * c, hc * c)
    up = [cv2.resize(a, size, interpolation=cv2.INTER_LINEAR) for a in (re, im, total)]
    full = [np.zeros((h, w), np.float32) for _ in up]
    for f, u in zip(full, up):
        f[:hc * c, :wc * c] = u
    gain = (params.reference_signal * mode.exposure * albedo * hit).astype(np.float32)
    own = np.float32(k) * distance                          # the last leg, pixel to camera
    cos_own, sin_own = np.cos(own), np.sin(own)
    ire, iim, light = full
    return Returns(gain * (ire * cos_own - iim * sin_own), gain * (ire * sin_own + iim * cos_own), gain * light,
                   distance.astype(np.float32))


def measured(r: Returns, mode: DepthRange) -> tuple[np.ndarray, np.ndarray]:
    """(amplitude e- of the modulated light, radial distance m) each pixel demodulates from its
    phasor: the angle turned back about its reference, so that it lies within half a wrap of it."""
    k = np.float32(mode.phase_per_metre)
    c, s = np.cos(k * r.reference), np.sin(k * r.reference)
    offset = np.arctan2(r.im * c - r.re * s, r.re * c + r.im * s)
    amplitude = np.sqrt(r.re * r.re + r.im * r.im)
    distance = np.where(amplitude > 0, r.reference + offset / k, np.float32(0.0))
    return amplitude.astype(np.float32, copy=False), distance.astype(np.float32, copy=False)


def over_exposure(light: np.ndarray, ambient_e: np.ndarray, params: ToFParams) -> np.ndarray:
    """Total collected light over the full well (> 1: the pixel saturates)."""
    return ((light + ambient_e) / params.full_well).astype(np.float32)


def depth_sigma(amplitude: np.ndarray, light: np.ndarray, ambient_e: np.ndarray, params: ToFParams,
                mode: DepthRange) -> np.ndarray:
    """Depth noise (m, rms, radial) of a four-phase measurement from shot and read noise.

    σ = c/(4πf) · √(L + B + r²) / (√2 · c_d · S) (after Lange & Seitz, "Solid-state time-of-flight
    range camera", IEEE J. Quantum Electron. 37(3), 2001), S the modulated amplitude, L all the returned
    light (equal to S for a single return; more where returns of other phases cancel), B ambient: it
    grows with distance (S ∝ 1/d²) and with sunlight, and falls with signal. inf where there is no
    signal.
    """
    scale = np.float32(1.0 / (np.sqrt(2.0) * params.demodulation_contrast * mode.phase_per_metre))
    with np.errstate(divide="ignore", invalid="ignore"):
        sigma = np.sqrt(light + ambient_e + np.float32(params.read_noise ** 2)) / amplitude * scale
    return np.where(amplitude > 0, sigma, np.float32(np.inf)).astype(np.float32, copy=False)


def shot_noise(amplitude: np.ndarray, light: np.ndarray, ambient_e: np.ndarray, params: ToFParams,
               rng: np.random.Generator) -> np.ndarray:
    """The measured amplitude (e-) with photon shot and read noise, clipped at the well.

    The amplitude estimate of a four-phase pixel has noise √(L + B + r²)/(√2·c_d) in e- of signal."""
    spread = np.sqrt(light + ambient_e + params.read_noise ** 2) / (np.sqrt(2.0) * params.demodulation_contrast)
    noisy = amplitude + spread * rng.standard_normal(amplitude.shape, dtype=np.float32)
    return np.clip(noisy, 0.0, params.full_well).astype(np.float32)


def confidence(amplitude: np.ndarray, light: np.ndarray, ambient_e: np.ndarray, params: ToFParams) -> np.ndarray:
    """Confidence in [0, 1]: the phase SNR √2·c_d·S / √(L + B + r²) over params.snr_full_confidence.
    Weak returns (dark, far, grazing, or drowned in sunlight) have low confidence."""
    snr = np.sqrt(2.0) * params.demodulation_contrast * amplitude / np.sqrt(
        light + ambient_e + params.read_noise ** 2)
    return np.clip(snr / params.snr_full_confidence, 0.0, 1.0).astype(np.float32)


def range_gate(z: np.ndarray, mode: DepthRange) -> np.ndarray:
    """True where depth z (m, along the optical axis) lies inside the mode's range."""
    return (z >= mode.min_m) & (z <= mode.max_m)


def to_depth_units(z: np.ndarray, valid: np.ndarray, depth_scale: float = 0.001) -> np.ndarray:
    """uint16 depth in device units of depth_scale m (z (H, W) m), 0 where not valid."""
    return depth_units(np.where(valid, z, 0.0), depth_scale)


def ir_image(amplitude: np.ndarray, params: ToFParams) -> np.ndarray:
    """The IR amplitude image, uint16, params.ir_full_scale at the full well."""
    return np.rint(amplitude * (params.ir_full_scale / params.full_well)).astype(np.uint16)
