"""fit_class_offsets: per-coarse-class logit offsets that undo a bias, fitted on held-out frames."""

from __future__ import annotations

import numpy as np
import pytest

from perception import CLASS_NAMES, NUM_CLASSES, InputError
from perception.training import COARSE_NAMES, Sample, fit_class_offsets

WATER, DIRT, GRASS = (CLASS_NAMES.index(n) for n in ("water", "dirt", "grass"))


class _Biased:
    """A 'model' that scores the true class 4 and every other 0, but adds ``bias`` to water's logit
    everywhere (what strong class weights do to a rare class): with bias 5 every pixel is water."""

    def __init__(self, bias: float) -> None:
        self.bias = bias

    def logits(self, images):
        out = []
        for im in images:
            truth = im[:, :, 0].astype(np.int64)  # the test frames carry their class in the red channel
            z = np.zeros((NUM_CLASSES, *truth.shape), np.float32)
            np.put_along_axis(z, truth[None], 4.0, axis=0)
            z[WATER] += self.bias
            out.append(z)
        return np.stack(out)


def _frames(n: int, source: str) -> list[Sample]:
    rng = np.random.default_rng(0)
    frames = []
    for k in range(n):
        label = rng.choice([DIRT, GRASS, WATER], size=(12, 16), p=[0.5, 0.45, 0.05]).astype(np.int16)
        rgb = np.zeros((12, 16, 3), np.uint8)
        rgb[:, :, 0] = label
        frames.append(Sample(f"{source}_{k}", rgb, label, source))
    return frames


def test_offsets_undo_a_bias_towards_a_rare_class():
    frames = _frames(4, "ycor") + _frames(2, "sim")
    fit = fit_class_offsets(_Biased(5.0), frames)
    # offsets count relative to each other: water must fall more than 1 below the others (4 - 5)
    others = min(fit.coarse["trail ground"], fit.coarse["grass"])
    assert fit.coarse["water"] - others <= -1.0  # (a tie goes to the lower id: dirt, grass)
    assert all(v > 0.999 for v in fit.miou_after.values())
    assert all(v < 0.2 for v in fit.miou_before.values())  # before: everything water
    water = np.array(fit.offsets)[WATER]
    assert water == fit.coarse["water"] and np.array(fit.offsets)[CLASS_NAMES.index("void")] == 0.0
    assert (
        set(fit.coarse) == set(COARSE_NAMES) and fit.frames == 6 and set(fit.miou_before) == {"sim", "ycor"}
    )


def test_an_unbiased_model_keeps_zero_offsets():
    """An offset moves only when it raises the objective: a perfect model's stay 0."""
    fit = fit_class_offsets(_Biased(0.0), _frames(3, "ycor"))
    assert all(v == 0.0 for v in fit.coarse.values()) and fit.miou_after == fit.miou_before


def test_bad_inputs_are_named():
    with pytest.raises(InputError, match="no frames"):
        fit_class_offsets(_Biased(0.0), [])
    with pytest.raises(InputError, match="limit > 0"):
        fit_class_offsets(_Biased(0.0), _frames(1, "ycor"), step=0.0)
    blank = Sample("x", np.zeros((4, 4, 3), np.uint8), np.full((4, 4), -1, np.int16), "ycor")
    with pytest.raises(InputError, match="no labelled pixel"):
        fit_class_offsets(_Biased(0.0), [blank])
