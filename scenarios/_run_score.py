"""A run scored against the final world's truth, and its metrics.json (without the timings).

:func:`score_run` takes what :func:`run_scenario` produced (the analysed cloud, the cost grid, the
kept plan) and measures it against the truth at the truth's resolution: the perception as ``trav
eval`` does, the path's safety (:func:`path_safety`: the swept body, the regions, the known world),
the speed against the planned limit and against the limit the true terrain gives, the speed per
true terrain class (:func:`terrain_speeds`), and the scenario's expectations
(:func:`check_expectations`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from costmap import CostGrid, CostmapParams, build_costmap
from perception import AnalysedCloud, Vehicle
from planner import Plan, SpeedLimits, speed_limits

from ._by_terrain import terrain_speeds
from ._expect import Check, check_expectations, over_true_limit
from ._safety import PathSafety, path_safety, resample_path, truth_reachable
from ._score import Scores, observed_mask, predicted_lethal, score_maps, surface_seen
from .sim._scenario import Region, Scenario
from .sim._truth import compute_truth

__all__ = ["METRICS_FORMAT", "RunScore", "run_metrics", "score_run", "world_geometry"]

#: ``format`` tag of metrics.json.
METRICS_FORMAT = "trav-stack/run"


def world_geometry(sc: Scenario, res: float) -> tuple[np.ndarray, tuple[int, int]]:
    """Origin (m) and (H, W) shape of a grid of cell ``res`` (m) over the scenario's world."""
    return sc.grid_geometry(res)


@dataclass(frozen=True, kw_only=True)
class RunScore:
    """What :func:`score_run` measured (the fields of :class:`RunResult` it fills, and the path's figures).

    Attributes
    ----------
    truth : CostGrid
        Truth layers of the final world (with classes).
    scores : Scores
    safety : PathSafety or None
    limits : SpeedLimits or None
        The path's limits on the cost grid (None without a path).
    true_limit_mps : (N,) float64 ndarray or None
        The true terrain's limit at each profile sample, m/s.
    checks : tuple of Check
    avoid : tuple of Region
    path : dict
        The path's figures of metrics.json ``plan`` (T, true limit, truth reachability).
    terrain : list of dict
        :func:`terrain_speeds` rows (empty without a path).
    """

    truth: CostGrid = field(repr=False)
    scores: Scores = field(repr=False)
    safety: PathSafety | None = field(repr=False)
    limits: SpeedLimits | None = field(repr=False)
    true_limit_mps: np.ndarray | None = field(repr=False)
    checks: tuple[Check, ...]
    avoid: tuple[Region, ...]
    path: dict[str, Any]
    terrain: list[dict[str, Any]]


def _perception_scores(
    sc: Scenario,
    veh: Vehicle,
    cloud: AnalysedCloud,
    points: np.ndarray,
    truth: CostGrid,
    costmap: CostmapParams | None = None,
) -> Scores:
    """Scores of the final cloud as ``trav eval`` computes them (its grid at the truth's resolution)."""
    res = truth.resolution_m
    cm = (costmap if costmap is not None else CostmapParams()).with_resolution(res)
    fine = build_costmap(cloud, veh, cm, origin_xy_m=truth.origin_xy_m, shape=truth.shape)
    seen = surface_seen(
        points, truth.layers["height"], truth.origin_xy_m, res, tolerance_m=sc.eval.surface_tolerance_m
    )
    scores, _, _ = score_maps(
        dict(truth.layers),
        pred_lethal=predicted_lethal(fine),
        observed=observed_mask(fine),
        pred_t=fine.layers.get("traversability"),
        pred_slope=fine.layers.get("slope_deg"),
        pred_gap=fine.layers.get("gap_m"),
        resolution_m=res,
        tolerance_m=sc.eval.tolerance_m,
        surface_seen=seen,
    )
    return scores


