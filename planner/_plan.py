"""``plan()``: OMPL over the cost grid, post-processing and the speed profile, in front of everything
the way OMPL's SimpleSetup fronts SpaceInformation, ProblemDefinition and Planner.

The steps, each in its module: the inputs' checks (``_validate``), the start and goal tolerance
(``_snap``), reachability and the grid reference (``_bound``), OMPL and post-processing (``_solve``),
the speed profile (``_profile``); the result types are in ``_result``, PLAN.json files in
``_plan_file``.

For 2-D vehicles the exact 8-connected grid optimum comes first: its polyline, post-processed, is the
first valid path (``statistics["first_path_time_s"]``) and OMPL's rival. OMPL plans inside the
ellipse that bounds every cheaper path and stops as soon as its own path costs less than
``stop_ratio`` times the rival (by default at its first path); the cheaper of the two post-processed
paths is returned (``statistics["source"]``). So a plan never costs more than the post-processed grid
optimum, and the planning time is short where OMPL has nothing to add."""

from __future__ import annotations

import math
import time
from types import MappingProxyType
from typing import Any

import numpy as np

from costmap import CostGrid
from perception import InputError, Vehicle

from ._bound import _ellipse_box, _grid_reference, _walled_off
from ._bound import clear_memo as _clear_references
from ._footprint import Footprint, FootprintMasks, footprint_masks, obstacle_cells
from ._footprint import clear_memo as _clear_masks
from ._ompl import CURVE_SAGITTA
from ._profile import SpeedProfile, speed_profile
from ._result import Plan, PlanStatus, _failed
from ._smooth import SmoothParams
from ._snap import _check_tolerance, _snap_endpoints
from ._solve import _costs_in_metres, _solve_path, _space
from ._speed import SpeedParams, speed_limits
from ._traverse import CellCosts
from ._validate import _check_args, _check_endpoints, _cost_layer, _footprint, _pose

__all__ = ["clear_caches", "plan"]


