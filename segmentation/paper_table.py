"""The paper's segmentation table (Acc, kappa, mean IoU, AUC of CNN3D, CNN3D_C and PointNet++ per
sensor) on emulated sensors, written beside the paper's figures.

    entries = paper_table(TableConfig(seed=0, stops=25, epochs=6))
    write_report(entries, "paper-table")      # table.md, table.csv, PR curves, overlays

Every source is captured over the same stops of the same seeded farm row (as the shape table,
segmentation.shape_eval), once: the frames become 9-channel samples (points, normals, colour) at the
training grid size and every model takes the channels it needs from them. The stops are split as the
paper split its data, the first 80 % of the row for training and the last 20 % held out
(segmentation.dataset.split_by_stop); each model is trained on the training stops with
segmentation.train.train and measured on the held-out ones, on the training grid, valid points only:
with the metrics' standard definitions, and as the paper's published evaluation computes them
(segmentation.metrics.paper_code_metrics), which is how its table's figures appear to have been counted.
A source is a camera URI or `truth`: the noise-free truth depth of emulated://paper (`truth:URI`,
that of another emulated camera).
"""
from __future__ import annotations

import csv
import dataclasses
import re
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Optional, Sequence

import cv2
import numpy as np
from matplotlib.figure import Figure
from sklearn.metrics import precision_recall_curve
from tqdm import tqdm

from sensors.frame import RGBDFrame, depth_units
from sensors.pictures import write_png
from segmentation.cloud import feature_channels
from segmentation.dataset import SegmentationDataset, make_sample, split_by_stop
from segmentation.inference import load_model, overlay
from segmentation.metrics import paper_code_metrics, segmentation_metrics
from segmentation.shape_eval import ShapeSource, paper_counterpart, parse_source, source_stops, stop_positions
from segmentation.train import TrainConfig, loss_weights, pick_device, predict_dataset, train

# The D435 twice: in its own default depth mode, and in the one the paper's ROS driver (realsense-ros
# 2.2) streamed by default, 640x480.
SOURCES = ("truth", "emulated://paper?reflectance=0", "emulated://paper?reflectance=1",
           "emulated://dcam710", "emulated://d435", "emulated://d435?depth=640x480")

# Model name in the table → (segmentation.train model kind, input features).
MODELS = {"CNN3D": ("cnn3d", "pts+norm"), "CNN3D_C": ("cnn3d", "pts+norm+rgb"),
          "PointNet++": ("pointnet2", "pts+norm")}

# The paper's Table "Performance of the proposed CNN3D architecture compared to 2D and 3D baselines":
# (sensor row, model) → (Acc %, kappa, mean IoU, AUC). PointNet++ is the paper's PNet (3D only).
PAPER = {
    ("stereo", "CNN3D"): (92.11, 0.62, 0.42, 0.62), ("stereo", "CNN3D_C"): (97.45, 0.87, 0.78, 0.87),
    ("stereo", "PointNet++"): (89.35, 0.45, 0.19, 0.31),
    ("ToF", "CNN3D"): (95.66, 0.72, 0.54, 0.70), ("ToF", "CNN3D_C"): (98.68, 0.91, 0.85, 0.92),
    ("ToF", "PointNet++"): (81.78, 0.42, 0.19, 0.29),
    ("simu - reflectance", "CNN3D"): (99.55, 0.95, 0.92, 0.96),
    ("simu - reflectance", "CNN3D_C"): (99.72, 0.98, 0.95, 0.99),
    ("simu - reflectance", "PointNet++"): (96.61, 0.63, 0.39, 0.57),
    ("simu w/ reflectance", "CNN3D"): (99.11, 0.92, 0.86, 0.93),
    ("simu w/ reflectance", "CNN3D_C"): (99.27, 0.94, 0.93, 0.98),
    ("simu w/ reflectance", "PointNet++"): (95.77, 0.43, 0.11, 0.19),
}
SIMULATED = ("simu - reflectance", "simu w/ reflectance")


