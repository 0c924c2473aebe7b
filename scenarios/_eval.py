"""``trav eval``: fuse a scenario's simulated scans with the perception, rasterise, score against truth.

For each vehicle: the scans of each pass go through the scan loop in order
(:func:`perception.fuse_frames`; with the simulator's per-point classes when ``classes = "truth"``,
as a perfect segmentation); after the last scan of each pass the analysed cloud is rasterised with
``build_costmap`` on the world's grid (origin and size of the world, the truth's resolution) and
scored against the truth of the world as it was during that pass (:mod:`._score`). The report's
scores are those of the final pass. The analysis and cost-grid parameters are the scenario's
(``[analysis]``, ``[costmap]``; the grid's resolution is always the truth's), with the keys of
``params`` (``--params FILE.toml``) over them.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from costmap import CostGrid, ParamTables, StackParams, build_costmap
from perception import AnalysedCloud, ConfigError, TraversabilityAnalyser, Vehicle, fuse_frames
from perception.io import Frame

from ._score import Scores, score_grid_maps, surface_seen
from .sim._lidar import LidarSpec
from .sim._scenario import Scenario, load_scenario
from .sim._schema import spec_to_dict
from .sim._simulate import iter_frames
from .sim._truth import compute_truth

__all__ = ["EvalReport", "VehicleEval", "evaluate", "evaluate_vehicle", "print_report"]


@dataclass(frozen=True)
class VehicleEval:
    """The evaluation of one vehicle.

    Attributes
    ----------
    vehicle : str
    scores : Scores
        After the final pass.
    pass_scores : tuple of Scores
        After each pass, against that pass's world.
    scans, points : int
        Scans fused and points in them.
    analysis_ms : float
        Total time in ``update``, ms.
    grid, truth : CostGrid
        The final predicted and true grids.
    missed, false : (H, W) bool ndarray
        Cells counted as missed lethal and as false lethal.
    cloud : AnalysedCloud or None
        The final analysed cloud.
    """

    vehicle: str
    scores: Scores
    pass_scores: tuple[Scores, ...]
    scans: int
    points: int
    analysis_ms: float
    grid: CostGrid = field(repr=False)
    truth: CostGrid = field(repr=False)
    missed: np.ndarray = field(repr=False)
    false: np.ndarray = field(repr=False)
    cloud: AnalysedCloud | None = field(default=None, repr=False)


@dataclass(frozen=True)
class EvalReport:
    """All vehicles of one scenario."""

    scenario: str
    lidar: LidarSpec
    classes: str
    results: tuple[VehicleEval, ...]
    failures: tuple[str, ...] = ()

    @property
    def ok(self) -> bool:
        """True when every checked threshold of the scenario's expectations holds."""
        return not self.failures

    def to_dict(self) -> dict[str, object]:
        """JSON-ready summary."""
        return {
            "scenario": self.scenario,
            "lidar": spec_to_dict(self.lidar),
            "classes": self.classes,
            "ok": self.ok,
            "failures": list(self.failures),
            "vehicles": {
                r.vehicle: {
                    "scores": r.scores.to_dict(),
                    "passes": [s.to_dict() for s in r.pass_scores],
                    "scans": r.scans,
                    "points": r.points,
                    "analysis_ms": round(r.analysis_ms, 1),
                }
                for r in self.results
            },
        }


def _check(sc: Scenario, vehicle: str, s: Scores) -> list[str]:
    ex = sc.expectations_for(vehicle)
    out = []
    checks = (
        ("lethal recall", s.lethal_recall, ex.lethal_recall_min, ">="),
        ("false-lethal rate", s.false_lethal_rate, ex.false_lethal_max, "<="),
        ("T MAE", s.t_mae, ex.t_mae_max, "<="),
        ("slope MAE", s.slope_mae_deg, ex.slope_mae_max_deg, "<="),
    )
    for name, value, bound, op in checks:
        if bound is None or not np.isfinite(value):
            continue
        if (op == ">=" and value < bound) or (op == "<=" and value > bound):
            out.append(f"{sc.name}/{vehicle}: {name} {value:.4f} (expected {op} {bound})")
    return out


