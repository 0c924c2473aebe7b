"""The runner's planning policy: deterministic attempts on the cost grid, then a check of the body.

**Attempts.** ``attempts`` first-solution queries (RRT-Connect by default) with the seeds ``seed,
seed + 1, ...``, each post-processed until it converges; the cheapest path is kept. A first-solution
planner stops at its first solution, not on a timer, so the path does not depend on the machine's
load (BIT* under a timer does) as long as it finishes within ``plan_time_s`` (10 s by default;
RRT-Connect needs 0.01-2 s on the built-in scenarios, but can stay stuck with a car in a narrow
passage: that attempt fails after the full time and the next seed is tried). A first solution can lie in a worse homotopy class than the optimum
(straight through a stream that is costly but not lethal, when a causeway is cheaper); smoothing
cannot leave its class. So for 2-D vehicles the exact 16-connected grid optimum (Dijkstra,
``planner.grid_optimum``) is the yardstick: when the best path costs more than it, the same attempts
run again with the cost grid restricted to a corridor of :data:`CORRIDOR_M` round the grid optimum,
and the cheaper result is kept (every corridor path is valid on the full grid, at the same cost).
Car-like vehicles skip this (the grid path ignores the turning radius).

**The body.** With ``margin = "footprint"`` (default) the planner checks the vehicle's oriented
``length x width`` rectangle against the cost grid's obstacles along the path and at every turn
(``planner.plan(..., footprint="vehicle")``, ``docs/planner.md``), the same model as the safety
check of :mod:`._safety`: a path the planner returns covers none of the grid's own obstacle cells
(T = 0 or a height gap). :func:`body_conflicts` counts them anyway, with the safety check's sweep,
and the runner reports the count (0 unless the two disagree). With ``margin = "half_width"`` the
planner checks the centre line only against the grid inflated by the half-width (a disk), as before
the footprint existed; a long body may then sweep over obstacles where it turns.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import replace
from types import MappingProxyType
from typing import Any

import numpy as np

from costmap import CostGrid, LethalReason
from perception import Vehicle
from planner import Footprint, Plan, PlanStatus, SmoothParams, grid_optimum, plan, speed_limits, speed_profile

from ._safety import resample_path, swept_cells, turn_step_deg

__all__ = ["CORRIDOR_M", "MARGINS", "body_conflicts", "footprint_radius", "plan_with_margins"]

#: Planning margins (``RunParams.margin``): the oriented body, or the centre line on the inflated grid.
MARGINS = ("footprint", "half_width")

#: Half-width of the corridor round the grid optimum, m.
CORRIDOR_M = 1.0

_OBSTACLE = np.uint8(LethalReason.TRAVERSABILITY | LethalReason.HEIGHT_GAP)


def footprint_radius(vehicle: Vehicle) -> float:
    """Radius of the circle round the vehicle's rectangle, m (``sqrt(length^2 + width^2) / 2``)."""
    return 0.5 * math.hypot(vehicle.length, vehicle.width)


def body_conflicts(poses: np.ndarray, vehicle: Vehicle, grid: CostGrid) -> int:
    """Obstacle cells of ``grid`` (T = 0 or height gap, not inflation) under the swept body rectangle."""
    spacing = 0.5 * grid.resolution_m
    samples, s = resample_path(
        poses, spacing_m=spacing, max_turn_deg=turn_step_deg(vehicle.length, vehicle.width, spacing)
    )
    cells, _, _ = swept_cells(samples, s, length_m=vehicle.length, width_m=vehicle.width, grid=grid)
    lethal = np.asarray(grid.layers["lethal"]).astype(np.uint8).ravel()
    return int(np.count_nonzero(lethal[cells] & _OBSTACLE))


def _corridor(grid: CostGrid, xy: np.ndarray, half_width_m: float) -> CostGrid:
    """``grid`` with every cell farther than ``half_width_m`` from the polyline ``xy`` lethal."""
    h, w = grid.shape
    inside = np.zeros((h, w), bool)
    samples, _ = resample_path(xy, spacing_m=0.5 * grid.resolution_m)
    r, c, ok = grid.world_to_index(samples[:, :2])
    inside[r[ok], c[ok]] = True
    from costmap import obstacle_distance

    near = obstacle_distance(inside, resolution_m=grid.resolution_m) <= half_width_m
    return grid.with_layers(cost=np.where(near, grid.cost, np.float32(np.inf)).astype(np.float32))


