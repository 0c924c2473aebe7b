"""Planning over cost grids (OMPL) and terrain-aware, jerk-limited speed profiles (Ruckig, CasADi).

``plan(grid, start, goal, vehicle=...)`` fronts it all, as OMPL's SimpleSetup does: the state space
from the vehicle's drive, the exact cell-cost objective and motion validator, BIT* by default, the
post-processing, the speed limits from terrain, curvature and slope, Ruckig's online profile and
CasADi's time optimum. See ``docs/planner.md``. OMPL, Ruckig and CasADi are imported on first use,
so importing planner is cheap.
"""

from __future__ import annotations

from perception._lazy import lazy_exports

# The names below load on first use (PEP 562): importing the package imports none of its modules.
__getattr__, __dir__ = lazy_exports(
    __name__,
    {
        "._casadi": ("OptimalProfile", "jerk_limited_optimum", "time_optimal_profile"),
        "._footprint": ("MAX_HEADINGS", "Footprint", "FootprintMasks", "footprint_masks", "obstacle_cells"),
        "._rectangle": ("rectangle_cells",),
        "._movingai": ("PASSABLE", "MovingAIQuery", "read_movingai_map", "read_movingai_scenarios"),
        "._ompl": ("EXCLUDED_PLANNERS", "PLANNERS", "SPACES"),
        "._plan": ("clear_caches", "plan"),
        "._plan_file": ("PLAN_FORMAT", "load_plan", "plan_to_dict", "save_plan"),
        "._png": ("save_plan_png",),
        "._profile": ("SpeedProfile", "speed_profile"),
        "._reference": ("CONNECTIVITIES", "GridPath", "grid_optimum"),
        "._result": ("Plan", "PlanStatus"),
        "._ruckig": ("ProfileCase", "RuckigProfile", "brake_distance", "ruckig_profile"),
        "._smooth": ("SmoothParams", "smooth_polyline"),
        "._speed": ("SpeedLimits", "SpeedParams", "phi", "speed_limits"),
        "._synthetic": ("random_cost_grid",),
        "._traverse": ("CellCosts", "Traversal", "traverse"),
        "._validate": ("check_planning_seeds",),
    },
)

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
    "check_planning_seeds",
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