def evaluate_vehicle(
    sc: Scenario,
    vehicle: Vehicle,
    frames: Sequence[Frame],
    *,
    classes: str,
    tolerance_m: float,
    params: StackParams,
    truths: Sequence[CostGrid] | None = None,
) -> VehicleEval:
    """Fuse the frames for one vehicle and score the cloud after each pass against that pass's truth.

    Parameters
    ----------
    sc : Scenario
    vehicle : Vehicle
    frames : sequence of perception.io.Frame
        The scenario's simulated frames (:func:`scenarios.iter_frames`), every pass.
    classes : {"truth", "none"}
        Per-point classes given to the analysis.
    tolerance_m : float, m
        Lethal matching tolerance.
    params : costmap.StackParams
        Analysis and cost-grid parameters (the grid is made at the truth's resolution).
    truths : sequence of CostGrid, optional
        The truth of each pass on the world's grid (computed when not given).

    Returns
    -------
    VehicleEval
    """
    analyser = TraversabilityAnalyser(vehicle, params.analysis)
    res = sc.truth.resolution_m
    origin, shape = sc.grid_geometry(res)
    cm_params = params.costmap.with_resolution(res)
    pass_scores: list[Scores] = []
    ms = 0.0
    points = 0
    grid = truth = missed = false = None
    for p in range(len(sc.passes)):
        for _, report in fuse_frames(analyser, [f for f in frames if f.pass_index == p], classes=classes):
            ms += report.stats.total_ms
            points += report.stats.points_in
        grid = build_costmap(analyser.cloud, vehicle, cm_params, origin_xy_m=origin, shape=shape)
        if truths is not None:
            truth = truths[p]
        else:
            truth = compute_truth(
                sc.build_world(p),
                vehicle,
                origin_xy_m=origin,
                resolution_m=res,
                shape=shape,
                params=sc.truth,
                use_classes=classes == "truth",
            )
        pts = np.concatenate([f.points for f in frames if f.pass_index <= p])
        seen = surface_seen(pts, truth.layers["height"], origin, res, tolerance_m=sc.eval.surface_tolerance_m)
        s, missed, false = score_grid_maps(truth, grid, tolerance_m=tolerance_m, surface_seen=seen)
        pass_scores.append(s)
    return VehicleEval(
        vehicle=vehicle.name,
        scores=pass_scores[-1],
        pass_scores=tuple(pass_scores),
        scans=len(frames),
        points=points,
        analysis_ms=ms,
        grid=grid,
        truth=truth,
        missed=missed,
        false=false,
        cloud=analyser.cloud,
    )


def evaluate(
    scenario: Scenario | str | Path,
    *,
    vehicles: Sequence[str] | None = None,
    lidar: LidarSpec | None = None,
    classes: str | None = None,
    tolerance_m: float | None = None,
    params: ParamTables | None = None,
) -> EvalReport:
    """Simulate a scenario's scans, run the perception for each vehicle and score it.

    Parameters
    ----------
    scenario : Scenario, built-in name or TOML path
    vehicles : sequence of str, optional
        Vehicle names (the scenario's, or presets/TOML paths); default every vehicle of the scenario.
    lidar : LidarSpec, optional
        Replace the rig's LiDAR (noise studies).
    classes : {"truth", "none"}, optional
        Per-point classes given to the analysis (default: the scenario's ``[eval] classes``).
    tolerance_m : float, m, optional
        Lethal matching tolerance (default: the scenario's).
    params : costmap.ParamTables, optional
        ``[analysis]`` and ``[costmap]`` keys over the scenario's (:func:`costmap.load_params`).

    Returns
    -------
    EvalReport
        ``failures`` lists the scenario's perception thresholds that were not met.
    """
    sc = load_scenario(scenario)
    classes = classes or sc.eval.classes
    if classes not in ("truth", "none"):
        raise ConfigError(f"evaluate: classes must be 'truth' or 'none', got {classes!r}")
    tol = sc.eval.tolerance_m if tolerance_m is None else float(tolerance_m)
    stack = sc.stack_params(params)
    chosen = [sc.vehicle(v) for v in vehicles] if vehicles else list(sc.vehicles)
    frames = list(iter_frames(sc, lidar=lidar, images=False))
    results = tuple(
        evaluate_vehicle(sc, v, frames, classes=classes, tolerance_m=tol, params=stack) for v in chosen
    )
    failures = tuple(f for r in results for f in _check(sc, r.vehicle, r.scores))
    return EvalReport(sc.name, lidar or sc.rig.lidar, classes, results, failures)


def print_report(report: EvalReport, console: object | None = None) -> None:
    """Print the scores as a table (rich)."""
    from rich.console import Console
    from rich.table import Table

    con = console if console is not None else Console()
    lid = report.lidar
    title = (
        f"{report.scenario}: {lid.name}, noise {lid.range_noise_m * 100:g} cm, outliers {lid.outlier_rate * 100:g} %, "
        f"classes {report.classes}"
    )
    caption = "recall, false: lethal cells; MAE of T, slope (deg), free height (m); cover: observed share"
    table = Table(title=title, caption=caption)
    for col in ("vehicle", "recall", "false", "T MAE", "slope", "gap m", "cover", "lethal", "ms/scan"):
        table.add_column(col, justify="left" if col == "vehicle" else "right", no_wrap=True)

    def f(v: float, fmt: str = ".3f") -> str:
        return "-" if not np.isfinite(v) else format(v, fmt)

    for r in report.results:
        s = r.scores
        table.add_row(
            r.vehicle,
            f(s.lethal_recall),
            f(s.false_lethal_rate),
            f(s.t_mae),
            f(s.slope_mae_deg, ".2f"),
            f(s.free_height_mae_m),
            f(s.coverage, ".2f"),
            str(s.true_lethal),
            f"{r.analysis_ms / max(r.scans, 1):.0f}",
        )
    con.print(table)
    for msg in report.failures:
        con.print(f"[red]FAIL[/red] {msg}")