def _attempts(
    grid: CostGrid,
    start: tuple[float, float, float],
    goal: tuple[float, float, float],
    veh: Vehicle,
    params: Any,
    seed0: int,
    log: list[dict[str, Any]],
    tick: Callable[[], None],
) -> tuple[Plan | None, Plan]:
    """The cheapest of ``params.attempts`` plans on ``grid`` (None when none is OK), and the last plan;
    for 2-D vehicles also on the corridor round the grid optimum when that is cheaper (module text)."""
    # post-processed until it converges (counted in sweeps, whatever the load); smooth_time_s caps it
    smoothing = SmoothParams(max_sweeps=100_000, time_limit_s=params.smooth_time_s)
    body = params.margin == "footprint"

    def run(g: CostGrid, where: str) -> tuple[Plan | None, Plan]:
        best: Plan | None = None
        last: Plan | None = None
        for k in range(params.attempts):
            last = plan(
                g,
                start,
                goal,
                vehicle=veh,
                time_limit_s=params.plan_time_s,
                planner=params.planner,
                seed=seed0 + k,
                smoothing=smoothing,
                with_profile=False,
                raise_on_invalid=False,
                footprint="vehicle" if body else "point",
            )
            log.append({"search": where, "seed": seed0 + k, "status": last.status.value, "cost": last.cost})
            tick()
            if last.ok and (best is None or last.cost < best.cost):
                best = last
            # an invalid endpoint or a walled-off goal is decided on the grid: other seeds cannot help
            # (an attempt that ran out of time is recorded, and the next seed tried)
            if not last.ok and (last.status is not PlanStatus.NO_PATH or "walled off" in last.reason):
                break
        assert last is not None
        return best, last

    best, last = run(grid, "grid")
    if (
        veh.drive == "car"
        or (not last.ok and last.status is not PlanStatus.NO_PATH)
        or "walled off" in last.reason
    ):
        return best, last
    # the yardstick follows the planner's rule for the body (its grid graph: per cell, the headings
    # the body can turn between on the spot; docs/planner.md, "Footprint")
    ref = grid_optimum(
        grid,
        np.asarray(start[:2]),
        np.asarray(goal[:2]),
        connectivity=16,
        footprint=Footprint.of(veh) if body else None,
    )
    if not ref.found or (best is not None and best.cost <= ref.cost):
        return best, last
    lane = _corridor(grid, ref.xy, max(CORRIDOR_M, 4 * grid.resolution_m))
    cand, last_c = run(lane, "corridor")
    if cand is not None and (best is None or cand.cost < best.cost):
        return cand, last_c
    return best, last


def plan_with_margins(
    grid: CostGrid,
    start: tuple[float, float, float],
    goal: tuple[float, float, float],
    veh: Vehicle,
    params: Any,
    *,
    seed: int,
    progress: Callable[[str, int, int], None] | None = None,
) -> tuple[Plan, int]:
    """Plan on the cost grid with the body (see the module text) and profile the kept path.

    Parameters
    ----------
    grid : CostGrid
        The incremental cost grid (half-width inflation); the plan is made on it as it is.
    start, goal : (x, y, yaw) m, m, rad
    veh : Vehicle
    params : RunParams
        ``margin``, ``attempts``, ``planner``, ``plan_time_s``, ``smooth_time_s``.
    seed : int
        First seed.
    progress : callable(stage, done, total), optional

    Returns
    -------
    plan : Plan
        With the speed profile when OK; ``statistics["attempts"]`` lists every query.
    conflicts : int
        Obstacle cells of the cost grid under the kept path's swept body (0 without a path).
    """
    done = [0]

    def tick() -> None:  # the number of queries is not known in advance: total 0 (open-ended)
        done[0] += 1
        if progress:
            progress("plan", done[0], 0)

    log: list[dict[str, Any]] = []
    best, last = _attempts(grid, start, goal, veh, params, seed, log, tick)
    if best is None:
        return replace(last, statistics=MappingProxyType({**last.statistics, "attempts": log})), 0
    conflicts = body_conflicts(best.poses, veh, grid)
    t = time.perf_counter()
    profile = speed_profile(speed_limits(grid, best.poses, veh), veh)
    stats = {
        **best.statistics,
        "attempts": log,
        "inflation_radius_m": veh.half_width,
        "profile_time_s": time.perf_counter() - t,
    }
    if progress:
        progress("plan", done[0], done[0])
    out = replace(
        best, profile=profile, traversal_time_s=profile.traversal_time_s, statistics=MappingProxyType(stats)
    )
    return out, conflicts
