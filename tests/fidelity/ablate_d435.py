"""Which mechanism of the emulated D435 flattens berries, and by how much: the shape indicators of the
same ripe berries with one mechanism changed at a time, relative to the paper's simulated sensor
without reflectance (emulated://paper?reflectance=0), as `berrysense evaluate-shape` measures them.

    bash .ci/env python -m tests.fidelity.ablate_d435 [--seed 3] [--stops 8] [--step 0.4] [--sun 0.3]
                                                      [--instrument completed|as-seen] [--only WORDS ...]

Prints a Markdown table: berries measured by both, mean roundness and mean smallest normalised radius
over the simulated sensor's on the same berries (×R, ×r₁) with their bootstrap standard errors, their
change from the default D435, and the share of the ripe berries' pixels that the left IR image clips
(255: the imager saturates there and the dots are lost).
Run on demand (minutes); not part of the test suite.
"""
from __future__ import annotations

import argparse
from typing import Callable

import numpy as np
from threadpoolctl import threadpool_limits

from emulation.d4 import D4Params
from emulation.d435 import D435Camera
from emulation.paper import PaperCamera, PaperParams
from emulation.sgbm import SGBMParams
from emulation.stereo import DAYLIGHT_VISIBLE_SHARE, StereoParams
from emulation.world import World, shared_world
from segmentation.shape import BerryShape, berry_instances
from segmentation.shape_eval import COMPLETED, INSTRUMENTS, ShapeSource, SourceShapes, check_instrument, describe_view
from sensors.realsense_filters import FilterSettings
from tests.fidelity import clipped_berry_pixels, clipped_share, farm_frames


def variants(world: World, seed: int, sun: float) -> dict[str, Callable[[], D435Camera]]:
    def d435(**kwargs) -> Callable[[], D435Camera]:
        return lambda: D435Camera(world, f"EMU{seed:06d}", seed=seed, color_size=None, sun=kwargs.pop("sun", sun),
                                  **kwargs)
    flat = lambda points: np.ones(len(points), np.float32)      # noqa: E731
    return {
        "default (D4-style, 9x9, preset penalties, row-causal paths, equiangular sub-pixel fit through the matching "
        "costs, speckle)": d435(),
        "depth 640x480 (realsense-ros 2.2's default, the paper's era), not 848x480": d435(depth_size=(640, 480)),
        "depth 1280x720 (the datasheet's largest), not 848x480": d435(depth_size=(1280, 720)),
        "census and SAD window 5x5": d435(matching=D4Params(census=5)),
        "penalties a tenth of the preset's": d435(matching=D4Params(k1=6, k2=34, k1_edge=10, k2_edge=19)),
        "no accumulation over the support": d435(matching=D4Params(rau=False)),
        "support arms up to 6 px (a 13x13 support), not 8": d435(matching=D4Params(max_arm=6)),
        "support arms up to 17 px (Zhang et al.'s), not 8": d435(matching=D4Params(max_arm=17)),
        "support arms across up to 16 px, along up to 8": d435(matching=D4Params(max_arm_across=16)),
        "support arms across up to 24 px, along up to 8": d435(matching=D4Params(max_arm_across=24)),
        "sub-pixel parabola through the paths' sums (locks to whole pixels; the earlier default)":
            d435(matching=D4Params(subpixel="parabola", subpixel_from="paths")),
        "sub-pixel parabola through the matching costs": d435(matching=D4Params(subpixel="parabola")),
        "sub-pixel equiangular fit through the paths' sums": d435(matching=D4Params(subpixel_from="paths")),
        "scanline paths on the four axes, one coming up from below (the earlier default)":
            d435(matching=D4Params(paths="four-axis")),
        "second-peak test off": d435(matching=D4Params(second_peak=0)),
        "the rsm stage on (a reading: 63 of the 168 others in 13x13 agreeing within 4 px)":
            d435(matching=D4Params(rsm=True)),
        "every validity test off (second peak, median, neighbours, left-right)":
            d435(matching=D4Params(second_peak=0, median=0, neighbour=0, lr_agree=-1)),
        "no subsurface scattering": d435(params=StereoParams(subsurface_fraction=0.0)),
        "light spreading 8 mm under the skin, not 3": d435(params=StereoParams(subsurface_length=0.008)),
        "auto exposure on the image's mean (the D4's rule, set point 1536 of 4095)":
            d435(params=StereoParams(ae_rule="mean")),
        "every uncertain choice towards flat (the mean rule, arms to 17 px, 8 mm under the skin)":
            d435(matching=D4Params(max_arm=17), params=StereoParams(ae_rule="mean", subsurface_length=0.008)),
        "no laser speckle (incoherent dots)": d435(params=StereoParams(speckle=False)),
        "glossy surfaces mirror the daylit surroundings, not an even sky": d435(params=StereoParams(surroundings=True)),
        "the dots' blur spot twice as wide (4.4 mrad, not 2.2)": d435(params=StereoParams(spot_sigma_rad=0.0044)),
        "daylight seen in the visible band too (no infrared-cut filter; 0.67 of its signal)":
            d435(params=StereoParams(visible_share=DAYLIGHT_VISIBLE_SHARE)),
        "no natural texture": d435(texture=flat),
        "projector off (natural texture and daylight alone)": d435(emitter=False),
        "indoors (sun 0)": d435(sun=0.0),
        "full sun (sun 1: 18 % of its light from the sky)": d435(sun=1.0),
        "the default sun lit as a sunny day's (30 % from the sky)": d435(params=StereoParams(sky_fraction=0.3)),
        "OpenCV SGBM with sub-pixel refit": d435(matching=SGBMParams()),
        "SDK spatial filter on (as realsense-viewer)": d435(filters=FilterSettings(spatial=True)),
        "SDK spatial filter and hole filling (farthest)": d435(filters=FilterSettings(spatial=True, hole_filling=1)),
    }


