"""Calibrating the confidence on held-out frames: a temperature, then a threshold for a stated accuracy.

1. **Temperature scaling** (Guo et al. 2017): one scalar T > 0 that minimises the negative
   log-likelihood of the held-out pixels' targets under ``softmax(logits / T)`` (for a target that
   is a group of classes, the likelihood of the group: the summed probability). The arg-max is
   unchanged; the confidence ``max softmax(logits / T)`` becomes a probability that means what it says.
2. **Threshold.** Sort the held-out pixels by confidence; ``min_confidence`` is the lowest
   confidence such that the pixels at or above it are right at least ``target_accuracy`` of the time
   (right = the arg-max class is in the pixel's target group). Pixels below it get no class.

Both are fitted on the model's own output (the exported, possibly quantised ONNX model, through
:class:`perception.Segmenter`) at its output resolution, labels down-sampled by nearest neighbour;
inference interpolates the confidence to the image's size before thresholding.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import asdict, dataclass

import cv2
import numpy as np

from .._errors import InputError
from ._data import Sample
from ._targets import coarse_of_target, group_matrix

__all__ = ["Calibration", "ConfidenceScores", "calibrate", "score_confidence"]


@dataclass(frozen=True)
class Calibration:
    """A fitted temperature and threshold, with what they gave on the calibration pixels.

    Attributes
    ----------
    temperature : float
    min_confidence : float
        Pixels below it get no class.
    target_accuracy : float
        Accuracy asked of the kept pixels.
    coverage : float
        Share of the calibration pixels kept.
    kept_accuracy, accuracy : float
        Accuracy of the kept pixels and of all of them.
    nll_before, nll_after : float
        Mean negative log-likelihood at T = 1 and at ``temperature``.
    pixels, frames : int
    """

    temperature: float
    min_confidence: float
    target_accuracy: float
    coverage: float
    kept_accuracy: float
    accuracy: float
    nll_before: float
    nll_after: float
    pixels: int
    frames: int

    def to_dict(self) -> dict[str, float | int]:
        return {k: (round(v, 4) if isinstance(v, float) else v) for k, v in asdict(self).items()}


@dataclass(frozen=True)
class ConfidenceScores:
    """How the threshold does on a set of frames, at each frame's full size.

    Attributes
    ----------
    coverage : float
        Share of the labelled pixels that keep a class.
    kept_accuracy : float
        Accuracy of those pixels (arg-max in the target group).
    accuracy : float
        Accuracy of all labelled pixels (no threshold).
    frames : int
    """

    coverage: float
    kept_accuracy: float
    accuracy: float
    frames: int

    def to_dict(self) -> dict[str, float | int]:
        return {k: (round(v, 4) if isinstance(v, float) else v) for k, v in asdict(self).items()}


def labelled_logits(
    segmenter: object, samples: Sequence[Sample], max_pixels: int, seed: int, *, coarse: bool = False
) -> tuple[np.ndarray, np.ndarray, np.ndarray, list[str]]:
    """The labelled pixels of held-out frames at the model's output size (labels down-sampled by
    nearest neighbour), a seeded random subset of at most ``max_pixels``: (P, 25) float32 logits,
    (P,) int64 targets (``coarse``: their coarse classes, pixels of none left out), (P,) int64
    index of each pixel's source in the sorted source names, and those names."""
    sources = sorted({s.source for s in samples})
    zs, ts, ss = [], [], []
    for start in range(0, len(samples), 4):
        chunk = samples[start : start + 4]
        logits = segmenter.logits([s.rgb for s in chunk])  # type: ignore[attr-defined]
        h, w = logits.shape[2:]
        for s, lg in zip(chunk, logits, strict=True):
            t = cv2.resize(s.label, (w, h), interpolation=cv2.INTER_NEAREST).ravel()
            if coarse:
                t = coarse_of_target(t)
            keep = t >= 0
            zs.append(lg.reshape(lg.shape[0], -1).T[keep])
            ts.append(t[keep])
            ss.append(np.full(int(keep.sum()), sources.index(s.source), dtype=np.int64))
    z, t, src = np.concatenate(zs), np.concatenate(ts).astype(np.int64), np.concatenate(ss)
    if len(t) > max_pixels:
        pick = np.sort(np.random.default_rng(seed).choice(len(t), max_pixels, replace=False))
        z, t, src = z[pick], t[pick], src[pick]
    return np.ascontiguousarray(z, dtype=np.float32), t, src, sources


