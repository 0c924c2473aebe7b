"""The file-to-file front of the cost grid (what ``trav costmap`` calls)."""

from __future__ import annotations

from pathlib import Path

from perception import InputError, Vehicle, atomic_outputs, check_outputs, load_analysed, load_vehicle

from ._builder import build_costmap
from ._grid import CostGrid, save_grid
from ._gridmap import GRID_MAP_TOPIC, save_grid_map_bag
from ._params import CostmapParams
from ._png import save_png
from ._ros import ROS_MODES, nav2_params_path, save_ros_map

__all__ = ["costmap_from_file"]


def costmap_from_file(
    analysed: str | Path,
    vehicle: Vehicle | str,
    output: str | Path,
    *,
    params: CostmapParams | None = None,
    png: str | Path | None = None,
    png_layer: str = "cost",
    ros_map: str | Path | None = None,
    ros_mode: str = "raw",
    grid_map: str | Path | None = None,
    grid_map_topic: str = GRID_MAP_TOPIC,
) -> CostGrid:
    """Read an analysed cloud (NPZ or PLY from ``trav analyse``), build its grid, write the files.

    Parameters
    ----------
    analysed : path
        Written by :func:`perception.save_analysed`.
    vehicle : Vehicle, preset name or TOML path
        The vehicle the cloud was analysed for.
    output : path
        The grid, ``.npz`` (:func:`save_grid`).
    params : CostmapParams, optional
    png : path, optional
        A picture of ``png_layer``.
    ros_map : path, optional
        A map_server ``.yaml`` (and ``.pgm`` beside it) in ``ros_mode`` (``raw`` or ``trinary``), with
        the Nav2 parameters beside them (:func:`save_ros_map`).
    grid_map : path, optional
        A ROS 2 bag folder with one ``grid_map_msgs/msg/GridMap`` on ``grid_map_topic``
        (:func:`save_grid_map_bag`).

    Returns
    -------
    CostGrid

    Raises
    ------
    InputError, ConfigError
        Bad paths or suffixes (checked before any work), an output that would replace the input
        or another output, an unreadable cloud, a bad vehicle, or a cloud analysed for another
        vehicle. The grid, the PNG, the ROS map's files and the grid_map bag are written together
        or not at all (:func:`perception.atomic_outputs`): a failure leaves every existing file as
        it was.
    """
    output = Path(output)
    if output.suffix.lower() != ".npz":
        raise InputError(f"grid output {output}: use the .npz suffix")
    if png is not None and Path(png).suffix.lower() != ".png":
        raise InputError(f"PNG output {png}: use the .png suffix")
    if ros_map is not None and Path(ros_map).suffix.lower() not in (".yaml", ".yml"):
        raise InputError(f"ROS map output {ros_map}: use the .yaml suffix")
    pgm = Path(ros_map).with_suffix(".pgm") if ros_map is not None else None
    nav2 = nav2_params_path(ros_map) if ros_map is not None else None
    if ros_mode not in ROS_MODES:
        raise InputError(f"ROS map mode must be one of {', '.join(ROS_MODES)}, got {ros_mode!r}")
    if grid_map is not None and Path(grid_map).exists() and not (Path(grid_map) / "metadata.yaml").is_file():
        raise InputError(
            f"grid_map bag {grid_map}: exists and is not a ROS 2 bag folder; choose another path"
        )
    check_outputs([output, png, ros_map, pgm, nav2, grid_map], [analysed])
    veh = load_vehicle(vehicle)
    params = (params if params is not None else CostmapParams()).validate()
    cloud = load_analysed(analysed)
    grid = build_costmap(cloud, veh, params)
    if png is not None and png_layer not in grid.layers:
        raise InputError(f"PNG layer '{png_layer}' is not a grid layer ({', '.join(grid.layers)})")
    with atomic_outputs() as stage:  # all the files appear together, or none of them
        save_grid(stage(output), grid)
        if png is not None:
            save_png(stage(png), grid, png_layer)
        if ros_map is not None:
            stage(pgm), stage(nav2)  # written by save_ros_map beside its YAML
            save_ros_map(stage(ros_map), grid, mode=ros_mode)
        if grid_map is not None:
            save_grid_map_bag(stage(grid_map), grid, topic=grid_map_topic)
    return grid
