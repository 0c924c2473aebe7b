"""ROS map_server files: a YAML description and a PGM image, readable by Nav2 and ROS 1 tools.

Occupancy (0-100, -1 unknown) from cost: the Nav2 profile of ``_nav2.py`` (:func:`occupancy_from_cost`):
0-98 graded, 99 lethal only by inflation (inscribed), 100 lethal, -1 unknown. PGM row 0 is the top of
the map (the highest y), so rows are flipped against the grid; ``origin`` in the YAML is the grid's
lower-left corner (x, y, yaw = 0). Beside the pair, ``<stem>_nav2_params.yaml`` holds the Nav2
parameters that make a static layer keep the graded costs (:func:`costmap.nav2_params_text`).

Modes (map_server's):
- ``raw`` (default): the pixel is the occupancy itself, 0-100, and 255 for unknown (as Nav2's
  map_saver writes raw maps; Nav2 reads any pixel above 100 as -1, ROS 1 reads 255 as -1). The
  graded values survive map_server, but Nav2's static layer keeps them only with
  ``trinary_costmap: false`` (its default ``true`` reads every value below ``lethal_cost_threshold``
  as free).
- ``trinary``: map_saver's classic picture: 254 free (occupancy <= 100 free_thresh), 0 occupied
  (>= 100 occupied_thresh), 205 unknown and everything in between. Loads as 0 / 100 / -1 only.

``scale`` mode is read (alpha marks unknown) but not written: a PGM has no alpha channel.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from perception import ConfigError, InputError, write_bytes_atomic, write_text_atomic

from ._grid import CostGrid
from ._nav2 import nav2_params_text, occupancy_from_cost

__all__ = ["ROS_MODES", "RosMap", "load_ros_map", "nav2_params_path", "save_ros_map"]

#: Modes :func:`save_ros_map` writes.
ROS_MODES = ("raw", "trinary")


@dataclass(frozen=True)
class RosMap:
    """An occupancy grid as map_server delivers it (``nav_msgs/OccupancyGrid`` data).

    Attributes
    ----------
    occupancy : (H, W) int8 ndarray
        0-100, -1 unknown; row 0 = lowest y (the cost grid's convention, not the PGM's).
    resolution_m : float
    origin_xy_m : (2,) float64 ndarray
        Lower-left corner, m.
    origin_yaw : float
        Radians (0 for our maps).
    mode : str
        ``trinary``, ``scale`` or ``raw``.
    negate : bool
    occupied_thresh, free_thresh : float
    image : Path
    nav2_params : Path or None
        The Nav2 parameter file written beside the map (None when read back).
    """

    occupancy: np.ndarray
    resolution_m: float
    origin_xy_m: np.ndarray
    origin_yaw: float
    mode: str
    negate: bool
    occupied_thresh: float
    free_thresh: float
    image: Path
    nav2_params: Path | None = None


def nav2_params_path(map_yaml: str | Path) -> Path:
    """Where :func:`save_ros_map` puts the Nav2 parameters of ``map_yaml``: ``<stem>_nav2_params.yaml``."""
    p = Path(map_yaml)
    return p.with_name(f"{p.stem}_nav2_params.yaml")


def _check_thresholds(mode: str, occupied: float, free: float) -> None:
    if not 0.0 <= free < occupied <= 1.0:
        raise ConfigError(
            f"ROS map thresholds need 0 <= free_thresh < occupied_thresh <= 1, got free_thresh={free!r}, "
            f"occupied_thresh={occupied!r}"
        )
    if mode == "trinary" and free >= 50 / 255:
        raise ConfigError(
            f"ROS map free_thresh must be < 50/255 = 0.196 in trinary mode (else the unknown pixel 205 "
            f"loads as free), got {free!r}"
        )


def save_ros_map(
    path: str | Path,
    grid: CostGrid,
    *,
    mode: str = "raw",
    occupied_thresh: float = 0.65,
    free_thresh: float = 0.196,
) -> RosMap:
    """Write ``grid``'s cost as a map_server pair ``path`` (YAML) + the same name with ``.pgm``, and the
    Nav2 parameters beside them (:func:`nav2_params_path`).

    The files are written atomically, the image first, the YAML last.

    Returns
    -------
    RosMap
        What map_server will load from the files (for ``trinary``, the occupancy reduced to 0/100/-1).

    Raises
    ------
    InputError
        ``path`` does not end in ``.yaml``/``.yml``, or the grid has no cost layer.
    ConfigError
        Unknown mode or bad thresholds.
    """
    path = Path(path)
    if path.suffix.lower() not in (".yaml", ".yml"):
        raise InputError(f"ROS map output {path}: use the .yaml suffix (the image goes beside it as .pgm)")
    if mode not in ROS_MODES:
        raise ConfigError(f"ROS map mode must be one of {', '.join(ROS_MODES)}, got {mode!r}")
    _check_thresholds(mode, occupied_thresh, free_thresh)
    occ = occupancy_from_cost(grid.cost, grid.layers.get("lethal"))
    if mode == "raw":
        pixels = np.where(occ < 0, 255, occ).astype(np.uint8)
        loaded = occ
    else:  # the thresholds as Nav2's map_saver applies them
        occ_i, free_i = round(occupied_thresh * 100), round(free_thresh * 100)
        pixels = np.full(occ.shape, 205, np.uint8)
        pixels[(occ >= 0) & (occ <= free_i)] = 254
        pixels[occ >= occ_i] = 0
        loaded = np.select([pixels == 254, pixels == 0], [0, 100], -1).astype(np.int8)
    import cv2

    image = path.with_suffix(".pgm")
    ok, buf = cv2.imencode(".pgm", np.ascontiguousarray(pixels[::-1]))  # binary P5; row 0 = top
    if not ok:
        raise InputError(f"could not encode the ROS map image {image}")
    write_bytes_atomic(image, buf.tobytes())
    x0, y0 = (float(v) for v in grid.origin_xy_m)
    lx, ly, lz = (float(v) for v in grid.local_origin_m)
    params = nav2_params_path(path)
    write_text_atomic(params, nav2_params_text(path, grid))
    text = (
        f"# trav-stack: Nav2 parameters in {params.name}; this frame's zero is at [{lx!r}, {ly!r}, {lz!r}]\n"
        f"image: {image.name}\n"
        f"mode: {mode}\n"
        f"resolution: {grid.resolution_m!r}\n"
        f"origin: [{x0!r}, {y0!r}, 0.0]\n"
        f"negate: 0\n"
        f"occupied_thresh: {occupied_thresh!r}\n"
        f"free_thresh: {free_thresh!r}\n"
    )
    write_text_atomic(path, text)
    return RosMap(
        loaded,
        grid.resolution_m,
        grid.origin_xy_m.copy(),
        0.0,
        mode,
        False,
        occupied_thresh,
        free_thresh,
        image,
        params,
    )


def _read_image(path: Path) -> tuple[np.ndarray, np.ndarray | None]:
    """Grey levels (H, W) float64 in [0, 255] (channel mean, as map_server) and alpha (or None)."""
    import cv2

    img = cv2.imread(str(path), cv2.IMREAD_UNCHANGED)
    if img is None:
        raise InputError(f"ROS map image {path}: missing or unreadable")
    if img.dtype != np.uint8:
        raise InputError(f"ROS map image {path}: expected 8-bit pixels, got {img.dtype}")
    if img.ndim == 2:
        return img.astype(np.float64), None
    alpha = img[:, :, 3] if img.shape[2] == 4 else None
    return img[:, :, :3].astype(np.float64).mean(axis=2), alpha


def load_ros_map(path: str | Path) -> RosMap:
    """Read a map_server YAML + image pair the way Nav2's map_server does.

    Raises
    ------
    InputError
        A missing or unreadable file, or a YAML without ``image``, ``resolution`` or ``origin``.
    ConfigError
        An unknown mode or bad thresholds.
    """
    import yaml

    path = Path(path)
    if not path.is_file():
        raise InputError(f"ROS map {path} does not exist")
    try:
        doc = yaml.safe_load(path.read_text())
    except (yaml.YAMLError, UnicodeDecodeError) as exc:
        raise InputError(f"{path}: not valid YAML ({exc})") from None
    if not isinstance(doc, dict):
        raise InputError(f"{path}: not a map_server YAML (expected a mapping)")
    for key in ("image", "resolution", "origin"):
        if key not in doc:
            raise InputError(f"{path}: missing key '{key}'")
    mode = str(doc.get("mode", "trinary"))
    if mode not in ("trinary", "scale", "raw"):
        raise ConfigError(f"{path}: key 'mode' must be trinary, scale or raw, got {mode!r}")
    occ_t = float(doc.get("occupied_thresh", 0.65))
    free_t = float(doc.get("free_thresh", 0.196))
    if mode != "raw":
        _check_thresholds("scale", occ_t, free_t)
    origin = doc["origin"]
    if not (isinstance(origin, list) and len(origin) == 3):
        raise InputError(f"{path}: key 'origin' must be [x, y, yaw], got {origin!r}")
    negate = bool(int(doc.get("negate", 0)))
    image = Path(doc["image"])
    if not image.is_absolute():
        image = path.parent / image
    grey, alpha = _read_image(image)
    shade = grey / 255.0
    occ_f = shade if negate else 1.0 - shade
    if mode == "raw":
        value = np.rint(grey)
        occ = np.where(value <= 100, value, -1)
    else:
        occ = np.where(occ_f > occ_t, 100, np.where(occ_f < free_t, 0, -1))
        if mode == "scale":
            between = (occ_f <= occ_t) & (occ_f >= free_t)
            occ = np.where(between, np.rint((occ_f - free_t) / (occ_t - free_t) * 100.0), occ)
            if alpha is not None:
                occ = np.where(alpha < 255, -1, occ)
    return RosMap(
        occ[::-1].astype(np.int8),
        float(doc["resolution"]),
        np.array(origin[:2], dtype=np.float64),
        float(origin[2]),
        mode,
        negate,
        occ_t,
        free_t,
        image,
    )
