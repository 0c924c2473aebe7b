"""The checks of :func:`planner.plan`'s inputs: arguments, the cost layer, the body, start and goal.

A bad argument raises :class:`perception.InputError`; a start or goal where the vehicle cannot stand
is a reason (``plan`` raises it or returns it with an INVALID_START / INVALID_GOAL status).
"""

from __future__ import annotations

import math
import tomllib
from typing import Any

import numpy as np

from costmap import CostGrid
from perception import ConfigError, InputError, Vehicle, load_vehicle, vehicle_from_mapping

from ._footprint import Footprint, FootprintMasks
from ._ompl import EXCLUDED_PLANNERS, PLANNERS
from ._result import PlanStatus
from ._smooth import SmoothParams
from ._speed import SpeedParams

__all__: list[str] = []

#: Largest seed OMPL's random number generator takes here.
MAX_SEED = 2**32 - 1


def check_planning_seeds(first: int, attempts: int, *, what: str) -> None:
    """InputError unless a run's planning seeds, ``first .. first + attempts - 1`` (one per attempt),
    are all at most :data:`MAX_SEED`; ``what`` says where ``first`` came from, in the user's terms
    (``--seed 4294967295``, ``scenario small seed 4294967294 (planning from seed + 1)``)."""
    last = first + attempts - 1
    if last > MAX_SEED:
        raise InputError(
            f"{what}: {attempts} planning attempt(s) use the seeds {first} to {last}, above the largest "
            f"planning seed {MAX_SEED}; give a smaller seed or fewer attempts (--attempts)"
        )


#: Largest |yaw| of a start or goal, rad: 100 turns. Any finite angle could be wrapped, but far out a
#: float has lost the angle's precision (at 1e16 rad its spacing is 2 rad; 1e300 holds no angle at all).
MAX_YAW_RAD = 200 * math.pi

#: Longest side of the vehicle's body in grid cells: the heading-binned body masks grow with its
#: square (~2 s at 100 cells, ~1 min at 300 on a 1000 x 1000 grid); a coarser grid plans the same body.
MAX_BODY_CELLS = 256

#: The vehicle keys a cost grid depends on (the analysis' thresholds and weights, the ground
#: factors, the inflation by the half-width): a grid built for another value of any is refused.
GRID_VEHICLE_KEYS = (
    "height_min",
    "height_max",
    "theta_max_deg",
    "h_max",
    "w_theta",
    "w_h",
    "width",
    "ground",
)


def _is_number(value: Any) -> bool:
    """A real number (bool is not one)."""
    return isinstance(value, (int, float, np.integer, np.floating)) and not isinstance(
        value, (bool, np.bool_)
    )


def _check_args(
    grid: Any,
    vehicle: Vehicle | str,
    time_limit_s: Any,
    planner: str,
    seed: Any,
    unknown_cost: float | None,
    smoothing: SmoothParams | None,
    speed: SpeedParams | None,
) -> tuple[Vehicle, str, SmoothParams]:
    """Check :func:`planner.plan`'s arguments (in this order; InputError for the first bad one):
    the vehicle, the planner's key (lower case) and the smoothing parameters (the defaults when None)."""
    if not isinstance(grid, CostGrid):
        raise InputError(f"grid must be a costmap.CostGrid, got {type(grid).__name__}")
    veh = load_vehicle(vehicle)
    if not (_is_number(time_limit_s) and math.isfinite(time_limit_s) and time_limit_s > 0):
        raise InputError(f"time_limit_s must be a finite number > 0, got {time_limit_s!r}")
    key = str(planner).lower()
    if key in EXCLUDED_PLANNERS:
        raise InputError(f"planner '{planner}' is not supported: {EXCLUDED_PLANNERS[key]}")
    if key not in PLANNERS:
        raise InputError(f"unknown planner '{planner}' (choose one of {', '.join(sorted(PLANNERS))})")
    if seed is not None and (
        isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or not 1 <= seed <= MAX_SEED
    ):
        raise InputError(f"seed must be an integer in [1, {MAX_SEED}], got {seed!r}")
    _check_grid(grid, veh)
    if unknown_cost is not None and not (
        _is_number(unknown_cost) and math.isfinite(unknown_cost) and unknown_cost >= 1
    ):
        raise InputError(f"unknown_cost must be a finite cost per metre >= 1, got {unknown_cost!r}")
    smoothing = smoothing or SmoothParams()
    smoothing.validate()
    (speed or SpeedParams()).validate()
    return veh, key, smoothing


def _check_grid(grid: CostGrid, veh: Vehicle) -> None:
    """InputError unless ``grid`` is at least 2 x 2 cells, was built for ``veh`` (the keys of
    :data:`GRID_VEHICLE_KEYS`, when the grid records its vehicle; else its name, when it has one)
    and holds the vehicle's body in at most :data:`MAX_BODY_CELLS` cells a side."""
    h, w = grid.shape
    if h < 2 or w < 2:
        raise InputError(f"grid is {h} x {w} cells; planning needs at least 2 x 2")
    if grid.vehicle_toml:
        try:
            built = vehicle_from_mapping(tomllib.loads(grid.vehicle_toml), source="the grid's vehicle")
        except (tomllib.TOMLDecodeError, ConfigError) as exc:
            raise InputError(f"grid's recorded vehicle is unreadable ({exc})") from None
        for key in GRID_VEHICLE_KEYS:
            a, b = getattr(built, key), getattr(veh, key)
            if (dict(a) if key == "ground" else a) != (dict(b) if key == "ground" else b):
                shown = "its ground factors differ" if key == "ground" else f"{key} {a!r} there, {b!r} here"
                raise InputError(
                    f"grid was built for vehicle '{built.name}', not for '{veh.name}' ({shown}); "
                    f"build the grid for this vehicle (trav costmap --vehicle {veh.name})"
                )
    elif grid.vehicle and grid.vehicle != veh.name:
        raise InputError(
            f"grid was built for vehicle '{grid.vehicle}', not for '{veh.name}'; build the grid for this "
            f"vehicle (trav costmap --vehicle {veh.name})"
        )
    side = max(veh.length, veh.width) / grid.resolution_m
    if side > MAX_BODY_CELLS:
        raise InputError(
            f"the vehicle's {veh.length:g} x {veh.width:g} m body is {side:.0f} cells long at "
            f"{grid.resolution_m:g} m per cell, more than {MAX_BODY_CELLS}; plan on a coarser grid"
        )


