"""Terrain-aware speed limits along a path, as piecewise-constant zones over arc length.

``v_limit(s) = min(v_terrain, v_curvature, v_slope)`` with, for a vehicle with top speed ``v_max``
and creep speed ``v_creep`` (``v_floor = v_creep``, or ``0.05 v_max`` when ``v_creep = 0``):

- terrain: ``v_terrain = v_max * phi(T)``, ``phi(T) = r + (1 - r) * T**p`` for ``T > 0`` with
  ``r = v_floor / v_max`` and ``p = SpeedParams.phi_exponent``; ``phi(0) = 0`` (never on a valid
  path). ``phi`` rises monotonically from ``r`` (creep) at ``T -> 0+`` to 1 at ``T = 1``. ``T`` is
  the grid's ``traversability`` layer; unknown (NaN) T creeps; without that layer ``T = 1``;
- curvature: ``v_curvature = sqrt(a_lat_max / kappa)``, where ``kappa(s)`` is the heading change over
  a window of ``curvature_window_m`` centred on ``s`` divided by the window (a polyline corner is
  driven as an arc spread over the window; on a true arc of radius R it gives 1/R), floored at
  ``v_floor``;
- slope: ``v_slope = v_floor + (v_max - v_floor) * clip(1 - slope_deg / theta_max_deg, 0, 1)`` from
  the ``slope_deg`` layer (no limit where it is missing or NaN).

Zones end at every cell border the path crosses (terrain and slope are exact per cell), at
``s_k +- window/2`` around every vertex (curvature is exact for polylines) and at most
``ds_m`` apart. Reversals of a car's path (cusps) are stops: the profile is planned per piece
between them.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from costmap import CostGrid
from perception import InputError, Vehicle

from ._traverse import traverse

__all__ = ["SpeedLimits", "SpeedParams", "phi", "speed_limits"]


@dataclass(frozen=True)
class SpeedParams:
    """Settings of the speed limits and of the profile.

    Attributes
    ----------
    phi_exponent : float
        ``p`` of ``phi(T)`` (1: linear in T; > 1 slows down more on middling ground).
    curvature_window_m : float
        Window over which heading changes are averaged into curvature, m.
    ds_m : float
        Longest zone, m.
    dt_s : float
        Control cycle of the Ruckig loop, s.
    jerk_optimum : bool
        Also solve CasADi's jerk-limited optimum (IPOPT) as the reference; else only the LP bound.
    """

    phi_exponent: float = 1.0
    curvature_window_m: float = 1.0
    ds_m: float = 0.1
    dt_s: float = 0.02
    jerk_optimum: bool = True

    def validate(self) -> None:
        """Raise ValueError naming a bad field."""
        for name in ("phi_exponent", "curvature_window_m", "ds_m", "dt_s"):
            value = getattr(self, name)
            if not (isinstance(value, (int, float)) and math.isfinite(value) and value > 0):
                raise ValueError(f"SpeedParams.{name} must be a finite number > 0, got {value!r}")


@dataclass(frozen=True, kw_only=True)
class SpeedLimits:
    """Piecewise-constant speed limits along a path.

    Attributes
    ----------
    boundaries_m : (Z + 1,) float64 ndarray
        Zone borders along the path, m, from 0 to the path length.
    limit_mps : (Z,) float64 ndarray
        Limit on ``[boundaries_m[k], boundaries_m[k + 1])``, m/s.
    terrain_mps, curvature_mps, slope_mps : (Z,) float64 ndarray
        The three components (inf where one does not limit).
    traversability : (Z,) float64 ndarray
        T of each zone's cell (NaN unknown).
    stops_m : (C,) float64 ndarray
        Arc lengths of cusps (reversals), where the vehicle must stand still.
    """

    boundaries_m: np.ndarray
    limit_mps: np.ndarray
    terrain_mps: np.ndarray
    curvature_mps: np.ndarray
    slope_mps: np.ndarray
    traversability: np.ndarray
    stops_m: np.ndarray

    @property
    def length_m(self) -> float:
        """Path length, m."""
        return float(self.boundaries_m[-1])

    def at(self, s: np.ndarray) -> np.ndarray:
        """The limit at arc lengths ``s`` (the zone that starts at or before each), m/s."""
        k = np.searchsorted(self.boundaries_m, np.asarray(s, dtype=np.float64), side="right") - 1
        return self.limit_mps[np.clip(k, 0, len(self.limit_mps) - 1)]


def phi(t: np.ndarray, *, creep_ratio: float, exponent: float = 1.0) -> np.ndarray:
    """Speed factor of traversability: 0 at T = 0, ``creep_ratio`` as T -> 0+, 1 at T = 1.

    Parameters
    ----------
    t : ndarray
        Traversability in [0, 1] (clipped); NaN counts as barely traversable (creep).
    creep_ratio : float
        ``v_creep / v_max`` in (0, 1].
    exponent : float
    """
    t = np.asarray(t, dtype=np.float64)
    tc = np.clip(np.where(np.isnan(t), 0.0, t), 0.0, 1.0)
    out = creep_ratio + (1.0 - creep_ratio) * tc**exponent
    return np.where(np.isnan(t) | (tc > 0), out, 0.0)


def _unique_sorted(x: np.ndarray, tol: float) -> np.ndarray:
    x = np.sort(x)
    keep = np.concatenate([[True], np.diff(x) > tol])
    return x[keep]


def speed_limits(
    grid: CostGrid, poses: np.ndarray, vehicle: Vehicle, params: SpeedParams | None = None
) -> SpeedLimits:
    """Speed limits along a path.

    Parameters
    ----------
    grid : CostGrid
        Reads its ``traversability`` and ``slope_deg`` layers when present.
    poses : (K, 3) float ndarray, m, m, rad
        The path (x, y, yaw); yaw tells a car's forward from reverse motion.
    vehicle : Vehicle
        ``v_max``, ``v_creep``, ``a_lat_max``, ``theta_max_deg``.
    params : SpeedParams, optional

    Returns
    -------
    SpeedLimits
    """
    params = params or SpeedParams()
    params.validate()
    poses = np.asarray(poses, dtype=np.float64)
    if poses.ndim != 2 or poses.shape[1] != 3 or len(poses) < 2 or not np.all(np.isfinite(poses)):
        raise InputError(f"poses must be a finite (K >= 2, 3) array, got shape {poses.shape}")
    d = np.diff(poses[:, :2], axis=0)
    seg_len = np.hypot(d[:, 0], d[:, 1])
    keep = np.concatenate([[True], seg_len > 1e-12])
    poses, d, seg_len = poses[keep], d[seg_len > 1e-12], seg_len[seg_len > 1e-12]
    if len(seg_len) == 0:
        raise InputError("the path has zero length")
    s_vert = np.concatenate([[0.0], np.cumsum(seg_len)])
    length = float(s_vert[-1])
    v_max = float(vehicle.v_max)
    v_floor = float(vehicle.v_creep) if vehicle.v_creep > 0 else 0.05 * v_max

    # direction of motion per segment: +1 forward along yaw, -1 reverse; cusps where it flips
    heading = np.arctan2(d[:, 1], d[:, 0])
    forward = np.cos(heading - poses[:-1, 2]) >= 0
    flips = np.flatnonzero(forward[1:] != forward[:-1]) + 1
    stops = s_vert[flips]

    # cell pieces along the path (exact), in cell units
    uv = grid.world_to_units(poses[:, :2])
    tr = traverse(uv[:-1], uv[1:])
    piece_s0 = s_vert[tr.seg] + tr.t0 * seg_len[tr.seg]

    # curvature: heading of motion (unwrapped) as a step function of s, differenced over a window
    motion = np.unwrap(heading + np.where(forward, 0.0, np.pi))
    w = params.curvature_window_m
    turn_vertices = s_vert[1:-1][np.abs(np.diff(motion)) > 1e-12]
    n_uniform = max(1, math.ceil(length / params.ds_m))
    cuts = np.concatenate(
        [
            piece_s0,
            np.linspace(0.0, length, n_uniform + 1),
            turn_vertices - 0.5 * w,
            turn_vertices + 0.5 * w,
            stops,
            [0.0, length],
        ]
    )
    bounds = _unique_sorted(cuts[(cuts >= 0.0) & (cuts <= length)], 1e-9)
    bounds[0], bounds[-1] = 0.0, length
    mid = 0.5 * (bounds[:-1] + bounds[1:])

    # terrain and slope from each zone's cell
    k = np.clip(np.searchsorted(piece_s0, mid, side="right") - 1, 0, len(piece_s0) - 1)
    rows, cols = tr.row[k], tr.col[k]
    h, wd = grid.shape
    rows, cols = np.clip(rows, 0, h - 1), np.clip(cols, 0, wd - 1)
    if "traversability" in grid.layers:
        t_val = np.asarray(grid.layers["traversability"], dtype=np.float64)[rows, cols]
    else:
        t_val = np.ones(len(mid))
    v_terrain = v_max * phi(t_val, creep_ratio=v_floor / v_max, exponent=params.phi_exponent)
    if "slope_deg" in grid.layers:
        slope = np.asarray(grid.layers["slope_deg"], dtype=np.float64)[rows, cols]
        frac = np.clip(1.0 - np.abs(slope) / vehicle.theta_max_deg, 0.0, 1.0)
        v_slope = np.where(np.isnan(slope), np.inf, v_floor + (v_max - v_floor) * frac)
    else:
        v_slope = np.full(len(mid), np.inf)

    def heading_at(s: np.ndarray) -> np.ndarray:
        j = np.clip(np.searchsorted(s_vert, s, side="right") - 1, 0, len(motion) - 1)
        return motion[j]

    kappa = np.abs(heading_at(mid + 0.5 * w) - heading_at(mid - 0.5 * w)) / w
    with np.errstate(divide="ignore"):
        v_curv = np.where(kappa > 1e-12, np.sqrt(vehicle.a_lat_max / np.maximum(kappa, 1e-300)), np.inf)
    v_curv = np.maximum(v_curv, v_floor)
    limit = np.minimum.reduce([np.full(len(mid), v_max), v_terrain, v_curv, v_slope])
    return SpeedLimits(
        boundaries_m=bounds,
        limit_mps=limit,
        terrain_mps=v_terrain,
        curvature_mps=v_curv,
        slope_mps=v_slope,
        traversability=t_val,
        stops_m=stops,
    )
