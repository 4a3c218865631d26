"""emulated://d435 — an Intel RealSense D435 emulated from the rendered farm by active stereo.

Each capture renders the view of the left IR imager (the depth origin), the right IR imager 50 mm to
its right (+x) and the projector between them, forms both 8-bit IR images lit by the dot pattern and
the sun, with the surfaces' natural 850 nm texture, each imager's own laser speckle on the dots and
the dots spread under the berries' skin (emulation.stereo), and matches them as the D435's ASIC does
(emulation.d4): every hole, flattened berry and left invalid band in the depth comes out of the
matching. librealsense's own post-processing filters then run on the depth when asked for, off by
default as realsense-ros streams it.

URI options (besides the common seed, at, row, sun, serial, name, drop, timeout_at, disconnect_after):
  depth=WxH[@FPS]  848x480 (default), 1280x720, 640x480, 640x360, 480x270, 424x240; FPS 6/15/30/60/90
  color=WxH|off    1280x720 (default), 1920x1080, 640x480, 640x360, 424x240, or off for no colour
  emitter=1|0      the IR projector on (default) or off
  speckle=1|0      the projector laser's speckle in each imager (default) or incoherent dots
  ae=percentile|mean
                   auto exposure on the 98th percentile (default) or, as the D4 does, on the mean
  surroundings=1|0 glossy surfaces mirror the daylit surroundings, each imager from its own view,
                   or (0, the default) an even sky (emulation.surroundings)
  visible=SHARE    share of a white surface's daylight signal the imagers take in the visible band,
                   0 <= SHARE < 1 (default 0: the 850 nm band alone; DAYLIGHT_VISIBLE_SHARE in
                   emulation.stereo, 0.67, is an estimate)
  preset=NAME      default, high_accuracy, high_density, medium_density (librealsense's visual presets)
  matcher=d4|sgbm  the D4-style matcher (default) or OpenCV SGBM with a sub-pixel refit, to compare
  decimation=N, spatial=1, temporal=1, hole_filling=0|1|2
                   librealsense post-processing, as d435:// takes it
  align=color|off  depth aligned to the colour camera by librealsense's rs.align, as realsense-ros's
                   aligned_depth_to_color (sensors.realsense_align): truth from the colour camera's view,
                   no IR images
"""
from __future__ import annotations

import hashlib
import time
from typing import Optional

import numpy as np

import cv2

from sensors.frame import GroundTruth, RGBDFrame
from sensors.geometry import Extrinsics, Intrinsics
from sensors.realsense_align import ColorAlignment, take_align_option
from sensors.realsense_filters import DepthPostProcessing, FilterSettings, take_filter_options
from sensors.uri import DeviceURI, parse_size
from emulation.camera import EmulatedCamera, Faults, take_common_options, world_for
from emulation.d4 import PRESETS, D4Matcher, D4Params
from emulation.projector import dot_pattern
from emulation.renderer import GBuffer
from emulation.sgbm import SGBMMatcher, SGBMParams
from emulation.stereo import (AE_RULES, PIXEL_PITCH, StereoParams, Texture, auto_exposure, daylight_radiance,
                              depth_from_disparity, even_sky_radiance, expose, laser_speckle, projector_irradiance,
                              speckle_contrast, subsurface_scatter, surface_radiance, visible_reflectance)
from emulation.sun import SUN, check_sun, to_sun
from emulation.surroundings import mirror_maps, render_surroundings
from emulation.texture import TextureTable
from emulation.world import World

# Depth modes: focal length in px. 848x480 and 1280x720 as measured on one unit (DESIGN.md); the
# others are the D435's scaled modes (librealsense intrinsics of the same unit family).
DEPTH_FX = {(1280, 720): 645.0, (848, 480): 427.0, (640, 480): 383.0, (640, 360): 322.5,
            (480, 270): 242.0, (424, 240): 213.5}
# Colour (OV2740, 69° x 42° field of view, datasheet): 640x480 is a 4:3 crop of 1280x720 scaled by 2/3.
COLOR_FX = {(1920, 1080): 1385.0, (1280, 720): 923.3, (640, 480): 615.5, (640, 360): 461.7,
            (424, 240): 307.8}
FRAME_RATES = (6, 15, 30, 60, 90)
MATCHERS = ("d4", "sgbm")
COLOR_OFFSET = -0.015     # m along x: the colour sensor beside the left imager (librealsense extrinsics)
DEPTH_SCALE = 0.001       # m per z16 unit, the D435 default


