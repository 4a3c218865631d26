"""Segmentation metrics with their standard definitions (scikit-learn), over valid points only.

accuracy = (TP + TN) / all; IoU per class = TP / (TP + FP + FN) from the confusion matrix summed over
every sample, mean IoU = its mean over classes; Cohen's kappa = (p_o - p_e) / (1 - p_e) with p_e from
the marginals of the same confusion matrix (sklearn.metrics.cohen_kappa_score); AUC = area under the
precision-recall curve of the strawberry class (average precision, sklearn.metrics.average_precision_score).

`paper_code_metrics` gives the same figures as the paper's published evaluation computes them, per
cloud and then averaged, so that a table can stand beside the paper's like for like.
"""
from __future__ import annotations

from typing import Sequence

import numpy as np
from sklearn import metrics as skm


def segmentation_metrics(target: np.ndarray, predicted: np.ndarray, probability: np.ndarray | None = None,
                         valid: np.ndarray | None = None, num_classes: int = 2,
                         positive: int = 1) -> dict:
    """Accuracy, per-class and mean IoU, Cohen's kappa and PR-AUC of a segmentation.

    target, predicted: integer class ids of any (equal) shape, e.g. (N, H, W). probability: the score of
    class `positive` per point (same shape), needed for the AUC (None gives auc = NaN). valid: bool mask of
    the points to count (no-data points are left out). Returns dict(accuracy, iou (num_classes,) array,
    mean_iou, kappa, auc, confusion (num_classes, num_classes) array: rows truth, columns prediction,
    points).
    """
    target = np.asarray(target)
    predicted = np.asarray(predicted)
    if target.shape != predicted.shape:
        raise ValueError(f"target {target.shape} and prediction {predicted.shape} differ in shape")
    mask = np.ones(target.shape, bool) if valid is None else np.asarray(valid, bool)
    if mask.shape != target.shape:
        raise ValueError(f"valid mask {mask.shape} does not match the target {target.shape}")
    t = target[mask].astype(np.int64).ravel()
    p = predicted[mask].astype(np.int64).ravel()
    if t.size == 0:
        raise ValueError("no valid points to evaluate")
    for name, a in (("target", t), ("prediction", p)):
        if a.min() < 0 or a.max() >= num_classes:
            raise ValueError(f"{name} holds class ids outside 0..{num_classes - 1}")
    labels = np.arange(num_classes)
    confusion = skm.confusion_matrix(t, p, labels=labels)
    with np.errstate(invalid="ignore", divide="ignore"):
        tp = np.diag(confusion).astype(np.float64)
        iou = tp / (confusion.sum(0) + confusion.sum(1) - tp)
    # Kappa is undefined (0/0) when truth and prediction are both one class; count perfect agreement as 1.
    if np.unique(np.concatenate([t, p])).size == 1:
        kappa = 1.0
    else:
        kappa = float(skm.cohen_kappa_score(t, p, labels=labels))
    auc = float("nan")
    if probability is not None:
        prob = np.asarray(probability, dtype=np.float64)
        if prob.shape != target.shape:
            raise ValueError(f"probability {prob.shape} does not match the target {target.shape}")
        positives = t == positive
        if positives.any():
            auc = float(skm.average_precision_score(positives, prob[mask].ravel()))
    return dict(accuracy=float(skm.accuracy_score(t, p)), iou=iou, mean_iou=float(np.nanmean(iou)),
                kappa=kappa, auc=auc, confusion=confusion, points=int(t.size))


# The strawberry probabilities at which the paper's evaluation reads its precision-recall curve.
PAPER_CODE_THRESHOLDS = tuple(round(0.5 + 0.05 * i, 2) for i in range(9))      # 0.5, 0.55, ..., 0.9


