"""``trav run``: a scenario end to end -- simulate, perceive, map, plan, profile, score, check, record.

For one vehicle: the scenario's scans (and camera images) are simulated along its trajectory and
fused one by one: ``TraversabilityAnalyser.update`` with the scan (world frame), then the camera
labels (``labels = "model"``: the shipped segmentation model on the rendered images through
:func:`perception.apply_camera_labels`; ``"masks"``: the rendered images' true masks through the
same projection, a perfect camera classifier that sees only what the cameras see; ``"truth"``: the
simulator's per-point classes, seen or not, for debugging; ``"none"``: geometry only), then ``CostmapBuilder.update`` on the rows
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

from costmap import CostGrid, CostmapBuilder, ParamTables, save_grid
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
from planner import Plan, SpeedLimits, save_plan

from ._expect import Check
from ._planning import MARGINS, footprint_radius, plan_with_margins
from ._run_score import METRICS_FORMAT, run_metrics, score_run, world_geometry
from ._safety import PathSafety
from ._score import Scores
from .sim._scenario import Region, Scenario, load_scenario
from .sim._simulate import iter_frames
from .sim._trajectory import pose_count

__all__ = [
    "LABEL_MEANING",
    "LABEL_SOURCES",
    "METRICS_FORMAT",
    "RunParams",
    "RunResult",
    "run_defaults_line",
    "run_scenario",
    "simulate_frames",
]

#: Where the camera classes come from (``--labels``).
LABEL_SOURCES = ("model", "masks", "truth", "none")
# ``--labels`` -> the classes of the scan loop (perception.fuse_frames)
_CLASSES = {"model": "camera", "masks": "masks", "truth": "truth", "none": "none"}

#: What each label source is, as the verbs print it.
LABEL_MEANING = {
    "model": "the shipped segmentation model on the camera images",
    "masks": "the camera images' true masks, a perfect camera classifier",
    "truth": "the simulator's class of every point, seen by a camera or not",
    "none": "geometry only",
}

#: ``progress(stage, done, total)``: stages "scans", "plan", "score".
Progress = Callable[[str, int, int], None]


@dataclass(frozen=True)
class RunParams:
    """How :func:`run_scenario` runs.

    Attributes
    ----------
    labels : {"model", "masks", "truth", "none"}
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


@dataclass(frozen=True, kw_only=True)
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


def run_defaults_line(sc: Scenario, vehicle: Vehicle, *, chosen: bool, labels: str) -> str:
    """``trav run: <scenario> / <vehicle> (...), labels <labels> (...)``: what a run uses, defaults named."""
    who = "" if chosen else " (the scenario's first vehicle; --vehicle to choose)"
    return f"trav run: {sc.name} / {vehicle.name}{who}, labels {labels} ({LABEL_MEANING[labels]})"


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


def run_scenario(
    scenario: Scenario | str | Path | None = None,
    *,
    vehicle: str | Vehicle | None = None,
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
    vehicle : str or Vehicle, optional
        A vehicle of the scenario by name (default its first), a preset, a TOML path, or a
        :class:`perception.Vehicle` (used as it is). The expectations are the scenario's for the
        vehicle's name (``[expect.by_vehicle.<name>]``).
    out_dir : path, optional
        Write ``run.rrd``, ``report.md`` (+ PNGs), ``metrics.json``, ``plan.json`` and ``grid.npz``
        there; nothing is written when None.
    params : RunParams, optional
    view : bool
        Also stream the recording to a spawned rerun viewer (needs ``out_dir``).
    progress : callable(stage, done, total), optional
    frames : sequence of Frame, optional
        Frames simulated before (:func:`simulate_frames`; with images for ``labels`` ``"model"`` and ``"masks"``),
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
    veh = vehicle if isinstance(vehicle, Vehicle) else sc.vehicle(vehicle)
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
    p = replace(p, resolution_m=cm.resolution_m)  # what the run used, for the planner and metrics.json
    analyser = TraversabilityAnalyser(veh, stack.analysis)
    origin, shape = world_geometry(sc, cm.resolution_m)
    builder = CostmapBuilder(veh, cm, origin_xy_m=origin, shape=shape)
    segmenter = _KeepingSegmenter(_segmenter()) if p.labels == "model" else None
    cameras = p.labels in ("model", "masks")
    if cameras and frames and sc.rig.cameras and not frames[0].images:
        raise InputError(f"run_scenario: labels {p.labels!r} needs frames simulated with images")
    total = len(frames) if frames is not None else sum(pose_count(ps.trajectory) for ps in sc.passes)
    source = frames if frames is not None else iter_frames(sc, images=cameras)
    points, poses = [], []
    n_images = 0
    t_sim = t_per = t_rec = 0.0
    # the body each scan is cleared of and filled under: the analysed vehicle's own, as the run always
    # did (trav eval takes the rig's, the frames' footprint_m: the two differ, docs/running.md)
    own = (float(veh.length), float(veh.width))
    fused = fuse_frames(analyser, source, classes=_CLASSES[p.labels], segmenter=segmenter, footprint_m=own)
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
    all_points = np.concatenate(points) if points else np.zeros((0, 3))
    score = score_run(
        sc,
        veh,
        labels=p.labels,
        plan=result_plan,
        grid=grid,
        cloud=cloud,
        points=all_points,
        start=start,
        goal=goal,
        costmap=cm,
    )
    timings["score_s"] = time.perf_counter() - t
    if progress:
        progress("score", 1, 1)
    timings["pipeline_s"] = time.perf_counter() - tick
    metrics = run_metrics(
        sc,
        veh,
        p,
        result_plan,
        score,
        grid,
        counts={
            "scans": len(points),
            "points": len(all_points),
            "images": n_images,
            "cloud_points": len(cloud.xyz),
        },
        path={
            "margin": p.margin,
            "inflation_radius_m": veh.half_width,
            "footprint_radius_m": footprint_radius(veh),
            "body_conflicts": conflicts,
        },
    )
    return RunResult(
        scenario=sc.name,
        vehicle=veh.name,
        labels=p.labels,
        plan=result_plan,
        grid=grid,
        truth=score.truth,
        scores=score.scores,
        safety=score.safety,
        limits=score.limits,
        true_limit_mps=score.true_limit_mps,
        checks=score.checks,
        metrics=metrics,
        cloud=cloud,
        trajectory=np.asarray(poses).reshape(-1, 4, 4),
        avoid=score.avoid,
        out_dir=out,
    )
