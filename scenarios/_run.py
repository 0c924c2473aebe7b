"""``trav run``: a scenario end to end -- simulate, perceive, map, plan, profile, score, check, record.

For one vehicle: the scenario's scans (and camera images) are simulated along its trajectory and
fused one by one: ``TraversabilityAnalyser.update`` with the scan (world frame), then the camera
labels (``labels = "model"``: the shipped UNet on the rendered images through
:func:`perception.apply_camera_labels`; ``"truth"``: the simulator's per-point classes, a perfect
segmentation for debugging; ``"none"``: geometry only), then ``CostmapBuilder.update`` on the rows
that changed. The cost grid covers the world at ``RunParams.resolution_m``. Planning follows
:mod:`._planning` (deterministic first-solution attempts, the grid optimum as a yardstick of the
homotopy class, larger margins when the body rectangle hits the grid's own obstacles), then the
speed profile (Ruckig, CasADi optimum) of the kept path. Everything is scored against the final
world's truth: the perception as ``trav eval`` does (0.1 m truth grid), the path by
:func:`path_safety`, and the scenario's expectations by :func:`check_expectations`.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field, replace
from functools import lru_cache
from pathlib import Path
from types import MappingProxyType
from typing import Any

import numpy as np

from costmap import CostGrid, CostmapBuilder, CostmapParams, ParamTables, build_costmap, save_grid
from perception import (
    AnalysedCloud,
    ConfigError,
    InputError,
    TraversabilityAnalyser,
    Vehicle,
    fuse_frames,
    write_json_atomic,
)
from perception.io import Frame
from planner import Plan, SpeedLimits, save_plan, speed_limits

from ._expect import Check, check_expectations
from ._planning import MARGINS, footprint_radius, plan_with_margins
from ._safety import PathSafety, path_safety, resample_path, truth_reachable
from ._score import Scores, observed_mask, predicted_lethal, score_maps, surface_seen
from .sim._scenario import Region, Scenario, load_scenario
from .sim._simulate import iter_frames
from .sim._trajectory import pose_count
from .sim._truth import compute_truth

__all__ = ["LABEL_SOURCES", "METRICS_FORMAT", "RunParams", "RunResult", "run_scenario", "simulate_frames"]

#: Where the camera classes come from (``--labels``).
LABEL_SOURCES = ("model", "truth", "none")
# ``--labels`` -> the classes of the scan loop (perception.fuse_frames)
_CLASSES = {"model": "camera", "truth": "truth", "none": "none"}

#: ``format`` tag of metrics.json.
METRICS_FORMAT = "trav-stack/run"

#: ``progress(stage, done, total)``: stages "scans", "plan", "score".
Progress = Callable[[str, int, int], None]


@dataclass(frozen=True)
class RunParams:
    """How :func:`run_scenario` runs.

    Attributes
    ----------
    labels : {"model", "truth", "none"}
        Source of the ground classes (see the module text).
    resolution_m : float or None
        Cost grid cell, m; None: the ``[costmap]`` ``resolution_m`` (0.2 m by default).
    planner : str
        OMPL planner of every attempt (``planner.PLANNERS``). A first-solution planner
        (``rrtconnect``) keeps runs deterministic; an optimising one (``bitstar``) stops on its timer.
    attempts : int
        Planning queries (seeds ``seed .. seed + attempts - 1``); the cheapest path is kept.
    plan_time_s : float
        OMPL time limit of each attempt, s. A first-solution planner gives the same path whatever
        the load only when it finishes within it, so it is generous (RRT-Connect needs 0.01-2 s on
        the built-in scenarios); an attempt that times out is recorded and the next seed tried.
    smooth_time_s : float
        Post-processing budget of each attempt, s; large enough that it converges (deterministic).
    seed : int or None
        First planning seed (>= 1); None: the scenario's seed + 1.
    margin : {"footprint", "half_width"}
        ``footprint``: the planner checks the body rectangle along the path and at every turn
        (``planner.plan(..., footprint="vehicle")``); ``half_width``: the centre line only, on the
        grid inflated by the half-width (see :mod:`._planning`).
    param_tables : costmap.ParamTables or None
        ``[analysis]`` and ``[costmap]`` keys over the scenario's (``--params FILE.toml``,
        :func:`costmap.load_params`).
    """

    labels: str = "model"
    resolution_m: float | None = None
    planner: str = "rrtconnect"
    attempts: int = 4
    plan_time_s: float = 10.0
    smooth_time_s: float = 10.0
    seed: int | None = None
    margin: str = "footprint"
    param_tables: ParamTables | None = None

    def validate(self) -> RunParams:
        """Raise ConfigError naming a bad field; returns self."""
        if self.labels not in LABEL_SOURCES:
            raise ConfigError(
                f"RunParams.labels must be one of {', '.join(LABEL_SOURCES)}, got {self.labels!r}"
            )
        for name in ("resolution_m", "plan_time_s", "smooth_time_s"):
            v = getattr(self, name)
            if name == "resolution_m" and v is None:
                continue
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0):
                raise ConfigError(f"RunParams.{name} must be a finite number > 0, got {v!r}")
        if not (isinstance(self.attempts, int) and self.attempts >= 1):
            raise ConfigError(f"RunParams.attempts must be an integer >= 1, got {self.attempts!r}")
        if self.margin not in MARGINS:
            raise ConfigError(f"RunParams.margin must be one of {', '.join(MARGINS)}, got {self.margin!r}")
        if self.seed is not None and not (isinstance(self.seed, int) and self.seed >= 1):
            raise ConfigError(f"RunParams.seed must be an integer >= 1, got {self.seed!r}")
        if self.param_tables is not None and not isinstance(self.param_tables, ParamTables):
            raise ConfigError(
                f"RunParams.param_tables must be costmap.ParamTables, got {self.param_tables!r}"
            )
        return self


@dataclass(frozen=True)
class RunResult:
    """One scenario run for one vehicle.

    Attributes
    ----------
    scenario, vehicle, labels : str
    plan : Plan
        With the speed profile when a path was found.
    grid : CostGrid
        The cost grid the plan was made on (world extent, ``RunParams.resolution_m``).
    truth : CostGrid
        Truth layers of the final world at the truth's resolution (with classes).
    scores : Scores
        Perception scores (as ``trav eval``).
    safety : PathSafety or None
        None when no path was found.
    limits : SpeedLimits or None
        Speed-limit zones along the path (predicted T per zone), None without a path.
    true_limit_mps : (N,) float64 ndarray or None
        The limit the true terrain gives at each profile sample, m/s.
    checks : tuple of Check
    metrics : mapping
        The content of metrics.json.
    cloud : AnalysedCloud
        The final analysed cloud.
    trajectory : (F, 4, 4) float64 ndarray
        world_from_base of every scan.
    avoid : tuple of Region
        The vehicle's regions to avoid.
    out_dir : Path or None
    """

    scenario: str
    vehicle: str
    labels: str
    plan: Plan
    grid: CostGrid = field(repr=False)
    truth: CostGrid = field(repr=False)
    scores: Scores = field(repr=False)
    safety: PathSafety | None = field(repr=False)
    limits: SpeedLimits | None = field(repr=False)
    true_limit_mps: np.ndarray | None = field(repr=False)
    checks: tuple[Check, ...] = ()
    metrics: Any = field(default_factory=dict, repr=False)
    cloud: AnalysedCloud | None = field(default=None, repr=False)
    trajectory: np.ndarray = field(default_factory=lambda: np.zeros((0, 4, 4)), repr=False)
    avoid: tuple[Region, ...] = ()
    out_dir: Path | None = None

    @property
    def failures(self) -> tuple[str, ...]:
        """Messages of the checks that do not hold."""
        return tuple(c.message for c in self.checks if not c.ok)

    @property
    def ok(self) -> bool:
        """True when every expectation holds."""
        return all(c.ok for c in self.checks)


@lru_cache(maxsize=1)
def _segmenter() -> Any:
    from perception import Segmenter

    return Segmenter()


class _KeepingSegmenter:
    """The segmenter, remembering its last predictions (for the recording)."""

    def __init__(self, inner: Any) -> None:
        self.inner = inner
        self.last: list[Any] = []

    def predict(self, images: list[np.ndarray], **kw: Any) -> list[Any]:
        self.last = self.inner.predict(images, **kw)
        return self.last


def simulate_frames(scenario: Scenario | str | Path, *, images: bool) -> list[Frame]:
    """All frames of the scenario (scans, and camera images when ``images``), in order."""
    return list(iter_frames(scenario, images=images))


def _world_geometry(sc: Scenario, res: float) -> tuple[np.ndarray, tuple[int, int]]:
    return sc.grid_geometry(res)


def _perception_scores(
    sc: Scenario, veh: Vehicle, cloud: AnalysedCloud, points: np.ndarray, truth: CostGrid
) -> Scores:
    """Scores of the final cloud as ``trav eval`` computes them (its grid at the truth's resolution)."""
    res = truth.resolution_m
    fine = build_costmap(
        cloud, veh, CostmapParams(resolution_m=res), origin_xy_m=truth.origin_xy_m, shape=truth.shape
    )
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


def run_scenario(
    scenario: Scenario | str | Path | None = None,
    *,
    vehicle: str | None = None,
    out_dir: str | Path | None = None,
    params: RunParams | None = None,
    view: bool = False,
    progress: Progress | None = None,
    frames: Sequence[Frame] | None = None,
) -> RunResult:
    """Run a scenario end to end for one vehicle and check its expectations.

    Parameters
    ----------
    scenario : Scenario, built-in name or TOML path, optional
        Default: the built-in ``small``.
    vehicle : str, optional
        A vehicle of the scenario (default its first), or a preset / TOML path.
    out_dir : path, optional
        Write ``run.rrd``, ``report.md`` (+ PNGs), ``metrics.json``, ``plan.json`` and ``grid.npz``
        there; nothing is written when None.
    params : RunParams, optional
    view : bool
        Also stream the recording to a spawned rerun viewer (needs ``out_dir``).
    progress : callable(stage, done, total), optional
    frames : sequence of Frame, optional
        Frames simulated before (:func:`simulate_frames`; with images for ``labels = "model"``),
        to share them between vehicles.

    Returns
    -------
    RunResult

    Raises
    ------
    ConfigError
        A scenario without ``[plan]``, bad parameters.
    InputError
        Frames without the camera images the labels need.
    """
    from ._recording import RunRecorder
    from ._report import write_report

    sc = load_scenario(scenario if scenario is not None else "small")
    p = (params or RunParams()).validate()
    if sc.plan is None:
        raise ConfigError(f"scenario {sc.name}: has no [plan] table (start and goal); trav run needs one")
    if view and out_dir is None:
        raise InputError("run_scenario: view=True needs out_dir (the recording is saved there)")
    veh = sc.vehicle(vehicle)
    timings: dict[str, float] = {}
    out = Path(out_dir) if out_dir is not None else None
    tick = time.perf_counter()
    recorder = RunRecorder(out / "run.rrd", sc, veh, view=view) if out is not None else None
    recording = {"file": "run.rrd", "recording_id": recorder.recording_id} if recorder is not None else {}
    try:
        result = _run(sc, veh, p, out, recorder, progress, frames, timings)
        record_s = timings.pop("record_scans_s", 0.0)
        if recorder is not None:
            t = time.perf_counter()
            recorder.log_result(result)
            recorder.close()
            recorder = None
            timings["record_s"] = time.perf_counter() - t + record_s
    except BaseException:
        if recorder is not None:
            recorder.abort()
        raise

    def timed() -> dict[str, Any]:
        extra = {"recording": recording} if recording else {}
        return {**result.metrics, **extra, "timings_s": {k: round(v, 3) for k, v in timings.items()}}

    if out is not None:
        t = time.perf_counter()
        save_plan(out / "plan.json", result.plan)
        save_grid(out / "grid.npz", result.grid)
        write_report(replace(result, metrics=timed()), out)
        timings["files_s"] = time.perf_counter() - t
    timings["total_s"] = time.perf_counter() - tick
    metrics = timed()
    if out is not None:
        write_json_atomic(out / "metrics.json", metrics)
    return replace(result, metrics=MappingProxyType(metrics), out_dir=out)


def _run(
    sc: Scenario,
    veh: Vehicle,
    p: RunParams,
    out: Path | None,
    recorder: Any,
    progress: Progress | None,
    frames: Sequence[Frame] | None,
    timings: dict[str, float],
) -> RunResult:
    tick = time.perf_counter()
    stack = sc.stack_params(p.param_tables)
    cm = stack.costmap if p.resolution_m is None else stack.costmap.with_resolution(p.resolution_m)
    analyser = TraversabilityAnalyser(veh, stack.analysis)
    origin, shape = _world_geometry(sc, cm.resolution_m)
    builder = CostmapBuilder(veh, cm, origin_xy_m=origin, shape=shape)
    segmenter = _KeepingSegmenter(_segmenter()) if p.labels == "model" else None
    if segmenter is not None and frames and sc.rig.cameras and not frames[0].images:
        raise InputError("run_scenario: labels 'model' needs frames simulated with images")
    total = len(frames) if frames is not None else sum(pose_count(ps.trajectory) for ps in sc.passes)
    source = frames if frames is not None else iter_frames(sc, images=p.labels == "model")
    points, poses = [], []
    n_images = 0
    t_sim = t_per = t_rec = 0.0
    fused = fuse_frames(analyser, source, classes=_CLASSES[p.labels], segmenter=segmenter)
    for i, (fr, report) in enumerate(fused):
        t = time.perf_counter()
        builder.update(analyser.cloud)
        t_sim += report.read_ms / 1e3
        t_per += (report.stats.total_ms + report.label_ms) / 1e3 + time.perf_counter() - t
        n_images += len(report.images)
        t = time.perf_counter()
        if recorder is not None:
            recorder.log_scan(fr, segmenter.last if segmenter is not None and fr.images else None)
        t_rec += time.perf_counter() - t
        points.append(fr.points)
        poses.append(fr.T_world_from_base)
        if progress:
            progress("scans", i + 1, total)
    timings.update(simulate_s=t_sim, perceive_s=t_per, record_scans_s=t_rec)
    cloud = analyser.cloud
    t = time.perf_counter()
    start = (sc.plan.start[0], sc.plan.start[1], math.radians(sc.plan.start[2]))
    goal = (sc.plan.goal[0], sc.plan.goal[1], math.radians(sc.plan.goal[2]))
    seed = p.seed if p.seed is not None else sc.seed + 1
    grid = builder.grid
    result_plan, conflicts = plan_with_margins(grid, start, goal, veh, p, seed=seed, progress=progress)
    timings["plan_s"] = time.perf_counter() - t

    t = time.perf_counter()
    world = sc.build_world(-1)
    t_origin, t_shape = _world_geometry(sc, sc.truth.resolution_m)
    truth_kw = {
        "origin_xy_m": t_origin,
        "resolution_m": sc.truth.resolution_m,
        "shape": t_shape,
        "params": sc.truth,
    }
    truth = compute_truth(world, veh, use_classes=True, **truth_kw)
    # the perception is scored against what it could know: without classes, g is unknown (as trav eval)
    score_truth = truth if p.labels != "none" else compute_truth(world, veh, use_classes=False, **truth_kw)
    all_points = np.concatenate(points) if points else np.zeros((0, 3))
    scores = _perception_scores(sc, veh, cloud, all_points, score_truth)
    ex = sc.expectations_for(veh.name)
    safety = limits = true_limit = None
    min_t = min_t_true = over_true = math.nan
    if result_plan.ok:
        safety = path_safety(result_plan.poses, veh, truth, avoid=ex.avoid)
        limits = speed_limits(grid, result_plan.poses, veh)
        min_t = (
            float(np.nanmin(limits.traversability)) if np.isfinite(limits.traversability).any() else math.nan
        )
        true_limits = speed_limits(truth, result_plan.poses, veh)
        true_limit = true_limits.at(result_plan.profile.s)
        over_true = float(max(0.0, np.max(result_plan.profile.v - true_limit)))
        samples, _ = resample_path(result_plan.poses, spacing_m=0.5 * truth.resolution_m)
        t_true = truth.sample("traversability", samples[:, :2])
        care = truth.sample("dont_care", samples[:, :2], outside=1.0) == 0
        sel = care & np.isfinite(t_true)
        min_t_true = float(t_true[sel].min()) if sel.any() else math.nan
    checks = check_expectations(
        ex, label=f"{sc.name}/{veh.name}", plan=result_plan, scores=scores, safety=safety,
        min_traversability=min_t, truth=truth, half_width_m=veh.half_width,
    )  # fmt: skip
    timings["score_s"] = time.perf_counter() - t
    if progress:
        progress("score", 1, 1)
    timings["pipeline_s"] = time.perf_counter() - tick
    metrics = _metrics(
        sc, veh, p, result_plan, scores, safety, checks, grid,
        counts={"scans": len(points), "points": len(all_points), "images": n_images, "cloud_points": len(cloud.xyz)},
        path={
            "margin": p.margin, "inflation_radius_m": veh.half_width, "footprint_radius_m": footprint_radius(veh),
            "body_conflicts": conflicts,
            "min_traversability": min_t, "min_traversability_true": min_t_true, "max_over_true_limit_mps": over_true,
            "truth_reachable": truth_reachable(truth, start, goal, veh.half_width),
        },
    )  # fmt: skip
    return RunResult(
        sc.name, veh.name, p.labels, result_plan, grid, truth, scores, safety, limits, true_limit,
        checks, metrics, cloud, np.asarray(poses).reshape(-1, 4, 4), ex.avoid, out,
    )  # fmt: skip


def _metrics(
    sc: Scenario,
    veh: Vehicle,
    p: RunParams,
    pl: Plan,
    scores: Scores,
    safety: PathSafety | None,
    checks: tuple[Check, ...],
    grid: CostGrid,
    *,
    counts: dict[str, int],
    path: dict[str, float],
) -> dict[str, Any]:
    """metrics.json without the timings (those are added by the caller)."""
    prof = pl.profile
    stats = pl.statistics
    return {
        "format": METRICS_FORMAT,
        "version": 1,
        "scenario": sc.name,
        "vehicle": veh.name,
        "labels": p.labels,
        "scenario_seed": sc.seed,
        "params": {
            "resolution_m": grid.resolution_m,
            "planner": p.planner,
            "attempts": p.attempts,
            "plan_time_s": p.plan_time_s,
            "smooth_time_s": p.smooth_time_s,
            "seed": p.seed,
        },
        "ok": all(c.ok for c in checks),
        "failures": [c.message for c in checks if not c.ok],
        "checks": [c.to_dict() for c in checks],
        "counts": counts,
        "grid": {
            "shape": list(grid.shape),
            "resolution_m": grid.resolution_m,
            "origin_xy_m": grid.origin_xy_m.tolist(),
            "known_share": float(np.isfinite(grid.cost).mean()),
            "lethal_share": float(np.isposinf(grid.cost).mean()),
        },
        "perception": scores.to_dict(),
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
        },
        "safety": safety.to_dict() if safety is not None else None,
    }
