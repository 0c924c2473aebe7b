"""Speed per terrain class along a run's profile: what a study needs to answer terrain questions.

A path's mean speed mixes terrain with manoeuvring: a car-like tractor that backs and turns through a
yard drives slowly because of its curves and stops, not because of the ground. So the profile is cut
into its control-cycle intervals, each interval is given the **true** terrain class under its midpoint
(the truth's ``class_id`` layer: what the ground is, whatever the perception thought), and per class:

* ``distance_m``, ``time_s``, ``v_mean_mps`` (= distance / time), ``v_max_mps``: everything driven on
  the class, manoeuvres included;
* ``straight_m``, ``v_straight_mps``: only the intervals where the curvature limit does not bind (the
  speed zone's curvature limit is at or above its terrain and slope limits), distance over time: the
  driven speed on straight-ish stretches (acceleration from and braking to stops included);
* ``v_terrain_mps``, ``v_terrain_true_mps``: the distance-weighted mean of the terrain's own limit,
  ``min(v_max phi(T), v_slope)``, from the cost grid the path was planned on and from the truth: what
  the ground allows, independent of the path's shape and of acceleration;
* ``t_mean``, ``t_true_mean``: the distance-weighted mean T of the grid and of the truth (NaN cells
  left out).

The row with ``terrain = "all"`` holds the same figures over the whole path.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from costmap import CostGrid
from perception import CLASS_NAMES
from planner import SpeedLimits, SpeedProfile

__all__ = ["ALL_TERRAIN", "TERRAIN_FIELDS", "terrain_speeds"]

#: ``terrain`` of the row over the whole path.
ALL_TERRAIN = "all"

#: The figures of each row, in order (after ``terrain``).
TERRAIN_FIELDS = (
    "distance_m",
    "time_s",
    "v_mean_mps",
    "v_max_mps",
    "straight_m",
    "v_straight_mps",
    "v_terrain_mps",
    "v_terrain_true_mps",
    "t_mean",
    "t_true_mean",
)

_TERRAIN_TOL_MPS = 1e-9


def _class_name(class_id: float) -> str:
    k = int(class_id) if math.isfinite(class_id) else -1
    return CLASS_NAMES[k] if 0 <= k < len(CLASS_NAMES) else "unknown"


def _zone(limits: SpeedLimits, s: np.ndarray) -> np.ndarray:
    k = np.searchsorted(limits.boundaries_m, s, side="right") - 1
    return np.clip(k, 0, len(limits.limit_mps) - 1)


def _weighted(values: np.ndarray, weights: np.ndarray) -> float:
    ok = np.isfinite(values) & (weights > 0)
    return float(np.sum(values[ok] * weights[ok]) / np.sum(weights[ok])) if ok.any() else math.nan


def terrain_speeds(
    poses: np.ndarray,
    profile: SpeedProfile,
    limits: SpeedLimits,
    true_limits: SpeedLimits,
    truth: CostGrid,
) -> list[dict[str, Any]]:
    """Distance, time and speeds per true terrain class along a profile (see the module text).

    Parameters
    ----------
    poses : (K, 3) float ndarray, m, m, rad
        The path the profile drives (``Plan.poses``, world frame).
    profile : SpeedProfile
        ``s`` (m), ``t`` (s), ``v`` (m/s) per control cycle.
    limits, true_limits : SpeedLimits
        The path's limits on the cost grid and on the truth (:func:`planner.speed_limits`).
    truth : CostGrid
        With the ``class_id`` layer (RUGD class ids, -1 unknown).

    Returns
    -------
    list of dict
        ``{"terrain": name, **TERRAIN_FIELDS}``: the ``"all"`` row first, then one per class by
        distance driven on it (largest first). Speeds m/s, distances m, times s; NaN where undefined.
    """
    s, t, v = (np.asarray(a, dtype=np.float64) for a in (profile.s, profile.t, profile.v))
    if len(s) < 2:
        return []
    ds, dt = np.diff(s), np.diff(t)
    mid = 0.5 * (s[1:] + s[:-1])
    p = np.asarray(poses, dtype=np.float64)
    seg = np.hypot(*np.diff(p[:, :2], axis=0).T)
    s_pose = np.concatenate([[0.0], np.cumsum(seg)])
    xy = np.column_stack([np.interp(mid, s_pose, p[:, 0]), np.interp(mid, s_pose, p[:, 1])])
    if "class_id" in truth.layers:
        names = np.array([_class_name(c) for c in range(-1, len(CLASS_NAMES))])
        ids = truth.sample("class_id", xy, outside=-1.0)
        ids = np.where(np.isfinite(ids), ids, -1.0).astype(np.int64)
        ids = np.where((ids >= 0) & (ids < len(CLASS_NAMES)), ids, -1)
        cls = names[ids + 1]
    else:
        cls = np.full(len(mid), "unknown")
    k = _zone(limits, mid)
    ground = np.minimum(limits.terrain_mps[k], limits.slope_mps[k])
    straight = limits.curvature_mps[k] >= ground - _TERRAIN_TOL_MPS
    kt = _zone(true_limits, mid)
    ground_true = np.minimum(true_limits.terrain_mps[kt], true_limits.slope_mps[kt])
    t_grid = limits.traversability[k]
    t_true = (
        truth.sample("traversability", xy) if "traversability" in truth.layers else np.full(len(mid), np.nan)
    )
    v_mid = np.maximum(v[1:], v[:-1])

    def row(name: str, sel: np.ndarray) -> dict[str, Any]:
        dist, time_s = float(ds[sel].sum()), float(dt[sel].sum())
        st = sel & straight
        dist_st, time_st = float(ds[st].sum()), float(dt[st].sum())
        return {
            "terrain": name,
            "distance_m": dist,
            "time_s": time_s,
            "v_mean_mps": dist / time_s if time_s > 0 else math.nan,
            "v_max_mps": float(v_mid[sel].max()) if sel.any() else math.nan,
            "straight_m": dist_st,
            "v_straight_mps": dist_st / time_st if time_st > 0 else math.nan,
            "v_terrain_mps": _weighted(ground[sel], ds[sel]),
            "v_terrain_true_mps": _weighted(ground_true[sel], ds[sel]),
            "t_mean": _weighted(t_grid[sel], ds[sel]),
            "t_true_mean": _weighted(t_true[sel], ds[sel]),
        }

    rows = [row(ALL_TERRAIN, np.ones(len(mid), bool))]
    names_here, inverse = np.unique(cls, return_inverse=True)
    dist = np.bincount(inverse, weights=ds, minlength=len(names_here))
    for j in np.argsort(-dist, kind="stable"):
        if dist[j] > 0:
            rows.append(row(str(names_here[j]), inverse == j))
    return rows
