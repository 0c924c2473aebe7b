"""Per-class logit offsets fitted on held-out frames after training (logit adjustment).

The training loss weights rare classes up (a puddle weighs 8 against 0.19 for vegetation, see
:class:`TrainConfig`), which is what makes them learnable, but it also moves every decision boundary
towards the common classes: on real frames the weighted model calls wet trail water. Menon et al.
(2021, "Long-tail learning via logit adjustment") undo such a shift by adding a per-class offset to
the logits at inference. Here the offsets are not derived from the weights but fitted, one per
coarse class (:data:`COARSE_NAMES`, shared by its RUGD members so that the fine classes within a
coarse class keep their order), to maximise the coarse mIoU on the calibration frames, averaged over
their sources (YCOR and renders count alike, whatever their pixel counts). The fit is a coordinate
ascent on a grid (``step``, within ``+-limit``), a few sweeps; an offset moves only when it raises
the objective, so a class the calibration frames cannot judge keeps 0.

The offsets go into the model's metadata (``class_offsets``) and :class:`perception.Segmenter` adds
them to every logit, so everything downstream (arg-max, confidence, its calibration) sees them.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from .._classes import NUM_CLASSES
from .._errors import InputError
from ._calibrate import labelled_logits
from ._data import Sample
from ._targets import COARSE_NAMES, coarse_of_prediction

__all__ = ["ClassOffsets", "fit_class_offsets"]


@dataclass(frozen=True)
class ClassOffsets:
    """Fitted logit offsets and what they did on the frames they were fitted on.

    Attributes
    ----------
    coarse : dict of str -> float
        Offset of each coarse class (logit units), added to each of its RUGD classes.
    offsets : (25,) tuple of float
        Per RUGD class (``void``: 0), as stored in the model's ``class_offsets``: the fitted ones
        plus any the model had.
    miou_before, miou_after : dict of str -> float
        Coarse mIoU per source of the fitting frames without and with the offsets (model output
        resolution).
    pixels, frames : int
    """

    coarse: dict[str, float]
    offsets: tuple[float, ...]
    miou_before: dict[str, float]
    miou_after: dict[str, float]
    pixels: int
    frames: int

    def to_dict(self) -> dict[str, object]:
        return {
            "coarse": {k: round(v, 4) for k, v in self.coarse.items()},
            "miou_before": {k: round(v, 4) for k, v in self.miou_before.items()},
            "miou_after": {k: round(v, 4) for k, v in self.miou_after.items()},
            "pixels": self.pixels,
            "frames": self.frames,
        }


def _miou_per_source(pred: np.ndarray, t: np.ndarray, src: np.ndarray, n_sources: int) -> np.ndarray:
    """Coarse mIoU of each source over the classes present in its truth; (S,) float64."""
    k = len(COARSE_NAMES) + 1  # the last bin: a prediction outside the coarse classes (void)
    p = np.where(pred < 0, k - 1, pred)
    cm = np.bincount((src * k + t) * k + p, minlength=n_sources * k * k).reshape(n_sources, k, k)
    tp = np.einsum("sii->si", cm)[:, :-1].astype(np.float64)
    truth, predicted = cm.sum(axis=2)[:, :-1], cm.sum(axis=1)[:, :-1]
    present = truth > 0
    iou = np.where(present, tp / np.maximum(truth + predicted - tp, 1), 0.0)
    return iou.sum(axis=1) / np.maximum(present.sum(axis=1), 1)


def fit_class_offsets(
    segmenter: object,
    samples: Sequence[Sample],
    *,
    limit: float = 4.0,
    step: float = 0.25,
    sweeps: int = 3,
    max_pixels: int = 300_000,
    seed: int = 0,
) -> ClassOffsets:
    """Fit one logit offset per coarse class on held-out frames (see the module docstring).

    Parameters
    ----------
    segmenter : Segmenter
        The model as it will ship, without offsets (any it has are fitted on top of).
    samples : sequence of Sample
        Held-out frames (their ``source`` groups them for the objective).
    limit, step : float
        The grid of offsets tried, logit units.
    sweeps : int
        Passes over the coarse classes.
    max_pixels : int
        Labelled pixels used at most (a seeded random subset).
    seed : int

    Returns
    -------
    ClassOffsets
    """
    if not samples:
        raise InputError("no frames to fit class offsets on")
    if not (limit > 0 and 0 < step <= limit and sweeps >= 1):
        raise InputError(f"need limit > 0, 0 < step <= limit and sweeps >= 1, got {limit}, {step}, {sweeps}")
    z, t, src, sources = labelled_logits(segmenter, samples, max_pixels, seed, coarse=True)
    if not len(t):
        raise InputError("the frames to fit class offsets on have no labelled pixel")
    member = coarse_of_prediction(np.arange(NUM_CLASSES))  # coarse class of each RUGD class, -1: void
    info_offsets = getattr(getattr(segmenter, "info", None), "class_offsets", ())
    existing = np.asarray(info_offsets or np.zeros(NUM_CLASSES), dtype=np.float32)

    def full(coarse: np.ndarray) -> np.ndarray:
        return np.where(member >= 0, coarse[np.maximum(member, 0)], 0.0).astype(np.float32)

    def score(coarse: np.ndarray) -> tuple[float, np.ndarray]:
        per = _miou_per_source(member[(z + full(coarse)).argmax(axis=1)], t, src, len(sources))
        return float(per.mean()), per

    coarse = np.zeros(len(COARSE_NAMES))
    best, before = score(coarse)
    grid = np.arange(-limit, limit + step / 2, step)
    for _ in range(sweeps):
        moved = False
        for c in range(len(COARSE_NAMES)):
            for value in grid:
                trial = coarse.copy()
                trial[c] = value
                s, _ = score(trial)
                if s > best + 1e-6:
                    best, coarse, moved = s, trial, True
        if not moved:
            break
    _, after = score(coarse)
    return ClassOffsets(
        coarse={name: float(v) for name, v in zip(COARSE_NAMES, coarse, strict=True)},
        offsets=tuple(float(v) for v in existing + full(coarse)),
        miou_before={name: float(v) for name, v in zip(sources, before, strict=True)},
        miou_after={name: float(v) for name, v in zip(sources, after, strict=True)},
        pixels=len(t),
        frames=len(samples),
    )