@dataclass(frozen=True)
class TableConfig:
    """seed: farm row; start, step (m) and stops: where every source is captured (the shape table's
    stops); train_fraction: share of the stops trained on (the rest, the far end of the row, held out);
    size: (width, height) grid the clouds are brought to; width: CNN3D channel multiplier; epochs,
    batch_size, lr, class_weight: training (segmentation.train.TrainConfig); points: points per cloud
    PointNet++ trains on (it is evaluated on all valid points); all_fruit: unripe berries are
    strawberries too (False: ripe ones only); models: names from MODELS; overlays: held-out frames drawn
    per source and model; device: "auto", "cpu" or "cuda"; threshold: strawberry probability threshold."""

    seed: int = 0
    start: float = 1.0
    step: float = 0.2
    stops: int = 25
    train_fraction: float = 0.8
    size: tuple[int, int] = (160, 120)
    width: float = 0.25
    epochs: int = 6
    batch_size: int = 2
    lr: float = 1e-3
    points: int = 4096
    class_weight: float = 0.0     # 0: from the strawberry fraction (TrainConfig)
    all_fruit: bool = True        # 3D shape cannot tell ripe from unripe fruit: every berry is a target
    models: tuple[str, ...] = tuple(MODELS)
    overlays: int = 2
    device: str = "auto"
    threshold: float = 0.5

    def __post_init__(self) -> None:
        unknown = [m for m in self.models if m not in MODELS]
        if unknown or not self.models:
            raise ValueError(f"unknown model(s) {', '.join(unknown) or '(none given)'}; use {', '.join(MODELS)}")
        if self.stops < 2:
            raise ValueError(f"need at least 2 stops (training and held-out), got {self.stops}")
        if self.epochs < 1:
            raise ValueError(f"need at least 1 epoch, got {self.epochs}")
        if self.points < 16:
            raise ValueError(f"PointNet++ needs at least 16 points per cloud, got {self.points}")


@dataclass
class TableEntry:
    """One row: a model trained and measured on one source. metrics: segmentation_metrics of the
    held-out stops; paper_code: paper_code_metrics of the same; target, probability, valid: (N, H, W)
    of the held-out samples (for PR curves); colour: (N, H, W, 3) uint8 of the same, for overlays (None
    without a colour stream); holes: the held-out strawberry pixels without depth (left out of the
    metrics); strawberry_weight: the strawberry class's cross-entropy weight it was trained with."""

    source: str
    model: str
    device_model: str
    paper_row: Optional[str]
    train_frames: int
    test_frames: int
    seconds: float
    metrics: dict
    target: np.ndarray = field(repr=False)
    probability: np.ndarray = field(repr=False)
    valid: np.ndarray = field(repr=False)
    paper_code: dict
    colour: Optional[np.ndarray] = field(default=None, repr=False)
    holes: int = 0
    strawberry_weight: float = float("nan")

    @property
    def paper(self) -> Optional[tuple[float, float, float, float]]:
        return PAPER.get((self.paper_row, self.model)) if self.paper_row else None


@dataclass
class SourceData:
    """A source captured once: samples with every feature the models take, and the held-out split."""

    source: ShapeSource
    device_model: str
    data: SegmentationDataset
    has_colour: bool


def truth_frame(frame: RGBDFrame) -> RGBDFrame:
    """The frame with its depth replaced by the noise-free truth depth (device units, 0 = nothing)."""
    if frame.truth is None:
        raise ValueError("truth source: the camera gives no ground truth; use an emulated:// camera")
    return dataclasses.replace(frame, depth=depth_units(frame.truth.depth, frame.depth_scale))


def capture_source(source: ShapeSource, positions: Sequence[float], config: TableConfig,
                   progress: bool = True) -> SourceData:
    """Capture one frame per stop and make the samples (9 channels when the source has colour, else 6)."""
    samples, model, colour = [], "", True
    for i, frame in tqdm(source_stops(source, positions), total=len(positions), desc=f"capturing {source.name}",
                         unit="stop", disable=not progress, leave=False):
        if source.truth:
            frame = truth_frame(frame)
        model = frame.device.model
        colour = colour and frame.color is not None
        samples.append((i, frame))
    if not samples:
        raise ValueError(f"{source.name}: no frames captured")
    features = "pts+norm+rgb" if colour else "pts+norm"
    made = [make_sample(f, features, config.size, config.all_fruit) for _, f in samples]
    stops = [i for i, _ in samples]
    data = SegmentationDataset(made, features, stops, augment=True, seed=config.seed)
    return SourceData(source, model, data, colour)


