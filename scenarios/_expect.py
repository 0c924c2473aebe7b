"""A scenario's expectations (``[expect]``, with the vehicle's overrides) checked against one run.

Each check is a :class:`Check`: its name (the ``[expect]`` key, ``speed_limit``, ``body_in_world``
or ``avoid:<region>``), whether it holds, the value, the bound and a one-line message. Checks that
need a path (traversal time, T, safety, speed, regions) are only made when a path was found; a
missing path is the ``path_exists`` check's failure. ``path_exists = false`` holds when the planner
found the goal unreachable (``no_path``), or refused a start or goal that is truly blocked (a
clearly lethal truth cell within the vehicle's half-width); refusing a truly free endpoint is a
failure, not the expected "no path".

Beside the limit the profile was planned under (``speed_limit``), the speed is checked against the
limit the *true* terrain gives (``max_over_true_limit_mps``, default 0.15 m/s: what a perception
error costs; the message gives the metres driven above it), and the swept body must stay inside the
known world (``body_in_world``: how far a corner reaches beyond the truth grid, m).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from costmap import CostGrid
from planner import Plan, PlanStatus

from ._safety import PathSafety
from ._score import Scores
from .sim._scenario import Expectations

__all__ = [
    "OVERSPEED_TOLERANCE_MPS",
    "OVER_TRUE_SLACK_MPS",
    "Check",
    "check_expectations",
    "endpoint_blocked",
    "over_true_limit",
]

#: Largest speed above the planned limit that still counts as "never above", m/s (float rounding).
OVERSPEED_TOLERANCE_MPS = 1e-6

#: Speed above the true terrain's limit that ``over_true_limit_m`` of metrics.json still ignores, m/s.
OVER_TRUE_SLACK_MPS = 0.01


def over_true_limit(
    s: np.ndarray, v: np.ndarray, true_limit_mps: np.ndarray, *, slack_mps: float = OVER_TRUE_SLACK_MPS
) -> tuple[float, float]:
    """How far and how long a profile drives above the limit the true terrain gives.

    Parameters
    ----------
    s, v : (N,) float ndarray
        The profile's arc length (m) and speed (m/s).
    true_limit_mps : (N,) float ndarray
        The true terrain's limit at each sample, m/s.
    slack_mps : float
        Excess that does not count for the distance, m/s.

    Returns
    -------
    max_excess_mps : float
        Largest ``v - true_limit`` (0 when never above), m/s.
    metres : float
        Arc length of the intervals with an end more than ``slack_mps`` above the true limit, m.
    """
    excess = np.asarray(v, dtype=np.float64) - np.asarray(true_limit_mps, dtype=np.float64)
    if len(excess) == 0:
        return 0.0, 0.0
    over = excess > slack_mps
    ds = np.diff(np.asarray(s, dtype=np.float64))
    return float(max(0.0, np.nanmax(excess))), float(ds[over[:-1] | over[1:]].sum())


@dataclass(frozen=True)
class Check:
    """One expectation checked.

    Attributes
    ----------
    name : str
        The ``[expect]`` key, ``speed_limit`` or ``avoid:<region name>``.
    ok : bool
    value : float, bool, str or None
        What was measured (None when it could not be).
    bound : str
        The expectation, e.g. ``">= 0.98"``.
    message : str
        ``"<scenario>/<vehicle>: <what> <value> (expected <bound>)"``.
    """

    name: str
    ok: bool
    value: float | bool | str | None
    bound: str
    message: str

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready dict."""
        return {
            "name": self.name,
            "ok": self.ok,
            "value": self.value,
            "bound": self.bound,
            "message": self.message,
        }


def endpoint_blocked(truth: CostGrid, xy: np.ndarray, radius_m: float) -> bool:
    """True when a clearly lethal truth cell's centre lies within ``radius_m`` (+ half a cell) of ``xy`` (m)."""
    res = truth.resolution_m
    reach = radius_m + 0.5 * res
    h, w = truth.shape
    x, y = float(xy[0]), float(xy[1])
    (r0, r1), (c0, c1), _ = truth.world_to_index(np.array([[x - reach, y - reach], [x + reach, y + reach]]))
    rows, cols = np.mgrid[max(r0, 0) : min(r1, h - 1) + 1, max(c0, 0) : min(c1, w - 1) + 1]
    if rows.size == 0:
        return False
    centres = truth.index_to_world(rows.ravel(), cols.ravel())
    near = np.hypot(centres[:, 0] - x, centres[:, 1] - y) <= reach
    lethal = np.asarray(truth.layers["lethal"], dtype=bool) & ~np.asarray(
        truth.layers["lethal_dont_care"], dtype=bool
    )
    return bool(np.any(lethal[rows.ravel()[near], cols.ravel()[near]]))


def _fmt(v: float) -> str:
    return "nan" if v is None or (isinstance(v, float) and math.isnan(v)) else f"{v:.4g}"


