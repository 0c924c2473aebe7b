"""The grid before OMPL, for :func:`planner.plan`: whether the goal can be reached at all and, for 2-D
vehicles, the grid reference's cost bound (the box OMPL plans in) and its valid polyline (the
fallback should OMPL find nothing)."""

from __future__ import annotations

import math
import time
from typing import Any

import numpy as np
from scipy import ndimage

from costmap import CostGrid

from ._footprint import FootprintMasks
from ._polyline import _dedupe
from ._reference import grid_optimum
from ._traverse import CellCosts

__all__: list[str] = []


def _walled_off(
    cost: np.ndarray, unknown_cost: float | None, masks: FootprintMasks | None, su: np.ndarray, gu: np.ndarray
) -> str:
    """'' when the cells of ``su`` and ``gu`` (cell units) are connected on the grid, else the reason."""
    # reachability on the grid (4-connected: exactly the moves the validity rule allows; with a body,
    # also 8-connected over cells where some heading is free: every valid path stays in them)
    free = np.isfinite(np.where(np.isnan(cost), unknown_cost if unknown_cost is not None else np.inf, cost))
    cells = np.floor(np.stack([su, gu])).astype(np.int64)
    walls = [(free, None)]
    if masks is not None:
        walls.append((free & masks.some_heading_free(), np.ones((3, 3), bool)))
    for ok, structure in walls:
        labels, _ = ndimage.label(ok, structure=structure)
        if labels[cells[0, 1], cells[0, 0]] != labels[cells[1, 1], cells[1, 0]]:
            reason = "the goal is walled off: no traversable cells connect it to the start"
            if structure is not None:
                reason = "the goal is walled off for the body: no cells where it fits connect it to the start"
            return reason
    return ""


def _grid_bound(
    grid: CostGrid,
    costs: CellCosts,
    s_pose: np.ndarray,
    g_pose: np.ndarray,
    su: np.ndarray,
    gu: np.ndarray,
    *,
    unknown_cost: float | None,
    masks: FootprintMasks | None,
    stats: dict[str, Any],
) -> tuple[tuple[float, float, float, float] | None, np.ndarray | None]:
    """The box OMPL plans in (:func:`_ellipse_box`, cell units; None when the grid reference has no
    valid path) and the grid reference's valid polyline from ``su`` to ``gu`` (cell units; None when
    it has none). Records ``grid8_cost`` (cost x m) and ``bound_time_s`` in ``stats``."""
    # every path cheaper than a valid grid path lies in the ellipse |x-s| + |x-g| <= c
    # (cost >= length): plan inside its bounding box -- a warm start that loses nothing
    res = grid.resolution_m
    tick = time.perf_counter()
    ref = grid_optimum(
        grid, s_pose[:2], g_pose[:2], connectivity=8, unknown_cost=unknown_cost, footprint=masks
    )
    bound, fallback = _bound_path(grid, costs, su, gu, ref.xy)
    if masks is None and ref.found:
        bound = ref.cost / res  # exact for a point, whether or not its polyline passes the rule
    stats["grid8_cost"] = bound * res
    stats["bound_time_s"] = time.perf_counter() - tick
    bounds = _ellipse_box(su, gu, bound, costs.shape) if math.isfinite(bound) else None
    return bounds, fallback


def _bound_path(
    grid: CostGrid, costs: CellCosts, su: np.ndarray, gu: np.ndarray, ref_xy: np.ndarray
) -> tuple[float, np.ndarray | None]:
    """The grid reference as valid polylines (cell units): the cost of the first valid one (inf when
    none is), and the first valid one from ``su`` to ``gu`` exactly (None when none is). With a
    footprint the turns at the start and goal cells' centres are not part of the grid rule, so the
    path is also tried without those two centres."""
    if len(ref_xy) == 0:
        return math.inf, None
    uv = grid.world_to_units(ref_xy)
    inner = uv[1:-1]
    exact = [np.vstack([su, inner, gu])]
    if len(inner) > 2:
        exact.append(np.vstack([su, inner[1:-1], gu]))
    bound = math.inf
    for k, p in enumerate([uv, *exact]):
        p = _dedupe(p)
        c, ok = costs.polyline(p)
        if ok:
            bound = min(bound, c)
            if k > 0:
                return bound, p
    return bound, None


def _ellipse_box(
    s: np.ndarray, g: np.ndarray, c: float, shape: tuple[int, int]
) -> tuple[float, float, float, float]:
    """Bounding box (u_lo, v_lo, u_hi, v_hi) of {x : |x - s| + |x - g| <= c} in the grid, cell units."""
    h, w = shape
    a = 0.5 * c
    f = 0.5 * float(np.hypot(*(g - s)))
    b = math.sqrt(max(a * a - f * f, 0.0))
    th = math.atan2(g[1] - s[1], g[0] - s[0])
    hx = math.sqrt((a * math.cos(th)) ** 2 + (b * math.sin(th)) ** 2) + 1.0
    hy = math.sqrt((a * math.sin(th)) ** 2 + (b * math.cos(th)) ** 2) + 1.0
    m = 0.5 * (s + g)
    return (max(0.0, m[0] - hx), max(0.0, m[1] - hy), min(float(w), m[0] + hx), min(float(h), m[1] + hy))