def with_features(data: SegmentationDataset, features: str) -> SegmentationDataset:
    """The dataset's samples keeping the first channels that make `features` (they nest: pts+norm are
    the first 6 of pts+norm+rgb)."""
    c = feature_channels(features)
    samples = [dict(s, cloud=s["cloud"][:c]) for s in data.samples]
    return SegmentationDataset(samples, features, data.stops, data.augment, data.seed)


def train_and_measure(captured: SourceData, name: str, config: TableConfig, checkpoints: Path,
                      progress: bool = True) -> TableEntry:
    """Train model `name` on the source's training stops and measure it on the held-out ones."""
    kind, features = MODELS[name]
    train_set, test_set = split_by_stop(with_features(captured.data, features), config.train_fraction)
    tc = TrainConfig(model=kind, features=features, width=config.width, size=config.size,
                     all_fruit=config.all_fruit, epochs=config.epochs, batch_size=config.batch_size,
                     lr=config.lr, seed=config.seed, device=config.device, points=config.points,
                     class_weight=config.class_weight)
    path = checkpoints / f"{slug(captured.source.name)}_{slug(name)}.pt"
    t0 = time.perf_counter()
    train(train_set, tc, path, progress=progress)
    seconds = time.perf_counter() - t0
    device = pick_device(config.device)
    model = load_model(path, device)
    target, prob, valid = predict_dataset(model, test_set, device)
    m = segmentation_metrics(target, (prob > config.threshold).astype(np.int64), prob, valid)
    colour = None
    if captured.has_colour:
        colour = np.stack([np.clip(s["cloud"][6:9].transpose(1, 2, 0) * 255, 0, 255).astype(np.uint8)
                           for s in split_by_stop(captured.data, config.train_fraction)[1].samples])
    return TableEntry(source=captured.source.name, model=name, device_model=captured.device_model,
                      paper_row=paper_counterpart(captured.source, captured.device_model),
                      train_frames=len(train_set), test_frames=len(test_set), seconds=seconds, metrics=m,
                      target=target, probability=prob, valid=valid, colour=colour,
                      holes=sum(int(s.get("holes", 0)) for s in test_set.samples),
                      paper_code=paper_code_metrics(target, prob, valid, config.threshold),
                      strawberry_weight=float(loss_weights(train_set, tc)[1]))


def paper_table(config: TableConfig = TableConfig(), sources: Sequence[str] = SOURCES,
                checkpoints: str | Path = "paper-table/checkpoints", progress: bool = True) -> list[TableEntry]:
    """Every model of config.models trained and measured on every source; one entry per pair, in
    source order. checkpoints: folder for the trained models (one file per source and model)."""
    if not sources:
        raise ValueError("name at least one source: a camera URI, or truth")
    positions = stop_positions(config.start, config.step, config.stops)
    parsed = [parse_source(s, config.seed) for s in sources]
    checkpoints = Path(checkpoints)
    entries = []
    with tqdm(total=len(parsed) * len(config.models), desc="paper table", unit="model", disable=not progress) as bar:
        for source in parsed:
            captured = capture_source(source, positions, config, progress)
            for name in config.models:
                bar.set_postfix_str(f"{source.name} {name}")
                if MODELS[name][1].endswith("rgb") and not captured.has_colour:
                    bar.update(1)
                    continue                  # no colour stream: no CNN3D_C row for this source
                entry = train_and_measure(captured, name, config, checkpoints, progress)
                entries.append(entry)
                bar.update(1)
                if progress:
                    tqdm.write(format_entry(entry))
    return entries


def slug(text: str) -> str:
    """A file-name-safe form of a source or model name."""
    text = re.sub(r"^emulated://", "", text)
    return re.sub(r"[^A-Za-z0-9]+", "_", text.replace("++", "pp")).strip("_").lower()


# --- reporting ----------------------------------------------------------------------------------

def errors(metrics: dict) -> tuple[int, int, int]:
    """(false negatives, false positives, valid points) of a segmentation's metrics: held-out valid
    points of strawberry predicted as background, and of background predicted as strawberry."""
    confusion = metrics["confusion"]            # rows truth, columns prediction; 1 = strawberry
    return int(confusion[1, 0]), int(confusion[0, 1]), int(metrics["points"])


