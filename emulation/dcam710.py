"""`emulated://dcam710`: an emulated Pico Zense DCAM710 time-of-flight camera on the rendered farm.

Streams as the real device: depth 640x480 uint16 mm (0 = no measurement), IR amplitude 640x480 uint16,
and colour from a separate RGB sensor 30 mm beside the ToF lens at 1920x1080, 1280x720, 640x480 or
640x360.
Each frame renders the ToF view's G-buffer and runs it through the pixel physics of `emulation.tof`:
active return (a berry's diffuse light partly from under its skin, late), light mixed as phasors
(multipath, the pixel's footprint, the lens, stray light inside the camera), sunlight (by each
surface's facing to the one sun and sky of emulation.sun), saturation, shot noise, confidence
threshold, range gating. `frame.extras` holds (H, W) maps on the depth grid: "saturated" (bool, the
pixel's well overflowed: no depth unless `saturated=keep`), "dropout" (bool, the confidence threshold
removed a return) and "confidence" (float32 in [0, 1]).

Options (besides the common seed, at, row, sun, serial, name, drop, timeout_at, disconnect_after):
`range=near|mid|far` (0.35-1.5 / 0.5-2.8 / 0.8-4.4 m, default near), `threshold=` confidence threshold
in percent (default 20, as the SDK), `color=WxH` (1920x1080, 1280x720, 640x480 default, 640x360, or
off; `rgb=` is the same option, as for zense://), `ir=0` to leave out the IR amplitude image; and the
physics' switches (emulation.tof.ToFParams): `footprint=1|2|3` (samples per pixel side summed as
phasors; 2 and 3 render the view at that multiple), `stray=0|1` (light scattered inside the camera,
on by default), `multipath=0|1` (single-bounce indirect light, off by default: it costs about as much
as the rest of the frame), `subsurface=0|1` (fruit sends most of its diffuse light back from under
its skin, late, so its depth sinks: on by default), `saturated=drop|keep` (saturated pixels have no
depth, as the SDK reports them, or keep the phase they measured).
"""
from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import Optional

import numpy as np

from sensors.frame import GroundTruth, RGBDFrame
from sensors.geometry import Extrinsics, Intrinsics
from sensors.uri import DeviceURI, parse_size
from emulation import flesh, tof
from emulation.camera import EmulatedCamera, Faults, take_common_options, unit_rays, world_for
from emulation.renderer import GBuffer
from emulation.sun import SUN, check_sun, diffuse_share, to_sun
from emulation.world import World

DEPTH_SIZE = (640, 480)
# ToF lens: the datasheet gives a 69° x 51° field of view; fx = fy = 460 px at 640x480 gives 69.6° x
# 55.1° as a pinhole (the real lens's barrel distortion, which trims the vertical, is not emulated).
DEPTH_INTRINSICS = Intrinsics(640, 480, 460.0, 460.0, 319.5, 239.5)
# RGB lens: about 70° horizontal at 1920x1080 (fx = 960 / tan 35°); 1280x720 and 640x360 are the same
# view scaled; 640x480 is the 4:3 centre (1440x1080) of it scaled, as the sensor's 4:3 mode crops.
_RGB_FULL = Intrinsics(1920, 1080, 1371.0, 1371.0, 959.5, 539.5)
COLOR_INTRINSICS = {
    (1920, 1080): _RGB_FULL,
    (1280, 720): _RGB_FULL.scaled(1280, 720),
    (640, 480): Intrinsics(1440, 1080, 1371.0, 1371.0, 719.5, 539.5).scaled(640, 480),
    (640, 360): _RGB_FULL.scaled(640, 360),
}
# The RGB sensor sits 30 mm to the right of the ToF lens (looking out of the camera), axes parallel.
DEPTH_TO_COLOR = Extrinsics(translation=np.array([-0.030, 0.0, 0.0]))


@dataclass(frozen=True, eq=False)
class ToFMeasurement:
    """What the ToF pixels make of one G-buffer, all (H, W) on the depth grid.

    depth: uint16 mm, 0 = no measurement. ir: uint16 amplitude. saturated: bool, the pixel's well
    overflowed (no depth, unless the params keep saturated pixels). dropout: bool, a return the
    confidence threshold removed. confidence: float32 in [0, 1]. sigma: float32 depth noise (m, rms,
    radial; inf where no signal).
    """

    depth: np.ndarray
    ir: np.ndarray
    saturated: np.ndarray
    dropout: np.ndarray
    confidence: np.ndarray
    sigma: np.ndarray


