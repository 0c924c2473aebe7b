"""Layer recognition in voxel columns (the paper's Eq. 1), the driving surface and the free height.

Eq. 1, bottom-up through the points p_1..p_N of one column with consecutive gaps dz:
L(p_1) = 1; L(p_i) = L(p_{i-1}) while dz <= z_max; L(p_i) = L(p_{i-1}) + 1 when dz > z_max,
with z_min = height_min and z_max = height_max of the vehicle.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["ColumnLayers", "recognise_layers"]


@dataclass(frozen=True)
class ColumnLayers:
    """Per-point result of :func:`recognise_layers`; (N,) arrays in the input order.

    Attributes
    ----------
    layer : int8
        Eq. 1 layer: 1 principal, 2.. above each gap > height_max.
    surface : bool
        Driving surface: below the column's first gap >= height_min. False for overhead points
        (layer >= 2, and principal-layer points above a gap in [height_min, height_max]).
    gap_m : float32, m
        The column's free height: its lowest gap >= gap_min_m; NaN where it has none.
    """

    layer: np.ndarray
    surface: np.ndarray
    gap_m: np.ndarray


def _within_column_cumsum(flags: np.ndarray, start: np.ndarray) -> np.ndarray:
    """Running count of ``flags`` that restarts at every ``start``; both (N,) bool."""
    cs = np.cumsum(flags, dtype=np.int64)
    before = cs - flags  # count before each point
    seg_first = np.maximum.accumulate(np.where(start, np.arange(len(flags)), 0))
    return cs - before[seg_first]


def recognise_layers(
    columns: np.ndarray,
    z: np.ndarray,
    *,
    height_min: float,
    height_max: float,
    gap_min_m: float,
) -> ColumnLayers:
    """Eq. 1 layers, surface flags and free heights of whole columns.

    Parameters
    ----------
    columns : (N,) int64 ndarray
        Column key of each point, non-decreasing (every point of a column present, contiguous).
    z : (N,) float64 ndarray, m
        Height of each point, ascending within each column.
    height_min, height_max : float, m
        z_min and z_max of Eq. 1 (the vehicle's lowest and highest height).
    gap_min_m : float, m
        Smallest gap that is stored as a free height.

    Returns
    -------
    ColumnLayers
    """
    n = len(z)
    if n == 0:
        return ColumnLayers(np.zeros(0, np.int8), np.zeros(0, bool), np.zeros(0, np.float32))
    start = np.empty(n, dtype=bool)
    start[0] = True
    np.not_equal(columns[1:], columns[:-1], out=start[1:])
    dz = np.empty(n)
    dz[0] = np.nan
    np.subtract(z[1:], z[:-1], out=dz[1:])
    dz[start] = np.nan  # no gap below the lowest point of a column
    with np.errstate(invalid="ignore"):
        new_layer = dz > height_max
        blocks = dz >= height_min
        free = dz >= gap_min_m
    layer = 1 + _within_column_cumsum(new_layer, start)
    surface = _within_column_cumsum(blocks, start) == 0
    # the lowest free gap of each column, broadcast to all its points
    seg = np.cumsum(start) - 1
    gap_seg = np.full(seg[-1] + 1, np.nan, dtype=np.float32)
    hit = np.flatnonzero(free)
    if len(hit):
        hit_seg = seg[hit]
        first = np.flatnonzero(np.r_[True, hit_seg[1:] != hit_seg[:-1]])
        gap_seg[hit_seg[first]] = dz[hit[first]]
    return ColumnLayers(
        layer=np.minimum(layer, np.iinfo(np.int8).max).astype(np.int8),
        surface=surface,
        gap_m=gap_seg[seg],
    )
