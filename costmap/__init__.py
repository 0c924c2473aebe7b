"""Cost grids from analysed clouds: multi-layer, continuous cost, height-gap limits.

``build_costmap(cloud, vehicle)`` rasterises an :class:`perception.AnalysedCloud` into a
:class:`CostGrid`; :class:`CostmapBuilder` keeps one in step with the perception's updates. The rules
(:data:`RULES`) are small pure functions; files: NPZ (:func:`save_grid`), ROS map_server YAML + PGM
with the Nav2 profile and its parameters (:func:`save_ros_map`), a ROS 2 bag with one
grid_map_msgs/GridMap (:func:`save_grid_map_bag`), PNG (:func:`save_png`). See ``docs/costmap.md``.
"""

from ._api import costmap_from_file
from ._builder import FULL_REBUILD_FRACTION, MAX_CELLS, CostmapBuilder, build_costmap
from ._config import PARAM_TABLES, ParamTables, StackParams, load_params, param_tables
from ._grid import (
    LAYERS,
    LETHAL,
    RESOLUTION_RANGE_M,
    UNKNOWN,
    CostGrid,
    LethalReason,
    load_grid,
    save_grid,
    world_to_cell,
    world_to_units,
)
from ._gridmap import GRID_MAP_MSGTYPE, GRID_MAP_TOPIC, grid_map_layers, load_grid_map_bag, save_grid_map_bag
from ._nav2 import (
    NAV2_INSCRIBED,
    NAV2_LETHAL,
    NAV2_OCCUPANCY_INSCRIBED,
    NAV2_PARAMETERS,
    NAV2_UNKNOWN,
    nav2_costs,
    nav2_params_text,
    occupancy_from_cost,
    static_layer_costs,
)
from ._params import Combine, CostmapParams, UnknownPolicy
from ._png import save_png
from ._raster import STAT_LAYERS, cell_stats
from ._ros import ROS_MODES, RosMap, load_ros_map, nav2_params_path, save_ros_map
from ._rules import (
    RULES,
    combine,
    compose,
    fill_unseen,
    footprint_disk,
    height_gap_lethal,
    inflation_decay,
    inflation_lethal,
    max_height_limit,
    obstacle_distance,
    traversability_cost,
    unknown_cost,
)
from ._update import CostmapUpdate

__all__ = [
    "FULL_REBUILD_FRACTION",
    "GRID_MAP_MSGTYPE",
    "GRID_MAP_TOPIC",
    "LAYERS",
    "LETHAL",
    "MAX_CELLS",
    "NAV2_INSCRIBED",
    "NAV2_LETHAL",
    "NAV2_OCCUPANCY_INSCRIBED",
    "NAV2_PARAMETERS",
    "NAV2_UNKNOWN",
    "PARAM_TABLES",
    "RESOLUTION_RANGE_M",
    "ROS_MODES",
    "RULES",
    "STAT_LAYERS",
    "UNKNOWN",
    "Combine",
    "CostGrid",
    "CostmapBuilder",
    "CostmapParams",
    "CostmapUpdate",
    "LethalReason",
    "ParamTables",
    "RosMap",
    "StackParams",
    "UnknownPolicy",
    "build_costmap",
    "cell_stats",
    "combine",
    "compose",
    "costmap_from_file",
    "fill_unseen",
    "footprint_disk",
    "grid_map_layers",
    "height_gap_lethal",
    "inflation_decay",
    "inflation_lethal",
    "load_grid",
    "load_grid_map_bag",
    "load_params",
    "load_ros_map",
    "max_height_limit",
    "nav2_costs",
    "nav2_params_path",
    "nav2_params_text",
    "obstacle_distance",
    "occupancy_from_cost",
    "param_tables",
    "save_grid",
    "save_grid_map_bag",
    "save_png",
    "save_ros_map",
    "static_layer_costs",
    "traversability_cost",
    "unknown_cost",
    "world_to_cell",
    "world_to_units",
]
