"""How far each sensor flattens the farm's berries along its line of sight, and how much of that the
smallest radius shows. A depth sensor's errors lie along its rays: ΔP pushes a berry's face back along
them, a stereo plate replaces its relief there. They shorten the enclosing ellipsoid's radius along the
view; the paper's smallest radius shows that only where it is the one along the view, on berries that
face the camera with their flattest side.

    bash .ci/env python -m tests.fidelity.along_view [--seed 3] [--start 1.0] [--step 0.2] [--stops 30]
        [--reference URI] [--camera URI ...]

The berries are found as by `berrysense evaluate-shape` (the same stops, clean-up and completed single
views), compared on the same berries with a reference, emulated://paper?reflectance=0 by default. Prints a
Markdown table per source: berries measured by both, ×r₁ (the mean smallest normalised radius over the
reference's, as evaluate-shape gives it), ×radius along the view (the ellipsoid's radius along the ray
to the berry's centroid, normalised as the radii are), and ×r₁ of the berries whose reference smallest
axis lies 0–30°, 30–60° and 60–90° from the view. Run on demand; not part of the test suite.
"""
from __future__ import annotations

import argparse
from dataclasses import dataclass

import numpy as np
from threadpoolctl import threadpool_limits

from segmentation.shape import Ellipsoid, berry_ellipsoid, berry_instances, radius_along_view
from segmentation.shape_eval import ShapeSource, parse_source, source_stops, stop_positions
from sensors.registry import open_camera

REFERENCE = "emulated://paper?reflectance=0"
CAMERAS = ("emulated://paper?reflectance=1", "emulated://dcam710", "emulated://d435")
ANGLES = ((0, 30), (30, 60), (60, 90))      # degrees between the reference's smallest axis and the view
Berries = dict[tuple[int, int], "ViewedBerry"]   # by (stop, instance)


@dataclass(frozen=True)
class ViewedBerry:
    """One berry's completed ellipsoid as a sensor saw it: r1, the smallest radius, and along, the
    radius along the view, both over the radii's Euclidean norm; angle: degrees between the smallest
    axis and the view."""

    r1: float
    along: float
    angle: float


def viewed(e: Ellipsoid, points: np.ndarray) -> ViewedBerry:
    """The ViewedBerry of ellipsoid e fitted to a berry's points (N, 3, camera frame, metres)."""
    view = np.mean(points, axis=0)
    view /= np.linalg.norm(view)
    smallest = e.rotation[:, np.argmin(e.radii)]
    angle = np.degrees(np.arccos(min(abs(float(smallest @ view)), 1.0)))
    return ViewedBerry(r1=float(e.radii.min() / np.linalg.norm(e.radii)), along=radius_along_view(e, points),
                       angle=float(angle))


def measure(source: ShapeSource, positions: list[float]) -> Berries:
    """{(stop, instance): ViewedBerry} of the ripe berries a source gives at each position."""
    out = {}
    with threadpool_limits(1):                                # BLAS threads only contend on small fits
        for stop, frame in source_stops(source, positions):
            for instance, berry in berry_instances(frame, truth_depth=source.truth).items():
                try:
                    e = berry_ellipsoid(berry.points, half=True, silhouette=berry.silhouette)
                except ValueError:
                    continue                                  # degenerate after clean-up
                out[(stop, instance)] = viewed(e, berry.points)
    return out


def checked_sources(uris: list[str], seed: int) -> list[ShapeSource]:
    """The sources, each parsed and its camera opened once, so that a bad URI stops the run before the
    first stop is measured."""
    out = []
    for uri in uris:
        try:
            source = parse_source(uri, seed)
            open_camera(source.uri).close()
        except ValueError as e:
            raise SystemExit(f"{uri}: {e}") from None
        out.append(source)
    return out


def row(name: str, mine: Berries, reference: Berries) -> str:
    """The table row of one source over the reference, on the berries both measured."""
    keys = sorted(set(mine) & set(reference))

    def ratio(field: str, ks: list[tuple[int, int]]) -> str:
        if not ks:
            return "—"
        theirs = np.mean([getattr(reference[k], field) for k in ks])
        return f"×{np.mean([getattr(mine[k], field) for k in ks]) / theirs:.2f}"

    last = ANGLES[-1][1]
    bands = [[k for k in keys if low <= reference[k].angle and (reference[k].angle < high or high == last)]
             for low, high in ANGLES]
    return (f"| {name} | {len(keys)} | {ratio('r1', keys)} | {ratio('along', keys)} | "
            + " | ".join(f"{len(ks)}, {ratio('r1', ks)}" for ks in bands) + " |")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seed", type=int, default=3)
    parser.add_argument("--start", type=float, default=1.0)
    parser.add_argument("--step", type=float, default=0.2)
    parser.add_argument("--stops", type=int, default=30)
    parser.add_argument("--reference", default=REFERENCE, metavar="URI",
                        help=f"the source the others are compared with (default {REFERENCE})")
    parser.add_argument("--camera", action="append", metavar="URI",
                        help="a source as evaluate-shape takes it (repeatable; default: the paper sensor with "
                             "reflectance, the DCAM710 and the D435)")
    args = parser.parse_args()
    try:
        positions = stop_positions(args.start, args.step, args.stops)
    except ValueError as e:
        raise SystemExit(str(e)) from None
    first, *others = checked_sources([args.reference, *(args.camera or CAMERAS)], args.seed)
    reference = measure(first, positions)
    print(f"farm seed {args.seed}, {args.stops} stops from {args.start} m; reference {args.reference}, "
          f"{len(reference)} berries\n")
    print("| source | berries | ×r₁ | ×radius along the view | " +
          " | ".join(f"smallest axis {low}–{high}° from the view: berries, ×r₁" for low, high in ANGLES) + " |")
    print("|---" * (4 + len(ANGLES)) + "|")
    print(row(args.reference, reference, reference))
    for source in others:
        print(row(source.name, measure(source, positions), reference), flush=True)


if __name__ == "__main__":
    main()