def table_rows(entries: Sequence[TableEntry]) -> list[dict]:
    """One dict per entry: source, model, frames, our Acc %, kappa, mean IoU, AUC, false negatives
    and false positives (counts, and % of the held-out valid points), the strawberry pixels without
    depth (holes) and the false negatives with them counted as missed (% of the same points), the
    figures as the paper's code counts them (paper_code_*: Acc %, kappa, strawberry IoU, AUC, the share
    of strawberry points missed and of background points marked, in %), and the paper's figures."""
    rows = []
    for e in entries:
        m, p, c = e.metrics, e.paper, e.paper_code
        fn, fp, points = errors(m)
        rows.append(dict(source=e.source, device=e.device_model, model=e.model, paper_row=e.paper_row or "",
                         train_frames=e.train_frames, test_frames=e.test_frames,
                         accuracy=100 * m["accuracy"], kappa=m["kappa"], mean_iou=m["mean_iou"], auc=m["auc"],
                         strawberry_iou=float(m["iou"][1]), false_negatives=fn, false_positives=fp,
                         valid_points=points, fn_percent=100.0 * fn / points, fp_percent=100.0 * fp / points,
                         holes=e.holes, fn_holes_percent=100.0 * (fn + e.holes) / points,
                         train_seconds=e.seconds, strawberry_weight=e.strawberry_weight,
                         paper_code_accuracy=100 * c["accuracy"], paper_code_kappa=c["kappa"],
                         paper_code_iou=c["iou"], paper_code_auc=c["auc"],
                         paper_code_missed_percent=100 * (1 - c["recall"]),
                         paper_code_marked_percent=100 * c["fpr"],
                         paper_accuracy=p[0] if p else None, paper_kappa=p[1] if p else None,
                         paper_mean_iou=p[2] if p else None, paper_auc=p[3] if p else None))
    return rows


def format_entry(e: TableEntry) -> str:
    m = e.metrics
    fn, fp, points = errors(m)
    return (f"{e.source:34s} {e.model:10s} Acc {100 * m['accuracy']:6.2f} %  kappa {m['kappa']:.3f}  "
            f"mean IoU {m['mean_iou']:.3f}  AUC {m['auc']:.3f}  FN {100 * fn / points:.2f} %  "
            f"FP {100 * fp / points:.2f} %  (as the paper's code counts: kappa {e.paper_code['kappa']:.3f}, IoU "
            f"{e.paper_code['iou']:.3f}; {e.train_frames} train / {e.test_frames} test frames, {e.seconds:.0f} s)")


def _num(v: Optional[float], digits: int = 2) -> str:
    return "—" if v is None or (isinstance(v, float) and np.isnan(v)) else f"{v:.{digits}f}"


def _paper_cells(row: dict) -> str:
    """The paper's row name and its four figures, as Markdown cells."""
    return " | ".join([row["paper_row"] or "—"] + [_num(row[k]) for k in ("paper_accuracy", "paper_kappa",
                                                                          "paper_mean_iou", "paper_auc")])


def ordering(entries: Sequence[TableEntry], model: str = "CNN3D", metric: str = "kappa") -> Optional[str]:
    """Whether paper-sim > ToF > stereo holds for `model` by `metric` (each simulated source above every
    ToF one, each ToF above every stereo one): a sentence, or None when a kind is missing."""
    by_row: dict[str, list[tuple[str, float]]] = {}
    for e in entries:
        if e.model == model and e.paper_row:
            kind = "paper-sim" if e.paper_row in SIMULATED else e.paper_row
            by_row.setdefault(kind, []).append((e.source, float(e.metrics[metric])))
    if not all(k in by_row for k in ("paper-sim", "ToF", "stereo")):
        return None
    sim, tof, stereo = (by_row[k] for k in ("paper-sim", "ToF", "stereo"))
    holds = min(v for _, v in sim) > max(v for _, v in tof) and min(v for _, v in tof) > max(v for _, v in stereo)
    values = "; ".join(f"{s} {v:.3f}" for s, v in sim + tof + stereo)
    return (f"{model} {metric}: paper-sim > ToF > stereo {'holds' if holds else 'does not hold'} ({values}).")


