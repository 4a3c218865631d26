"""Training samples from recordings or straight from any DepthCamera.

A sample is one frame as the network sees it: the organised cloud (C, H, W), its valid mask and the
target (H, W) (1 strawberry, 0 the rest; -100, the loss's ignore index, where there is no depth). Targets
come from the frame's truth labels (emulated data), or from a label image in `frame.extras["labels"]`
(real data annotated by hand), in the label ids of sensors.frame.LABELS. Ripe strawberries (1) are the
target; with all_fruit=True unripe ones (2) are too.
"""
from __future__ import annotations

import dataclasses
import math
from typing import Iterable, Sequence

import cv2
import numpy as np
import torch
from torch.utils.data import Dataset
from tqdm import tqdm

from recordings import STATUSES, RecordingDataset
from sensors.camera import DepthCamera
from sensors.frame import RIPE, UNRIPE, GroundTruth, RGBDFrame
from sensors.motion import MotionBase, frames_at
from segmentation.cloud import feature_channels, organised_cloud
from segmentation.stops import row_positions

IGNORE = -100


def labels_of(frame: RGBDFrame) -> np.ndarray:
    """The (H, W) uint8 label image of a frame: truth labels, else extras["labels"]."""
    if frame.truth is not None:
        return frame.truth.labels
    if "labels" in frame.extras:
        return np.asarray(frame.extras["labels"], dtype=np.uint8)
    raise ValueError("frame has no labels: training and evaluation need emulated frames (with truth) "
                     "or frames carrying a label image in extras['labels']")


def strawberry_mask(frame: RGBDFrame, all_fruit: bool = False) -> np.ndarray:
    """(H, W) bool: the strawberry pixels of the frame's labels, with depth or without."""
    labels = labels_of(frame)
    if labels.shape != frame.depth.shape:
        raise ValueError(f"label image {labels.shape} is not on the depth grid {frame.depth.shape}")
    return (labels == RIPE) | ((labels == UNRIPE) if all_fruit else False)


def strawberry_target(frame: RGBDFrame, all_fruit: bool = False) -> np.ndarray:
    """(H, W) int64: 1 strawberry, 0 not, IGNORE where the depth is 0."""
    target = strawberry_mask(frame, all_fruit).astype(np.int64)
    target[frame.depth == 0] = IGNORE
    return target


def resize_frame(frame: RGBDFrame, width: int, height: int) -> RGBDFrame:
    """The frame's depth grid (depth, IR, truth, extras) at another size, nearest neighbour so that no
    depth is invented between surfaces; the lens is scaled to match. Colour stays as it is (it is
    registered through the intrinsics)."""
    h, w = frame.depth.shape
    if (w, h) == (width, height):
        return frame

    def near(a):
        return None if a is None else cv2.resize(np.ascontiguousarray(a), (width, height),
                                                 interpolation=cv2.INTER_NEAREST)
    truth = frame.truth
    if truth is not None:
        truth = GroundTruth(depth=near(truth.depth), labels=near(truth.labels),
                            instances=near(truth.instances), normals=near(truth.normals))
    extras = {k: near(v) for k, v in frame.extras.items()
              if isinstance(v, np.ndarray) and v.shape[:2] == (h, w)}
    return dataclasses.replace(frame, depth=near(frame.depth), ir=near(frame.ir),
                               ir_right=near(frame.ir_right), truth=truth, extras=extras,
                               depth_intrinsics=frame.depth_intrinsics.scaled(width, height))


def make_sample(frame: RGBDFrame, features: str = "pts+norm", size: tuple[int, int] | None = None,
                all_fruit: bool = False) -> dict:
    """One sample: dict(cloud (C, H, W) float32, valid (H, W) bool, target (H, W) int64, holes: int, the
    strawberry pixels without depth, which no model sees and the metrics leave out).

    size: (width, height) to bring the frame to first (None keeps it)."""
    if size is not None:
        frame = resize_frame(frame, *size)
    cloud, valid = organised_cloud(frame, features)
    holes = int((strawberry_mask(frame, all_fruit) & (frame.depth == 0)).sum())
    return dict(cloud=cloud, valid=valid, target=strawberry_target(frame, all_fruit), holes=holes)


