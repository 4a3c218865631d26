"""`berrysense train`: train CNN3D (or a baseline) on recordings or on frames from any camera.

Outputs follow sensors.outputs: an existing --out is continued with --resume or replaced with
--overwrite, never silently; --resume refuses model flags that differ from the checkpoint's (leave
them out to keep its own). Ctrl-C, SIGTERM and SIGHUP stop between epochs' checkpoints.
"""
from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path

from segmentation.cli_common import add_class_weight_option, add_source_options, check_source, parse_size
from segmentation.stops import camera_and_platform
from sensors.arguments import COUNT, POSITIVE, SEED, SHARE
from sensors.outputs import check_output, input_paths
from sensors.signals import exit_status, stop_reason

HELP = "train CNN3D (or a baseline) on recordings"

DEFAULTS = dict(model="cnn3d", width=0.25, decoder="transpose", size=(160, 120), all_fruit=False)


def configure(parser: argparse.ArgumentParser) -> None:
    add_source_options(parser, frames_default=50)
    m = parser.add_argument_group("model and training")
    m.add_argument("--model", default=None, choices=("cnn3d", "pointnet2", "segnet"), help="default cnn3d")
    m.add_argument("--features", default=None,
                   help="pts | pts+norm | pts+norm+rgb | rgb (default pts+norm, rgb for segnet)")
    m.add_argument("--width", type=POSITIVE, default=None, help="channel multiplier (default 0.25; 1.0 = the paper's CNN3D)")
    m.add_argument("--decoder", default=None, choices=("transpose", "conv"), help="default transpose")
    m.add_argument("--size", type=parse_size, default=None, help="grid WIDTHxHEIGHT (default 160x120)")
    m.add_argument("--all-fruit", action="store_true", default=None, help="unripe strawberries are targets too")
    m.add_argument("--epochs", type=COUNT, default=20)
    m.add_argument("--batch-size", type=COUNT, default=4)
    m.add_argument("--lr", type=POSITIVE, default=1e-3, help="Adam learning rate")
    m.add_argument("--seed", type=SEED, default=0)
    m.add_argument("--device", default="auto", help="auto (GPU when present), cpu, cuda or cuda:N")
    m.add_argument("--points", type=COUNT, default=8192, help="points per cloud when training PointNet++")
    add_class_weight_option(m)
    m.add_argument("--train-fraction", type=SHARE, default=0.8, help="share of stops for training, 0..1")
    m.add_argument("--out", default="cnn3d.pt", help="checkpoint to write after every epoch")
    m.add_argument("--resume", action="store_true", help="continue from --out when it exists")
    m.add_argument("--overwrite", action="store_true", help="replace an existing --out (and --export)")
    m.add_argument("--export", metavar="FILE", help="also write a slim float16 copy for shipping")


def run(args: argparse.Namespace) -> int:
    from segmentation import dataset                   # torch: only once the command runs
    from segmentation.train import pick_device, train

    check_source(args)
    pick_device(args.device)                         # an unknown or absent device fails before any work
    config = _config(args)
    _check_outputs(args)
    common = dict(features=config.features, size=config.size, all_fruit=config.all_fruit, augment=True,
                  seed=args.seed)
    if args.recording:
        data = dataset.from_recordings(args.recording, args.name, **common)
    else:
        with camera_and_platform(args.camera) as (camera, platform):
            data = dataset.from_camera(camera, args.frames, step=args.step, platform=platform, **common)
    train_set, test_set = dataset.split_by_stop(data, args.train_fraction)
    lead = os.environ.get("RANK", "0") == "0"      # under torchrun, rank 0 reports and exports
    if lead:
        print(f"{len(train_set)} training and {len(test_set)} test samples; strawberry points "
              f"{100 * train_set.strawberry_fraction():.2f} %")
    try:
        history = train(train_set, config, args.out, test_set=test_set, resume=args.resume, overwrite=True)
    except KeyboardInterrupt as e:
        if lead and Path(args.out).exists():
            print(f"berrysense train: stopped by {stop_reason(e)}; {args.out} holds the last whole epoch "
                  "(continue with --resume)", file=sys.stderr)
            return exit_status(e)
        raise
    if history and lead:
        last = history[-1]
        print(f"wrote {args.out} after epoch {last['epoch']}: loss {last['loss']:.4f}, test "
              f"Acc {100 * last.get('accuracy', float('nan')):.2f} %, kappa {last.get('kappa', float('nan')):.3f}, "
              f"mean IoU {last.get('mean_iou', float('nan')):.3f}, AUC {last.get('auc', float('nan')):.3f}")
    if args.export and lead:
        from segmentation.checkpoint import export_checkpoint
        size = export_checkpoint(args.out, args.export, overwrite=args.overwrite)
        print(f"wrote {args.export} ({size / 1e6:.1f} MB)")
    return 0


def _config(args: argparse.Namespace):
    """The TrainConfig: flags, then (resuming) the checkpoint's model settings, then the defaults."""
    from segmentation.checkpoint import MODEL_SETTINGS, load_checkpoint
    from segmentation.train import TrainConfig, check_resumable

    given = {k: getattr(args, k) for k in MODEL_SETTINGS if k != "model" and getattr(args, k) is not None}
    if args.model is not None:
        given["model"] = args.model
    rest = dict(epochs=args.epochs, batch_size=args.batch_size, lr=args.lr, seed=args.seed, device=args.device,
                points=args.points)
    if args.class_weight is not None:            # else the default, or (resuming) the checkpoint's
        rest["class_weight"] = args.class_weight
    if args.resume and Path(args.out).exists():
        state = load_checkpoint(args.out)
        check_resumable(state, TrainConfig.from_checkpoint(state, **given), args.out)
        return TrainConfig.from_checkpoint(state, **given, **rest)
    settings = {**DEFAULTS, **given}
    settings.setdefault("features", "rgb" if settings["model"] == "segnet" else "pts+norm")
    return TrainConfig(**settings, **rest)


def _check_outputs(args: argparse.Namespace) -> None:
    """--out and --export, before any work: never an input, never an existing file without --resume
    (for --out) or --overwrite."""
    inputs = input_paths(args.recording, args.camera, args.config)
    check_output(args.out, inputs, args.overwrite or args.resume, "--out")
    if args.export:
        check_output(args.export, inputs + input_paths(args.out), args.overwrite, "--export")
        if Path(args.export).resolve() == Path(args.out).resolve():
            raise ValueError(f"--export {args.export} is the --out checkpoint itself; name another file")