def _pose(name: str, value: Any) -> np.ndarray:
    """(3,) x, y, yaw (m, m, rad; yaw NaN when not given) of ``value``; InputError unless it is 2 or 3
    finite numbers with |yaw| <= :data:`MAX_YAW_RAD`."""
    p = np.asarray(value, dtype=np.float64).ravel()
    if p.shape not in ((2,), (3,)) or not np.all(np.isfinite(p)):
        raise InputError(f"{name} must be x, y or x, y, yaw (finite, m and rad), got {value!r}")
    if len(p) == 3 and abs(p[2]) > MAX_YAW_RAD:
        raise InputError(f"{name} yaw must be within +-{MAX_YAW_RAD:.1f} rad (100 turns), got {p[2]:g}")
    return np.append(p, np.nan) if len(p) == 2 else p


def _cost_layer(grid: CostGrid) -> np.ndarray:
    """The grid's ``cost`` layer as float64, cost per metre; InputError unless the cheapest traversable
    cell costs at least 1 and no cell costs 0 or less."""
    cost = np.asarray(grid.cost, dtype=np.float64)
    finite = cost[np.isfinite(cost)]
    if finite.size and finite.min() < 1.0 - 1e-6:
        raise InputError(
            f"grid 'cost' layer has a traversable cell costing {finite.min():g} < 1 per metre "
            "(costs are per metre with the cheapest cell = 1)"
        )
    if np.any(cost <= 0):
        raise InputError("grid 'cost' layer has values <= 0")
    return cost


def _footprint(footprint: Footprint | str, veh: Vehicle) -> Footprint | None:
    """The body to check: the vehicle's rectangle, None for a point, or as given."""
    if isinstance(footprint, Footprint):
        return footprint.validate()
    if footprint == "vehicle":
        return Footprint.of(veh)
    if footprint == "point":
        return None
    raise InputError(f"footprint must be 'vehicle', 'point' or a planner.Footprint, got {footprint!r}")


def _blocking(masks: FootprintMasks, uv: np.ndarray) -> tuple[str, str]:
    """What blocks the body at ``uv`` (cell units; :meth:`FootprintMasks.blocking`) and, when the grid's
    edge may, the remedies."""
    what = masks.blocking(float(uv[0]), float(uv[1]))
    if what == "touches an obstacle":
        return what, ""
    return what, (
        "; the body may not leave the grid: move the point inward, or a tolerance_m moves it to the "
        "nearest cell where the body fits, or an unknown_cost treats the space beyond the edge as unknown"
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
        uv = grid.world_to_units(p[:2])
        where = f"(row {rows[0]}, col {cols[0]})"
        if yaw is None and not masks.point_turn_free(float(uv[0]), float(uv[1]), every=False):
            what, edge = _blocking(masks, uv)
            return f"{name} ({p[0]:g}, {p[1]:g}): {body} {what} at every heading {where}{edge}"
        if yaw is not None and not masks.points_free(uv[None], masks.bits[masks.bin_of(yaw)])[0]:
            what, edge = _blocking(masks, uv)
            return f"{name} ({p[0]:g}, {p[1]:g}, yaw {math.degrees(yaw):g} deg): {body} {what} at that yaw {where}{edge}"
    return ""


def _check_endpoints(
    grid: CostGrid,
    cost: np.ndarray,
    s_pose: np.ndarray,
    g_pose: np.ndarray,
    *,
    yaws: tuple[float, float] | None,
    unknown_ok: bool,
    masks: FootprintMasks | None,
) -> tuple[PlanStatus, str] | None:
    """None when start and goal are both valid (:func:`_check_endpoint`), else the status and reason of
    the first one that is not, the start first. ``yaws``: the start's and goal's yaw, rad, to check the
    body at (a car's), or None for some heading (a 2-D vehicle turns on the spot)."""
    s_yaw, g_yaw = yaws if yaws is not None else (None, None)
    same_yaw = yaws is None or math.isclose(math.remainder(s_yaw - g_yaw, math.tau), 0.0, abs_tol=1e-9)
    if np.array_equal(s_pose[:2], g_pose[:2]) and same_yaw:
        raise InputError(
            f"start and goal are the same pose ({s_pose[0]:g}, {s_pose[1]:g}): there is nothing to plan"
        )
    for name, p, yaw, status in (
        ("start", s_pose, s_yaw, PlanStatus.INVALID_START),
        ("goal", g_pose, g_yaw, PlanStatus.INVALID_GOAL),
    ):
        why = _check_endpoint(name, p, grid, cost, unknown_ok, masks, yaw)
        if why:
            return status, why
    return None
