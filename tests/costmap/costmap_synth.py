"""Synthetic analysed clouds for the cost-grid tests: ground planes, walls, overhangs, canopies."""

from __future__ import annotations

import numpy as np

from perception import AnalysedCloud


def plane(x0: float, x1: float, y0: float, y1: float, *, z: float = 0.0, spacing: float = 0.1) -> np.ndarray:
    """(N, 3) points at the centres of a ``spacing`` lattice (as voxel means), m."""
    xs = np.arange(x0 + spacing / 2, x1, spacing)
    ys = np.arange(y0 + spacing / 2, y1, spacing)
    gx, gy = np.meshgrid(xs, ys)
    return np.stack([gx.ravel(), gy.ravel(), np.full(gx.size, z)], axis=1)


def make_cloud(xyz: np.ndarray, *, vehicle: str = "", **fields) -> AnalysedCloud:
    """An analysed cloud over ``xyz``: every point flat, T = 1, surface, no gap, unless given.

    Any per-point field of :class:`perception.AnalysedCloud` may be given as a scalar or an (N,) array.
    """
    n = len(xyz)
    defaults = {
        "traversability": 1.0,
        "slope_deg": 0.0,
        "roughness": 0.0,
        "step_m": 0.0,
        "layer": 1,
        "surface": True,
        "gap_m": np.nan,
        "class_id": -1,
        "updated": True,
        "last_seen": 0,
    }
    defaults.update(fields)
    arrays = {k: np.broadcast_to(np.asarray(v), (n,)).copy() for k, v in defaults.items()}
    return AnalysedCloud(xyz=np.asarray(xyz, dtype=np.float64).reshape(-1, 3), **arrays, vehicle=vehicle)


def concat(*clouds: AnalysedCloud) -> AnalysedCloud:
    """The rows of several clouds, in order."""
    arrays = {k: np.concatenate([getattr(c, k) for c in clouds]) for k in clouds[0].arrays()}
    return AnalysedCloud(**arrays, vehicle=clouds[0].vehicle)


def with_overhang(
    x0: float,
    x1: float,
    y0: float,
    y1: float,
    *,
    z: float,
    region: tuple[float, float, float, float],
    overhead_surface: bool = False,
) -> AnalysedCloud:
    """Flat ground with a horizontal slab at height ``z`` over ``region`` = (x0, x1, y0, y1).

    Ground and slab points under the slab carry ``gap_m = z`` (their column's free height). The slab
    points are overhead (surface False, T NaN) unless ``overhead_surface``, when they are principal-
    layer surface points with T = 0 (as an analyser that sees the slab as a wall would give).
    """
    g = plane(x0, x1, y0, y1)
    rx0, rx1, ry0, ry1 = region
    under = (g[:, 0] >= rx0) & (g[:, 0] < rx1) & (g[:, 1] >= ry0) & (g[:, 1] < ry1)
    ground = make_cloud(g, gap_m=np.where(under, z, np.nan))
    slab = plane(rx0, rx1, ry0, ry1, z=z)
    if overhead_surface:
        top = make_cloud(slab, traversability=0.0, gap_m=z)
    else:
        top = make_cloud(slab, traversability=np.nan, surface=False, layer=2, gap_m=z)
    return concat(ground, top)
