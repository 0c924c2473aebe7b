"""The simulator: worlds, sensors and ground truth, and the scenario files that combine them.

* A world (:class:`WorldSpec` -> :func:`build_world` -> :class:`World`) is a terrain heightfield shaped
  by pieces (hills, ramps, steps, ditches, potholes, rubble, roads, ground patches, water) plus
  objects (boxes, walls, trees with branches, logs, gates, doors, canopies, vehicles, ...), one
  triangle mesh with a RUGD class per triangle.
* Sensors: a LiDAR (:func:`simulate_scan`, presets in :data:`LIDAR_PRESETS`) and cameras
  (:func:`render_view`: RGB and class mask) along a trajectory (:func:`iter_frames`), as the
  frames the real-data readers make (:class:`perception.io.Frame`, with the true classes).
* Truth from geometry only (:func:`compute_truth`).
* Scenario files (:func:`load_scenario`) and ``trav simulate`` (:func:`simulate`).

Nothing here imports the runner, the evaluation or the CLI (``scenarios/`` above it); it sits on
``perception`` and ``costmap`` only (truth grids, parameter tables). See ``docs/simulation.md``.
"""

from ._camera_sim import RenderStyle, render_view
from ._lidar import LIDAR_PRESETS, LidarSpec, Scan, simulate_scan
from ._scenario import Expectations, Region, Scenario, load_scenario, scenario_names
from ._simulate import SimulationResult, iter_frames, simulate
from ._training import random_world, render_training_views
from ._truth import TRUTH_LAYERS, TruthParams, compute_truth
from ._world import World, WorldSpec, build_world

__all__ = [
    "LIDAR_PRESETS",
    "TRUTH_LAYERS",
    "Expectations",
    "LidarSpec",
    "Region",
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
]
