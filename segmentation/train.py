"""Training: weighted cross entropy, Adam, a checkpoint (with its config) after every epoch, resumable.

Runs on the GPU when there is one, else on the CPU (use a small width there). Under `torchrun` (the
environment sets WORLD_SIZE > 1) the same call trains data-parallel with DistributedDataParallel: the
gloo backend on CPU, nccl on GPU, each process taking its share of the batches; rank 0 reports and
writes the checkpoint.
"""
from __future__ import annotations

import dataclasses
import math
import os
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch
import torch.distributed as dist
from torch import nn
from torch.nn.parallel import DistributedDataParallel
from torch.utils.data import DataLoader, DistributedSampler
from tqdm import tqdm

from segmentation.checkpoint import MODEL_SETTINGS, load_checkpoint, save_checkpoint
from segmentation.cloud import FEATURES, feature_channels
from segmentation.dataset import IGNORE, SegmentationDataset
from segmentation.inference import forward_grid
from segmentation.metrics import format_metrics, segmentation_metrics
from segmentation.models import MODELS, build_model


@dataclass
class TrainConfig:
    """model: "cnn3d" | "pointnet2" | "segnet". features: the input (segmentation.cloud.FEATURES).
    width, decoder: CNN3D's (width also SegNet's). size: (width, height) of the grid samples are
    brought to. lr: Adam's learning rate. device: "auto" (GPU if present), "cpu" or "cuda".
    class_weight: the strawberry class's cross-entropy weight (background 1); 0 takes (1 − p) / p from
    the training samples' strawberry fraction p, as the paper's text describes it (its published
    training code uses a fixed 16)."""

    model: str = "cnn3d"
    features: str = "pts+norm"
    width: float = 0.25
    decoder: str = "transpose"
    size: tuple[int, int] | None = (160, 120)
    all_fruit: bool = False
    epochs: int = 20
    batch_size: int = 4
    lr: float = 1e-3
    seed: int = 0
    device: str = "auto"
    points: int = 8192          # points per cloud for PointNet++ training
    class_weight: float = 0.0

    def __post_init__(self) -> None:
        if self.model not in MODELS:
            raise ValueError(f"model {self.model!r} is not one of {', '.join(MODELS)}")
        if self.features not in FEATURES:
            raise ValueError(f"features {self.features!r} are not one of {', '.join(FEATURES)}")
        if self.decoder not in ("transpose", "conv"):
            raise ValueError(f"decoder {self.decoder!r} is not transpose or conv")
        for name in ("width", "lr"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, (int, float)) or not (math.isfinite(value) and value > 0):
                raise ValueError(f"training setting {name}={value!r} must be a positive number")
        for name in ("epochs", "batch_size", "points"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int) or value < 1:
                raise ValueError(f"training setting {name}={value!r} must be a whole number, 1 or more")
        weight = self.class_weight
        number = isinstance(weight, (int, float)) and not isinstance(weight, bool) and math.isfinite(weight)
        if not (number and weight >= 0):
            raise ValueError(f"training setting class_weight={weight!r} must be 0 (from the strawberry fraction) or a "
                             "positive number")
        if self.size is not None:
            size = tuple(self.size)
            if len(size) != 2 or not all(isinstance(v, int) and not isinstance(v, bool) and v >= 16 for v in size):
                raise ValueError(f"training grid size {self.size!r} must be (width, height) of at least 16x16")
            self.size = size

    @classmethod
    def from_checkpoint(cls, state: dict, **overrides) -> "TrainConfig":
        """The config a checkpoint was trained with (model settings from it), with `overrides`."""
        known = {f.name for f in dataclasses.fields(cls)}
        stored = {k: tuple(v) if k == "size" and isinstance(v, list) else v
                  for k, v in state.get("train_config", {}).items() if k in known}
        return cls(**{**stored, **overrides})

    def model_config(self) -> dict:
        return dict(in_channels=feature_channels(self.features), num_classes=2, width=self.width,
                    decoder=self.decoder)


def loss_weights(train_set: SegmentationDataset, config: TrainConfig) -> torch.Tensor:
    """Cross-entropy weights (background, strawberry): config.class_weight, or where it is 0 the
    training set's own (SegmentationDataset.class_weights)."""
    if config.class_weight:
        return torch.tensor([1.0, float(config.class_weight)], dtype=torch.float32)
    return train_set.class_weights()


def pick_device(name: str = "auto") -> torch.device:
    """The torch device `name` asks for ("auto": a GPU when there is one); ValueError naming what is
    available when it is not a device torch knows, or not on this machine."""
    if name == "auto":
        return torch.device("cuda" if torch.cuda.is_available() else "cpu")
    try:
        device = torch.device(name)
    except (RuntimeError, TypeError, ValueError):
        raise ValueError(f"unknown device {name!r}; use auto, cpu, cuda or cuda:N") from None
    if device.type not in ("cpu", "cuda"):
        raise ValueError(f"device {name!r} is not supported; use auto, cpu, cuda or cuda:N")
    if device.type == "cuda":
        count = torch.cuda.device_count() if torch.cuda.is_available() else 0
        if count == 0:
            raise ValueError(f"device {name!r} asked for, but torch sees no GPU; use --device cpu")
        if device.index is not None and device.index >= count:
            raise ValueError(f"device {name!r} asked for, but torch sees {count} GPU(s): cuda:0..cuda:{count - 1}")
    return device


