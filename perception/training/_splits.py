"""Which frames train, calibrate and score: fixed rules on the sorted frame names, no hand-picking.

Neighbouring frames of a sequence are near copies, so held-out frames come in whole stretches
(YCOR) or whole sequences (RUGD), never as single frames between training frames.

- **RUGD** (:func:`rugd_holdout`): sort the names; every ``step``-th from the first is held out,
  with every other frame of its sequence (the name up to its last ``_``). On the 20 frames of
  ``../shared/data/rugd``: creek_00001, trail-10_00001, trail-15_00001, trail-6_00001.
- **YCOR** (:func:`ycor_split`): sort the names and cut them into ``blocks`` equal parts. In each
  part the ``test`` consecutive frames at its middle are the held-out test frames and the
  ``calibration`` frames at its start calibrate the confidence; the ``gap`` frames on each side of
  those stretches are dropped (neither trained on nor scored); the rest train. On the 831 frames of
  ``../shared/data/ycor``: 100 test, 50 calibration, 57 dropped, 624 training frames.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

from .._errors import InputError

__all__ = ["YcorSplit", "rugd_holdout", "ycor_split"]


def rugd_holdout(names: Sequence[str], *, step: int = 5) -> list[str]:
    """RUGD frames to hold out: every ``step``-th sorted name from the first, with its whole sequence.

    Parameters
    ----------
    names : sequence of str
        Frame names ``<sequence>_<number>``.
    step : int

    Returns
    -------
    list of str
        Sorted.
    """
    if step < 1:
        raise InputError(f"step must be >= 1, got {step}")
    ordered = sorted(set(names))
    seqs = {n.rsplit("_", 1)[0] for n in ordered[::step]}
    return [n for n in ordered if n.rsplit("_", 1)[0] in seqs]


@dataclass(frozen=True)
class YcorSplit:
    """YCOR frame names by use, each sorted.

    Attributes
    ----------
    train, calibration, test, dropped : tuple of str
    """

    train: tuple[str, ...]
    calibration: tuple[str, ...]
    test: tuple[str, ...]
    dropped: tuple[str, ...]


def ycor_split(
    names: Sequence[str], *, blocks: int = 5, test: int = 20, calibration: int = 10, gap: int = 3
) -> YcorSplit:
    """Split YCOR frames into train / calibration / test stretches (see the module docstring).

    Parameters
    ----------
    names : sequence of str
        Frame names; sorted here (YCOR's are frame numbers, so sorted = recorded order).
    blocks : int
        Number of equal parts.
    test, calibration : int
        Consecutive frames per part held out for scores / for calibrating the confidence.
    gap : int
        Frames dropped on each side of every held-out stretch.

    Returns
    -------
    YcorSplit
    """
    ordered = sorted(set(names))
    n = len(ordered)
    part = n / max(blocks, 1)
    if blocks < 1 or min(test, calibration, gap) < 0 or calibration + test + 4 * gap > part:
        raise InputError(
            f"cannot split {n} frames into {blocks} parts of {test} test + {calibration} calibration "
            f"frames with gaps of {gap}"
        )
    use = ["train"] * n
    for k in range(blocks):
        start = round(k * part)
        mid = round(k * part + part / 2 - test / 2)
        for lo, hi, what in ((start, start + calibration, "calibration"), (mid, mid + test, "test")):
            for i in range(max(0, lo - gap), min(n, hi + gap)):
                if use[i] == "train":
                    use[i] = "dropped"
            for i in range(lo, hi):
                use[i] = what
    by = {w: tuple(nm for nm, u in zip(ordered, use, strict=True) if u == w) for w in set(use) | {"train"}}
    return YcorSplit(by["train"], by.get("calibration", ()), by.get("test", ()), by.get("dropped", ()))
