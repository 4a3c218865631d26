"""`berrysense evaluate`: the paper's segmentation columns (Acc, kappa, mean IoU, AUC) for a model on
a recording or on frames from any camera, with an optional PR curve and overlay pictures.

With --paper-table it builds the paper's whole segmentation table instead: CNN3D, CNN3D_C and
PointNet++ trained and measured on each emulated sensor over the same stops of one farm row
(segmentation.paper_table), written to --out beside the paper's figures:

    berrysense evaluate --paper-table --out paper-table --seed 0 --stops 25 --epochs 6
"""
from __future__ import annotations

import argparse
import contextlib
import json
import shlex
import time

from segmentation.cli_common import (add_class_weight_option, add_source_options, check_distinct, check_source,
                                     parse_size)
from segmentation.stops import camera_and_platform
from sensors.arguments import COUNT, FRACTION, NON_NEGATIVE, POSITIVE, SEED, SHARE
from sensors.outputs import atomic_file, check_output, check_output_folder, input_paths, staged_folder, write_bytes

HELP = "segmentation table (Acc, kappa, mean IoU, AUC) per sensor"


def configure(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--model", default=None, metavar="PATH", help="checkpoint (default: the shipped CNN3D)")
    add_source_options(parser, frames_default=10)
    parser.add_argument("--split", default="all", choices=("all", "test"),
                        help="'test': only the held-out 20 %% of stops, as split for training")
    parser.add_argument("--threshold", type=FRACTION, default=0.5, help="strawberry probability threshold, 0..1")
    parser.add_argument("--pr-curve", metavar="PNG", help="write the precision-recall curve here")
    parser.add_argument("--overlays", metavar="DIR", help="write one overlay PNG per frame here")
    parser.add_argument("--json", metavar="FILE", help="write the metrics as JSON here")
    parser.add_argument("--overwrite", action="store_true", help="replace existing outputs (files, or files in folders)")
    t = parser.add_argument_group("the paper's segmentation table (--paper-table)")
    t.add_argument("--paper-table", action="store_true",
                   help="train and measure CNN3D, CNN3D_C and PointNet++ on every --source over the same stops")
    t.add_argument("--source", action="append", metavar="URI",
                   help="a sensor, repeatable: truth (noise-free depth of emulated://paper), or a camera URI "
                        "(default: truth, emulated://paper?reflectance=0, ?reflectance=1, emulated://dcam710, "
                        "emulated://d435)")
    t.add_argument("--out", default="paper-table", metavar="DIR",
                   help="folder for table.md, table.csv, pr_curves.png, overlays/ and checkpoints/")
    t.add_argument("--seed", type=SEED, default=0, help="farm seed of emulated sources lacking ?seed= (default 0)")
    t.add_argument("--stops", type=COUNT, default=25, help="stops per source (default 25)")
    t.add_argument("--start", type=NON_NEGATIVE, default=1.0, metavar="M", help="first stop, m along the row (default 1.0)")
    t.add_argument("--stop-step", type=POSITIVE, default=0.2, metavar="M", help="m between stops (default 0.2)")
    t.add_argument("--train-fraction", type=SHARE, default=0.8, help="share of stops trained on (default 0.8)")
    t.add_argument("--size", type=parse_size, default=(160, 120), help="grid WIDTHxHEIGHT (default 160x120)")
    t.add_argument("--width", type=POSITIVE, default=0.25, help="CNN3D channel multiplier (default 0.25)")
    t.add_argument("--epochs", type=COUNT, default=6, help="training epochs per model (default 6)")
    t.add_argument("--batch-size", type=COUNT, default=2)
    t.add_argument("--lr", type=POSITIVE, default=1e-3, help="Adam learning rate")
    t.add_argument("--points", type=COUNT, default=4096, help="points per cloud PointNet++ trains on (default 4096)")
    add_class_weight_option(t)
    t.add_argument("--ripe-only", action="store_true",
                   help="only ripe berries are targets (default: every berry, as 3D shape cannot tell ripeness)")
    t.add_argument("--models", default="CNN3D,CNN3D_C,PointNet++", help="comma-separated subset of the models")
    t.add_argument("--device", default="auto", help="auto (GPU when present), cpu or cuda")
    t.add_argument("--quiet", action="store_true", help="no progress bars")


def run_paper_table(args: argparse.Namespace) -> int:
    from segmentation.paper_table import SOURCES, TableConfig, format_table, paper_table, write_report
    from segmentation.train import pick_device                    # torch: only once the command runs

    if args.recording or args.camera:
        raise ValueError("--paper-table captures its own sources; name them with --source, not --camera/--recording")
    pick_device(args.device)
    config = TableConfig(seed=args.seed, start=args.start, step=args.stop_step, stops=args.stops,
                         train_fraction=args.train_fraction, size=args.size, width=args.width,
                         epochs=args.epochs, batch_size=args.batch_size, lr=args.lr, points=args.points,
                         class_weight=args.class_weight or 0.0,
                         models=tuple(m.strip() for m in args.models.split(",") if m.strip()),
                         device=args.device, threshold=args.threshold,
                         all_fruit=not args.ripe_only)
    t0 = time.perf_counter()
    with staged_folder(args.out, input_paths(args.source, args.config), args.overwrite, "--out") as folder:
        entries = paper_table(config, args.source or SOURCES, checkpoints=f"{folder.path}/checkpoints",
                              progress=not args.quiet)
        seconds = time.perf_counter() - t0
        written = write_report(entries, folder.path, config, command=_command(args), seconds=seconds)
        paths = [folder.final(p) for p in written]
    print(format_table(entries), end="")
    print(f"wall time {seconds / 60:.1f} min; wrote {', '.join(str(p) for p in paths[:3])} "
          f"and {len(paths) - 3} overlays")
    return 0


def _command(args: argparse.Namespace) -> str:
    """The command as the settings that were used, so the report says how to make it again."""
    sources = "".join(f" --source {shlex.quote(s)}" for s in args.source or ())
    return (f"berrysense evaluate --paper-table --out {shlex.quote(str(args.out))}{sources} --seed {args.seed} "
            f"--stops {args.stops} --start {args.start} --stop-step {args.stop_step} "
            f"--size {args.size[0]}x{args.size[1]} --width {args.width} --epochs {args.epochs} "
            f"--batch-size {args.batch_size} --points {args.points} --models {shlex.quote(args.models)}"
            + (f" --class-weight {args.class_weight:g}" if args.class_weight else "")
            + (" --ripe-only" if args.ripe_only else ""))


def run(args: argparse.Namespace) -> int:
    if args.paper_table:
        return run_paper_table(args)
    from segmentation.evaluation import evaluate_frames        # torch: only once the command runs
    from segmentation.inference import load_model, pr_curve_plot

    check_source(args)
    model = load_model(args.model)
    inputs = input_paths(args.recording, args.camera, args.model, args.config)
    check_distinct(pr_curve=args.pr_curve, json=args.json, overlays=args.overlays)
    for flag, path in (("--pr-curve", args.pr_curve), ("--json", args.json)):
        if path:
            check_output(path, inputs, args.overwrite, flag)
    if args.overlays:
        check_output_folder(args.overlays, inputs, args.overwrite, "--overlays")
    frames, source = _frames(args)
    with contextlib.ExitStack() as stack:
        folder = stack.enter_context(staged_folder(args.overlays, inputs, args.overwrite, "--overlays")) \
            if args.overlays else None
        result = evaluate_frames(model, frames, args.threshold, folder.path if folder else None)
    m = result.metrics
    name = f"{model.meta['kind'].upper()} ({model.meta['features']})"
    print(f"{'Model':28s} {'Data':40s} {'Acc [%]':>8s} {'kappa':>6s} {'mean IoU':>9s} {'AUC':>6s}")
    print(f"{name:28s} {source[:40]:40s} {100 * m['accuracy']:8.2f} {m['kappa']:6.3f} "
          f"{m['mean_iou']:9.3f} {m['auc']:6.3f}")
    print(f"{result.frames} frames, {m['points']} valid points, strawberry IoU {m['iou'][1]:.3f}"
          + (f", grid sizes {sorted(result.grids)}" if len(result.grids) > 1 else ""))
    c = result.paper_code
    print(f"as the paper's evaluation code counts (per frame, then the mean): Acc {100 * c['accuracy']:.2f} %, "
          f"kappa {c['kappa']:.3f}, IoU {c['iou']:.3f}, AUC {c['auc']:.3f}; strawberry points missed "
          f"{100 * (1 - c['recall']):.1f} %, background marked {100 * c['fpr']:.2f} %")
    if args.pr_curve:
        with atomic_file(args.pr_curve, inputs, args.overwrite, "--pr-curve") as tmp:
            pr_curve_plot(result.target, result.probability, result.valid, tmp, title=f"{name} on {source}")
        print(f"wrote {args.pr_curve}")
    if args.json:
        text = json.dumps(dict(model=name, data=source, frames=result.frames, accuracy=m["accuracy"],
                               kappa=m["kappa"], mean_iou=m["mean_iou"], iou=m["iou"].tolist(), auc=m["auc"],
                               confusion=m["confusion"].tolist(), paper_code=result.paper_code), indent=2)
        write_bytes(args.json, text.encode(), inputs, args.overwrite, "--json")
    return 0


def _frames(args: argparse.Namespace) -> tuple[list, str]:
    """(the frames to evaluate, what they came from): every stop of the recordings or --frames of the
    camera, or only the held-out stops with --split test."""
    from segmentation.dataset import capture_frames, recording_frames, test_stops

    if args.recording:
        frames, stops = recording_frames(args.recording, args.name)
        source = ", ".join(args.recording)
    else:
        with camera_and_platform(args.camera) as (camera, platform):
            frames = capture_frames(camera, args.frames, args.step, platform=platform)
        stops = list(range(len(frames)))
        source = args.camera
    if args.split == "test":
        held_out = test_stops(stops, args.train_fraction)
        frames = [f for f, s in zip(frames, stops) if s in held_out]
    frames = [f for f in frames if f is not None]
    if not frames:
        raise ValueError(f"no frames to evaluate in {source}")
    return frames, source