def check_resumable(state: dict, config: TrainConfig, path: str | Path) -> None:
    """A resumed run must build the model the checkpoint holds: ValueError naming each setting that
    differs (use the checkpoint's, e.g. TrainConfig.from_checkpoint, or train a new one)."""
    stored = state.get("train_config", {})
    differ = []
    for key in MODEL_SETTINGS:
        if key in stored:
            old, new = stored[key], getattr(config, key)
            if (tuple(old) if isinstance(old, list) else old) != (tuple(new) if isinstance(new, list) else new):
                differ.append(f"{key} {new!r} (checkpoint: {old!r})")
    if differ:
        raise ValueError(f"cannot resume {path} with other model settings: {'; '.join(differ)}; leave them "
                         "out to keep the checkpoint's, or train a new checkpoint")


def _distributed() -> tuple[int, int, int]:
    """(rank, world size, local rank) from torchrun's environment; (0, 1, 0) when not distributed."""
    world = int(os.environ.get("WORLD_SIZE", "1"))
    return int(os.environ.get("RANK", "0")), world, int(os.environ.get("LOCAL_RANK", "0"))


def _batches_for_points(cloud: torch.Tensor, target: torch.Tensor, n: int, generator: torch.Generator):
    """PointNet++ input: n valid points per cloud (drawn with replacement when fewer)."""
    pts, tgt = [], []
    for c, t in zip(cloud, target):
        flat = c.reshape(c.shape[0], -1).T
        tf = t.reshape(-1)
        idx = torch.nonzero(tf != IGNORE).squeeze(1)
        pick = idx[torch.randint(len(idx), (n,), generator=generator)] if len(idx) < n else \
            idx[torch.randperm(len(idx), generator=generator)[:n]]
        pts.append(flat[pick])
        tgt.append(tf[pick])
    return torch.stack(pts), torch.stack(tgt)