class DCAM710Camera(EmulatedCamera):
    """An emulated DCAM710 on `world`.

    depth_range: "near", "mid" or "far". threshold: confidence threshold in [0, 1]. color_size:
    (width, height) of the RGB stream or None for no colour. sun: ambient level, 0 indoor .. 1 full
    sun. ir: stream the IR amplitude image. params: the pixel model. depth_size: render the depth grid at another size (the same lens;
    for quick looks and tests; the device streams 640x480).
    """

    model = "DCAM710"

    def __init__(self, world: World, serial: str = "EMU000000", *, depth_range: str = "near",
                 threshold: Optional[float] = None, color_size: Optional[tuple[int, int]] = (640, 480),
                 sun: float = SUN, ir: bool = True, params: tof.ToFParams = tof.ToFParams(),
                 mount: Optional[Extrinsics] = None, faults: Faults = Faults(), seed: int = 0,
                 name: Optional[str] = None, depth_size: tuple[int, int] = DEPTH_SIZE) -> None:
        super().__init__(world, serial, mount=mount, faults=faults, seed=seed, name=name)
        if depth_range not in tof.RANGES:
            raise ValueError(f"unknown DCAM710 depth range {depth_range!r}; use one of {', '.join(tof.RANGES)}")
        if color_size is not None and tuple(color_size) not in COLOR_INTRINSICS:
            raise ValueError(f"the DCAM710 has no {color_size[0]}x{color_size[1]} colour mode; use one of "
                             + ", ".join(f"{w}x{h}" for w, h in COLOR_INTRINSICS))
        threshold = params.threshold if threshold is None else float(threshold)
        if not 0.0 <= threshold <= 1.0:
            raise ValueError(f"confidence threshold {threshold} must lie in [0, 1]")
        self.range = tof.RANGES[depth_range]
        self.threshold = threshold
        self.sun = check_sun(sun)
        self.ir = bool(ir)
        self.params = params
        self.depth_intrinsics = DEPTH_INTRINSICS.scaled(*depth_size) if tuple(depth_size) != DEPTH_SIZE \
            else DEPTH_INTRINSICS
        self.color_intrinsics = COLOR_INTRINSICS[tuple(color_size)] if color_size is not None else None
        self.depth_to_color = DEPTH_TO_COLOR

    @property
    def render_intrinsics(self) -> Intrinsics:
        """The grid the ToF view is rendered on: the depth grid, params.footprint samples per pixel side."""
        s = self.params.footprint
        k = self.depth_intrinsics
        return k if s == 1 else k.scaled(k.width * s, k.height * s)

    def measure(self, g: GBuffer, rng: np.random.Generator) -> ToFMeasurement:
        """The ToF pixel pipeline over a G-buffer of the ToF view on render_intrinsics (see emulation.tof)."""
        p, mode = self.params, self.range
        # Light mixes in the scene and the optics before the pixels collect it, so multipath, the
        # footprint, the lens and the stray light come before the sunlight, saturation and noise.
        rays, ray_length = unit_rays(g.intrinsics)
        distance = g.depth * ray_length                           # radial: what a ToF pixel measures
        cos = tof.incidence_cosine(g.normals, rays)
        signal = tof.active_return(g.nir, cos, g.gloss, g.shininess, distance, p, mode)
        if p.subsurface:
            diffuse = tof.diffuse_return(g.nir, cos, g.gloss, distance, p, mode)
            light = tof.subsurface_returns(signal, diffuse, distance, np.isin(g.labels, flesh.LABELS), p, mode)
        else:
            light = tof.returns(signal, distance, mode)
        if p.multipath:
            k = g.intrinsics
            light = light + tof.single_bounce(rays * distance[..., None], g.normals, g.nir * (1.0 - g.gloss),
                                              distance, (k.fx, k.fy), p, mode)
        light = tof.stray_light(tof.lens_blur(tof.footprint_sum(light, p.footprint), p), p)
        amplitude, distance = tof.measured(light, mode)
        daylit = tof.reflected_daylight(g.nir, g.normals, rays, g.gloss, g.shininess, to_sun(g.pose),
                                        diffuse_share(self.sun))
        sunlight = tof.ambient(tof.footprint_mean(daylit, p.footprint), self.sun, p, mode)
        ratio = tof.over_exposure(light.light, sunlight, p)
        sigma = tof.depth_sigma(amplitude, light.light, sunlight, p, mode)
        conf = tof.confidence(amplitude, light.light, sunlight, p)
        noisy_amplitude = tof.shot_noise(amplitude, light.light, sunlight, p, rng)

        returned = amplitude > 0
        saturated = returned & (ratio > 1.0)
        lost = saturated if p.saturation_invalid else np.zeros_like(saturated)
        dropout = returned & ~lost & (conf < self.threshold)
        with np.errstate(invalid="ignore"):
            noise = np.where(returned, sigma * rng.standard_normal(amplitude.shape, dtype=np.float32), 0.0)
        _, native_length = unit_rays(self.depth_intrinsics)
        z = (distance + noise) / native_length
        valid = returned & ~lost & ~dropout & tof.range_gate(z, mode)
        return ToFMeasurement(depth=tof.to_depth_units(z, valid), ir=tof.ir_image(noisy_amplitude, p),
                              saturated=saturated, dropout=dropout, confidence=conf, sigma=sigma)

    def _truth_view(self, g: GBuffer, pose: np.ndarray) -> GBuffer:
        """The G-buffer on the depth grid: the render itself, its centre samples (odd footprints), or a
        render of its own (even ones, which have no sample at a pixel's centre)."""
        s = self.params.footprint
        if s == 1:
            return g
        if s % 2 == 0:
            return self.world.render(self.depth_intrinsics, pose, color=False)
        c = s // 2
        picked = {f.name: np.ascontiguousarray(value[c::s, c::s]) for f in dataclasses.fields(g)
                  if isinstance(value := getattr(g, f.name), np.ndarray) and value.shape[:2] == g.depth.shape}
        return dataclasses.replace(g, intrinsics=self.depth_intrinsics, **picked)

    def _render_frame(self, number: int, timestamp: float) -> RGBDFrame:
        pose = self.pose()
        g = self.world.render(self.render_intrinsics, pose, color=False)
        m = self.measure(g, self.noise_rng(number))
        t = self._truth_view(g, pose)
        color = None
        if self.color_intrinsics is not None:
            color_pose = pose @ self.depth_to_color.inverse().matrix
            color = self.world.render(self.color_intrinsics, color_pose, color=True, geometry=False).color
        truth = GroundTruth(depth=np.ascontiguousarray(t.depth), labels=np.ascontiguousarray(t.labels),
                            instances=np.ascontiguousarray(t.instances),
                            normals=np.ascontiguousarray(t.normals))
        extras = {"saturated": m.saturated, "dropout": m.dropout, "confidence": m.confidence}
        return self._frame(number, timestamp, depth=m.depth, depth_scale=0.001,
                           depth_intrinsics=self.depth_intrinsics, color=color,
                           color_intrinsics=self.color_intrinsics if color is not None else None,
                           depth_to_color=self.depth_to_color if color is not None else None,
                           ir=m.ir if self.ir else None, truth=truth, extras=extras)


