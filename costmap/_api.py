"""The file-to-file front of the cost grid (what ``trav costmap`` calls)."""

from __future__ import annotations

from pathlib import Path

from perception import InputError, Vehicle, atomic_outputs, check_outputs, load_analysed, load_vehicle

from ._builder import build_costmap
from ._grid import CostGrid, save_grid
from ._params import CostmapParams
from ._png import save_png
from ._ros import save_ros_map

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
        A map_server ``.yaml`` (and ``.pgm`` beside it) in ``ros_mode``.

    Returns
    -------
    CostGrid

    Raises
    ------
    InputError, ConfigError
        Bad paths or suffixes (checked before any work), an output that would replace the input
        or another output, an unreadable cloud, a bad vehicle, or a cloud analysed for another
        vehicle. The grid, the PNG and the ROS map's YAML and PGM are written together or not at
        all (:func:`perception.atomic_outputs`): a failure leaves every existing file as it was.
    """
    output = Path(output)
    if output.suffix.lower() != ".npz":
        raise InputError(f"grid output {output}: use the .npz suffix")
    if png is not None and Path(png).suffix.lower() != ".png":
        raise InputError(f"PNG output {png}: use the .png suffix")
    if ros_map is not None and Path(ros_map).suffix.lower() not in (".yaml", ".yml"):
        raise InputError(f"ROS map output {ros_map}: use the .yaml suffix")
    pgm = Path(ros_map).with_suffix(".pgm") if ros_map is not None else None
    check_outputs([output, png, ros_map, pgm], [analysed])
    veh = load_vehicle(vehicle)
    params = (params if params is not None else CostmapParams()).validate()
    cloud = load_analysed(analysed)
    grid = build_costmap(cloud, veh, params)
    if png is not None and png_layer not in grid.layers:
        raise InputError(f"PNG layer '{png_layer}' is not a grid layer ({', '.join(grid.layers)})")
    with atomic_outputs() as stage:
        save_grid(stage(output), grid)
        if png is not None:
            save_png(stage(png), grid, png_layer)
        if ros_map is not None:
            stage(pgm)  # the PGM save_ros_map writes beside its YAML
            save_ros_map(stage(ros_map), grid, mode=ros_mode)
    return grid
