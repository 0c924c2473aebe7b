"""``plan()``: OMPL over the cost grid, post-processing and the speed profile, in front of everything
the way OMPL's SimpleSetup fronts SpaceInformation, ProblemDefinition and Planner."""

from __future__ import annotations

import enum
import itertools
import json
import math
import time
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from types import MappingProxyType
from typing import Any

import numpy as np
from scipy import ndimage

from costmap import CostGrid
from perception import InputError, Vehicle, load_vehicle, write_json_atomic

from ._footprint import Footprint, FootprintMasks, footprint_masks, obstacle_cells
from ._ompl import CURVE_SAGITTA, EXCLUDED_PLANNERS, PLANNERS, solve_ompl
from ._profile import SpeedProfile, speed_profile
from ._reference import grid_optimum
from ._smooth import SmoothParams, shortcut_curved, smooth_polyline
from ._speed import SpeedParams, speed_limits
from ._traverse import CellCosts

__all__ = ["PLAN_FORMAT", "Plan", "PlanStatus", "load_plan", "plan", "plan_to_dict", "save_plan"]

#: ``format`` tag of PLAN.json files.
PLAN_FORMAT = "trav-stack/plan"
_VERSION = 1


class PlanStatus(enum.Enum):
    """Outcome of :func:`plan` (an expected failure is a status, never an exception)."""

    OK = "ok"
    NO_PATH = "no_path"
    INVALID_START = "invalid_start"
    INVALID_GOAL = "invalid_goal"


@dataclass(frozen=True)
class Plan:
    """A planned, speed-limited path.

    Attributes
    ----------
    status : PlanStatus
    poses : (K, 3) float64 ndarray, m, m, rad, grid frame
        x, y, yaw from start to goal (empty unless OK). Yaw is the vehicle's heading: the direction
        of travel for 2-D vehicles, the car's heading (also when reversing) for car-like ones.
    length_m : float
    cost : float
        Cost integral along the path, cost per metre x m (equals the length on the cheapest ground).
    profile : SpeedProfile or None
    traversal_time_s : float
        The profile's time from start to stop at the goal (inf unless OK).
    planner : str
    statistics : mapping
        OMPL's numbers (iterations, motion checks, ...), timings, seed, costs before and after
        post-processing, the grid bound.
    reason : str
        Why the status is not OK ("" when it is).
    start, goal : (3,) float64 ndarray
        As requested (yaw NaN when not given).
    vehicle : str
    frame_id : str
    """

    status: PlanStatus
    poses: np.ndarray
    length_m: float
    cost: float
    profile: SpeedProfile | None
    traversal_time_s: float
    planner: str
    statistics: Mapping[str, Any] = field(default_factory=dict)
    reason: str = ""
    start: np.ndarray = field(default_factory=lambda: np.full(3, np.nan))
    goal: np.ndarray = field(default_factory=lambda: np.full(3, np.nan))
    vehicle: str = ""
    frame_id: str = "world"

    @property
    def ok(self) -> bool:
        """True when a path was found (like OMPL's ``PlannerStatus`` in a boolean context)."""
        return self.status is PlanStatus.OK


def _pose(name: str, value: Any) -> np.ndarray:
    p = np.asarray(value, dtype=np.float64).ravel()
    if p.shape not in ((2,), (3,)) or not np.all(np.isfinite(p)):
        raise InputError(f"{name} must be x, y or x, y, yaw (finite, m and rad), got {value!r}")
    return np.append(p, np.nan) if len(p) == 2 else p


def _failed(
    status: PlanStatus,
    reason: str,
    planner: str,
    start: np.ndarray,
    goal: np.ndarray,
    vehicle: Vehicle,
    grid: CostGrid,
    stats: dict[str, Any],
) -> Plan:
    return Plan(
        status,
        np.zeros((0, 3)),
        math.inf,
        math.inf,
        None,
        math.inf,
        planner,
        MappingProxyType(stats),
        reason,
        start,
        goal,
        vehicle.name,
        grid.frame_id,
    )


