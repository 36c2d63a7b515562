"""COCO-style average precision for boxes and masks, in numpy.

Why our own
-----------
The default install has neither torch nor pycocotools, and the evaluation must score the
ONNX model as the system runs it (`YoloSegDetector`), not ultralytics' validator. The
definition is COCO's:

* per class, all predictions of the split sorted by score (descending, stable);
* per image and IoU threshold, each prediction in that order takes the still unmatched
  ground-truth instance of its class with which it has the highest IoU, if that IoU is at
  least the threshold (a true positive); otherwise it is a false positive;
* precision is made monotone (the running maximum from the right) and sampled at the 101
  recall points 0, 0.01, ..., 1 (0 beyond the highest recall reached); AP is their mean;
* mAP is the mean over the classes that have ground truth (a class with ground truth and no
  prediction scores 0); mAP50 at IoU 0.5, mAP50-95 the mean over 0.50:0.05:0.95.

Box IoU uses x1y1x2y2 boxes; mask IoU the pixel sets. (ultralytics' own validator samples
the same 101 points but interpolates the precision envelope, so its figures differ in the
second decimal.)
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from takeapart.perception.detector import box_iou

__all__ = [
    "IOU_THRESHOLDS",
    "Prediction",
    "GroundTruth",
    "mask_iou",
    "average_precision",
    "match_predictions",
    "evaluate_map",
    "mask_to_box",
]

IOU_THRESHOLDS = np.round(np.linspace(0.5, 0.95, 10), 2)


@dataclass(frozen=True)
class Prediction:
    class_id: int
    score: float
    box: np.ndarray  # (4,) x1y1x2y2
    mask: np.ndarray | None = None  # (H, W) bool


@dataclass(frozen=True)
class GroundTruth:
    class_id: int
    box: np.ndarray
    mask: np.ndarray | None = None


def mask_to_box(mask: np.ndarray) -> np.ndarray:
    """Tight box (corner-origin x1y1x2y2) of a binary mask; zeros when empty."""
    rows = np.flatnonzero(mask.any(axis=1))
    cols = np.flatnonzero(mask.any(axis=0))
    if rows.size == 0:
        return np.zeros(4)
    return np.array([cols[0], rows[0], cols[-1] + 1, rows[-1] + 1], dtype=np.float64)


def mask_iou(a: Sequence[np.ndarray], b: Sequence[np.ndarray]) -> np.ndarray:
    """IoU matrix (N, M) between two lists of same-sized binary masks."""
    if len(a) == 0 or len(b) == 0:
        return np.zeros((len(a), len(b)))
    A = np.stack([np.asarray(m, dtype=bool).ravel() for m in a]).astype(np.float32)
    B = np.stack([np.asarray(m, dtype=bool).ravel() for m in b]).astype(np.float32)
    inter = A @ B.T
    union = A.sum(axis=1)[:, None] + B.sum(axis=1)[None, :] - inter
    return np.where(union > 0, inter / np.maximum(union, 1e-12), 0.0).astype(np.float64)


def average_precision(tp: np.ndarray, n_gt: int) -> float:
    """COCO 101-point AP of predictions already sorted by decreasing score (``tp`` their
    true-positive flags) against ``n_gt`` ground-truth instances."""
    tp = np.asarray(tp, dtype=bool)
    if n_gt <= 0:
        return float("nan")
    if tp.size == 0:
        return 0.0
    ctp = np.cumsum(tp)
    cfp = np.cumsum(~tp)
    recall = ctp / n_gt
    precision = ctp / np.maximum(ctp + cfp, 1)
    envelope = np.maximum.accumulate(precision[::-1])[::-1]
    points = np.linspace(0.0, 1.0, 101)
    idx = np.searchsorted(recall, points, side="left")
    sampled = np.where(idx < len(envelope), envelope[np.minimum(idx, len(envelope) - 1)], 0.0)
    return float(sampled.mean())


def match_predictions(ious: np.ndarray, threshold: float) -> np.ndarray:
    """True-positive flags of predictions (rows of ``ious``, already sorted by decreasing
    score) against ground truth (columns): each takes the unmatched column of highest IoU,
    if at least ``threshold``."""
    n, m = ious.shape
    tp = np.zeros(n, dtype=bool)
    taken = np.zeros(m, dtype=bool)
    for i in range(n):
        if m == 0:
            break
        cand = np.where(taken, -1.0, ious[i])
        j = int(np.argmax(cand))
        if cand[j] >= threshold:
            tp[i] = True
            taken[j] = True
    return tp


def evaluate_map(
    images: Sequence[tuple[Sequence[Prediction], Sequence[GroundTruth]]],
    kind: str = "box",
    class_names: Sequence[str] | None = None,
    thresholds: Sequence[float] = tuple(IOU_THRESHOLDS),
) -> dict:
    """mAP50, mAP50-95 and the per-class APs over a list of (predictions, ground truth) per
    image. ``kind`` is "box" or "mask"."""
    if kind not in ("box", "mask"):
        raise ValueError(f"kind must be 'box' or 'mask', got {kind!r}")
    thresholds = np.asarray(thresholds, dtype=float)
    classes = sorted(
        {g.class_id for _, gts in images for g in gts}
        | {p.class_id for preds, _ in images for p in preds}
    )
    # per class: (score, image, tp flags per threshold) for every prediction
    per_class: dict[int, list[tuple[float, int, np.ndarray]]] = {c: [] for c in classes}
    n_gt = {c: 0 for c in classes}
    for k, (preds, gts) in enumerate(images):
        for c in classes:
            P = [p for p in preds if p.class_id == c]
            G = [g for g in gts if g.class_id == c]
            n_gt[c] += len(G)
            if not P:
                continue
            order = np.argsort([-p.score for p in P], kind="stable")
            P = [P[i] for i in order]
            if not G:
                ious = np.zeros((len(P), 0))
            elif kind == "box":
                ious = box_iou(np.stack([p.box for p in P]), np.stack([g.box for g in G]))
            else:
                ious = mask_iou([p.mask for p in P], [g.mask for g in G])
            flags = np.stack([match_predictions(ious, t) for t in thresholds], axis=1)
            for i, p in enumerate(P):
                per_class[c].append((float(p.score), k, flags[i]))
    ap = {}
    for c in classes:
        if n_gt[c] == 0:
            continue
        rows = per_class[c]
        order = np.argsort([-r[0] for r in rows], kind="stable")
        flags = (
            np.stack([rows[i][2] for i in order])
            if rows
            else np.zeros((0, len(thresholds)), dtype=bool)
        )
        ap[c] = np.array([average_precision(flags[:, t], n_gt[c]) for t in range(len(thresholds))])
    i50 = int(np.argmin(np.abs(thresholds - 0.5)))

    def name(c: int) -> str:
        return class_names[c] if class_names and c < len(class_names) else str(c)

    if not ap:
        return {"map50": float("nan"), "map50_95": float("nan"), "per_class": {}}
    return {
        "map50": float(np.mean([v[i50] for v in ap.values()])),
        "map50_95": float(np.mean([v.mean() for v in ap.values()])),
        "per_class": {
            name(c): {"ap50": float(v[i50]), "ap50_95": float(v.mean()), "instances": n_gt[c]}
            for c, v in ap.items()
        },
    }
