"""The grid before OMPL, for :func:`planner.plan`: whether the goal can be reached at all and, for 2-D
vehicles, the grid reference: its cost bound and its valid polyline (post-processed, the first valid
path, and OMPL's rival), and the box OMPL plans in (:func:`_ellipse_box`)."""

from __future__ import annotations

import hashlib
import math
import time
from collections import OrderedDict
from typing import Any

import cv2
import numpy as np

from costmap import CostGrid

from ._footprint import FootprintMasks
from ._polyline import _dedupe, _headings
from ._reference import grid_optimum
from ._smooth import SmoothParams, smooth_polyline
from ._traverse import CellCosts

__all__ = ["clear_memo"]

_MEMO: OrderedDict[tuple, tuple[float, np.ndarray | None, float, dict[str, Any]]] = OrderedDict()
_MEMO_SIZE = 4


def clear_memo() -> None:
    """Forget the memoised grid references (:func:`_grid_reference`; benchmarks time cold plans)."""
    _MEMO.clear()


def _grid_reference(
    grid: CostGrid,
    costs: CellCosts,
    cost: np.ndarray,
    s_pose: np.ndarray,
    g_pose: np.ndarray,
    su: np.ndarray,
    gu: np.ndarray,
    *,
    unknown_cost: float | None,
    masks: FootprintMasks | None,
    smoothing: SmoothParams | None,
    stats: dict[str, Any],
    t_begin: float,
    cpu_begin: float,
) -> tuple[float, np.ndarray | None, float]:
    """The grid reference of a 2-D query: its cost bound (cost x cell units, :func:`_grid_bound`), its
    post-processed polyline as poses (K, 3) in cell units and rad (None when it has no valid one) and
    that path's cost (cell units; inf when None). Memoised on the query (the cost array's content,
    the ends, the body, the post-processing): a runner plans one query several times with other
    seeds. Records the statistics of :func:`_grid_bound`, ``first_path_time_s`` (from ``t_begin``,
    a ``time.perf_counter()`` value, to the grid optimum's polyline checked valid: a valid path from
    then on), ``first_path_cpu_s`` (the process's CPU time to then, from ``cpu_begin``, a
    ``time.process_time()`` value), ``reference_time_s`` (its post-processing) and
    ``reference_memoised``."""
    key = (
        cost.shape,
        hashlib.blake2b(np.ascontiguousarray(cost).tobytes(), digest_size=16).digest(),
        unknown_cost,
        None if masks is None else masks.key,
        tuple(np.concatenate([s_pose[:2], g_pose[:2], su, gu]).tolist()),
        smoothing,
    )
    hit = _MEMO.get(key)
    if hit is not None:
        _MEMO.move_to_end(key)
        bound, poses, ref_cost, recorded = hit
        stats.update(recorded, reference_memoised=True)
        if poses is not None:
            stats["first_path_time_s"] = time.perf_counter() - t_begin
            stats["first_path_cpu_s"] = time.process_time() - cpu_begin
        return bound, None if poses is None else poses.copy(), ref_cost
    before = set(stats)
    bound, polyline = _grid_bound(
        grid, costs, s_pose, g_pose, su, gu, unknown_cost=unknown_cost, masks=masks, stats=stats
    )
    poses, ref_cost = None, math.inf
    if polyline is not None:
        tick = time.perf_counter()
        first = tick - t_begin, time.process_time() - cpu_begin  # the polyline passed the exact checks
        poses, ref_cost = _reference_path(costs, polyline, smoothing)
        stats["reference_time_s"] = time.perf_counter() - tick
    recorded = {k: v for k, v in stats.items() if k not in before}
    if poses is not None:
        stats["first_path_time_s"], stats["first_path_cpu_s"] = first
    _MEMO[key] = (bound, None if poses is None else poses.copy(), ref_cost, recorded)
    while len(_MEMO) > _MEMO_SIZE:
        _MEMO.popitem(last=False)
    stats["reference_memoised"] = False
    return bound, poses, ref_cost


def _reference_path(
    costs: CellCosts, polyline: np.ndarray, smoothing: SmoothParams | None
) -> tuple[np.ndarray | None, float]:
    """The grid reference's polyline (cell units) post-processed like OMPL's (smoothed unless
    ``smoothing`` is None): (poses (K, 3) in cell units and rad, or None when it is not valid, cost in
    cell units)."""
    uv = _dedupe(smooth_polyline(costs, polyline, smoothing)) if smoothing is not None else polyline
    path_cost, ok = costs.polyline(uv)
    if not ok:
        return None, path_cost
    return np.column_stack([uv, _headings(uv)]), path_cost


def _components(
    cost: np.ndarray, unknown_cost: float | None, masks: FootprintMasks | None
) -> list[np.ndarray]:
    """The reachability labels, (H, W) int each (0: not free): the 4-connected traversable cells
    (exactly the moves the validity rule allows) and, with a body, the 8-connected cells where some
    heading is free (every valid path stays in them)."""
    free = np.isfinite(np.where(np.isnan(cost), unknown_cost if unknown_cost is not None else np.inf, cost))
    out = [_labels(free, 4)]
    if masks is not None:
        out.append(_labels(free & masks.some_heading_free(), 8))
    return out


def _labels(mask: np.ndarray, connectivity: int) -> np.ndarray:
    """(H, W) int32: the 4- or 8-connected components of ``mask`` (H, W) bool, 0 where it is False
    (OpenCV: the same partition as ``scipy.ndimage.label`` without its import time)."""
    image = np.ascontiguousarray(mask, dtype=bool).view(np.uint8)
    return cv2.connectedComponents(image, connectivity=connectivity, ltype=cv2.CV_32S)[1]


def _walled_off(
    cost: np.ndarray, unknown_cost: float | None, masks: FootprintMasks | None, su: np.ndarray, gu: np.ndarray
) -> str:
    """'' when the cells of ``su`` and ``gu`` (cell units) are connected on the grid, else the reason."""
    cells = np.floor(np.stack([su, gu])).astype(np.int64)
    for k, labels in enumerate(_components(cost, unknown_cost, masks)):
        if labels[cells[0, 1], cells[0, 0]] != labels[cells[1, 1], cells[1, 0]]:
            if k == 0:
                return "the goal is walled off: no traversable cells connect it to the start"
            return "the goal is walled off for the body: no cells where it fits connect it to the start"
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
) -> tuple[float, np.ndarray | None]:
    """The grid reference's cost bound (cost x cell units: every path cheaper than it lies in the
    ellipse of :func:`_ellipse_box`; inf when it has no valid path) and its valid polyline from ``su``
    to ``gu`` (cell units; None when it has none). Records ``grid8_cost`` (cost x m) and
    ``bound_time_s`` in ``stats``."""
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
    return bound, fallback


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