def error_kinds(entries: Sequence[TableEntry], model: str = "CNN3D", holes: bool = False) -> Optional[str]:
    """Which error each source's `model` makes most, false negatives or false positives (the paper:
    stereo misses fruit, ToF sees fruit that is not there): a sentence, or None without the model.
    holes: count the strawberry pixels without depth as false negatives too."""
    parts = []
    for e in entries:
        if e.model == model:
            fn, fp, _ = errors(e.metrics)
            fn += e.holes if holes else 0
            parts.append(f"{e.source} {'FP > FN' if fp > fn else 'FN > FP' if fn > fp else 'FP = FN'}"
                         f" (FP {fp}, FN {fn} points)")
    if not parts:
        return None
    reading = ", the strawberry pixels without depth counted as missed" if holes else ""
    return f"{model} errs mostly by{reading}: " + "; ".join(parts) + "."


def error_leaders(entries: Sequence[TableEntry], model: str = "CNN3D") -> Optional[str]:
    """On which source `model` misses the largest share of the strawberry points, and on which it marks
    the largest share of the background as strawberry, as the paper's code counts them (1 − its "TPS",
    and its "FPS"; the paper saw stereo "increasing False Negatives", ToF "increasing False
    Positives"): a sentence, or None with fewer than two sources."""
    rows = [(e.source, 1 - e.paper_code["recall"], e.paper_code["fpr"]) for e in entries
            if e.model == model and np.isfinite(e.paper_code["recall"])]
    if len(rows) < 2:
        return None
    missed, marked = max(rows, key=lambda r: r[1]), max(rows, key=lambda r: r[2])
    return (f"{model}, as the paper's code counts: the most strawberry points missed on {missed[0]} "
            f"({100 * missed[1]:.1f} % of them), the most background marked as strawberry on {marked[0]} "
            f"({100 * marked[2]:.2f} % of it).")


def format_table(entries: Sequence[TableEntry]) -> str:
    """The segmentation table as Markdown, the paper's figures beside ours, then the same entries as the
    paper's code counts them (paper_code_metrics). FN, FP: held-out valid points of strawberry segmented
    as background, and of background segmented as strawberry, in % of all held-out valid points; FN +
    holes: FN with the strawberry pixels without depth, in % of the same."""
    lines = ["| source | model | train / test frames | Acc [%] | κ | mean IoU | AUC | FN [%] | FP [%] | "
             "FN + holes [%] | paper row | paper Acc [%] | paper κ | paper mean IoU | paper AUC |",
             "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|"]
    rows = table_rows(entries)
    for r in rows:
        lines.append(f"| {r['source']} | {r['model']} | {r['train_frames']} / {r['test_frames']} | "
                     f"{_num(r['accuracy'])} | {_num(r['kappa'])} | {_num(r['mean_iou'])} | {_num(r['auc'])} | "
                     f"{_num(r['fn_percent'])} | {_num(r['fp_percent'])} | {_num(r['fn_holes_percent'])} | "
                     f"{_paper_cells(r)} |")
    notes = [s for s in (ordering(entries, m, "kappa") for m in MODELS) if s]
    notes += [s for s in (error_kinds(entries, m, holes) for m in MODELS for holes in (False, True)) if s]
    legend = ("\nFN, FP: held-out valid points of strawberry segmented as background (false negatives) and "
              "of background segmented as strawberry (false positives), in % of all held-out valid points; "
              "FN + holes: the false negatives with the strawberry pixels that have no depth counted as missed "
              "too (the paper's evaluation code leaves those pixels out, as the figures above do), in % of the "
              "same points; counts in table.csv.\n")
    code = ["\n## As the paper's evaluation code counts\n",
            "Each held-out cloud on its points with depth, then the mean over the clouds; κ with the code's "
            "expected accuracy (P·TP + N·TN) / n²; IoU of the strawberry class alone (the paper's \"mean "
            "IoU\"); AUC under the mean precision and recall at probabilities 0.5 to 0.9; missed: strawberry "
            "points segmented as background, in % of the strawberry points; marked: background points "
            "segmented as strawberry, in % of the background (segmentation.metrics.paper_code_metrics).\n",
            "| source | model | Acc [%] | κ | IoU | AUC | missed [%] | marked [%] | paper row | paper Acc [%] | "
            "paper κ | paper mean IoU | paper AUC |",
            "|---|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for r in rows:
        code.append(f"| {r['source']} | {r['model']} | {_num(r['paper_code_accuracy'])} | "
                    f"{_num(r['paper_code_kappa'])} | {_num(r['paper_code_iou'])} | {_num(r['paper_code_auc'])} | "
                    f"{_num(r['paper_code_missed_percent'], 1)} | {_num(r['paper_code_marked_percent'])} | "
                    f"{_paper_cells(r)} |")
    code_notes = [s for s in (error_leaders(entries, m) for m in MODELS) if s]
    return ("\n".join(lines) + "\n" + legend + "".join(f"\n{s}\n" for s in notes) + "\n".join(code) + "\n"
            + "".join(f"\n{s}\n" for s in code_notes))


def write_table_csv(entries: Sequence[TableEntry], path: str | Path) -> Path:
    path = Path(path)
    rows = table_rows(entries)
    if not rows:
        raise ValueError("no table entries to write")
    columns = list(rows[0])
    with path.open("w", newline="") as f:
        writer = csv.DictWriter(f, fieldnames=columns)
        writer.writeheader()
        for r in rows:
            writer.writerow({k: ("" if v is None else f"{v:.4f}" if isinstance(v, float) else v)
                             for k, v in r.items()})
    return path


def pr_curves_plot(entries: Sequence[TableEntry], path: str | Path) -> Path:
    """One panel per model, one strawberry precision-recall curve per source (held-out points)."""
    models = [m for m in MODELS if any(e.model == m for e in entries)]
    fig = Figure(figsize=(5 * len(models), 4.2), dpi=100)
    axes = fig.subplots(1, len(models), squeeze=False)
    for ax, model in zip(axes[0], models):
        for e in entries:
            if e.model != model:
                continue
            t = e.target[e.valid] == 1
            if not t.any():
                continue
            precision, recall, _ = precision_recall_curve(t, e.probability[e.valid])
            ax.step(recall, precision, where="post", label=f"{e.source} (AUC {e.metrics['auc']:.2f})")
        ax.set(xlabel="recall", ylabel="precision", xlim=(0, 1), ylim=(0, 1.02), title=f"{model}, held-out stops")
        ax.legend(loc="upper right", fontsize=7)
    fig.tight_layout()
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path)
    return path


