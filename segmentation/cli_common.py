"""Options the segmentation commands share: where frames come from, and the grid size."""
from __future__ import annotations

import argparse
from pathlib import Path

from sensors.arguments import COUNT, NON_NEGATIVE, POSITIVE
from sensors.uri import parse_int


def parse_size(text: str) -> tuple[int, int]:
    """'160x120' → (160, 120)."""
    try:
        w, h = (parse_int(v) for v in str(text).lower().split("x"))
    except ValueError:
        raise argparse.ArgumentTypeError(f"size {text!r} must be WIDTHxHEIGHT, e.g. 160x120") from None
    if w < 16 or h < 16:
        raise argparse.ArgumentTypeError(f"size {text!r} is too small; CNN3D pools 4 times (use >= 16x16)")
    return w, h


def add_class_weight_option(group: argparse._ArgumentGroup) -> None:
    """--class-weight W: the strawberry class's cross-entropy weight (segmentation.train.TrainConfig)."""
    group.add_argument("--class-weight", type=NON_NEGATIVE, default=None, metavar="W",
                       help="strawberry cross-entropy weight (default, or 0: from the strawberry fraction; a "
                            "resumed run keeps its checkpoint's; the paper's published training code uses 16)")


def add_source_options(parser: argparse.ArgumentParser, frames_default: int = 10) -> None:
    src = parser.add_argument_group("data (a recording, or frames straight from a camera)")
    src.add_argument("--recording", action="append", metavar="FILE",
                     help="recording (.mcap) to read; repeat for several runs")
    src.add_argument("--name", metavar="CAMERA", help="camera name inside the recording (default: all)")
    src.add_argument("--camera", metavar="URI", help="any camera URI, e.g. emulated://dcam710?seed=1 "
                     "or replay://run.mcap?camera=d435")
    src.add_argument("--frames", type=COUNT, default=frames_default, help="frames to take from --camera")
    src.add_argument("--step", type=POSITIVE, default=None, metavar="M",
                     help="move an emulated --camera this far along the row between frames")


def check_source(args: argparse.Namespace) -> None:
    if bool(args.recording) == bool(args.camera):
        raise ValueError("give either --recording FILE or --camera URI")


def check_distinct(**outputs) -> None:
    """Refuse two output flags that name the same path (the second would overwrite the first)."""
    seen: dict = {}
    for flag, path in outputs.items():
        if path is None:
            continue
        key = Path(path).resolve()
        if key in seen:
            raise ValueError(f"--{flag.replace('_', '-')} and --{seen[key].replace('_', '-')} both name {path}; "
                             "give each output its own path")
        seen[key] = flag