def color_mode(text: str) -> Optional[tuple[int, int]]:
    if text.strip().lower() in ("off", "none", "0"):
        return None
    w, h, fps = parse_size(text)
    if fps not in (None, 30):
        raise ValueError(f"the DCAM710 streams colour at 30 fps, not {fps}")
    if (w, h) not in COLOR_INTRINSICS:
        raise ValueError("the DCAM710 colour modes are " + ", ".join(f"{a}x{b}" for a, b in COLOR_INTRINSICS)
                         + " (or off)")
    return w, h


def percent(text: str) -> float:
    value = float(text)
    if not 0.0 <= value <= 100.0:
        raise ValueError("a confidence threshold in percent, 0 to 100 (the SDK default is 20)")
    return value / 100.0


def range_mode(text: str) -> str:
    return str(text).strip().lower()


def open_camera(uri: DeviceURI) -> DCAM710Camera:
    """`emulated://dcam710?seed=0&at=3.2&range=near&threshold=20&color=640x480&sun=0.3`."""
    common = take_common_options(uri)
    depth_range = uri.take("range", range_mode, "near", choices=tuple(tof.RANGES))
    threshold = uri.take("threshold", percent, None)
    color_size = uri.take("color", color_mode, (640, 480))
    if "rgb" in uri.options:
        rgb_size = uri.take("rgb", color_mode)
        if "color" in uri.options and rgb_size != color_size:
            raise ValueError(f"{uri.uri}: rgb= and color= name the same stream; give one of them")
        color_size = rgb_size
    defaults = tof.ToFParams()
    params = dataclasses.replace(
        defaults, footprint=uri.take("footprint", int, defaults.footprint, choices=(1, 2, 3)),
        stray_fraction=defaults.stray_fraction if uri.take("stray", bool, True) else 0.0,
        multipath=uri.take("multipath", bool, defaults.multipath),
        subsurface=uri.take("subsurface", bool, defaults.subsurface),
        saturation_invalid=uri.take("saturated", str, "drop" if defaults.saturation_invalid else "keep",
                                    choices=("drop", "keep")) == "drop")
    return DCAM710Camera(world_for(common), common.serial, depth_range=depth_range, threshold=threshold,
                         color_size=color_size, sun=common.sun, ir=uri.take("ir", bool, True), params=params,
                         faults=common.faults, seed=common.seed, name=common.name)
