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
"""

from ._camera_sim import RenderStyle, render_view
from ._eval import EvalReport, VehicleEval, evaluate, print_report
from ._lidar import LIDAR_PRESETS, LidarSpec, Scan, simulate_scan
from ._scenario import Scenario, load_scenario, scenario_names
from ._score import Scores, score_grids, score_maps, surface_seen
from ._simulate import Frame, SimulationResult, iter_frames, simulate
from ._training import random_world, render_training_views
from ._truth import TRUTH_LAYERS, TruthParams, compute_truth
from ._world import World, WorldSpec, build_world

__all__ = [
    "LIDAR_PRESETS",
    "TRUTH_LAYERS",
    "EvalReport",
    "Frame",
    "LidarSpec",
    "RenderStyle",
    "Scan",
    "Scenario",
    "Scores",
    "SimulationResult",
    "TruthParams",
    "VehicleEval",
    "World",
    "WorldSpec",
    "build_world",
    "compute_truth",
    "evaluate",
    "iter_frames",
    "load_scenario",
    "print_report",
    "random_world",
    "render_training_views",
    "render_view",
    "scenario_names",
    "score_grids",
    "score_maps",
    "simulate",
    "simulate_scan",
    "surface_seen",
]