def check_expectations(
    ex: Expectations,
    *,
    label: str,
    plan: Plan,
    scores: Scores,
    safety: PathSafety | None,
    min_traversability: float,
    truth: CostGrid,
    half_width_m: float,
    true_limit_mps: np.ndarray | None = None,
) -> tuple[Check, ...]:
    """Check ``ex`` against a run's outcome.

    Parameters
    ----------
    ex : Expectations
        The vehicle's expectations (``Scenario.expectations_for``).
    label : str
        ``"<scenario>/<vehicle>"``, the start of every message.
    plan : Plan
    scores : Scores
        Perception scores of the run.
    safety : PathSafety or None
        None when no path was found.
    min_traversability : float
        Lowest predicted T of the cells the path crosses.
    truth : CostGrid
        Truth layers (for refused endpoints).
    half_width_m : float, m
        Radius within which a refused endpoint must be truly blocked.
    true_limit_mps : (N,) float ndarray, optional
        The limit the true terrain gives at each profile sample, m/s (the
        ``max_over_true_limit_mps`` check needs it).

    Returns
    -------
    tuple of Check
    """
    out: list[Check] = []

    def add(name: str, ok: bool, value: Any, bound: str, what: str) -> None:
        shown = (
            value if isinstance(value, str) else _fmt(value) if not isinstance(value, bool) else str(value)
        )
        out.append(Check(name, bool(ok), value, bound, f"{label}: {what} {shown} (expected {bound})"))

    if ex.path_exists is not None:
        if ex.path_exists:
            add(
                "path_exists",
                plan.ok,
                plan.status.value,
                "ok",
                "plan status" + (f" [{plan.reason}]" if plan.reason else ""),
            )
        else:
            ok = plan.status is PlanStatus.NO_PATH
            if plan.status is PlanStatus.INVALID_START:
                ok = endpoint_blocked(truth, plan.start, half_width_m)
            elif plan.status is PlanStatus.INVALID_GOAL:
                ok = endpoint_blocked(truth, plan.goal, half_width_m)
            what = "plan status" + (f" [{plan.reason}]" if plan.reason else "")
            if not ok and not plan.ok:
                what += " but the refused endpoint is free in the truth;"
            add("path_exists", ok, plan.status.value, "no_path", what)
    if plan.ok and safety is not None:
        if ex.max_traversal_time_s is not None:
            t = plan.traversal_time_s
            add(
                "max_traversal_time_s",
                t <= ex.max_traversal_time_s,
                t,
                f"<= {ex.max_traversal_time_s:g} s",
                "traversal time",
            )
        if ex.min_traversability is not None:
            ok = math.isfinite(min_traversability) and min_traversability >= ex.min_traversability
            add(
                "min_traversability",
                ok,
                min_traversability,
                f">= {ex.min_traversability:g}",
                "lowest T on the path",
            )
        add(
            "max_safety_violations",
            safety.violations <= ex.max_safety_violations,
            float(safety.violations),
            f"<= {ex.max_safety_violations}",
            "truly lethal cells under the footprint",
        )
        over = plan.profile.max_overspeed_mps if plan.profile is not None else math.nan
        add(
            "speed_limit",
            over <= OVERSPEED_TOLERANCE_MPS,
            over,
            f"<= {OVERSPEED_TOLERANCE_MPS:g} m/s",
            "speed above the limit, m/s:",
        )
        if ex.max_over_true_limit_mps is not None and true_limit_mps is not None and plan.profile is not None:
            bound = ex.max_over_true_limit_mps
            top, metres = over_true_limit(plan.profile.s, plan.profile.v, true_limit_mps, slack_mps=bound)
            add(
                "max_over_true_limit_mps",
                top <= bound,
                top,
                f"<= {bound:g} m/s",
                f"speed above the true terrain's limit ({metres:.2f} m of the path above the bound), m/s:",
            )
        add(
            "body_in_world",
            safety.outside_reach_m <= 0.0,
            safety.outside_reach_m,
            "<= 0 m",
            f"body beyond the known world ({safety.outside_m:.2f} m of the path), m:",
        )
        for region in ex.avoid:
            name = region.name or "region"
            metres = safety.avoid_m.get(name, 0.0)
            add(f"avoid:{name}", metres == 0.0, metres, "0 m", f"path inside '{name}', m:")
    perception = (
        ("lethal_recall_min", "lethal recall", scores.lethal_recall, ex.lethal_recall_min, ">="),
        ("false_lethal_max", "false-lethal rate", scores.false_lethal_rate, ex.false_lethal_max, "<="),
        ("t_mae_max", "T MAE", scores.t_mae, ex.t_mae_max, "<="),
        ("slope_mae_max_deg", "slope MAE", scores.slope_mae_deg, ex.slope_mae_max_deg, "<="),
    )
    for key, what, value, bound, op in perception:
        if bound is None or not math.isfinite(value):
            continue
        ok = value >= bound if op == ">=" else value <= bound
        add(key, ok, float(value), f"{op} {bound:g}", what)
    return tuple(out)