def score_run(
    sc: Scenario,
    veh: Vehicle,
    *,
    labels: str,
    plan: Plan,
    grid: CostGrid,
    cloud: AnalysedCloud,
    points: np.ndarray,
    start: tuple[float, float, float],
    goal: tuple[float, float, float],
    costmap: CostmapParams | None = None,
) -> RunScore:
    """Score a run against the truth of the scenario's final world (see the module text).

    Parameters
    ----------
    sc : Scenario
    veh : Vehicle
    labels : {"model", "truth", "none"}
        Without classes (``none``) the perception is scored against the truth without classes.
    plan : Plan
        The kept plan (with its profile when OK).
    grid : CostGrid
        The cost grid it was planned on.
    cloud : AnalysedCloud
        The final analysed cloud.
    points : (N, 3) float ndarray, m, world
        Every scan point (for the surface the sensor saw).
    start, goal : (x, y, yaw) m, m, rad
    costmap : CostmapParams, optional
        The run's cost-grid parameters; the perception is scored on a grid made with them at the
        truth's resolution, as ``trav eval`` does (default: the defaults).

    Returns
    -------
    RunScore
    """
    world = sc.build_world(-1)
    t_origin, t_shape = world_geometry(sc, sc.truth.resolution_m)
    truth_kw = {
        "origin_xy_m": t_origin,
        "resolution_m": sc.truth.resolution_m,
        "shape": t_shape,
        "params": sc.truth,
    }
    truth = compute_truth(world, veh, use_classes=True, **truth_kw)
    # the perception is scored against what it could know: without classes, g is unknown (as trav eval)
    score_truth = truth if labels != "none" else compute_truth(world, veh, use_classes=False, **truth_kw)
    scores = _perception_scores(sc, veh, cloud, points, score_truth, costmap)
    ex = sc.expectations_for(veh.name)
    safety = limits = true_limit = None
    min_t = min_t_true = over_true = math.nan
    over_true_m = math.nan
    terrain: list[dict[str, Any]] = []
    if plan.ok:
        safety = path_safety(plan.poses, veh, truth, avoid=ex.avoid)
        limits = speed_limits(grid, plan.poses, veh)
        finite = np.isfinite(limits.traversability)
        min_t = float(np.nanmin(limits.traversability)) if finite.any() else math.nan
        # as the perception scores: without classes, against what geometry alone could know
        true_limits = speed_limits(score_truth, plan.poses, veh)
        true_limit = true_limits.at(plan.profile.s)
        over_true, over_true_m = over_true_limit(plan.profile.s, plan.profile.v, true_limit)
        samples, _ = resample_path(plan.poses, spacing_m=0.5 * truth.resolution_m)
        t_true = truth.sample("traversability", samples[:, :2])
        care = truth.sample("dont_care", samples[:, :2], outside=1.0) == 0
        sel = care & np.isfinite(t_true)
        min_t_true = float(t_true[sel].min()) if sel.any() else math.nan
        terrain = terrain_speeds(plan.poses, plan.profile, limits, true_limits, score_truth)
    checks = check_expectations(
        ex,
        label=f"{sc.name}/{veh.name}",
        plan=plan,
        scores=scores,
        safety=safety,
        min_traversability=min_t,
        truth=truth,
        half_width_m=veh.half_width,
        true_limit_mps=true_limit,
    )
    path = {
        "min_traversability": min_t,
        "min_traversability_true": min_t_true,
        "max_over_true_limit_mps": over_true,
        "over_true_limit_m": over_true_m,
        "truth_reachable": truth_reachable(truth, start, goal, veh.half_width),
    }
    return RunScore(
        truth=truth,
        scores=scores,
        safety=safety,
        limits=limits,
        true_limit_mps=true_limit,
        checks=checks,
        avoid=ex.avoid,
        path=path,
        terrain=terrain,
    )


def run_metrics(
    sc: Scenario,
    veh: Vehicle,
    params: Any,
    pl: Plan,
    score: RunScore,
    grid: CostGrid,
    *,
    counts: dict[str, int],
    path: dict[str, Any],
) -> dict[str, Any]:
    """metrics.json without the timings (those are added by the caller)."""
    prof = pl.profile
    stats = pl.statistics
    return {
        "format": METRICS_FORMAT,
        "version": 1,
        "scenario": sc.name,
        "vehicle": veh.name,
        "labels": params.labels,
        "scenario_seed": sc.seed,
        "params": {
            "resolution_m": params.resolution_m,
            "planner": params.planner,
            "attempts": params.attempts,
            "plan_time_s": params.plan_time_s,
            "smooth_time_s": params.smooth_time_s,
            "seed": params.seed,
        },
        "ok": all(c.ok for c in score.checks),
        "failures": [c.message for c in score.checks if not c.ok],
        "checks": [c.to_dict() for c in score.checks],
        "counts": counts,
        "grid": {
            "shape": list(grid.shape),
            "resolution_m": grid.resolution_m,
            "origin_xy_m": grid.origin_xy_m.tolist(),
            "known_share": float(np.isfinite(grid.cost).mean()),
            "lethal_share": float(np.isposinf(grid.cost).mean()),
        },
        "perception": score.scores.to_dict(),
        "plan": {
            "status": pl.status.value,
            "reason": pl.reason,
            "planner": pl.planner,
            "seed": stats.get("seed"),
            "attempts": [{k: v for k, v in a.items()} for a in stats.get("attempts", [])],
            "length_m": pl.length_m,
            "cost": pl.cost,
            "traversal_time_s": pl.traversal_time_s,
            "optimum_time_s": prof.optimum_time_s if prof else math.nan,
            "lp_bound_time_s": prof.lp_bound_time_s if prof else math.nan,
            "time_ratio": prof.time_ratio if prof else math.nan,
            "mean_speed_mps": pl.length_m / pl.traversal_time_s
            if prof and pl.traversal_time_s > 0
            else math.nan,
            "max_speed_mps": float(prof.v.max()) if prof else math.nan,
            "max_overspeed_mps": prof.max_overspeed_mps if prof else math.nan,
            "optimum": prof.statistics.get("optimum") if prof else None,
            **path,
            **score.path,
        },
        "safety": score.safety.to_dict() if score.safety is not None else None,
        "terrain": score.terrain,
    }