def write_overlays(entry: TableEntry, folder: str | Path, count: int, threshold: float = 0.5) -> list[Path]:
    """Pictures of the first `count` held-out frames: colour (when there is one) beside the overlay
    (TP green, FP orange, FN purple, TN grey, no depth black), twice the grid size."""
    paths = []
    for i in range(min(count, len(entry.target))):
        pred = entry.probability[i] > threshold
        pic = overlay(pred, entry.valid[i], np.where(entry.valid[i], entry.target[i], 0))
        if entry.colour is not None:
            pic = np.hstack([entry.colour[i], pic])
        pic = cv2.resize(pic, (2 * pic.shape[1], 2 * pic.shape[0]), interpolation=cv2.INTER_NEAREST)
        path = Path(folder) / f"{slug(entry.source)}_{slug(entry.model)}_{i}.png"
        write_png(path, pic)
        paths.append(path)
    return paths


def write_report(entries: Sequence[TableEntry], out: str | Path, config: TableConfig = TableConfig(),
                 command: str = "", seconds: Optional[float] = None) -> list[Path]:
    """table.md (with the settings and the command), table.csv, pr_curves.png and overlays/*.png in `out`."""
    if not entries:
        raise ValueError("no table entries to write")
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    head = ["# Segmentation on emulated sensors, beside the paper's table", ""]
    if command:
        head += [f"Command: `{command}`", ""]
    head += [f"Farm seed {config.seed}, {config.stops} stops from {config.start} m every {config.step} m; "
             f"first {round(100 * config.train_fraction)} % of the stops trained on, the rest held out. "
             f"Grid {config.size[0]}x{config.size[1]}, CNN3D width {config.width}, {config.epochs} epochs, "
             f"batch {config.batch_size}, PointNet++ trained on {config.points} points per cloud; strawberry "
             f"loss weight {f'{config.class_weight:g}' if config.class_weight else 'from the strawberry fraction'}."
             + (f" Wall time {seconds / 60:.1f} min." if seconds is not None else ""), ""]
    md = out / "table.md"
    md.write_text("\n".join(head) + "\n" + format_table(entries))
    paths = [md, write_table_csv(entries, out / "table.csv"), pr_curves_plot(entries, out / "pr_curves.png")]
    for e in entries:
        paths += write_overlays(e, out / "overlays", config.overlays, config.threshold)
    return paths
