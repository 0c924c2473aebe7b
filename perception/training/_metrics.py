"""Segmentation scores: confusion matrix, per-class IoU, mIoU (numpy only, no torch).

IoU of class c = TP / (TP + FP + FN) over all pixels of a set of frames (pixels labelled -1 are
ignored). mIoU is the mean over the classes that occur in the ground truth of that set; a class
that is predicted but absent from the truth has no IoU of its own, but its false positives lower
the IoU of the classes they were taken from.

Two class sets: RUGD's 25 (frames labelled in RUGD classes: RUGD, renders) and the six coarse
classes of :data:`perception.training.COARSE_NAMES` (any frame, YCOR's included: predictions and
targets are both mapped onto them; a ``void`` prediction counts as ``none``, a miss).
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from dataclasses import dataclass

import numpy as np

from .._classes import CLASS_NAMES, NUM_CLASSES
from .._errors import InputError
from ._targets import COARSE_NAMES, coarse_of_prediction, coarse_of_target

__all__ = [
    "SegmentationScores",
    "coarse_confusion",
    "confusion_matrix",
    "evaluate_segmenter",
    "scores_from_confusion",
]

#: Names of the coarse confusion's rows and columns: the six coarse classes and ``none``.
COARSE_TABLE = (*COARSE_NAMES, "none")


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
    confusion : (K, K) int64 ndarray
        Pixels by (truth, prediction); K = 25 (RUGD) or 7 (coarse + none).
    iou : (K,) float64 ndarray
        Per-class IoU; NaN for classes absent from the truth.
    miou : float
        Mean of ``iou`` over the classes present in the truth.
    pixel_accuracy : float
        Fraction of labelled pixels predicted right.
    frames : int
        Number of frames scored.
    names : tuple of str
        Class name of each row.
    """

    confusion: np.ndarray
    iou: np.ndarray
    miou: float
    pixel_accuracy: float
    frames: int
    names: tuple[str, ...] = CLASS_NAMES

    def per_class(self) -> dict[str, float]:
        """IoU by class name, for the classes present in the truth."""
        return {self.names[i]: float(v) for i, v in enumerate(self.iou) if np.isfinite(v)}

    def confusions(self, top: int = 3) -> dict[str, list[tuple[str, float]]]:
        """Per true class, the ``top`` classes its pixels are most often taken for, with the share of them."""
        out = {}
        for i in np.flatnonzero(self.confusion.sum(axis=1)):
            row = self.confusion[i].astype(np.float64) / self.confusion[i].sum()
            row[i] = 0
            order = [j for j in np.argsort(-row, kind="stable")[:top] if row[j] > 0]
            out[self.names[i]] = [(self.names[j], float(row[j])) for j in order]
        return out

    def to_dict(self) -> dict[str, object]:
        """A JSON-ready summary (no confusion matrix)."""
        return {
            "frames": self.frames,
            "miou": round(self.miou, 4),
            "pixel_accuracy": round(self.pixel_accuracy, 4),
            "iou": {k: round(v, 4) for k, v in self.per_class().items()},
            "confused_with": {
                k: {n: round(v, 3) for n, v in c if v >= 0.01} for k, c in self.confusions().items()
            },
        }

    def table(self) -> str:
        """A Markdown table: class, share of truth pixels, IoU."""
        share = self.confusion.sum(axis=1) / max(1, self.confusion.sum())
        conf = self.confusions()
        lines = ["| class | pixels % | IoU | most often taken for |", "|---|---:|---:|---|"]
        for i in np.flatnonzero(np.isfinite(self.iou)):
            taken = ", ".join(f"{n} {100 * v:.0f} %" for n, v in conf.get(self.names[i], []) if v >= 0.01)
            lines.append(f"| {self.names[i]} | {100 * share[i]:.1f} | {self.iou[i]:.3f} | {taken} |")
        lines.append(f"| **mIoU** ({self.frames} frames) | | **{self.miou:.3f}** | |")
        lines.append(f"| pixel accuracy | | {self.pixel_accuracy:.3f} | |")
        return "\n".join(lines)


def coarse_confusion(pred: np.ndarray, target: np.ndarray) -> np.ndarray:
    """Pixel counts by (true coarse class, predicted coarse class), (7, 7) int64.

    Parameters
    ----------
    pred : (H, W) int ndarray
        Predicted RUGD ids (``void`` and -1 count as ``none``, index 6).
    target : (H, W) int ndarray
        Target ids (a RUGD class or a group); ignored where -1 or RUGD's ``void``.
    """
    p = coarse_of_prediction(pred)
    p[p < 0] = len(COARSE_NAMES)
    return confusion_matrix(p, coarse_of_target(target), num_classes=len(COARSE_TABLE))


def scores_from_confusion(
    confusion: np.ndarray, *, frames: int = 0, names: tuple[str, ...] | None = None
) -> SegmentationScores:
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
    if names is None:
        names = (
            CLASS_NAMES if len(cm) == NUM_CLASSES else COARSE_TABLE if len(cm) == len(COARSE_TABLE) else ()
        )
    if len(names) != len(cm):
        raise InputError(f"{len(names)} class names for a {len(cm)} x {len(cm)} confusion matrix")
    return SegmentationScores(cm, iou, miou, acc, frames, tuple(names))


def evaluate_segmenter(
    segmenter: object,
    samples: Sequence[object] | Iterable[object],
    *,
    classes: str = "rugd",
    batch: int = 4,
) -> SegmentationScores:
    """Score a :class:`perception.Segmenter` on labelled samples (objects with ``rgb`` and ``label``).

    Each frame is segmented at its own size, exactly as inference does, every pixel with its arg-max
    class (no abstention: the scores are of the classes, the confidence is scored apart).

    Parameters
    ----------
    classes : {"rugd", "coarse"}
        RUGD's 25 classes (targets that are groups are ignored) or the six coarse classes.
    """
    if classes not in ("rugd", "coarse"):
        raise InputError(f"classes must be 'rugd' or 'coarse', got {classes!r}")
    samples = list(samples)
    if not samples:
        raise InputError("no samples to evaluate")
    k = NUM_CLASSES if classes == "rugd" else len(COARSE_TABLE)
    cm = np.zeros((k, k), dtype=np.int64)
    for start in range(0, len(samples), batch):
        chunk = samples[start : start + batch]
        segs = segmenter.predict([s.rgb for s in chunk], abstain=False)  # type: ignore[attr-defined]
        for s, seg in zip(chunk, segs, strict=True):
            if classes == "rugd":
                cm += confusion_matrix(seg.class_id, s.label)
            else:
                cm += coarse_confusion(seg.class_id, s.label)
    return scores_from_confusion(cm, frames=len(samples))
