"""Per-cell statistics of an analysed cloud, scattered straight into the grid's layers.

Aggregation rules (each cell's points; "surface" = ``AnalysedCloud.surface`` with a finite T):

=================  =====================================================================
traversability     min T over surface points (conservative: one T = 0 point makes the cell lethal)
slope_deg          max over surface points
step_m             max over surface points
roughness          max over surface points
slope_radius_m     max over surface points (the widest PCA disc a slope needed: sparse data)
vegetation_m       max over surface points (the tallest permeable vegetation on the ground)
ground_m           max over surface points (the height of the supporting ground)
gap_m              min over all points with a free height (the lowest overhang governs)
class_id           most frequent class of the surface points with a known class; ties go to the
                   smaller id; -1 when none
count              points in the cell (surface and overhead), without the held-back ones
                   (layer 0: no scan confirmed them, see docs/method.md), so an outlier-only
                   cell stays unobserved
last_seen          max scan index, -1 never
=================  =====================================================================
"""

from __future__ import annotations

import numpy as np

from perception import NUM_CLASSES, AnalysedCloud

__all__ = ["STAT_LAYERS", "cell_stats", "empty_stats"]

#: The per-cell layers :func:`cell_stats` produces, with their empty value.
STAT_LAYERS: dict[str, tuple[np.dtype, float | int]] = {
    "traversability": (np.dtype(np.float32), np.nan),
    "slope_deg": (np.dtype(np.float32), np.nan),
    "step_m": (np.dtype(np.float32), np.nan),
    "roughness": (np.dtype(np.float32), np.nan),
    "slope_radius_m": (np.dtype(np.float32), np.nan),
    "vegetation_m": (np.dtype(np.float32), np.nan),
    "ground_m": (np.dtype(np.float32), np.nan),
    "gap_m": (np.dtype(np.float32), np.nan),
    "class_id": (np.dtype(np.int16), -1),
    "count": (np.dtype(np.int32), 0),
    "last_seen": (np.dtype(np.int32), -1),
}

_SURFACE_MIN = ("traversability",)
_SURFACE_MAX = ("slope_deg", "step_m", "roughness", "slope_radius_m", "vegetation_m", "ground_m")
_SLOT_BITS = 5  # class slot = class id + 1 in the sort key of the class vote
_INF = np.float32(np.inf)
assert NUM_CLASSES + 1 <= 1 << _SLOT_BITS


def empty_stats(shape: tuple[int, int]) -> dict[str, np.ndarray]:
    """Full-size stat layers with every cell empty."""
    return {k: np.full(shape, v, dtype=d) for k, (d, v) in STAT_LAYERS.items()}


def cell_stats(
    cloud: AnalysedCloud, cells: np.ndarray, shape: tuple[int, int], *, points: np.ndarray | None = None
) -> dict[str, np.ndarray]:
    """Stat layers of the points of ``cloud`` (the rules in the module docstring).

    Parameters
    ----------
    cloud : AnalysedCloud
    cells : (M,) int64 ndarray
        Flat cell id (``row * W + col``, in ``[0, H W)``) of each point taken.
    shape : (H, W)
    points : (M,) int64 ndarray, optional
        Rows of ``cloud`` taken; default all rows (then M = N).

    Returns
    -------
    dict of str to (H, W) ndarray, one per :data:`STAT_LAYERS` name.
    """
    layers = empty_stats(shape)
    accumulate({k: v.reshape(-1) for k, v in layers.items()}, cloud, points, np.asarray(cells, np.int64))
    return layers


def accumulate(
    flat: dict[str, np.ndarray],
    cloud: AnalysedCloud,
    points: np.ndarray | None,
    cells: np.ndarray,
    target: np.ndarray | None = None,
) -> None:
    """Write the stats of the given points into flat (H W,) layers, in place.

    The cells of ``target`` (all cells when None) are emptied first; every point's cell must be
    among them. Unsorted ``np.minimum.at`` and friends with +-inf standing for "none" (numpy >= 2
    has fast paths for them: ~0.3 ms per layer for 100k points here, 4-5x less than sorting the
    points and ``reduceat``); only the class vote sorts, and only the voting points.
    """
    sel = slice(None) if target is None else target
    for name in ("traversability", "gap_m"):
        flat[name][sel] = _INF
    for name in _SURFACE_MAX:
        flat[name][sel] = -_INF
    flat["class_id"][sel] = -1
    flat["count"][sel] = 0
    flat["last_seen"][sel] = -1

    def pick(a: np.ndarray) -> np.ndarray:
        return a if points is None else a[points]

    t = pick(cloud.traversability)
    surface = pick(cloud.surface) & np.isfinite(t)
    on = cells[surface]
    np.minimum.at(flat["traversability"], on, t[surface])
    for name in _SURFACE_MAX:  # fmax(x, -inf) turns NaN into -inf ("none")
        np.maximum.at(flat[name], on, np.fmax(pick(getattr(cloud, name))[surface], -_INF))
    np.minimum.at(flat["gap_m"], cells, np.fmin(pick(cloud.gap_m), _INF))
    np.maximum.at(flat["last_seen"], cells, pick(cloud.last_seen))
    confirmed = pick(cloud.layer) != 0
    np.add.at(flat["count"], cells[confirmed], np.int32(1))  # (a Python 1 takes numpy's slow path)
    with np.errstate(invalid="ignore"):  # the "none" sentinels back to NaN: x + (x - x) is x for a
        for name in ("traversability", "gap_m", *_SURFACE_MAX):  # finite x and NaN for +-inf,
            if target is None:  # 10x faster than a[np.isinf(a)] = np.nan
                a = flat[name]
                a += a - a
            else:
                v = flat[name][target]
                v += v - v
                flat[name][target] = v

    # class mode: sort the voters by (cell, class); runs of equal keys; the longest run per cell
    # wins, ties to the smaller class (the score's low bits)
    cls = pick(cloud.class_id).astype(np.int64)
    vote = surface & (cls >= 0) & (cls < NUM_CLASSES)
    if not vote.any():
        return
    mask = (1 << _SLOT_BITS) - 1
    # (cell << 5 | slot) < 2**32 for any grid of up to 2**27 cells: uint32 sorts twice as fast
    key = np.sort(((cells[vote] << _SLOT_BITS) | (cls[vote] + 1)).astype(np.uint32)).astype(np.int64)
    run = np.ones(len(key), bool)
    np.not_equal(key[1:], key[:-1], out=run[1:])
    runs = np.flatnonzero(run)
    run_key = key[runs]
    run_cell = run_key >> _SLOT_BITS
    score = (np.diff(runs, append=len(key)) << _SLOT_BITS) | (mask - (run_key & mask))
    first = np.ones(len(runs), bool)
    np.not_equal(run_cell[1:], run_cell[:-1], out=first[1:])
    starts = np.flatnonzero(first)
    best = np.maximum.reduceat(score, starts)
    flat["class_id"][run_cell[starts]] = (mask - (best & mask) - 1).astype(np.int16)
