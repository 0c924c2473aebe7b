"""OMPL, then post-processing, for :func:`planner.plan`: the state space of a vehicle and the solve
with its statistics."""

from __future__ import annotations

import itertools
import math
import time
from typing import Any

import numpy as np

from perception import Vehicle

from ._footprint import FootprintMasks
from ._ompl import solve_ompl
from ._polyline import _dedupe, _headings
from ._smooth import SmoothParams, shortcut_curved, smooth_polyline
from ._traverse import CellCosts

__all__: list[str] = []


def _space(veh: Vehicle, masks: FootprintMasks | None) -> str:
    """OMPL's state space (one of :data:`planner.SPACES`) for the vehicle's drive and body."""
    if veh.drive == "car":
        return "reeds_shepp" if veh.reverse else "dubins"
    # a 2-D body turns on the spot: SE(2), turn-move-turn (module planner._ompl)
    return "2d" if masks is None else "turn_move_turn"


def _solve_path(
    costs: CellCosts,
    start: tuple[float, float, float],
    goal: tuple[float, float, float],
    *,
    smoothing: SmoothParams | None,
    rival_cost: float | None = None,
    **ompl_args: Any,
) -> tuple[np.ndarray | None, float, dict[str, Any]]:
    """OMPL, then post-processing: (poses (K, 3) in cell units and rad or None, cost in cell units, stats).
    ``rival_cost`` (cell units): the post-processed grid optimum's (:func:`smooth_polyline`)."""
    result, problem = solve_ompl(costs, start, goal, **ompl_args)
    stats = dict(result.statistics)
    stats["status"] = result.status
    try:
        if not result.solved:
            return None, math.inf, stats
        stats["raw_cost_cells"] = result.cost
        tick = time.perf_counter()
        if ompl_args["space"] in ("2d", "turn_move_turn"):
            # turn-move-turn: each vertex's checked turns sweep the direct turn's bins (_ompl), so the
            # positions alone are a valid polyline (with the yaw along each segment its heading)
            uv = _dedupe(result.vertices[:, :2])
            if smoothing is not None:
                uv = _dedupe(smooth_polyline(costs, uv, smoothing, rival_cost=rival_cost))
            cost, ok = costs.polyline(uv)
            poses = np.column_stack([uv, _headings(uv)])
        else:
            verts = result.vertices
            if smoothing is not None:
                verts = shortcut_curved(
                    verts,
                    problem.pose_cost,
                    max_connections=smoothing.max_connections,
                    deadline=smoothing.deadline(),
                )
            poses = problem.dense_poses(verts)
            cost = sum(problem.pose_cost(a, b) for a, b in itertools.pairwise(verts))
            ok = math.isfinite(cost)
        stats["simplify_time_s"] = time.perf_counter() - tick
        stats["cost_cells"] = cost
        if not ok:  # OMPL's path is valid and the post-processing keeps validity
            raise RuntimeError("internal error: the planned path crosses an invalid cell")
        return poses, float(cost), stats
    finally:
        problem.close()


def _costs_in_metres(stats: dict[str, Any], res: float) -> dict[str, Any]:
    """``stats`` of :func:`_solve_path` with its path costs (cell units) in cost x m, like
    ``Plan.cost``: ``raw_cost_cells`` and ``cost_cells`` become ``raw_cost`` and ``cost`` (in place)."""
    for k in ("raw_cost_cells", "cost_cells", "cost_threshold_cells"):
        if k in stats:
            stats[k[: -len("_cells")]] = stats.pop(k) * res
    return stats
