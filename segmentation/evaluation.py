"""evaluate_frames: how well a model segments a set of frames (the paper's Acc, kappa, mean IoU, AUC), on
each frame's own depth grid, valid points only, with an overlay picture per frame if asked."""
from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Optional, Sequence

import numpy as np
from torch import nn
from tqdm import tqdm

from sensors.frame import RGBDFrame
from sensors.pictures import write_png
from segmentation.dataset import strawberry_target
from segmentation.inference import overlay, segment
from segmentation.metrics import paper_code_metrics, segmentation_metrics


@dataclass
class Evaluation:
    """metrics: segmentation_metrics over every valid point of every frame; paper_code: the same frames
    as the paper's evaluation code counts them (paper_code_metrics: per frame, then the mean); frames:
    how many; grids: the (H, W) depth grids they came on; target, probability, valid: flat over every
    point (a PR curve)."""

    metrics: dict
    paper_code: dict
    frames: int
    grids: set = field(default_factory=set)
    target: np.ndarray = field(default=None, repr=False)
    probability: np.ndarray = field(default=None, repr=False)
    valid: np.ndarray = field(default=None, repr=False)


def evaluate_frames(model: nn.Module, frames: Sequence[RGBDFrame], threshold: float = 0.5,
                    overlays: Optional[Path] = None, progress: bool = True) -> Evaluation:
    """Segment every frame (frames need labels: truth, or extras["labels"]) and measure it against its
    strawberry target (all fruit if the model was trained so). overlays: a folder to write
    `frame_NNNN_overlay.png` into, one per frame in order."""
    all_fruit = model.meta.get("all_fruit", False)
    targets, preds, probs, valids = [], [], [], []
    for i, frame in enumerate(tqdm(frames, desc="segmenting", unit="frame", disable=not progress)):
        labels, prob = segment(model, frame, threshold)
        target = strawberry_target(frame, all_fruit)
        valid = frame.depth > 0
        targets.append(np.where(valid, target, 0).ravel())
        preds.append(labels.ravel())
        probs.append(prob.ravel())
        valids.append(valid.ravel())
        if overlays is not None:
            write_png(Path(overlays) / f"frame_{i:04d}_overlay.png", overlay(labels, valid, target))
    target, valid, prob = np.concatenate(targets), np.concatenate(valids), np.concatenate(probs)
    metrics = segmentation_metrics(target, np.concatenate(preds), prob, valid)
    code = paper_code_metrics(targets, probs, valids, threshold)
    return Evaluation(metrics, code, len(frames), {f.depth.shape for f in frames}, target, prob, valid)
