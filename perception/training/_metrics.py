"""Segmentation scores: confusion matrix, per-class IoU, mIoU (numpy only, no torch).

IoU of class c = TP / (TP + FP + FN) over all pixels of a set of frames (pixels labelled -1 are
ignored). mIoU is the mean over the classes that occur in the ground truth of that set; a class
that is predicted but absent from the truth has no IoU of its own, but its false positives lower
the IoU of the classes they were taken from.
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from dataclasses import dataclass

import numpy as np

from .._classes import CLASS_NAMES, NUM_CLASSES
from .._errors import InputError

__all__ = ["SegmentationScores", "confusion_matrix", "evaluate_segmenter", "scores_from_confusion"]


def confusion_matrix(pred: np.ndarray, target: np.ndarray, num_classes: int = NUM_CLASSES) -> np.ndarray:
    """Pixel counts by (true class, predicted class).

    Parameters
    ----------
    pred, target : (H, W) int ndarray
        Class ids; target pixels < 0 are ignored.

    Returns
    -------
    (num_classes, num_classes) int64 ndarray
        Row = truth, column = prediction.
    """
    pred, target = np.asarray(pred), np.asarray(target)
    if pred.shape != target.shape:
        raise InputError(f"prediction shape {pred.shape} differs from the target's {target.shape}")
    ok = (target >= 0) & (target < num_classes) & (pred >= 0) & (pred < num_classes)
    idx = target[ok].astype(np.int64) * num_classes + pred[ok].astype(np.int64)
    return np.bincount(idx, minlength=num_classes * num_classes).reshape(num_classes, num_classes)


@dataclass(frozen=True)
class SegmentationScores:
    """Scores of a model on a set of frames.

    Attributes
    ----------
    confusion : (25, 25) int64 ndarray
        Pixels by (truth, prediction).
    iou : (25,) float64 ndarray
        Per-class IoU; NaN for classes absent from the truth.
    miou : float
        Mean of ``iou`` over the classes present in the truth.
    pixel_accuracy : float
        Fraction of labelled pixels predicted right.
    frames : int
        Number of frames scored.
    """

    confusion: np.ndarray
    iou: np.ndarray
    miou: float
    pixel_accuracy: float
    frames: int

    def per_class(self) -> dict[str, float]:
        """IoU by class name, for the classes present in the truth."""
        return {CLASS_NAMES[i]: float(v) for i, v in enumerate(self.iou) if np.isfinite(v)}

    def to_dict(self) -> dict[str, object]:
        """A JSON-ready summary (no confusion matrix)."""
        return {
            "frames": self.frames,
            "miou": round(self.miou, 4),
            "pixel_accuracy": round(self.pixel_accuracy, 4),
            "iou": {k: round(v, 4) for k, v in self.per_class().items()},
        }

    def table(self) -> str:
        """A Markdown table: class, share of truth pixels, IoU."""
        share = self.confusion.sum(axis=1) / max(1, self.confusion.sum())
        lines = ["| class | pixels % | IoU |", "|---|---:|---:|"]
        for i in np.flatnonzero(np.isfinite(self.iou)):
            lines.append(f"| {CLASS_NAMES[i]} | {100 * share[i]:.1f} | {self.iou[i]:.3f} |")
        lines.append(f"| **mIoU** ({self.frames} frames) | | **{self.miou:.3f}** |")
        lines.append(f"| pixel accuracy | | {self.pixel_accuracy:.3f} |")
        return "\n".join(lines)


def scores_from_confusion(confusion: np.ndarray, *, frames: int = 0) -> SegmentationScores:
    """Per-class IoU, mIoU and pixel accuracy from a (K, K) confusion matrix (row = truth)."""
    cm = np.asarray(confusion, dtype=np.int64)
    tp = np.diag(cm).astype(np.float64)
    truth, predicted = cm.sum(axis=1), cm.sum(axis=0)
    with np.errstate(invalid="ignore", divide="ignore"):
        iou = np.where(truth > 0, tp / (truth + predicted - tp), np.nan)
    present = np.isfinite(iou)
    miou = float(iou[present].mean()) if present.any() else float("nan")
    total = cm.sum()
    acc = float(tp.sum() / total) if total else float("nan")
    return SegmentationScores(cm, iou, miou, acc, frames)


def evaluate_segmenter(
    segmenter: object, samples: Sequence[object] | Iterable[object], *, batch: int = 4
) -> SegmentationScores:
    """Score a :class:`perception.Segmenter` on labelled samples (objects with ``rgb`` and ``label``).

    Each frame is segmented at its own size, exactly as inference does.
    """
    samples = list(samples)
    if not samples:
        raise InputError("no samples to evaluate")
    cm = np.zeros((NUM_CLASSES, NUM_CLASSES), dtype=np.int64)
    for start in range(0, len(samples), batch):
        chunk = samples[start : start + batch]
        segs = segmenter.predict([s.rgb for s in chunk])  # type: ignore[attr-defined]
        for s, seg in zip(chunk, segs, strict=True):
            cm += confusion_matrix(seg.class_id, s.label)
    return scores_from_confusion(cm, frames=len(samples))
