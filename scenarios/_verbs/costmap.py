"""``trav costmap``: rasterise an analysed cloud into a cost grid (NPZ, optional PNG and ROS map)."""

from __future__ import annotations

import argparse

from ._checks import ros2_topic

NAME = "costmap"
HELP = "rasterise an analysed cloud (NPZ/PLY from trav analyse) into a multi-layer cost grid"
EXAMPLES = """
trav costmap cloud.npz --vehicle rover -o grid.npz
trav costmap cloud.ply --vehicle tall -o grid.npz --resolution 0.1 --png grid.png --png-layer traversability
trav costmap cloud.npz --vehicle rover -o grid.npz --ros-map maps/grid.yaml --unknown lethal
"""


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("analysed", metavar="ANALYSED", help="analysed cloud, .npz or .ply")
    parser.add_argument("--vehicle", required=True, help="preset name or vehicle TOML")
    parser.add_argument("-o", "--output", required=True, metavar="GRID.npz", help="the grid (NPZ)")
    parser.add_argument("--params", metavar="FILE.toml", help="[costmap] parameters (the flags go over them)")
    parser.add_argument("--resolution", type=float, metavar="M", help="cell size, m (0.2)")
    parser.add_argument(
        "--unknown",
        choices=["keep", "lethal", "fixed", "free"],
        help="cost of unknown cells: keep NaN (default), lethal, fixed (3 per m), free (1)",
    )
    parser.add_argument("--png", metavar="GRID.png", help="also a picture of a layer")
    parser.add_argument("--png-layer", default="cost", metavar="LAYER", help="layer of the picture (cost)")
    parser.add_argument(
        "--ros-map",
        metavar="GRID.yaml",
        help="also a ROS map_server YAML + PGM and the Nav2 parameters (GRID_nav2_params.yaml)",
    )
    parser.add_argument(
        "--ros-mode",
        choices=["raw", "trinary"],
        default="raw",
        help="map_server mode: raw keeps graded costs (default), trinary free/occupied/unknown",
    )
    parser.add_argument(
        "--grid-map",
        metavar="BAG_DIR",
        help="also a ROS 2 bag with one grid_map_msgs/GridMap holding every layer",
    )
    parser.add_argument(
        "--grid-map-topic",
        type=ros2_topic,
        default="/grid_map",
        metavar="TOPIC",
        help="its topic, a fully qualified ROS 2 name (/grid_map)",
    )


def run(args: argparse.Namespace) -> int:
    from dataclasses import replace
    from pathlib import Path

    import numpy as np

    from costmap import StackParams, costmap_from_file, load_params, nav2_params_path

    from .._console import say
    from ._checks import check_places

    ros = Path(args.ros_map) if args.ros_map else None
    ros_files = [ros, ros.with_suffix(".pgm"), nav2_params_path(ros)] if ros is not None else []
    bag = args.grid_map if args.grid_map and not Path(args.grid_map).exists() else None  # else: a bag?
    check_places([args.output, args.png, *ros_files], [bag])
    params = load_params(args.params).apply().costmap if args.params else StackParams().costmap
    flags = {"resolution_m": args.resolution, "unknown_policy": args.unknown}
    params = replace(params, **{k: v for k, v in flags.items() if v is not None})
    grid = costmap_from_file(
        args.analysed,
        args.vehicle,
        args.output,
        params=params,
        png=args.png,
        png_layer=args.png_layer,
        ros_map=args.ros_map,
        ros_mode=args.ros_mode,
        grid_map=args.grid_map,
        grid_map_topic=args.grid_map_topic,
    )
    h, w = grid.shape
    known = int(np.count_nonzero(~np.isnan(grid.layers["traversability"])))
    lethal = int(np.count_nonzero(np.isposinf(grid.cost)))
    say(args, f"{args.output}: {w} x {h} cells at {grid.resolution_m:g} m, {known} known, {lethal} lethal")
    return 0
