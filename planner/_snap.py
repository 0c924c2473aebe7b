"""Start and goal tolerance for :func:`planner.plan`, as Nav2's planners have it: a start or goal where
the vehicle cannot stand (a lethal or unknown cell, or the body touching an obstacle), or a goal that
the start cannot reach, moves to the nearest cell centre within the tolerance where it can stand and,
for the goal, that the start reaches.

"Can stand" is the rule of the endpoint checks: a traversable cell (unknown ones only with an
``unknown_cost``) and, with a body, some free heading bin at the cell's centre (a car: the bin of its
yaw). A 2-D vehicle's body goes to the nearest centre where it turns freely (every bin free) when
there is one within the tolerance: a centre where it fits at a few headings only may be a trap (beside
the grid's edge, a body that fits only along the edge cannot leave it), then to the nearest where it
fits at some heading. "Reaches" is the reachability test that comes before planning (:func:`planner._bound._components`):
the same 4-connected free cells and, with a body, the same 8-connected cells where it fits.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from costmap import CostGrid
from perception import InputError

from ._bound import _components
from ._footprint import FootprintMasks
from ._validate import _check_endpoint

__all__: list[str] = []


def _check_tolerance(tolerance_m: Any) -> float:
    """``tolerance_m`` as a float; InputError unless it is a finite number >= 0."""
    ok = isinstance(tolerance_m, (int, float, np.integer, np.floating)) and not isinstance(tolerance_m, bool)
    if not (ok and math.isfinite(tolerance_m) and tolerance_m >= 0):
        raise InputError(f"tolerance_m must be a finite distance >= 0 (m), got {tolerance_m!r}")
    return float(tolerance_m)


def _standable(
    cost: np.ndarray, unknown_cost: float | None, masks: FootprintMasks | None, yaw: float | None
) -> list[np.ndarray]:
    """The cells whose centre is a valid endpoint (module text), (H, W) bool each, the preferred first:
    for a 2-D vehicle's body those where it turns freely, then those where it fits at some heading."""
    free = np.isfinite(np.where(np.isnan(cost), np.inf if unknown_cost is None else unknown_cost, cost))
    if masks is None:
        return [free]
    sub = masks.subcells
    centre = masks.grid()[sub // 2 :: sub, sub // 2 :: sub]  # the sub-cell holding each centre
    if yaw is not None:
        return [free & ((centre & masks.bits[masks.bin_of(yaw)]) == 0)]
    return [free & (centre == 0), free & (centre != masks.full)]


def _nearest(grid: CostGrid, ok: np.ndarray, xy: np.ndarray, tolerance_m: float) -> np.ndarray | None:
    """The centre (2,) m of the cell in ``ok`` nearest to ``xy`` within ``tolerance_m`` (ties: the lower
    row, then column), or None."""
    res = grid.resolution_m
    h, w = ok.shape
    uv = grid.world_to_units(xy)
    r = tolerance_m / res
    c0, c1 = max(0, math.floor(uv[0] - r - 0.5)), min(w, math.ceil(uv[0] + r + 0.5))
    r0, r1 = max(0, math.floor(uv[1] - r - 0.5)), min(h, math.ceil(uv[1] + r + 0.5))
    if c0 >= c1 or r0 >= r1:
        return None
    rows, cols = np.nonzero(ok[r0:r1, c0:c1])
    if len(rows) == 0:
        return None
    rows, cols = rows + r0, cols + c0
    d = np.hypot(cols + 0.5 - uv[0], rows + 0.5 - uv[1]) * res
    k = np.flatnonzero(d <= tolerance_m + 1e-9)
    if len(k) == 0:
        return None
    best = k[np.lexsort((cols[k], rows[k], d[k]))[0]]
    return grid.index_to_world([rows[best]], [cols[best]])[0]


def _snap_endpoints(
    grid: CostGrid,
    cost: np.ndarray,
    s_pose: np.ndarray,
    g_pose: np.ndarray,
    *,
    tolerance_m: float,
    unknown_cost: float | None,
    masks: FootprintMasks | None,
    yaws: tuple[float, float] | None,
) -> tuple[np.ndarray, np.ndarray, dict[str, Any]]:
    """Start and goal (3,) moved within ``tolerance_m`` where needed (module text), and what moved:
    ``{"start" | "goal": {"requested": [x, y], "used": [x, y], "distance_m": d}}``.

    The start moves when it fails the endpoint checks of :func:`planner.plan` (at its yaw in
    ``yaws`` for a car, None: at some heading); the goal when it fails them or the (moved) start
    cannot reach it. An endpoint with no valid cell within the tolerance stays (the endpoint checks
    or the reachability test then report it).
    """
    yaw = (None, None) if yaws is None else yaws
    unknown_ok = unknown_cost is not None
    invalid = [
        bool(_check_endpoint(name, pose, grid, cost, unknown_ok, masks, y))
        for name, pose, y in (("start", s_pose, yaw[0]), ("goal", g_pose, yaw[1]))
    ]
    out = [s_pose.copy(), g_pose.copy()]
    snapped: dict[str, Any] = {}
    if tolerance_m <= 0:
        return out[0], out[1], snapped
    for k, name in enumerate(("start", "goal")):
        if k == 0 and not invalid[0]:
            continue
        tiers = _standable(cost, unknown_cost, masks, None if yaws is None else yaws[k])
        if k == 1:
            # the goal must be reachable from the start (the labels of the reachability test)
            h, w = cost.shape
            su, gu = (np.floor(grid.world_to_units(q[:2])).astype(np.int64) for q in out)
            reach = np.ones((h, w), bool)
            if 0 <= su[0] < w and 0 <= su[1] < h:
                for labels in _components(cost, unknown_cost, masks):
                    here = labels[su[1], su[0]]
                    reach &= (labels == here) & (here != 0)
            if not invalid[1] and 0 <= gu[0] < w and 0 <= gu[1] < h and reach[gu[1], gu[0]]:
                continue  # the goal is fine where it is
            tiers = [ok & reach for ok in tiers]
        xy = next((q for ok in tiers if (q := _nearest(grid, ok, out[k][:2], tolerance_m)) is not None), None)
        if xy is None:
            continue
        snapped[name] = {
            "requested": out[k][:2].tolist(),
            "used": xy.tolist(),
            "distance_m": float(np.hypot(*(xy - out[k][:2]))),
        }
        out[k][:2] = xy
    return out[0], out[1], snapped
