"""Planning over cost grids (OMPL) and terrain-aware, jerk-limited speed profiles (Ruckig, CasADi).

``plan(grid, start, goal, vehicle=...)`` fronts it all, as OMPL's SimpleSetup does: the state space
from the vehicle's drive, the exact cell-cost objective and motion validator, BIT* by default, the
post-processing, the speed limits from terrain, curvature and slope, Ruckig's online profile and
CasADi's time optimum. See ``docs/planner.md``. OMPL, Ruckig and CasADi are imported on first use,
so importing planner is cheap.
"""

from ._casadi import OptimalProfile, jerk_limited_optimum, time_optimal_profile
from ._footprint import (
    MAX_HEADINGS,
    Footprint,
    FootprintMasks,
    footprint_masks,
    obstacle_cells,
    rectangle_cells,
)
from ._movingai import PASSABLE, MovingAIQuery, read_movingai_map, read_movingai_scenarios
from ._ompl import EXCLUDED_PLANNERS, PLANNERS, SPACES
from ._plan import clear_caches, plan
from ._plan_file import PLAN_FORMAT, load_plan, plan_to_dict, save_plan
from ._png import save_plan_png
from ._profile import SpeedProfile, speed_profile
from ._reference import CONNECTIVITIES, GridPath, grid_optimum
from ._result import Plan, PlanStatus
from ._ruckig import ProfileCase, RuckigProfile, brake_distance, ruckig_profile
from ._smooth import SmoothParams, smooth_polyline
from ._speed import SpeedLimits, SpeedParams, phi, speed_limits
from ._synthetic import random_cost_grid
from ._traverse import CellCosts, Traversal, traverse

__all__ = [
    "CONNECTIVITIES",
    "EXCLUDED_PLANNERS",
    "MAX_HEADINGS",
    "PASSABLE",
    "PLANNERS",
    "PLAN_FORMAT",
    "SPACES",
    "CellCosts",
    "Footprint",
    "FootprintMasks",
    "GridPath",
    "MovingAIQuery",
    "OptimalProfile",
    "Plan",
    "PlanStatus",
    "ProfileCase",
    "RuckigProfile",
    "SmoothParams",
    "SpeedLimits",
    "SpeedParams",
    "SpeedProfile",
    "Traversal",
    "brake_distance",
    "clear_caches",
    "footprint_masks",
    "grid_optimum",
    "jerk_limited_optimum",
    "load_plan",
    "obstacle_cells",
    "phi",
    "plan",
    "plan_to_dict",
    "random_cost_grid",
    "read_movingai_map",
    "read_movingai_scenarios",
    "rectangle_cells",
    "ruckig_profile",
    "save_plan",
    "save_plan_png",
    "smooth_polyline",
    "speed_limits",
    "speed_profile",
    "time_optimal_profile",
    "traverse",
]
