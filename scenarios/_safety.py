"""Safety of a planned path against the world's truth: the vehicle's swept footprint, speed, T, regions.

**Footprint.** The planner's model (:mod:`planner._footprint`, ``docs/planner.md``): the vehicle is a
rectangle ``length x width`` centred on the path's pose, its long side along the yaw; along segment
k the yaw is pose k's, and at vertex k the body turns on the spot from pose k-1's yaw to pose k's,
the shorter way (a 2-D vehicle at a polyline corner; a car's dense poses turn in small steps). The
path is resampled every ``spacing_m`` of arc length (default half a truth cell) and every
``max_turn_deg`` of rotation at a vertex (default: 5 degrees, or less, so that the body's corners
move at most ``spacing_m`` between samples). At every sample the cells the rectangle covers are
found exactly (:func:`planner.rectangle_cells`: every half-open cell holding a point of the closed
rectangle), so the check is exact to the sampling, ``spacing_m``. The planner checks the same body
over every pose in between, conservatively: a path it calls valid covers no obstacle cell of its own
grid here (a property test checks it). A **violation** is a swept cell that is clearly lethal in the
truth (``lethal`` and not ``lethal_dont_care``: a slope, a step edge, a free height or a ground over
the vehicle's limits); swept cells lethal only within the margins of the vehicle's limits are
counted apart (``marginal``). The centre line alone (the cells the path itself crosses) is reported
too: a violation there is a wheel track through an obstacle, not only a corner of the body.

**The known world.** The truth grid covers the scenario's world; beyond it nothing is known (the
planner's body check treats cells outside its grid as free). The rectangle's corners at every sample
give how far the body reaches out of the world (``outside_reach_m``) and the arc length over which
it does (``outside_m``): a body corner at y = -0.14 m on a world starting at y = 0 reaches 0.14 m out.

**Speed.** The profile must never exceed the limit it was planned under (``max_overspeed_mps``);
the limit the *true* terrain gives (the same rule on the truth's T and slope) is reported beside it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from costmap import CostGrid
from perception import InputError, Vehicle
from planner import rectangle_cells

from .sim._scenario import Region
from .sim._truth import CAUSES

__all__ = ["PathSafety", "body_outside", "path_safety", "resample_path", "swept_cells", "turn_step_deg"]

_MAX_TURN_DEG = 5.0
_OUTSIDE_TOL_M = 1e-6  # a corner this close to the world's edge is inside (float rounding)


@dataclass(frozen=True)
class PathSafety:
    """What a path does to the true world.

    Attributes
    ----------
    footprint_m : (2,) float
        Length and width of the rectangle swept, m.
    samples : int
        Poses at which the footprint was placed.
    violations : int
        Distinct clearly lethal truth cells under the swept footprint.
    marginal : int
        Distinct swept cells lethal only within the margins of the vehicle's limits.
    centre_violations : int
        Clearly lethal truth cells crossed by the centre line.
    first_violation_s_m : float
        Arc length at which the footprint first covers a clearly lethal cell, m (NaN: never).
    violation_xy_m : (K, 2) float64 ndarray
        Centres of the violated cells, m (for plots).
    causes : dict of str to int
        Violated cells per true lethal cause (a cell may have several).
    outside_share : float
        Share of the covered cells (per sample, summed) that lie outside the truth grid.
    outside_reach_m : float
        Farthest a corner of the body reaches beyond the truth grid (the known world), m; 0 inside.
    outside_m : float
        Arc length over which some part of the body is outside the known world, m.
    avoid_m : dict of str to float
        Metres of the centre line inside each region to avoid.
    """

    footprint_m: tuple[float, float]
    samples: int
    violations: int
    marginal: int
    centre_violations: int
    first_violation_s_m: float
    violation_xy_m: np.ndarray = field(repr=False)
    causes: dict[str, int] = field(default_factory=dict)
    outside_share: float = 0.0
    outside_reach_m: float = 0.0
    outside_m: float = 0.0
    avoid_m: dict[str, float] = field(default_factory=dict)

    def to_dict(self) -> dict[str, object]:
        """JSON-ready summary (without the cell list)."""
        return {
            "footprint_m": list(self.footprint_m),
            "samples": self.samples,
            "violations": self.violations,
            "marginal": self.marginal,
            "centre_violations": self.centre_violations,
            "first_violation_s_m": self.first_violation_s_m,
            "causes": dict(self.causes),
            "outside_share": self.outside_share,
            "outside_reach_m": self.outside_reach_m,
            "outside_m": self.outside_m,
            "avoid_m": dict(self.avoid_m),
        }


def resample_path(
    poses: np.ndarray, *, spacing_m: float, max_turn_deg: float = 5.0
) -> tuple[np.ndarray, np.ndarray]:
    """Poses every ``spacing_m`` along a path, with turns on the spot split into small rotations.

    Parameters
    ----------
    poses : (K, 2) or (K, 3) float ndarray, m, m, rad
        The path; without yaw the direction of travel is used.
    spacing_m : float, m
    max_turn_deg : float, degrees
        Largest rotation between two samples at a vertex.

    Returns
    -------
    samples : (M, 3) float64 ndarray
        x, y (m) and yaw (rad). Along segment k the yaw is pose k's; at vertex k it turns from pose
        k-1's yaw to pose k's in steps of at most ``max_turn_deg``.
    s : (M,) float64 ndarray
        Arc length of each sample, m.
    """
    p = np.asarray(poses, dtype=np.float64)
    if p.ndim != 2 or p.shape[1] not in (2, 3) or len(p) < 1 or not np.all(np.isfinite(p)):
        raise InputError(f"poses must be a finite (K >= 1, 2 or 3) array, got shape {p.shape}")
    if not (math.isfinite(spacing_m) and spacing_m > 0):
        raise InputError(f"spacing_m must be a finite number > 0, got {spacing_m!r}")
    d = np.diff(p[:, :2], axis=0)
    seg = np.hypot(d[:, 0], d[:, 1])
    if p.shape[1] == 2:
        head = np.arctan2(d[:, 1], d[:, 0]) if len(d) else np.zeros(0)
        yaw = np.append(head, head[-1] if len(head) else 0.0)
    else:
        yaw = p[:, 2]
    s_vert = np.concatenate([[0.0], np.cumsum(seg)])
    # along each segment: positions evenly spaced, the start pose's yaw (the end point belongs to
    # the next segment; the last pose is added at the end)
    n_seg = np.maximum(np.ceil(seg / spacing_m).astype(np.int64), 1)
    k = np.repeat(np.arange(len(seg)), n_seg)
    frac = (np.arange(int(n_seg.sum())) - np.repeat(np.cumsum(n_seg) - n_seg, n_seg)) / np.repeat(
        n_seg, n_seg
    )
    xy = p[k, :2] + frac[:, None] * d[k]
    along = np.column_stack([xy, yaw[k]])
    s_along = s_vert[k] + frac * seg[k]
    # at vertices 1..K-1: the arrival with the previous yaw, then rotations to this one (shortest
    # way) in steps of at most max_turn_deg; a vertex without a turn gets only the arrival
    turn = np.angle(np.exp(1j * (yaw[1:] - yaw[:-1]))) if len(yaw) > 1 else np.zeros(0)
    n_rot = np.ceil(np.abs(turn) / math.radians(max_turn_deg)).astype(np.int64) + 1
    kr = np.repeat(np.arange(len(turn)), n_rot)
    fr = (np.arange(int(n_rot.sum())) - np.repeat(np.cumsum(n_rot) - n_rot, n_rot)) / np.repeat(
        np.maximum(n_rot - 1, 1), n_rot
    )
    rot = np.column_stack([p[kr + 1, :2], yaw[kr] + fr * turn[kr]])
    s_rot = s_vert[kr + 1]
    last = np.array([[p[-1, 0], p[-1, 1], yaw[-1]]])
    samples = np.concatenate([along, rot, last])
    s = np.concatenate([s_along, s_rot, [s_vert[-1]]])
    # order: by arc length; at a vertex the rotation (key 1) comes after the arrival (key 0)
    # and before the departure along the next segment (key 2)
    key = np.concatenate([np.where(frac == 0, 2, 0), np.ones(len(rot), np.int64), [0]])
    order = np.lexsort((key, s))
    return samples[order], s[order]


def turn_step_deg(length_m: float, width_m: float, spacing_m: float) -> float:
    """Rotation between samples at a vertex, degrees: 5, or less so that the rectangle's corners
    move at most ``spacing_m``."""
    return min(_MAX_TURN_DEG, math.degrees(spacing_m / max(0.5 * math.hypot(length_m, width_m), 1e-9)))


def swept_cells(
    samples: np.ndarray,
    s: np.ndarray,
    *,
    length_m: float,
    width_m: float,
    grid: CostGrid,
) -> tuple[np.ndarray, np.ndarray, float]:
    """Cells of ``grid`` covered by a rectangle placed at every sample (exactly, per sample).

    Parameters
    ----------
    samples : (M, 3) float ndarray
        x, y (m), yaw (rad) of the rectangle's centre and long axis.
    s : (M,) float ndarray
        Arc length of each sample, m.
    length_m, width_m : float, m
    grid : CostGrid
        Only its geometry is used.

    Returns
    -------
    cells : (C,) int64 ndarray
        Sorted flat indices ``row * W + col`` of the covered cells.
    first_s : (C,) float64 ndarray
        Arc length at which each cell is first covered, m.
    outside_share : float
        Share of the covered cells (per sample, summed) outside the grid.
    """
    h, w = grid.shape
    pose, flat, _ = rectangle_cells(
        samples,
        length_m=length_m,
        width_m=width_m,
        origin_xy_m=grid.origin_xy_m,
        resolution_m=grid.resolution_m,
        shape=grid.shape,
    )
    inside = flat >= 0
    best = np.full(h * w, np.inf)
    np.minimum.at(best, flat[inside], np.asarray(s, dtype=np.float64)[pose[inside]])
    cells = np.flatnonzero(np.isfinite(best))
    return cells, best[cells], float(np.count_nonzero(~inside)) / max(len(flat), 1)


def body_outside(
    samples: np.ndarray, s: np.ndarray, *, length_m: float, width_m: float, extent_m: tuple[float, ...]
) -> tuple[float, float]:
    """How far a rectangle placed at every sample reaches out of an axis-aligned extent.

    Parameters
    ----------
    samples : (M, 3) float ndarray
        x, y (m), yaw (rad) of the rectangle's centre and long axis.
    s : (M,) float ndarray
        Arc length of each sample, m.
    length_m, width_m : float, m
    extent_m : (x_min, x_max, y_min, y_max), m
        The known world (``CostGrid.extent_m``).

    Returns
    -------
    reach_m : float
        Largest distance of a corner beyond the extent, m (0 when the body stays inside).
    outside_m : float
        Arc length between samples of which at least one has a corner outside, m.
    """
    p = np.asarray(samples, dtype=np.float64)
    if len(p) == 0:
        return 0.0, 0.0
    c, sn = np.cos(p[:, 2]), np.sin(p[:, 2])
    hx, hy = 0.5 * length_m, 0.5 * width_m
    ex = np.abs(c) * hx + np.abs(sn) * hy  # half extent of the rotated rectangle along x
    ey = np.abs(sn) * hx + np.abs(c) * hy
    x0, x1, y0, y1 = extent_m
    reach = np.maximum.reduce(
        [x0 - (p[:, 0] - ex), (p[:, 0] + ex) - x1, y0 - (p[:, 1] - ey), (p[:, 1] + ey) - y1, np.zeros(len(p))]
    )
    out = reach > _OUTSIDE_TOL_M
    reach = np.where(out, reach, 0.0)
    ds = np.diff(np.asarray(s, dtype=np.float64))
    return float(reach.max()), float(ds[out[:-1] | out[1:]].sum()) if len(ds) else 0.0


def path_safety(
    poses: np.ndarray,
    vehicle: Vehicle,
    truth: CostGrid,
    *,
    avoid: tuple[Region, ...] = (),
    spacing_m: float | None = None,
) -> PathSafety:
    """Check a path's swept footprint against the truth (see the module text).

    Parameters
    ----------
    poses : (K, 3) float ndarray, m, m, rad
        The planned poses (``Plan.poses``).
    vehicle : Vehicle
        ``length`` and ``width`` give the footprint.
    truth : CostGrid
        Layers ``lethal``, ``lethal_dont_care`` and ``cause`` (:func:`compute_truth`).
    avoid : tuple of Region
        Regions the centre line must stay out of.
    spacing_m : float, m, optional
        Sampling of the path (default half a truth cell).

    Returns
    -------
    PathSafety
    """
    for name in ("lethal", "lethal_dont_care", "cause"):
        if name not in truth.layers:
            raise InputError(f"path_safety: the truth grid has no '{name}' layer (use compute_truth)")
    spacing = 0.5 * truth.resolution_m if spacing_m is None else float(spacing_m)
    samples, s = resample_path(
        poses, spacing_m=spacing, max_turn_deg=turn_step_deg(vehicle.length, vehicle.width, spacing)
    )
    cells, first_s, outside = swept_cells(
        samples, s, length_m=vehicle.length, width_m=vehicle.width, grid=truth
    )
    reach, outside_m = body_outside(
        samples, s, length_m=vehicle.length, width_m=vehicle.width, extent_m=truth.extent_m
    )
    lethal = np.asarray(truth.layers["lethal"], dtype=bool).ravel()
    ldc = np.asarray(truth.layers["lethal_dont_care"], dtype=bool).ravel()
    cause = np.asarray(truth.layers["cause"]).astype(np.uint8).ravel()
    hazard = lethal & ~ldc
    bad = cells[hazard[cells]]
    rows, cols = np.divmod(bad, truth.shape[1])
    # centre line: cells of the samples' centres (the samples are half a truth cell apart)
    r, c, inside = truth.world_to_index(samples[:, :2])
    centre = np.unique(r[inside] * truth.shape[1] + c[inside])
    avoid_m = {}
    ds = np.diff(s)
    for i, region in enumerate(avoid):
        mid = 0.5 * (samples[1:, :2] + samples[:-1, :2])
        avoid_m[region.name or f"region {i}"] = float(ds[region.contains(mid)].sum()) if len(mid) else 0.0
    return PathSafety(
        footprint_m=(float(vehicle.length), float(vehicle.width)),
        samples=len(samples),
        violations=len(bad),
        marginal=int(np.count_nonzero(lethal[cells] & ldc[cells])),
        centre_violations=int(np.count_nonzero(hazard[centre])),
        first_violation_s_m=float(first_s[hazard[cells]].min()) if len(bad) else math.nan,
        violation_xy_m=truth.index_to_world(rows, cols),
        causes={k: int(np.count_nonzero(cause[bad] & bit)) for k, bit in CAUSES.items()},
        outside_share=float(outside),
        outside_reach_m=reach,
        outside_m=outside_m,
        avoid_m=avoid_m,
    )


def truth_reachable(truth: CostGrid, start_xy: np.ndarray, goal_xy: np.ndarray, radius_m: float) -> bool:
    """Whether a perfect perception would leave a path: start and goal 4-connected on the truth's free
    cells, every lethal truth cell inflated by ``radius_m`` (the cost grid's disk model, centre to centre).

    Parameters
    ----------
    truth : CostGrid
        With a ``lethal`` layer.
    start_xy, goal_xy : (2,) float, m
    radius_m : float, m
        The vehicle's half-width (the cost grid's inflation radius).
    """
    from scipy import ndimage

    from costmap import obstacle_distance

    lethal = np.asarray(truth.layers["lethal"], dtype=bool)
    free = obstacle_distance(lethal, resolution_m=truth.resolution_m) > radius_m + 1e-6
    free &= np.isfinite(np.asarray(truth.layers["traversability"], dtype=np.float64))
    labels, _ = ndimage.label(free)
    rows, cols, inside = truth.world_to_index(np.array([start_xy[:2], goal_xy[:2]], dtype=np.float64))
    if not inside.all():
        return False
    a, b = labels[rows[0], cols[0]], labels[rows[1], cols[1]]
    return bool(a != 0 and a == b)
