"""``trav costmap``: rasterise an analysed cloud into a cost grid (NPZ, optional PNG and ROS map)."""

from __future__ import annotations

import argparse

NAME = "costmap"
HELP = "rasterise an analysed cloud (NPZ/PLY from trav analyse) into a multi-layer cost grid"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("analysed", metavar="ANALYSED", help="analysed cloud, .npz or .ply")
    parser.add_argument("--vehicle", required=True, help="preset name or vehicle TOML")
    parser.add_argument("-o", "--output", required=True, metavar="GRID.npz", help="the grid (NPZ)")
    parser.add_argument("--params", metavar="FILE.toml", help="[costmap] parameters (the flags go over them)")
    parser.add_argument("--resolution", type=float, metavar="M", help="cell size, m (0.2)")
    parser.add_argument("--unknown", choices=["keep", "lethal", "fixed", "free"],
                        help="cost of unknown cells: keep NaN (default), lethal, fixed (3 per m), free (1)")  # fmt: skip
    parser.add_argument("--png", metavar="GRID.png", help="also a picture of a layer")
    parser.add_argument("--png-layer", default="cost", metavar="LAYER", help="layer of the picture (cost)")
    parser.add_argument("--ros-map", metavar="GRID.yaml", help="also a ROS map_server YAML + PGM")


def run(args: argparse.Namespace) -> int:
    from dataclasses import replace

    import numpy as np

    from costmap import StackParams, costmap_from_file, load_params

    params = load_params(args.params).apply().costmap if args.params else StackParams().costmap
    flags = {"resolution_m": args.resolution, "unknown_policy": args.unknown}
    params = replace(params, **{k: v for k, v in flags.items() if v is not None})
    grid = costmap_from_file(args.analysed, args.vehicle, args.output, params=params, png=args.png,
                             png_layer=args.png_layer, ros_map=args.ros_map)  # fmt: skip
    h, w = grid.shape
    known = int(np.count_nonzero(~np.isnan(grid.layers["traversability"])))
    lethal = int(np.count_nonzero(np.isposinf(grid.cost)))
    print(f"{args.output}: {w} x {h} cells at {grid.resolution_m:g} m, {known} known, {lethal} lethal")
    return 0
