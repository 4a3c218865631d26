"""`berrysense evaluate-shape`: the paper's shape table (roundness, ellipsoid radii), spectral profile
plot and normal-change-rate pictures for any set of cameras or recordings.

    berrysense evaluate-shape --camera truth --camera emulated://paper?reflectance=0 \\
        --camera emulated://dcam710 --camera emulated://d435 --seed 0 --start 1.0 --step 0.2 --stops 21

The work is done by segmentation.shape_eval (evaluate_shape, write_report). Besides the paper's table, the
ratios to the simulated sensor are given per distance band (--distance-bands), as a sensor's shape
fidelity depends on how far the berries are. --instrument as-seen fits each single view's ellipsoid to the
view as it is seen, the other reading of the paper's procedure (segmentation.shape_eval.INSTRUMENTS).
"""
from __future__ import annotations

import argparse

from segmentation.shape import OutlierFilter
from segmentation.shape_eval import (COMPLETED, DISTANCE_BANDS, INSTRUMENTS, check_instrument, distance_bands,
                                     evaluate_shape, format_report, stop_positions, write_report)
from sensors.arguments import COUNT, FRACTION, NON_NEGATIVE, POSITIVE, SEED, number
from sensors.outputs import check_output_folder, input_paths, staged_folder

HELP = "shape table (roundness, radii) per sensor"


def configure(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--camera", action="append", metavar="URI",
                        help="a source, repeatable: a camera URI (emulated://paper?reflectance=0, "
                             "emulated://dcam710, replay://run.mcap?camera=d435, ...), 'truth' (the noise-free "
                             "truth depth of emulated://paper) or truth:URI (that of another emulated camera)")
    parser.add_argument("--stops", type=COUNT, default=21, metavar="N",
                        help="stops per source (default 21); a recording gives at most its own")
    parser.add_argument("--start", type=NON_NEGATIVE, default=1.0, metavar="M",
                        help="first stop of emulated cameras, m along the row (default 1.0)")
    parser.add_argument("--step", type=POSITIVE, default=0.2, metavar="M",
                        help="distance between stops of emulated cameras, m (default 0.2, as the paper)")
    parser.add_argument("--seed", type=SEED, default=0, help="farm seed of emulated sources lacking ?seed= (default 0)")
    parser.add_argument("--degree", type=number(int, low=0, high=20), default=10, help="spherical harmonics degree (default 10)")
    parser.add_argument("--min-points", type=number(int, low=10), default=OutlierFilter.min_points, metavar="N",
                        help=f"skip berries with fewer points after clean-up (default {OutlierFilter.min_points})")
    parser.add_argument("--max-occluded", type=FRACTION, default=OutlierFilter.max_occluded, metavar="F",
                        help="skip berries whose outline something nearer hides over more than this fraction "
                             f"(default {OutlierFilter.max_occluded}; 1 keeps every berry)")
    parser.add_argument("--distance-bands", type=POSITIVE, nargs="+", default=list(DISTANCE_BANDS), metavar="M",
                        help="edges (m, increasing) of the distance bands the ratios are also given by "
                             f"(default {' '.join(f'{e:g}' for e in DISTANCE_BANDS)})")
    parser.add_argument("--instrument", choices=INSTRUMENTS, default=COMPLETED,
                        help="how a single view is measured: completed (default: completed by its mirror image "
                             "and fitted to its surface, so that half a berry and noise do not change the shape) "
                             "or as-seen (the minimum-volume ellipsoid holding every cleaned point as it is seen, "
                             "the other reading of the paper's procedure; noise grows it)")
    parser.add_argument("--full-scans", action="store_true",
                        help="sources are complete 3D scans: fit whole ellipsoids, not half ones")
    parser.add_argument("--out", default="shape-eval", metavar="DIR",
                        help="folder for table.md, table.csv and the pictures (default shape-eval/)")
    parser.add_argument("--quiet", action="store_true", help="no progress bars")
    parser.add_argument("--overwrite", action="store_true", help="replace the report's files in --out")


def run(args: argparse.Namespace) -> int:
    if not args.camera:
        raise ValueError("name at least one source with --camera URI (or camera = [...] in --config)")
    distance_bands(args.distance_bands)                   # bad edges are refused before any frame
    check_instrument(args.instrument, half=not args.full_scans)
    inputs = input_paths(args.camera, args.config)
    check_output_folder(args.out, inputs, args.overwrite, "--out")
    positions = stop_positions(args.start, args.step, args.stops)
    results = evaluate_shape(args.camera, positions, seed=args.seed, half=not args.full_scans,
                             degree=args.degree, instrument=args.instrument,
                             params=OutlierFilter(min_points=args.min_points, max_occluded=args.max_occluded),
                             progress=not args.quiet)
    with staged_folder(args.out, inputs, args.overwrite, "--out") as folder:
        paths = [folder.final(p) for p in write_report(results, folder.path, args.distance_bands)]
    print(format_report(results, args.distance_bands), end="")
    for path in paths:
        print(path)
    return 0
