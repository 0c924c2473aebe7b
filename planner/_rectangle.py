"""The exact geometry of the vehicle's rectangle on a grid: which cells it covers (separating axes).

The yardstick of the footprint masks (:mod:`planner._footprint`, whose kernels use the same test) and
of the scenarios' safety check (``scenarios._safety``).
"""

from __future__ import annotations

import math

import numpy as np

from costmap import world_to_units

__all__ = ["rectangle_cells"]

_TOL = 1e-9  # cell units: touching counts as overlapping (kernels); half-open cells (rectangle_cells)


def _box_meets_rectangle(
    dx: np.ndarray, dy: np.ndarray, box: float, c: np.ndarray, s: np.ndarray, hl: float, hw: float
) -> np.ndarray:
    """Separating-axis test: the axis-aligned box of half-size ``box`` centred at (dx, dy) against the
    rectangle centred at 0 with axes (c, s), (-s, c) and half-sizes (hl, hw); touching counts."""
    ac, as_ = np.abs(c), np.abs(s)
    return (
        (np.abs(dx) <= box + hl * ac + hw * as_ + _TOL)
        & (np.abs(dy) <= box + hl * as_ + hw * ac + _TOL)
        & (np.abs(dx * c + dy * s) <= hl + box * (ac + as_) + _TOL)
        & (np.abs(dy * c - dx * s) <= hw + box * (ac + as_) + _TOL)
    )


def rectangle_cells(
    poses: np.ndarray,
    *,
    length_m: float,
    width_m: float,
    origin_xy_m: np.ndarray,
    resolution_m: float,
    shape: tuple[int, int],
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The cells a rectangle covers at each pose, exactly (separating axes per cell).

    Cells are half-open, ``[x0, x0 + res) x [y0, y0 + res)`` (the grid contract), the rectangle is
    closed: a cell counts when it holds a point of the rectangle.

    Parameters
    ----------
    poses : (N, 3) float ndarray, m, m, rad
        Centre and long-axis yaw of each rectangle.
    length_m, width_m : float, m
    origin_xy_m : (2,) float, m
        Lower-left corner of the grid.
    resolution_m : float, m
    shape : (H, W)

    Returns
    -------
    pose : (M,) int64 ndarray
        Pose index of each covered cell.
    flat : (M,) int64 ndarray
        ``row * W + col`` of the cell; -1 for cells outside the grid.
    count : (N,) int64 ndarray
        Covered cells per pose, outside ones included.
    """
    p = np.asarray(poses, dtype=np.float64).reshape(-1, 3)
    res = float(resolution_m)
    h, w = shape
    hl, hw = 0.5 * length_m / res, 0.5 * width_m / res
    r = math.ceil(math.hypot(hl, hw)) + 1
    off = np.arange(-r, r + 1)
    oi, oj = (a.ravel() for a in np.meshgrid(off, off, indexing="ij"))
    poses_out, flats = [], []
    chunk = max(1, 400_000 // len(oi))
    # the box [j - tol, j + 1 - tol] once the test's tolerance is added: a half-open cell
    half = 0.5 - _TOL
    for lo in range(0, len(p), chunk):
        q = p[lo : lo + chunk]
        u = world_to_units(q[:, 0], origin_xy_m[0], res)
        v = world_to_units(q[:, 1], origin_xy_m[1], res)
        col = np.floor(u).astype(np.int64)[:, None] + oj[None]
        row = np.floor(v).astype(np.int64)[:, None] + oi[None]
        c, s = np.cos(q[:, 2])[:, None], np.sin(q[:, 2])[:, None]
        hit = _box_meets_rectangle(col + half - u[:, None], row + half - v[:, None], half, c, s, hl, hw)
        k, m = np.nonzero(hit)
        rr, cc = row[k, m], col[k, m]
        inside = (rr >= 0) & (rr < h) & (cc >= 0) & (cc < w)
        poses_out.append(k + lo)
        flats.append(np.where(inside, rr * w + cc, -1))
    pose = np.concatenate(poses_out) if poses_out else np.zeros(0, np.int64)
    flat = np.concatenate(flats) if flats else np.zeros(0, np.int64)
    return pose, flat, np.bincount(pose, minlength=len(p))