def offset_pose(pose: np.ndarray, x: float) -> np.ndarray:
    """The pose of a sensor `x` metres along the optical x axis of the sensor at `pose`."""
    shift = np.eye(4)
    shift[0, 3] = x
    return np.asarray(pose, np.float64) @ shift


class D435Camera(EmulatedCamera):
    """An emulated D435. depth_size, color_size: (width, height) from DEPTH_FX / COLOR_FX (color_size None
    for no colour stream); sun in [0, 1]; emitter: projector on; texture: an optional NIR reflectance
    factor over the world's surfaces (see emulation.stereo.Texture), e.g. a printed speckle target,
    used instead of the materials' own natural texture; matching: D4Params for the D4-style matcher
    (e.g. a preset from emulation.d4.PRESETS) or SGBMParams for OpenCV's; filters: librealsense
    post-processing of the depth; align: the depth aligned to the colour camera after the filters
    (sensors.realsense_align), its truth rendered from the colour camera's view, and no IR images
    (they stay on the depth imager's grid).

    After each capture `timings` holds the seconds spent rendering, forming the IR images, matching
    and post-processing ("filters", the alignment included).
    """

    model = "D435"

    def __init__(self, world: World, serial: str, mount: Optional[Extrinsics] = None, faults: Faults = Faults(),
                 seed: int = 0, name: Optional[str] = None, depth_size: tuple[int, int] = (848, 480),
                 color_size: Optional[tuple[int, int]] = (1280, 720), fps: float = 30.0, sun: float = SUN,
                 emitter: bool = True, params: StereoParams = StereoParams(),
                 texture: Optional[Texture] = None, matching: D4Params | SGBMParams = D4Params(),
                 filters: FilterSettings = FilterSettings(), align: bool = False) -> None:
        super().__init__(world, serial, mount=mount, faults=faults, seed=seed, name=name)
        if align and color_size is None:
            raise ValueError("D435 depth aligned to colour needs the colour stream: give a colour mode")
        if tuple(depth_size) not in DEPTH_FX:
            raise ValueError(f"D435 depth {depth_size[0]}x{depth_size[1]} is not a D435 mode; use one of "
                             + ", ".join(f"{w}x{h}" for w, h in DEPTH_FX))
        if color_size is not None and tuple(color_size) not in COLOR_FX:
            raise ValueError(f"D435 color {color_size[0]}x{color_size[1]} is not a D435 mode; use one of "
                             + ", ".join(f"{w}x{h}" for w, h in COLOR_FX) + " or off")
        self.fps = float(fps)
        self.sun = check_sun(sun)
        self.emitter = bool(emitter)
        self.params = params
        self.texture = texture
        w, h = depth_size
        f = DEPTH_FX[(w, h)]
        self.depth_intrinsics = Intrinsics(w, h, f, f, (w - 1) / 2.0, (h - 1) / 2.0)
        self.color_intrinsics = None
        if color_size is not None:
            cw, ch = color_size
            cf = COLOR_FX[(cw, ch)]
            self.color_intrinsics = Intrinsics(cw, ch, cf, cf, (cw - 1) / 2.0, (ch - 1) / 2.0)
        self.depth_to_color = Extrinsics(np.eye(3), np.array([-COLOR_OFFSET, 0.0, 0.0]))
        # A pixel integrates light over its area: the spot is widened by half a pixel's angle, so that
        # dots do not alias away between pixel centres at the low resolutions.
        spot = float(np.hypot(params.spot_sigma_rad, 0.5 / f))
        self.pattern = dot_pattern(serial, params.dots, params.projector_hfov_deg, params.projector_vfov_deg,
                                   spot, intensity_spread=params.dot_intensity_spread)
        # The projector's shadow map: the depth grid's size (one GL framebuffer size for all passes),
        # stretched over the projector's field of view.
        half_h, half_v = np.radians(params.projector_hfov_deg) / 2, np.radians(params.projector_vfov_deg) / 2
        self.shadow_intrinsics = Intrinsics(w, h, (w / 2) / np.tan(half_h), (h / 2) / np.tan(half_v),
                                            (w - 1) / 2.0, (h - 1) / 2.0)
        self.matcher = D4Matcher(matching) if isinstance(matching, D4Params) else SGBMMatcher(matching)
        # The laser's speckle as this mode's pixel integrates it: the native pixel (1280x720's) scaled
        # by the modes' focal lengths (640x480 is a crop, the others span the whole field).
        self.speckle_contrast = speckle_contrast(PIXEL_PITCH * DEPTH_FX[(1280, 720)] / f)
        self.filters = filters
        self.align = bool(align)
        self._post: Optional[DepthPostProcessing] = None
        self._aligner: Optional[tuple[Intrinsics, ColorAlignment]] = None
        self.timings: dict[str, float] = {}
        self._rays = self.depth_intrinsics.rays()

    def with_params(self, params: StereoParams) -> "D435Camera":
        """A new camera like this one (world, serial, mount, faults, seed, name, modes, sun, emitter,
        texture, matcher, filters) with other optics, light and sensor parameters."""
        k, c = self.depth_intrinsics, self.color_intrinsics
        return D435Camera(self.world, self.info.serial, mount=self._mount, faults=self.faults, seed=self._seed,
                          name=self.name, depth_size=(k.width, k.height),
                          color_size=None if c is None else (c.width, c.height), fps=self.fps, sun=self.sun,
                          emitter=self.emitter, params=params, texture=self.texture,
                          matching=self.matcher.params, filters=self.filters, align=self.align)

    @property
    def mount(self) -> Optional[Extrinsics]:
        """The depth optical frame in base_link: the colour camera's where the depth is aligned to it.
        The imagers stay where they are mounted (pose())."""
        return self.depth_to_color.inverse().compose(self._mount) if self.align else self._mount

    @property
    def min_z(self) -> float:
        """Closest depth (m) the 126-pixel disparity window can measure at this resolution: fx·B/126."""
        return self.depth_intrinsics.fx * self.params.baseline / self.matcher.params.max_disparity

    def _mirror(self, pose: np.ndarray, *views: GBuffer) -> Optional[tuple[np.ndarray, np.ndarray]]:
        """The surroundings the views' glossy surfaces mirror (emulation.surroundings), rendered around
        the camera at `pose`: (maps, shininess) for surface_radiance; None with params.surroundings
        off (an even sky), or without daylight or anything glossy in view."""
        p = self.params
        if not p.surroundings or self.sun <= 0:
            return None
        shininess = np.unique(np.concatenate([v.shininess[v.gloss > 0] for v in views]))
        if shininess.size == 0:
            return None
        around = render_surroundings(
            lambda k, face: self.world.render(k, face, color=False), pose,
            lambda g, face: daylight_radiance(g.normals, self._daylight_reflectance(g), g.gloss, to_sun(face),
                                              self.sun, p),
            even_sky_radiance(self.sun, p))
        return mirror_maps(around, shininess), shininess

    def _visible(self, gbuffer: GBuffer) -> np.ndarray:
        """(H, W) visible reflectance of the surfaces seen (emulation.stereo.visible_reflectance)."""
        table = np.zeros(len(gbuffer.materials), np.float32)     # row 0: nothing hit
        for i, m in enumerate(gbuffer.materials[1:], 1):
            table[i] = visible_reflectance(m.linear_albedo())
        return table[gbuffer.material]

    def _daylight_reflectance(self, gbuffer: GBuffer) -> np.ndarray:
        """(H, W) reflectance of daylight: nir, blended with the visible one by params.visible_share."""
        share = self.params.visible_share
        if share <= 0:
            return gbuffer.nir
        return ((1 - share) * gbuffer.nir + share * self._visible(gbuffer)).astype(np.float32)

    def _radiance(self, gbuffer, pose: np.ndarray, projector_x: float, shadow: Optional[np.ndarray],
                  mirror: Optional[tuple[np.ndarray, np.ndarray]] = None) -> np.ndarray:
        """Radiance seen by one imager from its G-buffer; projector_x: projector position along x (m);
        mirror: the surroundings its glossy surfaces mirror (see _mirror)."""
        p = self.params
        points = self._rays * gbuffer.depth[..., None]
        projector = np.array([projector_x, 0.0, 0.0], np.float32)
        if shadow is not None:
            sharp, smeared = projector_irradiance(points, gbuffer.normals, projector, self.pattern, shadow,
                                                  self.shadow_intrinsics, p)
            # Speckle on the dots' diffuse return, not on the glossy highlights' smeared light. Before the
            # spread under the skin: the light that travels there comes back without it (laser_speckle).
            if p.speckle:
                sharp = sharp * laser_speckle(sharp.shape, self.speckle_contrast, self.speckle_rng(pose))
            flesh = np.isin(gbuffer.labels, p.translucent_labels) & (gbuffer.depth > 0)
            if flesh.any():   # the spread in pixels at the fruit's distance
                sigma_px = p.subsurface_length * self.depth_intrinsics.fx / float(np.median(gbuffer.depth[flesh]))
                sharp = subsurface_scatter(sharp, flesh, sigma_px, p.subsurface_fraction)
        else:
            sharp = smeared = np.zeros(gbuffer.depth.shape, np.float32)
        visible = self._visible(gbuffer) if p.visible_share > 0 else None
        return surface_radiance(points, gbuffer.normals, gbuffer.nir, gbuffer.gloss, gbuffer.shininess,
                                sharp, smeared, projector, to_sun(pose), self.sun, p,
                                self._texture(gbuffer, points, pose), visible, mirror)

    def speckle_rng(self, pose: np.ndarray) -> np.random.Generator:
        """The speckle generator of an imager at `pose` (4x4 camera-to-world): a camera that stays where
        it is sees the same speckle in every frame, as a real one does, so averaging frames does not
        remove it; a move of about 0.1 mm or more gives another."""
        key = hashlib.blake2b((np.round(np.asarray(pose, np.float64), 4) + 0.0).tobytes(), digest_size=8).digest()
        return np.random.default_rng([self._seed, int.from_bytes(key, "little"), 2])

    def _texture(self, gbuffer: GBuffer, points: np.ndarray, pose: np.ndarray) -> np.ndarray:
        """NIR reflectance factor (H, W) of the surfaces seen, fixed on them in world coordinates: the
        camera's `texture` if given, else each material's natural texture."""
        if self.texture is None:
            table = TextureTable(m.texture for m in gbuffer.materials[1:])
            return table.image(gbuffer.material, gbuffer.depth, self._rays, pose, self.depth_intrinsics.fx)
        hit = gbuffer.hit
        world = points[hit] @ pose[:3, :3].T.astype(np.float32) + pose[:3, 3].astype(np.float32)
        factor = np.ones(gbuffer.depth.shape, np.float32)
        factor[hit] = np.clip(self.texture(world), 0.0, 1.0)
        return factor

    def _render_frame(self, number: int, timestamp: float) -> RGBDFrame:
        p, k = self.params, self.depth_intrinsics
        t0 = time.perf_counter()
        left_pose = self.pose()
        right_pose = offset_pose(left_pose, p.baseline)
        left = self.world.render(k, left_pose, color=False)
        right = self.world.render(k, right_pose, color=False)
        shadow = None
        if self.emitter:
            shadow = self.world.render(self.shadow_intrinsics, offset_pose(left_pose, p.projector_offset),
                                       color=False, geometry=False).depth
        color = color_view = None
        if self.color_intrinsics is not None:
            # Aligned frames take their truth from the colour camera's view: render its geometry too.
            color_view = self.world.render(self.color_intrinsics, offset_pose(left_pose, COLOR_OFFSET),
                                           color=True, geometry=self.align)
            color = color_view.color
        mirror = self._mirror(left_pose, left, right)     # one map for both: they share an orientation
        t1 = time.perf_counter()
        radiance_left = self._radiance(left, left_pose, p.projector_offset, shadow, mirror)
        radiance_right = self._radiance(right, right_pose, p.projector_offset - p.baseline, shadow, mirror)
        # Both imagers share one exposure, set by the left image (the D435 synchronises them).
        gain = auto_exposure(radiance_left, p)
        rng = self.noise_rng(number)
        ir_left, ir_right = expose(radiance_left, gain, p, rng), expose(radiance_right, gain, p, rng)
        t2 = time.perf_counter()
        disparity = self.matcher(ir_left, ir_right)
        depth = depth_from_disparity(disparity, k.fx, p, DEPTH_SCALE)
        t3 = time.perf_counter()
        truth = GroundTruth(depth=left.depth, labels=left.labels, instances=left.instances, normals=left.normals)
        extras = {"disparity": disparity}
        if self.filters.any:
            depth, k = self._post_process(depth, number, timestamp)
            truth, extras, ir_left, ir_right = (_resampled(x, k) for x in (truth, extras, ir_left, ir_right))
            # Disparity in pixels of the decimated grid, so that fx·B/d holds with its intrinsics.
            extras["disparity"] = extras["disparity"] * np.float32(k.fx / self.depth_intrinsics.fx)
        to_color = self.depth_to_color
        if self.align:
            depth, k, to_color = self._aligned(depth, k, color), self.color_intrinsics, Extrinsics()
            truth = GroundTruth(depth=color_view.depth, labels=color_view.labels, instances=color_view.instances,
                                normals=color_view.normals)
            ir_left = ir_right = None
            extras = {}
        self.timings = {"render": t1 - t0, "ir": t2 - t1, "match": t3 - t2, "filters": time.perf_counter() - t3}
        return self._frame(number, timestamp, depth=depth, depth_scale=DEPTH_SCALE, depth_intrinsics=k,
                           color=color, color_intrinsics=self.color_intrinsics if color is not None else None,
                           depth_to_color=to_color if color is not None else None,
                           ir=ir_left, ir_right=ir_right, truth=truth, extras=extras)

    def _aligned(self, depth: np.ndarray, k: Intrinsics, color: np.ndarray) -> np.ndarray:
        """The depth on grid `k` (the filters' output) aligned to the colour grid by librealsense."""
        if self._aligner is None or self._aligner[0] != k:
            if self._aligner is not None:
                self._aligner[1].close()
            self._aligner = (k, ColorAlignment(k, self.color_intrinsics, self.depth_to_color, DEPTH_SCALE))
        return self._aligner[1](depth, color)

    def _post_process(self, depth: np.ndarray, number: int, timestamp: float) -> tuple[np.ndarray, Intrinsics]:
        if self._post is None:
            self._post = DepthPostProcessing(self.filters, self.depth_intrinsics, DEPTH_SCALE, self.params.baseline)
        return self._post(depth, number, timestamp)

    def _stop(self) -> None:
        if self._post is not None:
            self._post.close()
            self._post = None
        if self._aligner is not None:
            self._aligner[1].close()
            self._aligner = None