def rotate_about_z(cloud: np.ndarray, angle: float, features: str) -> np.ndarray:
    """The cloud with its points (and normals) rotated by `angle` radians about the camera's z axis.

    The grid stays as it is; only the coordinates change, as the paper's augmentation of the clouds.
    Zero (invalid) points stay zero."""
    if features == "rgb":
        return cloud
    c, s = math.cos(angle), math.sin(angle)
    out = cloud.copy()
    groups = (0, 3) if feature_channels(features) >= 6 else (0,)
    for g in groups:
        x, y = cloud[g], cloud[g + 1]
        out[g] = c * x - s * y
        out[g + 1] = s * x + c * y
    return out


class SegmentationDataset(Dataset):
    """Samples held in memory; each item is (cloud tensor (C, H, W), target tensor (H, W) long).

    stops: the stop index each sample came from (for the split). augment: random rotation about z in
    [-pi, pi), drawn from a generator seeded per item and epoch (set_epoch), so runs are reproducible.
    """

    def __init__(self, samples: Sequence[dict], features: str, stops: Sequence[int] | None = None,
                 augment: bool = False, seed: int = 0) -> None:
        if not samples:
            raise ValueError("no samples: the recording or camera gave no labelled frames")
        self.samples = list(samples)
        self.features = features
        self.stops = list(range(len(samples))) if stops is None else list(stops)
        self.augment = augment
        self.seed = seed
        self.epoch = 0

    def __len__(self) -> int:
        return len(self.samples)

    def set_epoch(self, epoch: int) -> None:
        self.epoch = epoch

    def __getitem__(self, i: int) -> tuple[torch.Tensor, torch.Tensor]:
        s = self.samples[i]
        cloud = s["cloud"]
        if self.augment:
            rng = np.random.default_rng((self.seed, self.epoch, i))
            cloud = rotate_about_z(cloud, rng.uniform(-math.pi, math.pi), self.features)
        return torch.from_numpy(np.ascontiguousarray(cloud)), torch.from_numpy(s["target"])

    def subset(self, indices: Iterable[int], augment: bool | None = None) -> "SegmentationDataset":
        idx = list(indices)
        return SegmentationDataset([self.samples[i] for i in idx], self.features,
                                   [self.stops[i] for i in idx],
                                   self.augment if augment is None else augment, self.seed)

    def strawberry_fraction(self) -> float:
        """Fraction of valid points that are strawberry."""
        fruit = sum(int((s["target"] == 1).sum()) for s in self.samples)
        total = sum(int((s["target"] != IGNORE).sum()) for s in self.samples)
        if total == 0:
            raise ValueError("the samples hold no valid depth at all")
        return fruit / total

    def class_weights(self, cap: float = 100.0) -> torch.Tensor:
        """Cross-entropy weights (background, strawberry) = (1, (1 - p) / p), p the strawberry fraction,
        so both classes weigh the same in total (the paper weighs by this fraction); capped at `cap`."""
        p = self.strawberry_fraction()
        if p == 0:
            raise ValueError("no strawberry points in the training samples; record where there is fruit, "
                             "or pass all_fruit to count unripe berries too")
        return torch.tensor([1.0, min(cap, (1 - p) / p)], dtype=torch.float32)


def split_by_stop(data: SegmentationDataset, train_fraction: float = 0.8
                  ) -> tuple[SegmentationDataset, SegmentationDataset]:
    """The first `train_fraction` of the stops (in row order) for training, the rest for testing.

    Splitting by stop keeps every camera's frame of one stop on the same side, and taking the held-out
    stops as one stretch of row keeps overlapping views of neighbouring stops from leaking across."""
    held_out = test_stops(data.stops, train_fraction)
    train_stops = set(data.stops) - held_out
    train = [i for i, s in enumerate(data.stops) if s in train_stops]
    test = [i for i, s in enumerate(data.stops) if s not in train_stops]
    return data.subset(train), data.subset(test, augment=False)