def _check_endpoint(
    name: str,
    p: np.ndarray,
    grid: CostGrid,
    cost: np.ndarray,
    unknown_ok: bool,
    masks: FootprintMasks | None = None,
    yaw: float | None = None,
) -> str:
    """'' when the endpoint's cell is traversable and the body fits there (at ``yaw``, or at some
    heading when None), else the reason."""
    rows, cols, inside = grid.world_to_index(p[:2])
    x0, x1, y0, y1 = grid.extent_m
    if not inside[0]:
        return (
            f"{name} ({p[0]:g}, {p[1]:g}) is outside the grid (x in [{x0:g}, {x1:g}), y in [{y0:g}, {y1:g}))"
        )
    c = cost[rows[0], cols[0]]
    if np.isnan(c) and not unknown_ok:
        return (
            f"{name} ({p[0]:g}, {p[1]:g}) is in an unknown cell (row {rows[0]}, col {cols[0]}); "
            "pass unknown_cost to plan through unknown cells"
        )
    if np.isinf(c):
        return f"{name} ({p[0]:g}, {p[1]:g}) is in a lethal cell (row {rows[0]}, col {cols[0]})"
    if masks is not None:
        fp = masks.footprint
        body = f"the {fp.length_m:g} x {fp.width_m:g} m footprint"
        uv = (p[:2] - grid.origin_xy_m) / grid.resolution_m
        if yaw is None and not masks.point_turn_free(float(uv[0]), float(uv[1]), every=False):
            return (
                f"{name} ({p[0]:g}, {p[1]:g}): {body} touches an obstacle at every heading "
                f"(row {rows[0]}, col {cols[0]})"
            )
        if yaw is not None and not masks.points_free(uv[None], masks.bits[masks.bin_of(yaw)])[0]:
            return (
                f"{name} ({p[0]:g}, {p[1]:g}, yaw {math.degrees(yaw):g} deg): {body} touches an obstacle "
                f"at that yaw (row {rows[0]}, col {cols[0]})"
            )
    return ""


def _footprint(footprint: Footprint | str, veh: Vehicle) -> Footprint | None:
    """The body to check: the vehicle's rectangle, None for a point, or as given."""
    if isinstance(footprint, Footprint):
        return footprint.validate()
    if footprint == "vehicle":
        return Footprint.of(veh)
    if footprint == "point":
        return None
    raise InputError(f"footprint must be 'vehicle', 'point' or a planner.Footprint, got {footprint!r}")


def _dedupe(uv: np.ndarray) -> np.ndarray:
    """The polyline without repeated consecutive points (a zero-length segment has no heading)."""
    keep = np.ones(len(uv), bool)
    keep[1:] = np.any(np.diff(uv, axis=0) != 0.0, axis=1)
    return uv[keep]


def _bound_path(
    grid: CostGrid, costs: CellCosts, su: np.ndarray, gu: np.ndarray, ref_xy: np.ndarray
) -> tuple[float, np.ndarray | None]:
    """The grid reference as valid polylines (cell units): the cost of the first valid one (inf when
    none is), and the first valid one from ``su`` to ``gu`` exactly (None when none is). With a
    footprint the turns at the start and goal cells' centres are not part of the grid rule, so the
    path is also tried without those two centres."""
    if len(ref_xy) == 0:
        return math.inf, None
    uv = (ref_xy - grid.origin_xy_m) / grid.resolution_m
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


