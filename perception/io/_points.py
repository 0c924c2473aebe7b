"""Small helpers shared by the readers: coordinate columns to points, one-line error text, a file check."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from .._errors import InputError

__all__ = ["require_file", "xyz_from_columns"]


def require_file(path: Path, what: str) -> None:
    """Raise :class:`InputError` ``"{what} {path} ..."`` unless ``path`` is a file.

    A folder is named as one (a ROS 2 bag's folder, with its ``metadata.yaml``, as a bag), not
    reported missing.
    """
    if path.is_dir():
        hint = " (a ROS 2 bag: read it with --bag)" if (path / "metadata.yaml").is_file() else ""
        raise InputError(f"{what} {path} is a folder, not a file{hint}")
    if not path.is_file():
        raise InputError(f"{what} {path} does not exist")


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