def plan(
    grid: CostGrid,
    start: Any,
    goal: Any,
    *,
    vehicle: Vehicle | str,
    time_limit_s: float = 1.0,
    planner: str = "bitstar",
    seed: int | None = None,
    unknown_cost: float | None = None,
    simplify: bool = True,
    smoothing: SmoothParams | None = None,
    speed: SpeedParams | None = None,
    with_profile: bool = True,
    raise_on_invalid: bool = True,
    footprint: Footprint | str = "vehicle",
    stop_ratio: float | None = math.inf,
    tolerance_m: float = 0.0,
) -> Plan:
    """Plan a path over ``grid`` with OMPL and give it a terrain-aware, jerk-limited speed profile.

    Parameters
    ----------
    grid : CostGrid
        ``cost`` layer: cost per metre (>= 1, the cheapest cell 1), ``inf`` lethal, NaN unknown;
        ``traversability`` and ``slope_deg`` set speed limits when present.
    start, goal : (2,) or (3,) float, m, m, rad
        x, y and optionally yaw. Yaw matters for car-like vehicles (default: facing the other end);
        a 2-D vehicle turns on the spot, so its yaw is ignored.
    vehicle : Vehicle or str
        A vehicle or a preset name; ``drive`` picks the space (diff/omni: 2-D; car: Reeds-Shepp if
        ``reverse`` else Dubins, with ``min_turning_radius``), and the motion limits set the speed.
    time_limit_s : float
        OMPL's most planning time, s (like ``SimpleSetup.solve(time)``; the grid reference,
        post-processing and the profile come on top and are timed in ``statistics``).
    planner : str
        One of :data:`planner.PLANNERS` (default BIT*).
    seed : int, optional
        Seed of OMPL's random numbers (a random one, recorded in ``statistics``, when None).
    unknown_cost : float, optional
        Cost per metre of unknown cells (>= 1); None (default) treats them as not traversable.
    simplify : bool
        Post-process the path (never raising its cost nor entering an invalid cell).
    smoothing : SmoothParams, optional
        The post-processing's budget (default ``SmoothParams()``: counted in sweeps, not seconds, so
        that a seed gives the same path on any machine).
    speed : SpeedParams, optional
        The speed limits and the profile. Default: ``SpeedParams(jerk_optimum=False)``, the Ruckig
        profile with CasADi's LP bound as its yardstick (``optimum_time_s``); ``SpeedParams()`` also
        solves the jerk-limited optimum (IPOPT, about 0.3-1 s per 100 m of path).
    with_profile : bool
        Compute the speed profile (default); without it ``profile`` is None and the traversal time
        NaN (for benchmarks of the path alone).
    raise_on_invalid : bool
        Raise InputError for a start or goal outside the grid, in a lethal or an unknown cell, or
        where the body cannot stand (default); when False, return a Plan with status INVALID_START /
        INVALID_GOAL instead.
    footprint : Footprint or {"vehicle", "point"}
        The body checked against the grid's obstacle cells (:func:`planner.obstacle_cells`) along the
        path and at every turn (``docs/planner.md``, "Footprint"): ``"vehicle"`` (default) its
        ``length x width`` rectangle, ``"point"`` the centre line only (the cost grid's inflation is
        then the whole margin; maps of free cells), or a :class:`Footprint`. The cost stays the
        centre line's. With a body a 2-D vehicle is planned in SE(2), turn-move-turn (turns on the
        spot at the vertices, forward along the segments; the yaw of start and goal stays free).
    stop_ratio : float or None
        2-D vehicles: OMPL stops as soon as its path costs less than ``stop_ratio`` x the
        post-processed grid optimum (OMPL's cost threshold): ``inf`` (default) at its first path,
        1.0 once it beats the grid optimum; None: OMPL runs for its whole ``time_limit_s``. The
        cheaper of the two post-processed paths is returned either way.
    tolerance_m : float
        A start or goal where the vehicle cannot stand, or a goal the start cannot reach, moves to the
        nearest cell centre within this distance, m, where it can (Nav2's planner tolerance); what
        moved is in ``statistics["snapped"]``, and the path starts or ends there (``start`` and
        ``goal`` stay as requested). 0 (default): no tolerance.

    Returns
    -------
    Plan
        Status OK with poses and a profile, or NO_PATH with the reason (walled off, or nothing
        found within the time).

    Raises
    ------
    InputError
        Bad arguments, a grid without a usable ``cost`` layer, an unknown planner.
    """
    t_begin, cpu_begin = time.perf_counter(), time.process_time()
    veh, key, smoothing = _check_args(
        grid, vehicle, time_limit_s, planner, seed, unknown_cost, smoothing, speed
    )
    stop_ratio = _check_stop_ratio(stop_ratio)
    tolerance_m = _check_tolerance(tolerance_m)
    s_pose, g_pose = _pose("start", start), _pose("goal", goal)
    s_asked, g_asked = s_pose, g_pose
    cost = _cost_layer(grid)
    seed = int(seed) if seed is not None else int(np.random.SeedSequence().entropy % (2**31 - 1)) + 1
    stats: dict[str, Any] = {"seed": seed, "time_limit_s": float(time_limit_s)}
    res = grid.resolution_m
    car = veh.drive == "car"
    # the body never leaves the grid, unless unknown cells may be entered: then the space beyond the
    # edge is like them, free for the body (the centre stays on the grid either way)
    masks = _body_masks(grid, _footprint(footprint, veh), car, stats, outside_free=unknown_cost is not None)
    su, gu, s_yaw, g_yaw = _endpoints_in_cells(grid, s_pose, g_pose, car)
    if tolerance_m > 0:
        s_pose, g_pose, snapped = _snap_endpoints(
            grid,
            cost,
            s_pose,
            g_pose,
            tolerance_m=tolerance_m,
            unknown_cost=unknown_cost,
            masks=masks,
            yaws=(s_yaw, g_yaw) if car else None,
        )
        if snapped:
            stats["snapped"] = snapped
            su, gu, s_yaw, g_yaw = _endpoints_in_cells(grid, s_pose, g_pose, car)

    invalid = _check_endpoints(
        grid,
        cost,
        s_pose,
        g_pose,
        yaws=(s_yaw, g_yaw) if car else None,
        unknown_ok=unknown_cost is not None,
        masks=masks,
    )
    if invalid is not None:
        status, why = invalid
        if tolerance_m > 0:
            reach = " that the start reaches" if status is PlanStatus.INVALID_GOAL else ""
            why += f" (and no cell within the tolerance of {tolerance_m:g} m where it can stand{reach})"
        if raise_on_invalid:
            raise InputError(why)
        return _failed(status, why, key, s_asked, g_asked, veh, grid, stats)

    costs = CellCosts(cost, unknown_cost, footprint=masks)
    reason = _walled_off(cost, unknown_cost, masks, su, gu)
    if reason:
        return _failed(PlanStatus.NO_PATH, reason, key, s_asked, g_asked, veh, grid, stats)

    reference, ref_cost, bound = None, math.inf, math.inf
    smooth = smoothing if simplify else None
    if not car:  # the grid optimum's polyline, post-processed: the first valid path and OMPL's rival
        bound, reference, ref_cost = _grid_reference(
            grid,
            costs,
            cost,
            s_pose,
            g_pose,
            su,
            gu,
            unknown_cost=unknown_cost,
            masks=masks,
            smoothing=smooth,
            stats=stats,
            t_begin=t_begin,
            cpu_begin=cpu_begin,
        )
        if reference is not None:
            stats["reference_cost"] = ref_cost * res
            bound = min(bound, ref_cost)  # every cheaper path lies in its ellipse too
    poses, path_cost, ompl_stats = _solve_path(
        costs,
        (float(su[0]), float(su[1]), s_yaw),
        (float(gu[0]), float(gu[1]), g_yaw),
        space=_space(veh, masks),
        turning_radius_cells=veh.min_turning_radius / res,
        planner=key,
        time_limit_s=float(time_limit_s),
        seed=seed,
        bounds=_ellipse_box(su, gu, bound, costs.shape) if math.isfinite(bound) else None,
        cost_threshold=_threshold(stop_ratio, ref_cost if reference is not None else None),
        smoothing=smooth,
        rival_cost=ref_cost if reference is not None else None,
    )
    stats.update(_costs_in_metres(ompl_stats, res))  # report costs in cost x m, like Plan.cost
    stats["source"] = "ompl"
    if reference is not None and (poses is None or ref_cost < path_cost):
        poses, path_cost = reference, ref_cost
        stats["source"] = "grid_reference"
    if poses is None:
        reason = (
            f"{key} found no path within {time_limit_s:g} s ({stats['status']}); a longer time may find one"
        )
        return _failed(PlanStatus.NO_PATH, reason, key, s_asked, g_asked, veh, grid, stats)

    length = _to_world(grid, poses, s_pose, g_pose)
    if with_profile:  # the jerk-limited optimum only when asked for (docstring)
        profile = _timed_profile(grid, poses, veh, speed or SpeedParams(jerk_optimum=False), stats)
    else:
        profile = None
    stats["total_time_s"] = time.perf_counter() - t_begin
    return Plan(
        status=PlanStatus.OK,
        poses=poses,
        length_m=length,
        cost=path_cost * res,
        profile=profile,
        traversal_time_s=profile.traversal_time_s if profile is not None else math.nan,
        planner=key,
        statistics=MappingProxyType(stats),
        start=s_asked,
        goal=g_asked,
        vehicle=veh.name,
        frame_id=grid.frame_id,
        local_origin_m=grid.local_origin_m.copy(),
    )