def predict_dataset(model: nn.Module, data: SegmentationDataset, device: torch.device
                    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Strawberry probabilities of a model on every sample of a dataset, without augmentation.

    Returns (target (N, H, W) int64 with no-depth points set to 0, probability (N, H, W) float32,
    valid (N, H, W) bool)."""
    model.eval()
    targets, probs = [], []
    with torch.no_grad():
        for s in data.samples:
            cloud = torch.from_numpy(np.ascontiguousarray(s["cloud"])).unsqueeze(0).to(device)
            target = torch.from_numpy(s["target"]).unsqueeze(0)
            prob = forward_grid(model, cloud, valid=target != IGNORE)
            targets.append(s["target"])
            probs.append(prob[0].cpu().numpy())
    target = np.stack(targets)
    valid = target != IGNORE
    return np.where(valid, target, 0), np.stack(probs).astype(np.float32), valid


def evaluate_dataset(model: nn.Module, data: SegmentationDataset, device: torch.device,
                     threshold: float = 0.5) -> dict:
    """segmentation_metrics of a model over every sample of a dataset (valid points only)."""
    target, prob, valid = predict_dataset(model, data, device)
    return segmentation_metrics(target, (prob > threshold).astype(np.int64), prob, valid)


def train(train_set: SegmentationDataset, config: TrainConfig, out: str | Path,
          test_set: SegmentationDataset | None = None, resume: bool = False, progress: bool = True,
          overwrite: bool = False) -> list:
    """Train a model; returns the history (one dict per epoch: loss, seconds, and test metrics).

    out: checkpoint path, rewritten (atomically) after every epoch; an existing one is an error unless
    resume or overwrite. resume: continue from `out` when it exists (model, optimiser, epoch and
    history); `config` must then agree with the checkpoint on the model settings (MODEL_SETTINGS).
    Under `berrysense train` (whose stop_signals turn SIGTERM and SIGHUP into Ctrl-C), a stop comes
    between two checkpoints: the last one written stays whole.
    """
    rank, world, device = _join_processes(config)
    torch.manual_seed(config.seed)
    out = Path(out)
    state = _resumed_state(out, config, resume, overwrite)
    history, start = (list(state["history"]), int(state["epoch"])) if state else ([], 0)
    if train_set.features != config.features:
        raise ValueError(f"the dataset holds {train_set.features!r} features but the model takes "
                         f"{config.features!r}; build the dataset with the same features")
    model, optimizer = _model_and_optimizer(config, device, state, world)
    criterion = nn.CrossEntropyLoss(weight=loss_weights(train_set, config).to(device), ignore_index=IGNORE)
    sampler = DistributedSampler(train_set, num_replicas=world, rank=rank, seed=config.seed) \
        if world > 1 else None
    generator = torch.Generator().manual_seed(config.seed)
    loader = DataLoader(train_set, batch_size=config.batch_size, shuffle=sampler is None,
                        sampler=sampler, generator=generator if sampler is None else None, drop_last=False)
    show = progress and rank == 0
    for epoch in range(start, config.epochs):
        train_set.set_epoch(epoch)
        if sampler is not None:
            sampler.set_epoch(epoch)
        t0 = time.perf_counter()
        # Closed even when a signal stops the epoch, so that the reason is printed on a line of its own.
        with tqdm(loader, desc=f"epoch {epoch + 1}/{config.epochs}", unit="batch", disable=not show,
                  leave=False) as bar:
            losses = _train_epoch(model, bar, criterion, optimizer, config, device, generator)
        record = dict(epoch=epoch + 1, loss=_mean_loss(losses, world), seconds=time.perf_counter() - t0,
                      batches=len(losses))     # batches: this process's share of the epoch
        history.append(record)
        if rank == 0:
            _end_epoch(model.module if world > 1 else model, record, history, config, out, optimizer,
                       test_set, device, show)
    if world > 1:
        dist.barrier()
    return history


def _join_processes(config: TrainConfig) -> tuple[int, int, torch.device]:
    """(rank, world size, device) of this process; under torchrun, its process group joined (gloo on
    CPU, nccl on GPU) and its own GPU picked."""
    rank, world, local_rank = _distributed()
    device = pick_device(config.device)
    if world > 1:
        if device.type == "cuda":
            device = torch.device("cuda", local_rank)
            torch.cuda.set_device(device)
        if not dist.is_initialized():
            dist.init_process_group("nccl" if device.type == "cuda" else "gloo")
    return rank, world, device


def _resumed_state(out: Path, config: TrainConfig, resume: bool, overwrite: bool) -> dict | None:
    """The checkpoint to continue from (resume, and `out` exists), else None; an existing `out` is
    refused unless resume or overwrite."""
    if resume and out.exists():
        state = load_checkpoint(out)
        check_resumable(state, config, out)
        return state
    if out.exists() and not overwrite:
        raise ValueError(f"checkpoint {out} already exists; continue it with --resume, replace it with "
                         "--overwrite, or choose another --out")
    return None


def _model_and_optimizer(config: TrainConfig, device: torch.device, state: dict | None,
                         world: int) -> tuple[nn.Module, torch.optim.Optimizer]:
    """The model (wrapped for data-parallel training when world > 1) and its Adam optimiser, with the
    checkpoint's weights and optimiser state when resuming."""
    model = build_model(config.model, **config.model_config()).to(device)
    optimizer = torch.optim.Adam(model.parameters(), lr=config.lr)
    if state is not None:
        model.load_state_dict(state["state_dict"])
        if state.get("optimizer"):
            optimizer.load_state_dict(state["optimizer"])
    if world > 1:
        model = DistributedDataParallel(model, device_ids=[device.index] if device.type == "cuda" else None)
    return model, optimizer


def _train_epoch(model: nn.Module, batches, criterion: nn.Module, optimizer: torch.optim.Optimizer,
                 config: TrainConfig, device: torch.device, generator: torch.Generator) -> list[float]:
    """One pass over the batches; the loss of each. PointNet++ takes `config.points` points per cloud."""
    model.train()
    losses = []
    for cloud, target in batches:
        if config.model == "pointnet2":
            cloud, target = _batches_for_points(cloud, target, config.points, generator)
            logits = model(cloud.to(device)).transpose(1, 2)
        else:
            logits = model(cloud.to(device))
        loss = criterion(logits, target.to(device))
        optimizer.zero_grad()
        loss.backward()
        optimizer.step()
        losses.append(float(loss.detach()))
        batches.set_postfix(loss=f"{losses[-1]:.4f}")
    return losses


def _mean_loss(losses: list[float], world: int) -> float:
    """The epoch's mean batch loss, over every process when data-parallel."""
    total = torch.tensor([sum(losses), len(losses)], dtype=torch.float64)
    if world > 1:
        dist.all_reduce(total)
    return float(total[0] / max(1.0, float(total[1])))


def _end_epoch(model: nn.Module, record: dict, history: list, config: TrainConfig, out: Path,
               optimizer: torch.optim.Optimizer, test_set: SegmentationDataset | None, device: torch.device,
               show: bool) -> None:
    """Rank 0's end of an epoch: test metrics into the record, the checkpoint written, a line shown."""
    line = ""
    if test_set is not None:
        m = evaluate_dataset(model, test_set, device)
        record.update(accuracy=m["accuracy"], kappa=m["kappa"], mean_iou=m["mean_iou"], auc=m["auc"])
        line = format_metrics(m)
    save_checkpoint(out, model, config, record["epoch"], history, optimizer)
    if show:
        tqdm.write(f"epoch {record['epoch']}/{config.epochs}: loss {record['loss']:.4f}  "
                   f"{record['seconds']:.1f} s  {line}")