def _log_softmax(z: np.ndarray) -> np.ndarray:
    z = z - z.max(axis=1, keepdims=True)
    return z - np.log(np.exp(z).sum(axis=1, keepdims=True))


def _nll(z: np.ndarray, member: np.ndarray, temperature: float) -> float:
    logp = _log_softmax(z / temperature)
    m = np.where(member, logp, -np.inf).max(axis=1, keepdims=True)
    group = m[:, 0] + np.log(np.where(member, np.exp(logp - m), 0.0).sum(axis=1))
    return float(-group.mean())


def calibrate(
    segmenter: object,
    samples: Sequence[Sample],
    *,
    target_accuracy: float = 0.9,
    max_pixels: int = 300_000,
    seed: int = 0,
) -> Calibration:
    """Fit the temperature and the confidence threshold of a model on held-out frames.

    Parameters
    ----------
    segmenter : Segmenter
        The model as it will ship (its own temperature and threshold are not used).
    samples : sequence of Sample
        Held-out frames, labels as targets.
    target_accuracy : float
        Accuracy the kept pixels must reach, in (0, 1).
    max_pixels : int
        Labelled pixels used at most (a seeded random subset).
    seed : int

    Returns
    -------
    Calibration
    """
    from scipy.optimize import minimize_scalar

    if not 0 < target_accuracy < 1:
        raise InputError(f"target_accuracy must be in (0, 1), got {target_accuracy}")
    if not samples:
        raise InputError("no frames to calibrate on")
    z, t, _, _ = labelled_logits(segmenter, samples, max_pixels, seed)
    z = z.astype(np.float64)
    if not len(t):
        raise InputError("the calibration frames have no labelled pixel")
    member = group_matrix()[t]
    res = minimize_scalar(
        lambda logt: _nll(z, member, float(np.exp(logt))),
        bounds=(np.log(0.05), np.log(20.0)),
        method="bounded",
    )
    temperature = float(np.exp(res.x))
    p = np.exp(_log_softmax(z / temperature))
    conf = p.max(axis=1)
    right = member[np.arange(len(t)), p.argmax(axis=1)]
    order = np.argsort(-conf, kind="stable")
    acc_top = np.cumsum(right[order]) / np.arange(1, len(t) + 1)
    ok = np.flatnonzero(acc_top >= target_accuracy)
    if ok.size == 0:
        threshold = float(conf.max())  # not even the surest pixel is right often enough: keep almost none
    elif ok[-1] == len(t) - 1:
        threshold = 0.0  # every pixel together is accurate enough
    else:
        threshold = float(conf[order[ok[-1]]])
    kept = conf >= threshold
    return Calibration(
        temperature=temperature,
        min_confidence=threshold,
        target_accuracy=float(target_accuracy),
        coverage=float(kept.mean()),
        kept_accuracy=float(right[kept].mean()) if kept.any() else float("nan"),
        accuracy=float(right.mean()),
        nll_before=_nll(z, member, 1.0),
        nll_after=float(res.fun),
        pixels=len(t),
        frames=len(samples),
    )


def score_confidence(segmenter: object, samples: Sequence[Sample]) -> ConfidenceScores:
    """Coverage and accuracy of the kept pixels of a model with its own calibration, at full size."""
    if not samples:
        raise InputError("no samples to score")
    groups = group_matrix()
    n = kept_n = right_n = kept_right = 0
    for start in range(0, len(samples), 4):
        chunk = samples[start : start + 4]
        segs = segmenter.predict([s.rgb for s in chunk], confidence=True, abstain=False)  # type: ignore[attr-defined]
        thr = segmenter.info.min_confidence  # type: ignore[attr-defined]
        for s, seg in zip(chunk, segs, strict=True):
            valid = s.label >= 0
            right = groups[s.label[valid], seg.class_id[valid]]
            kept = seg.confidence[valid] >= thr
            n += valid.sum()
            kept_n += kept.sum()
            right_n += right.sum()
            kept_right += (right & kept).sum()
    return ConfidenceScores(
        coverage=float(kept_n / max(n, 1)),
        kept_accuracy=float(kept_right / kept_n) if kept_n else float("nan"),
        accuracy=float(right_n / max(n, 1)),
        frames=len(samples),
    )
