"""Small helpers shared by the readers: coordinate columns to points, one-line error text."""

from __future__ import annotations

import numpy as np

__all__ = ["xyz_from_columns"]


def xyz_from_columns(x: np.ndarray, y: np.ndarray, z: np.ndarray, *, organised: bool) -> np.ndarray:
    """Stack coordinate columns into a new (N, 3) float64 array.

    Parameters
    ----------
    x, y, z : (N,) numeric ndarray, m
        Coordinates, any dtype and byte order (views into a structured record are fine).
    organised : bool
        The cloud is a sensor's organised grid (an Ouster scan): there, a point at exactly
        (0, 0, 0) or with a NaN coordinate is "no return" and its whole row becomes NaN.

    Returns
    -------
    (N, 3) float64 ndarray, m
    """
    out = np.empty((len(x), 3), dtype=np.float64)
    out[:, 0], out[:, 1], out[:, 2] = x, y, z
    if organised:  # column-wise: reductions over a length-3 axis are ~8x slower
        a, b, c = out[:, 0], out[:, 1], out[:, 2]
        out[((a == 0) & (b == 0) & (c == 0)) | np.isnan(a) | np.isnan(b) | np.isnan(c)] = np.nan
    return out


def _one_line(exc: BaseException) -> str:
    """A library's error message on one line (the CLI prints one line per error)."""
    return " ".join(str(exc).split())