def paper_code_metrics(target: Sequence[np.ndarray], probability: Sequence[np.ndarray], valid: Sequence[np.ndarray],
                       threshold: float = 0.5, positive: int = 1) -> dict:
    """The metrics as the paper's published evaluation code computes them (github.com/lelouedec/
    PhD_3DPerception, com_elec_agri/test.py and metrics.py), which differ from the standard ones:

    - each cloud is measured on its own points with depth (the code drops points at (0, 0, 0), as the
      product's invalid points are), and the figures are means over the clouds;
    - kappa = (p_o − p_e) / (1 − p_e + 5·10⁻⁶) with p_e = (P·TP + N·TN) / n², P and N the cloud's
      strawberry and background points: Cohen's p_e takes the predicted marginals, (P·P̂ + N·N̂) / n²,
      where this takes the correct predictions;
    - IoU: of the strawberry class alone, TP / (TP + FP + FN); the paper's "mean IoU" is its mean over
      the clouds, not over the classes;
    - recall TP / (TP + FN) and false-positive rate FP / (FP + TN): the code's "TPS" and "FPS" (which
      it prints only after its threshold sweep, at the last, 0.9; here at `threshold`, as the rest);
    - AUC: the area, by trapezoids, under the clouds' mean precision against their mean recall at the
      probabilities PAPER_CODE_THRESHOLDS, with (recall 1, precision 0) and (recall 0, precision 1)
      added at the ends.

    A point is strawberry where its probability is >= threshold. The code tests the network's raw
    strawberry output there (its CNN3D ends without a softmax, though the variable is named so); this
    tests the softmax probability, as every other metric here does. Where a ratio is 0/0 in a cloud,
    the curve's precision and recall count 0, as the code's small added denominators make them; IoU,
    recall and false-positive rate leave that cloud out of their mean (the code's mean would be NaN).
    target, probability, valid: the clouds' class ids, strawberry scores and points with depth, each an
    (N, H, W) array or a sequence of N per-cloud arrays (clouds may differ in size).
    Returns dict(accuracy, kappa, iou, recall, fpr, auc: floats, NaN where no cloud gives one; clouds:
    the clouds with points)."""
    if not len(target) == len(probability) == len(valid):
        raise ValueError(f"{len(target)} targets, {len(probability)} probabilities and {len(valid)} masks: give one "
                         "of each per cloud")
    clouds = []
    for i, (t, p, v) in enumerate(zip(target, probability, valid)):
        t, p, v = np.asarray(t), np.asarray(p, np.float64), np.asarray(v, bool)
        if not t.shape == p.shape == v.shape or t.ndim < 1:
            raise ValueError(f"cloud {i}: target {t.shape}, probability {p.shape} and valid {v.shape} differ in shape "
                             "(give (N, ...) clouds)")
        if v.any():
            clouds.append((t[v] == positive, p[v]))
    if not clouds:
        raise ValueError("no valid points to evaluate")

    def nanmean(values: list) -> float:
        kept = [v for v in values if np.isfinite(v)]
        return float(np.mean(kept)) if kept else float("nan")

    def ratio(a: float, b: float, empty: float = float("nan")) -> float:
        return a / b if b else empty

    def counts(truth: np.ndarray, score: np.ndarray, at: float) -> tuple[int, int, int, int]:
        predicted = score >= at
        tp, fp = int((truth & predicted).sum()), int((~truth & predicted).sum())
        return tp, fp, int((truth & ~predicted).sum()), int((~truth & ~predicted).sum())

    figures: dict[str, list] = {k: [] for k in ("accuracy", "kappa", "iou", "recall", "fpr")}
    for truth, score in clouds:
        tp, fp, fn, tn = counts(truth, score, threshold)
        n, positives, negatives = truth.size, tp + fn, fp + tn
        expected = (positives * tp + negatives * tn) / n ** 2          # the code's "expected accuracy"
        figures["accuracy"].append((tp + tn) / n)
        figures["kappa"].append(((tp + tn) / n - expected) / (1 - expected + 5e-6))      # the code's 5e-6
        figures["iou"].append(ratio(tp, tp + fp + fn))
        figures["recall"].append(ratio(tp, tp + fn))
        figures["fpr"].append(ratio(fp, fp + tn))
    precision, recall = [0.0], [1.0]
    for at in PAPER_CODE_THRESHOLDS:
        c = [counts(truth, score, at) for truth, score in clouds]
        precision.append(float(np.mean([ratio(tp, tp + fp, 0.0) for tp, fp, _, _ in c])))
        recall.append(float(np.mean([ratio(tp, tp + fn, 0.0) for tp, _, fn, _ in c])))
    precision.append(1.0)
    recall.append(0.0)
    return dict({k: nanmean(v) for k, v in figures.items()}, auc=float(skm.auc(recall, precision)) + 0.0,
                clouds=len(clouds))        # + 0.0: no −0.0


def format_metrics(m: dict) -> str:
    """One line, as the paper's table: Acc %, kappa, mean IoU, AUC."""
    return (f"Acc {100 * m['accuracy']:.2f} %  kappa {m['kappa']:.3f}  mean IoU {m['mean_iou']:.3f}  "
            f"IoU(strawberry) {m['iou'][1]:.3f}  AUC {m['auc']:.3f}")
