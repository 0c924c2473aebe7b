"""Simulated worlds and sensors with ground truth, scenarios, the end-to-end runner and the `trav` CLI.

* ``scenarios.sim``, the simulator: worlds (:class:`WorldSpec` -> :func:`build_world`), a LiDAR
  (:func:`simulate_scan`) and cameras (:func:`render_view`) along a trajectory (:func:`iter_frames`),
  truth from geometry only (:func:`compute_truth`), scenario files (:func:`load_scenario`) and
  ``trav simulate`` (:func:`simulate`). See ``docs/simulation.md``.
* Scoring against the truth (:func:`score_grids`) and ``trav eval`` (:func:`evaluate`).
* End to end: ``trav run`` (:func:`run_scenario`: perception, cost grid, plan, speed profile, scored
  against truth; run.rrd, report.md, metrics.json), ``trav study`` (:func:`run_study`: scenarios x
  seeds x vehicles x vehicle settings into one tidy table with speed per terrain class, local pool
  or Ray, resumable) and ``trav regress`` (:func:`regress`: expectations against a baseline, JUnit
  XML). See ``docs/running.md``.
"""

from __future__ import annotations

import importlib
from typing import Any

# Names are imported on first use (PEP 562), so that ``import scenarios.cli`` (the ``trav`` command)
# stays light: ``trav --help`` must not pay for numpy, open3d and the planner (bench/cli_startup.py).
_LAZY: dict[str, tuple[str, ...]] = {
    "._console": ("print_run_summary",),
    "._eval": ("EvalReport", "VehicleEval", "evaluate", "evaluate_vehicle", "print_report"),
    "._expect": ("Check", "check_expectations"),
    "._labelled": (
        "KITTI_GROUND",
        "KITTI_OBSTACLE",
        "LabelledScores",
        "read_semantickitti",
        "read_semantickitti_poses",
        "score_labelled_grid",
    ),
    "._regress": ("TOLERANCES", "Comparison", "RegressionReport", "Tolerance", "compare_reports", "regress"),
    "._run": ("LABEL_SOURCES", "RunParams", "RunResult", "run_scenario", "simulate_frames"),
    "._safety": ("PathSafety", "path_safety"),
    "._score": ("Scores", "observed_mask", "predicted_lethal", "score_grids", "score_maps", "surface_seen"),
    "._study": ("BACKENDS", "StudyResult", "StudyTask", "run_study"),
    ".sim": (
        "LIDAR_PRESETS",
        "TRUTH_LAYERS",
        "LidarSpec",
        "RenderStyle",
        "Scan",
        "Scenario",
        "SimulationResult",
        "TruthParams",
        "World",
        "WorldSpec",
        "build_world",
        "compute_truth",
        "iter_frames",
        "load_scenario",
        "random_world",
        "render_training_views",
        "render_view",
        "scenario_names",
        "simulate",
        "simulate_scan",
    ),
}
_WHERE = {name: mod for mod, names in _LAZY.items() for name in names}


def __getattr__(name: str) -> Any:
    mod = _WHERE.get(name)
    if mod is None:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    value = getattr(importlib.import_module(mod, __name__), name)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(__all__))


__all__ = [
    "BACKENDS",
    "KITTI_GROUND",
    "KITTI_OBSTACLE",
    "LABEL_SOURCES",
    "LIDAR_PRESETS",
    "TOLERANCES",
    "TRUTH_LAYERS",
    "Check",
    "Comparison",
    "EvalReport",
    "LabelledScores",
    "LidarSpec",
    "PathSafety",
    "RegressionReport",
    "RenderStyle",
    "RunParams",
    "RunResult",
    "Scan",
    "Scenario",
    "Scores",
    "SimulationResult",
    "StudyResult",
    "StudyTask",
    "Tolerance",
    "TruthParams",
    "VehicleEval",
    "World",
    "WorldSpec",
    "build_world",
    "check_expectations",
    "compare_reports",
    "compute_truth",
    "evaluate",
    "evaluate_vehicle",
    "iter_frames",
    "load_scenario",
    "observed_mask",
    "path_safety",
    "predicted_lethal",
    "print_report",
    "print_run_summary",
    "random_world",
    "read_semantickitti",
    "read_semantickitti_poses",
    "regress",
    "render_training_views",
    "render_view",
    "run_scenario",
    "run_study",
    "scenario_names",
    "score_grids",
    "score_labelled_grid",
    "score_maps",
    "simulate",
    "simulate_frames",
    "simulate_scan",
    "surface_seen",
]
