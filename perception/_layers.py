"""Layer recognition in voxel columns (the paper's Eq. 1), the driving surface and the free height.

Eq. 1, bottom-up through the points p_1..p_N of one column with consecutive gaps dz:
L(p_1) = 1; L(p_i) = L(p_{i-1}) while dz <= z_max; L(p_i) = L(p_{i-1}) + 1 when dz > z_max,
with z_min = height_min and z_max = height_max of the vehicle.

Beyond Eq. 1, :func:`overhead_only_columns` finds columns whose lowest surface point floats more than
the vehicle's height above the ground seen around them (a tree crown or a canopy over unseen ground):
their points are overhead and their ground unknown, not a step (``docs/method.md``, Section 2).
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

__all__ = ["ColumnLayers", "local_ground", "overhead_only_columns", "recognise_layers"]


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


def overhead_only_columns(
    height: np.ndarray, lowest: np.ndarray, *, kernel: np.ndarray, clearance_m: float
) -> np.ndarray:
    """Columns whose driving surface floats: overhead points with the ground beneath them unseen.

    A column whose lowest surface point lies more than ``clearance_m`` above the local ground of
    its neighbourhood (the lowest max-height pixel under ``kernel``, the column included) holds
    only overhead points (a tree crown, an overhang, the underside of a canopy): the ground under
    it was not seen. Eq. 1 cannot tell, since the gap below is not in the column's points; read as
    a driving surface it would be a step of its whole height next to the ground. A wall or a box
    side reaches down to the ground in its own column, so it is never overhead-only; nor is a
    column with no known pixel in its neighbourhood but its own (nothing to compare with).

    Parameters
    ----------
    height : (A, B) float ndarray, m
        Max-height image of the Eq. 1 surface (the highest surface point per column), NaN unknown.
    lowest : (A, B) float ndarray, m
        The lowest surface point per column, NaN unknown.
    kernel : (k, k) uint8 ndarray
        The neighbourhood (1 inside), k odd, centred on the column.
    clearance_m : float, m
        Height above the local ground beyond which the vehicle passes below (its ``height_min``, the
        lowest setting, as for Eq. 1's surface, plus the rise of its steepest drivable slope over the
        kernel's radius: the ground under the column may be that much above the neighbourhood's
        lowest pixel).

    Returns
    -------
    (A, B) bool ndarray
        True for overhead-only columns.
    """
    if height.shape != lowest.shape or height.ndim != 2:
        raise ValueError(f"height {height.shape} and lowest {lowest.shape} must be one 2-D shape")
    ground = local_ground(height, kernel)
    with np.errstate(invalid="ignore"):
        return np.asarray(lowest > ground + np.float32(clearance_m))


def local_ground(height: np.ndarray, kernel: np.ndarray) -> np.ndarray:
    """(A, B) float32, m: the lowest known pixel of ``height`` under ``kernel`` round each column
    (+inf where the neighbourhood holds no known pixel); the local ground of
    :func:`overhead_only_columns`."""
    known = np.isfinite(height)
    if not known.any():
        return np.full(height.shape, np.inf, dtype=np.float32)
    return cv2.erode(
        np.where(known, height, np.inf).astype(np.float32),
        kernel,
        borderType=cv2.BORDER_CONSTANT,
        borderValue=np.inf,
    )