def frame_shapes(frame, truth: bool = False, instrument: str = COMPLETED) -> dict[int, BerryShape]:
    """{instance: shape} of the ripe berries of one frame, as `berrysense evaluate-shape --instrument`
    describes them (truth: of its noise-free truth depth)."""
    check_instrument(instrument)                      # a bad name is an error, not a degenerate berry
    out = {}
    with threadpool_limits(1):
        for instance, berry in berry_instances(frame, truth_depth=truth).items():
            try:
                shape = describe_view(berry, instrument)
            except ValueError:
                continue                              # degenerate after clean-up
            out[instance] = shape
    return out


def measure(camera, positions: list[float], seed: int, truth: bool = False,
            instrument: str = COMPLETED) -> tuple[dict, np.ndarray]:
    """{(stop, instance): shape} of the ripe berries seen, the camera moved to each position by the
    emulated platform of farm `seed`, measured as `instrument` says (segmentation.shape_eval.INSTRUMENTS);
    and the (clipped, all) counts of their pixels in the left IR images (clipped_berry_pixels)."""
    out, clipped = {}, np.zeros(2, int)
    for stop, (_, frame) in enumerate(farm_frames(camera, seed, positions)):
        if frame is not None:                     # None: the camera gave no frame at this stop
            out.update({(stop, k): v for k, v in frame_shapes(frame, truth, instrument).items()})
            clipped += clipped_berry_pixels(frame)
    return out, clipped


def ratios(shapes: dict, reference: dict) -> tuple[int, float, float]:
    """(berries both measured, their mean roundness and mean smallest radius over the reference's), as
    SourceShapes.relative_to gives them; NaN ratios when they share none."""
    mine, theirs = (SourceShapes(ShapeSource(name, name), list(d.values()), list(d))
                    for name, d in (("variant", shapes), ("reference", reference)))
    r, r1, n = mine.relative_to(theirs)
    return n, r, r1


def standard_errors(shapes: dict, reference: dict, draws: int = 2000) -> tuple[float, float]:
    """Bootstrap standard errors of the two ratios of `ratios` over the berries both measured (drawn
    again with replacement, `draws` times): how far the ratio could move with other berries of the same
    kind; NaN with fewer than two."""
    common = [k for k in shapes if k in reference]
    if len(common) < 2:
        return float("nan"), float("nan")
    draw = np.random.default_rng(0).integers(0, len(common), (draws, len(common)))
    out = []
    for value in (lambda s: s.roundness, lambda s: s.radii[0]):
        a = np.array([value(shapes[k]) for k in common])
        b = np.array([value(reference[k]) for k in common])
        out.append(float(np.std(a[draw].mean(1) / b[draw].mean(1))))
    return out[0], out[1]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seed", type=int, default=3)
    parser.add_argument("--stops", type=int, default=8)
    parser.add_argument("--start", type=float, default=1.0)
    parser.add_argument("--step", type=float, default=0.4)
    parser.add_argument("--sun", type=float, default=0.3)
    parser.add_argument("--instrument", choices=INSTRUMENTS, default=COMPLETED,
                        help="how single views are measured (berrysense evaluate-shape --instrument)")
    parser.add_argument("--only", nargs="+", default=[], metavar="WORDS",
                        help="run the default and the variants whose names contain any of these words")
    args = parser.parse_args()
    world = shared_world(args.seed)
    positions = [args.start + i * args.step for i in range(args.stops)]
    reference, _ = measure(PaperCamera(world, PaperParams(reflectance=False), seed=args.seed), positions,
                           args.seed, instrument=args.instrument)
    print(f"farm seed {args.seed}, {args.stops} stops from {args.start} m every {args.step} m, sun {args.sun}; "
          f"reference emulated://paper?reflectance=0 ({len(reference)} berries); instrument {args.instrument}\n")
    print("| D435 variant | berries | ×R | ×r₁ | Δ×R | Δ×r₁ | berry pixels clipped |")
    print("|---|---|---|---|---|---|---|")
    base = None
    chosen = {name: make for name, make in variants(world, args.seed, args.sun).items()
              if name.startswith("default") or not args.only or any(word in name for word in args.only)}
    for name, make in chosen.items():
        shapes, clipped = measure(make(), positions, args.seed, instrument=args.instrument)
        n, r, r1 = ratios(shapes, reference)
        se, se1 = standard_errors(shapes, reference)
        base = base or (r, r1)
        print(f"| {name} | {n} | ×{r:.2f} ± {se:.2f} | ×{r1:.2f} ± {se1:.2f} | {r - base[0]:+.2f} | "
              f"{r1 - base[1]:+.2f} | {clipped_share(clipped):.3f} |", flush=True)
    print("\n±: bootstrap standard error over the berries measured (tests.fidelity.ablate_d435.standard_errors)")


if __name__ == "__main__":
    main()