def from_frames(frames: Iterable[RGBDFrame], features: str = "pts+norm", size: tuple[int, int] | None = None,
                all_fruit: bool = False, stops: Sequence[int] | None = None, augment: bool = False,
                seed: int = 0) -> SegmentationDataset:
    """A dataset of the given frames (None entries, e.g. a failed capture, are skipped)."""
    samples, kept = [], []
    stops = list(stops) if stops is not None else None
    for i, frame in enumerate(frames):
        if frame is None:
            continue
        samples.append(make_sample(frame, features, size, all_fruit))
        kept.append(stops[i] if stops is not None else i)
    return SegmentationDataset(samples, features, kept, augment, seed)


def recording_frames(paths: Sequence[str] | str, camera: str | None = None, progress: bool = True
                     ) -> tuple[list[RGBDFrame], list[int]]:
    """Every stop's frame of `camera` (default: every camera) in one or more recordings, with the stop
    each came from. Each path is one run (a list inside the list: the parts of one run); stops of later
    runs are numbered after those of earlier ones so that a split keeps runs in order."""
    paths = [paths] if isinstance(paths, str) else list(paths)
    frames, stops, offset = [], [], 0
    for path in paths:
        run = RecordingDataset([path], statuses=STATUSES)
        recording = run.recordings[0]
        if camera is not None and camera not in recording.cameras:
            raise ValueError(f"recording {path} has no camera {camera!r}; it has {', '.join(recording.cameras)}")
        for stop, name, frame in tqdm(run, total=len(run), desc=f"reading {path}", unit="frame",
                                      disable=not progress):
            if camera in (None, name):
                frames.append(frame)
                stops.append(offset + stop.index)
        offset += max((stop.index for stop in recording.stops), default=-1) + 1
    return frames, stops


def test_stops(stops: Sequence[int], train_fraction: float = 0.8) -> set[int]:
    """The held-out stops of split_by_stop: the last (1 - train_fraction) of the stops in row order."""
    if not 0 < train_fraction < 1:
        raise ValueError(f"train_fraction must lie in (0, 1), got {train_fraction}")
    ordered = sorted(set(stops))
    if len(ordered) < 2:
        raise ValueError(f"need at least 2 stops to split, got {len(ordered)}")
    n_train = min(len(ordered) - 1, max(1, round(train_fraction * len(ordered))))
    return set(ordered[n_train:])


def from_recordings(paths: Sequence[str] | str, camera: str | None = None, features: str = "pts+norm",
                    size: tuple[int, int] | None = None, all_fruit: bool = False, augment: bool = False,
                    seed: int = 0, progress: bool = True) -> SegmentationDataset:
    """A dataset of the frames of recordings (see recording_frames)."""
    frames, stops = recording_frames(paths, camera, progress)
    return from_frames(frames, features, size, all_fruit, stops, augment, seed)


def from_camera(camera: DepthCamera, count: int, features: str = "pts+norm",
                size: tuple[int, int] | None = None, all_fruit: bool = False, augment: bool = False,
                seed: int = 0, step: float | None = None, progress: bool = True,
                platform: MotionBase | None = None) -> SegmentationDataset:
    """A dataset of `count` frames captured from any DepthCamera, each frame its own stop (see
    capture_frames for `step` and `platform`)."""
    frames = capture_frames(camera, count, step, progress, platform)
    return from_frames(frames, features, size, all_fruit, None, augment, seed)


def capture_frames(camera: DepthCamera, count: int, step: float | None = None, progress: bool = True,
                   platform: MotionBase | None = None) -> list[RGBDFrame | None]:
    """`count` frames from any DepthCamera (None where a capture timed out); with `step` (metres) the
    platform moves the camera along the row by that much before each frame after the first, like the
    stops of a capture run. The camera is started if it is not running and left as it was found."""
    if count < 1:
        raise ValueError(f"need at least one frame, got {count}")
    stops = frames_at(camera, row_positions(platform, step, count), platform)
    return [frame for _, frame in tqdm(stops, total=count, desc="capturing", unit="frame", disable=not progress)]