def _headings(xy: np.ndarray) -> np.ndarray:
    d = np.diff(xy, axis=0)
    h = np.arctan2(d[:, 1], d[:, 0])
    return np.append(h, h[-1])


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
        OMPL's planning time, s (like ``SimpleSetup.solve(time)``; the grid bound, post-processing
        and the profile come on top and are timed in ``statistics``).
    planner : str
        One of :data:`planner.PLANNERS` (default BIT*).
    seed : int, optional
        Seed of OMPL's random numbers (a random one, recorded in ``statistics``, when None).
    unknown_cost : float, optional
        Cost per metre of unknown cells (>= 1); None (default) treats them as not traversable.
    simplify : bool
        Post-process the path (never raising its cost nor entering an invalid cell).
    smoothing : SmoothParams, optional
    speed : SpeedParams, optional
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
    t_begin = time.perf_counter()
    if not isinstance(grid, CostGrid):
        raise InputError(f"grid must be a costmap.CostGrid, got {type(grid).__name__}")
    veh = load_vehicle(vehicle)
    if not (isinstance(time_limit_s, (int, float)) and math.isfinite(time_limit_s) and time_limit_s > 0):
        raise InputError(f"time_limit_s must be a finite number > 0, got {time_limit_s!r}")
    key = str(planner).lower()
    if key in EXCLUDED_PLANNERS:
        raise InputError(f"planner '{planner}' is not supported: {EXCLUDED_PLANNERS[key]}")
    if key not in PLANNERS:
        raise InputError(f"unknown planner '{planner}' (choose one of {', '.join(sorted(PLANNERS))})")
    if seed is not None and (isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 1):
        raise InputError(f"seed must be an integer >= 1, got {seed!r}")
    if unknown_cost is not None and not (math.isfinite(unknown_cost) and unknown_cost >= 1):
        raise InputError(f"unknown_cost must be a finite cost per metre >= 1, got {unknown_cost!r}")
    smoothing = smoothing or SmoothParams()
    smoothing.validate()
    (speed or SpeedParams()).validate()
    s_pose, g_pose = _pose("start", start), _pose("goal", goal)
    cost = np.asarray(grid.cost, dtype=np.float64)
    finite = cost[np.isfinite(cost)]
    if finite.size and finite.min() < 1.0 - 1e-6:
        raise InputError(
            f"grid 'cost' layer has a traversable cell costing {finite.min():g} < 1 per metre "
            "(costs are per metre with the cheapest cell = 1)"
        )
    if np.any(cost <= 0):
        raise InputError("grid 'cost' layer has values <= 0")
    seed = int(seed) if seed is not None else int(np.random.SeedSequence().entropy % (2**31 - 1)) + 1
    stats: dict[str, Any] = {"seed": seed, "time_limit_s": float(time_limit_s)}
    res = grid.resolution_m
    car = veh.drive == "car"
    body = _footprint(footprint, veh)
    masks = None
    if body is not None:
        # curves are checked on chords: their sagitta grows the body (module _ompl)
        masks = footprint_masks(obstacle_cells(grid), body, res, extra_cells=CURVE_SAGITTA if car else 0.0)
        stats["footprint"] = masks.describe()
    su = (s_pose[:2] - grid.origin_xy_m) / res
    gu = (g_pose[:2] - grid.origin_xy_m) / res
    heading = math.atan2(gu[1] - su[1], gu[0] - su[0])
    s_yaw = heading if np.isnan(s_pose[2]) or not car else float(s_pose[2])
    g_yaw = heading if np.isnan(g_pose[2]) or not car else float(g_pose[2])
    for name, p, yaw, status in (
        ("start", s_pose, s_yaw, PlanStatus.INVALID_START),
        ("goal", g_pose, g_yaw, PlanStatus.INVALID_GOAL),
    ):
        why = _check_endpoint(name, p, grid, cost, unknown_cost is not None, masks, yaw if car else None)
        if why:
            if raise_on_invalid:
                raise InputError(why)
            return _failed(status, why, key, s_pose, g_pose, veh, grid, stats)

    costs = CellCosts(cost, unknown_cost, footprint=masks)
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
            return _failed(PlanStatus.NO_PATH, reason, key, s_pose, g_pose, veh, grid, stats)

    bounds = None
    fallback = None  # a valid polyline of the grid reference (2-D vehicles), should OMPL find nothing
    if not car:
        # every path cheaper than a valid grid path lies in the ellipse |x-s| + |x-g| <= c
        # (cost >= length): plan inside its bounding box -- a warm start that loses nothing
        tick = time.perf_counter()
        ref = grid_optimum(
            grid, s_pose[:2], g_pose[:2], connectivity=8, unknown_cost=unknown_cost, footprint=masks
        )
        bound, fallback = _bound_path(grid, costs, su, gu, ref.xy)
        if masks is None and ref.found:
            bound = ref.cost / res  # exact for a point, whether or not its polyline passes the rule
        stats["grid8_cost"] = bound * res
        stats["bound_time_s"] = time.perf_counter() - tick
        if math.isfinite(bound):
            bounds = _ellipse_box(su, gu, bound, costs.shape)
    if car:
        space = "reeds_shepp" if veh.reverse else "dubins"
    else:  # a 2-D body turns on the spot: SE(2), turn-move-turn (module planner._ompl)
        space = "2d" if masks is None else "turn_move_turn"
    poses, path_cost, ompl_stats = _solve_path(
        costs,
        (float(su[0]), float(su[1]), s_yaw),
        (float(gu[0]), float(gu[1]), g_yaw),
        space=space,
        turning_radius_cells=veh.min_turning_radius / res,
        planner=key,
        time_limit_s=float(time_limit_s),
        seed=seed,
        bounds=bounds,
        smoothing=smoothing if simplify else None,
    )
    for k in ("raw_cost_cells", "cost_cells"):  # report costs in cost x m, like Plan.cost
        if k in ompl_stats:
            ompl_stats[k[: -len("_cells")]] = ompl_stats.pop(k) * res
    stats.update(ompl_stats)
    if poses is None and fallback is not None:
        # OMPL ran out of time, but the grid reference's polyline is valid under the same checks:
        # return it (smoothed) rather than no path
        uv = _dedupe(smooth_polyline(costs, fallback, smoothing)) if simplify else fallback
        path_cost, ok = costs.polyline(uv)
        if ok:
            poses = np.column_stack([uv, _headings(uv)])
            stats["fallback"] = "grid_optimum"
    if poses is None:
        reason = (
            f"{key} found no path within {time_limit_s:g} s ({stats['status']}); a longer time may find one"
        )
        return _failed(PlanStatus.NO_PATH, reason, key, s_pose, g_pose, veh, grid, stats)
    poses[:, :2] = poses[:, :2] * res + grid.origin_xy_m
    poses[0, :2], poses[-1, :2] = s_pose[:2], g_pose[:2]
    length = float(np.hypot(*np.diff(poses[:, :2], axis=0).T).sum())
    profile = None
    if with_profile:
        tick = time.perf_counter()
        profile = speed_profile(speed_limits(grid, poses, veh, speed), veh, speed)
        stats["profile_time_s"] = time.perf_counter() - tick
    stats["total_time_s"] = time.perf_counter() - t_begin
    return Plan(
        PlanStatus.OK,
        poses,
        length,
        path_cost * res,
        profile,
        profile.traversal_time_s if profile is not None else math.nan,
        key,
        MappingProxyType(stats),
        "",
        s_pose,
        g_pose,
        veh.name,
        grid.frame_id,
    )