def clear_caches(*, masks: bool = True, references: bool = True) -> None:
    """Forget what :func:`plan` memoises between calls: the footprint masks of the last grids
    (``masks``) and the grid optima of the last queries (``references``); benchmarks use it to time
    cold plans."""
    if masks:
        _clear_masks()
    if references:
        _clear_references()


def _threshold(stop_ratio: float | None, rival: float | None) -> float | None:
    """OMPL's cost threshold (cell units): ``stop_ratio`` x the rival's cost; None without either."""
    if stop_ratio is None or rival is None:
        return None
    return math.inf if math.isinf(stop_ratio) else stop_ratio * rival


def _check_stop_ratio(stop_ratio: Any) -> float | None:
    """``stop_ratio`` as a float (or None); InputError unless it is None or a number > 0 (inf: stop at
    the first path)."""
    if stop_ratio is None:
        return None
    number = isinstance(stop_ratio, (int, float, np.integer, np.floating)) and not isinstance(
        stop_ratio, bool
    )
    if not (number and stop_ratio > 0):
        raise InputError(f"stop_ratio must be None or a number > 0 (inf allowed), got {stop_ratio!r}")
    return float(stop_ratio)


def _body_masks(
    grid: CostGrid, body: Footprint | None, car: bool, stats: dict[str, Any], *, outside_free: bool
) -> FootprintMasks | None:
    """The heading-binned obstacle masks of ``body`` on the grid (None for a point; the space beyond the
    grid free for the body when ``outside_free``, else an obstacle); records their description as
    ``footprint`` in ``stats``."""
    if body is None:
        return None
    # curves are checked on chords: their sagitta grows the body (module _ompl)
    extra = CURVE_SAGITTA if car else 0.0
    masks = footprint_masks(
        obstacle_cells(grid), body, grid.resolution_m, extra_cells=extra, outside_free=outside_free
    )
    stats["footprint"] = masks.describe()
    return masks


def _endpoints_in_cells(
    grid: CostGrid, s_pose: np.ndarray, g_pose: np.ndarray, car: bool
) -> tuple[np.ndarray, np.ndarray, float, float]:
    """Start and goal in cell units, (2,) each, and their yaws, rad: as given for a car, else (or when
    not given) the direction from start to goal."""
    su, gu = grid.world_to_units(s_pose[:2]), grid.world_to_units(g_pose[:2])
    heading = math.atan2(gu[1] - su[1], gu[0] - su[0])
    s_yaw = heading if np.isnan(s_pose[2]) or not car else float(s_pose[2])
    g_yaw = heading if np.isnan(g_pose[2]) or not car else float(g_pose[2])
    return su, gu, s_yaw, g_yaw


def _to_world(grid: CostGrid, poses: np.ndarray, s_pose: np.ndarray, g_pose: np.ndarray) -> float:
    """Turn ``poses`` (K, 3) from cell units to m in the grid frame, in place, with the ends exactly at
    the requested start and goal; returns the path's length, m."""
    poses[:, :2] = poses[:, :2] * grid.resolution_m + grid.origin_xy_m
    poses[0, :2], poses[-1, :2] = s_pose[:2], g_pose[:2]
    return float(np.hypot(*np.diff(poses[:, :2], axis=0).T).sum())


def _timed_profile(
    grid: CostGrid, poses: np.ndarray, veh: Vehicle, speed: SpeedParams | None, stats: dict[str, Any]
) -> SpeedProfile:
    """The speed profile along ``poses`` (K, 3), m and rad, under the terrain's, curvature's and
    slope's limits; records ``profile_time_s`` in ``stats``."""
    tick = time.perf_counter()
    profile = speed_profile(speed_limits(grid, poses, veh, speed), veh, speed)
    stats["profile_time_s"] = time.perf_counter() - tick
    return profile