def _resampled(value, k: Intrinsics):
    """An image, GroundTruth or dict of images brought to the (decimated) depth grid `k` by nearest
    neighbour, as the IR the device decimates with its depth."""
    if value is None:
        return None
    if isinstance(value, GroundTruth):
        return GroundTruth(*(_resampled(getattr(value, f), k) for f in ("depth", "labels", "instances", "normals")))
    if isinstance(value, dict):
        return {name: _resampled(image, k) for name, image in value.items()}
    if value.shape[:2] == (k.height, k.width):
        return value
    return np.ascontiguousarray(cv2.resize(value, (k.width, k.height), interpolation=cv2.INTER_NEAREST))


def open_camera(uri: DeviceURI) -> D435Camera:
    """An emulated D435 from `emulated://d435?depth=848x480&color=1280x720&emitter=1&sun=0.3&seed=0`
    (the module docstring lists every option)."""
    options = take_common_options(uri)
    w, h, fps = uri.take("depth", parse_size, (848, 480, None))
    if (w, h) not in DEPTH_FX:
        raise ValueError(f"{uri.uri}: depth={w}x{h} is not a D435 depth mode; use one of "
                         + ", ".join(f"{a}x{b}" for a, b in DEPTH_FX))
    if fps is not None and fps not in FRAME_RATES:
        raise ValueError(f"{uri.uri}: depth frame rate {fps} is not a D435 rate; use one of "
                         + ", ".join(map(str, FRAME_RATES)))
    color_text = uri.take("color", str, "1280x720")
    color_size = None
    if color_text.strip().lower() not in ("off", "none", "0"):
        try:
            cw, ch, _ = parse_size(color_text)
        except ValueError as e:
            raise ValueError(f"{uri.uri}: option color={color_text!r}: {e}, or off") from None
        if (cw, ch) not in COLOR_FX:
            raise ValueError(f"{uri.uri}: color={cw}x{ch} is not a D435 colour mode; use one of "
                             + ", ".join(f"{a}x{b}" for a, b in COLOR_FX) + " or off")
        color_size = (cw, ch)
    emitter = uri.take("emitter", bool, True)
    speckle = uri.take("speckle", bool, True)
    surroundings = uri.take("surroundings", bool, False)
    ae_rule = uri.take("ae", str, "percentile", choices=AE_RULES)
    visible_share = uri.take("visible", float, 0.0, low=0.0)
    if visible_share >= 1.0:
        raise ValueError(f"{uri.uri}: option visible={uri.options['visible']!r} must be below 1: daylight always "
                         "has a near-infrared part")
    preset = uri.take("preset", str, "default", choices=tuple(PRESETS))
    matcher = uri.take("matcher", str, "d4", choices=MATCHERS)
    if matcher == "sgbm" and "preset" in uri.options:
        raise ValueError(f"{uri.uri}: preset= sets the D4-style matcher; leave it out with matcher=sgbm")
    matching = PRESETS[preset] if matcher == "d4" else SGBMParams()
    params = StereoParams(speckle=speckle, ae_rule=ae_rule, visible_share=visible_share, surroundings=surroundings)
    return D435Camera(world_for(options), serial=options.serial, faults=options.faults, seed=options.seed,
                      name=options.name, depth_size=(w, h), color_size=color_size, fps=fps or 30.0,
                      sun=options.sun, emitter=emitter, params=params, matching=matching,
                      filters=take_filter_options(uri), align=take_align_option(uri, color_size is not None))
