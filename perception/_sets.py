"""Set operations on integer index arrays (database rows, voxel and column keys), by sorting.

numpy 2's ``np.unique`` (and so ``np.union1d``) finds the distinct values of an array through a
hash table before sorting them; on the row and key arrays of one update (10^4-10^5 int64) that is
5-15 times slower than one sort and a comparison of neighbours. These give the same arrays (sorted,
distinct, the input's dtype) that way.
"""

from __future__ import annotations

import numpy as np

__all__ = ["spans", "union_sorted", "unique_sorted"]


def _distinct(s: np.ndarray) -> np.ndarray:
    """The distinct values of a sorted array."""
    if len(s) < 2:
        return s
    keep = np.empty(len(s), dtype=bool)
    keep[0] = True
    np.not_equal(s[1:], s[:-1], out=keep[1:])
    return s[keep]


def unique_sorted(values: np.ndarray) -> np.ndarray:
    """``np.unique(values)`` of a 1-D integer array: its distinct values, ascending; (N,) -> (M,)."""
    return _distinct(np.sort(np.asarray(values).ravel()))


def union_sorted(*arrays: np.ndarray) -> np.ndarray:
    """``np.union1d`` of 1-D integer arrays: the distinct values of all of them, ascending."""
    return _distinct(np.sort(np.concatenate([np.asarray(a).ravel() for a in arrays])))


def spans(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """The concatenated ranges ``a[i] .. b[i] - 1``; (M,) int64 each -> (sum(b - a),) int64."""
    lengths = b - a
    total = int(lengths.sum())
    if total == 0:
        return np.zeros(0, dtype=np.int64)
    return np.repeat(a - (np.cumsum(lengths) - lengths), lengths) + np.arange(total)