def _solve_path(
    costs: CellCosts,
    start: tuple[float, float, float],
    goal: tuple[float, float, float],
    *,
    smoothing: SmoothParams | None,
    **ompl_args: Any,
) -> tuple[np.ndarray | None, float, dict[str, Any]]:
    """OMPL, then post-processing: (poses (K, 3) in cell units and rad or None, cost in cell units, stats)."""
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
                uv = _dedupe(smooth_polyline(costs, uv, smoothing))
            cost, ok = costs.polyline(uv)
            poses = np.column_stack([uv, _headings(uv)])
        else:
            verts = result.vertices
            if smoothing is not None:
                verts = shortcut_curved(verts, problem.pose_cost, time_limit_s=smoothing.time_limit_s)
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


def plan_to_dict(p: Plan) -> dict[str, Any]:
    """The PLAN.json object (plain lists and numbers; inf and NaN become null when written)."""
    return {
        "format": PLAN_FORMAT,
        "version": _VERSION,
        "status": p.status.value,
        "reason": p.reason,
        "planner": p.planner,
        "vehicle": p.vehicle,
        "frame_id": p.frame_id,
        "start": p.start.tolist(),
        "goal": p.goal.tolist(),
        "length_m": p.length_m,
        "cost": p.cost,
        "traversal_time_s": p.traversal_time_s,
        "poses": p.poses.tolist(),
        "speed_profile": p.profile.to_dict() if p.profile is not None else None,
        "statistics": dict(p.statistics),
    }


def save_plan(path: str | Path, p: Plan) -> Path:
    """Write ``p`` as PLAN.json atomically; returns the path."""
    path = Path(path)
    write_json_atomic(path, plan_to_dict(p))
    return path


def _num(v: Any) -> float:
    return math.inf if v is None else float(v)


def load_plan(path: str | Path) -> Plan:
    """Read a PLAN.json written by :func:`save_plan`."""
    path = Path(path)
    try:
        d = json.loads(path.read_text())
    except OSError as exc:
        raise InputError(f"plan {path}: cannot read ({exc.strerror})") from None
    except json.JSONDecodeError as exc:
        raise InputError(f"plan {path}: not JSON ({exc})") from None
    if not isinstance(d, dict) or d.get("format") != PLAN_FORMAT:
        raise InputError(f"plan {path}: not a {PLAN_FORMAT} file")
    try:
        sp = d["speed_profile"]
        prof = None
        if sp is not None:
            prof = SpeedProfile(
                *(np.asarray(sp[k], dtype=np.float64) for k in ("s", "t", "v", "a", "v_limit")),
                _num(sp["traversal_time_s"]),
                _num(sp["optimum_time_s"]),
                _num(sp.get("lp_bound_time_s")),
                _num(sp["time_ratio"]),
                _num(sp["max_overspeed_mps"]),
                dict(sp.get("statistics", {})),
            )
        nan3 = [math.nan] * 3
        return Plan(
            PlanStatus(d["status"]),
            np.asarray(d["poses"], dtype=np.float64).reshape(-1, 3),
            _num(d["length_m"]),
            _num(d["cost"]),
            prof,
            _num(d["traversal_time_s"]),
            str(d["planner"]),
            MappingProxyType(dict(d.get("statistics", {}))),
            str(d.get("reason", "")),
            np.array([math.nan if v is None else v for v in d.get("start", nan3)], dtype=np.float64),
            np.array([math.nan if v is None else v for v in d.get("goal", nan3)], dtype=np.float64),
            str(d.get("vehicle", "")),
            str(d.get("frame_id", "world")),
        )
    except (KeyError, ValueError, TypeError) as exc:
        raise InputError(f"plan {path}: bad or missing field ({exc})") from None
