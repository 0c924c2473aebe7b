"""Simulated worlds and sensors with ground truth, scenarios, the end-to-end runner and the `trav` CLI.

* A world (:class:`WorldSpec` -> :func:`build_world` -> :class:`World`) is a terrain heightfield shaped
  by pieces (hills, ramps, steps, ditches, potholes, rubble, roads, ground patches, water) plus
  objects (boxes, walls, trees with branches, logs, gates, doors, canopies, vehicles, ...), one
  triangle mesh with a RUGD class per triangle.
* Sensors: a LiDAR (:func:`simulate_scan`, presets in :data:`LIDAR_PRESETS`) and cameras
  (:func:`render_view`: RGB and class mask) along a trajectory (:func:`iter_frames`).
* Truth from geometry only (:func:`compute_truth`), scored by :func:`score_grids`.
* Scenario files (:func:`load_scenario`), ``trav simulate`` (:func:`simulate`) and ``trav eval``
  (:func:`evaluate`). See ``docs/simulation.md``.
* End to end: ``trav run`` (:func:`run_scenario`: perception, cost grid, plan, speed profile, scored
  against truth; run.rrd, report.md, metrics.json), ``trav study`` (:func:`run_study`, local pool or
  Ray) and ``trav regress`` (:func:`regress`). See ``docs/running.md``.
"""

from ._camera_sim import RenderStyle, render_view
from ._console import print_run_summary
from ._eval import EvalReport, VehicleEval, evaluate, print_report
from ._expect import Check, check_expectations
from ._lidar import LIDAR_PRESETS, LidarSpec, Scan, simulate_scan
from ._regress import TOLERANCES, RegressionReport, Tolerance, compare_reports, regress
from ._run import LABEL_SOURCES, RunParams, RunResult, run_scenario, simulate_frames
from ._safety import PathSafety, path_safety
from ._scenario import Scenario, load_scenario, scenario_names
from ._score import Scores, observed_mask, predicted_lethal, score_grids, score_maps, surface_seen
from ._simulate import Frame, SimulationResult, iter_frames, simulate
from ._study import BACKENDS, StudyResult, StudyTask, run_study
from ._training import random_world, render_training_views
from ._truth import TRUTH_LAYERS, TruthParams, compute_truth
from ._world import World, WorldSpec, build_world

__all__ = [
    "BACKENDS",
    "LABEL_SOURCES",
    "LIDAR_PRESETS",
    "TOLERANCES",
    "TRUTH_LAYERS",
    "Check",
    "EvalReport",
    "Frame",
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
    "iter_frames",
    "load_scenario",
    "observed_mask",
    "path_safety",
    "predicted_lethal",
    "print_report",
    "print_run_summary",
    "random_world",
    "regress",
    "render_training_views",
    "render_view",
    "run_scenario",
    "run_study",
    "scenario_names",
    "score_grids",
    "score_maps",
    "simulate",
    "simulate_frames",
    "simulate_scan",
    "surface_seen",
]
