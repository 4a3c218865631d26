"""The emulated farm's clouds against the paper's table of the data sets it captured (its Table 1: points
per cloud, depth range, share of strawberry points, instances per cloud), per sensor, with the
paper's figures beside them.

    bash .ci/env python -m tests.fidelity.datasets [--seed 3] [--start 1.0] [--step 0.4] [--stops 8]

Per sensor, over the stops: the organised cloud's size (the paper's "# points" reads as that: its
real sensors' 640x480 clouds hold 307,200 points and it gives "~300k"), the mean share of it with
depth, the depth range (1st and 99th percentiles and the largest, metres along the optical axis),
the share of the cloud's pixels and of its points with depth that are strawberry (ripe and unripe,
as the paper annotated "the location of strawberry fruits") and ripe, and the ripe berries per cloud
(instances with at least MIN_PIXELS pixels with depth; the paper counts "instances of ripe
strawberries"). The emulated D435 runs at 640x480, the paper's stereo cloud size, on its depth
imager's grid and aligned to its 640x480 colour camera
(realsense-ros's aligned_depth_to_color). Run on demand; not part of the test suite.
"""
from __future__ import annotations

import argparse
from dataclasses import dataclass

import numpy as np

from sensors.frame import RIPE, UNRIPE, RGBDFrame
from sensors.registry import open_camera
from tests.fidelity import farm_frames

MIN_PIXELS = 20
# The paper's Table 1: (points per cloud, depth range, strawberry points %, instances per cloud).
PAPER = {"stereo": ("~300k", "20 cm – 65 m", 4.9, 750 / 57), "ToF": ("~300k", "20–70 cm", 3.0, 1574 / 132),
         "simu": ("~400k", "20–80 cm", 4.5, 1200 / 134)}
SOURCES = {"emulated://paper?reflectance=0": "simu", "emulated://dcam710?color=0": "ToF",
           "emulated://d435?depth=640x480&color=0": "stereo",
           "emulated://d435?depth=640x480&color=640x480&align=color": "stereo"}


@dataclass
class Cloud:
    """One frame's figures: pixels, the share with depth, depths (m) of its points, strawberry and ripe
    shares of the pixels and of the points with depth, ripe berries seen."""

    pixels: int
    with_depth: float
    depths: np.ndarray
    strawberry: float
    strawberry_with_depth: float
    ripe_with_depth: float
    ripe_berries: int


def cloud_figures(frame: RGBDFrame) -> Cloud:
    """The Table-1 figures of one emulated frame (its truth labels stand for the annotation)."""
    z = frame.depth_m()
    valid = z > 0
    labels, instances = frame.truth.labels, frame.truth.instances
    strawberry = np.isin(labels, (RIPE, UNRIPE))
    ripe = labels == RIPE
    seen = np.unique(instances[ripe & valid], return_counts=True)
    return Cloud(pixels=z.size, with_depth=float(valid.mean()), depths=z[valid], strawberry=float(strawberry.mean()),
                 strawberry_with_depth=float(strawberry[valid].mean()), ripe_with_depth=float(ripe[valid].mean()),
                 ripe_berries=int((seen[1][seen[0] > 0] >= MIN_PIXELS).sum()))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seed", type=int, default=3, help="the farm")
    parser.add_argument("--start", type=float, default=1.0, help="first stop along the row, m")
    parser.add_argument("--step", type=float, default=0.4, help="between stops, m")
    parser.add_argument("--stops", type=int, default=8)
    args = parser.parse_args()
    positions = [args.start + args.step * i for i in range(args.stops)]
    print(f"farm seed {args.seed}, {args.stops} stops from {args.start} m every {args.step} m\n")
    print("| sensor (paper's data set) | points per cloud | with depth | depth 1–99 % (largest), m | strawberry % "
          "of the cloud / of its points with depth | ripe % of points with depth | ripe berries per cloud | "
          "paper: points, range, strawberry %, instances per cloud |")
    print("|---|---|---|---|---|---|---|---|")
    for uri, name in SOURCES.items():
        clouds = [cloud_figures(f) for _, f in farm_frames(open_camera(f"{uri}&seed={args.seed}"), args.seed, positions)
                  if f is not None]
        if not clouds:
            print(f"| {uri} ({name}) | no frame | | | | | | |")
            continue
        depths = np.concatenate([c.depths for c in clouds])
        lo, hi = np.percentile(depths, [1, 99])
        points, extent, share, per_cloud = PAPER[name]
        print(f"| {uri} ({name}) | {clouds[0].pixels / 1e3:.0f}k | {np.mean([c.with_depth for c in clouds]):.2f} | "
              f"{lo:.2f}–{hi:.2f} ({depths.max():.1f}) | {100 * np.mean([c.strawberry for c in clouds]):.1f} / "
              f"{100 * np.mean([c.strawberry_with_depth for c in clouds]):.1f} | "
              f"{100 * np.mean([c.ripe_with_depth for c in clouds]):.1f} | "
              f"{np.mean([c.ripe_berries for c in clouds]):.1f} | {points}, {extent}, {share} %, {per_cloud:.1f} |",
              flush=True)


if __name__ == "__main__":
    main()
