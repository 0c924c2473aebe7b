"""grid_map export: the cost grid as one ``grid_map_msgs/msg/GridMap`` in a ROS 2 bag (rosbags, no ROS).

grid_map's conventions (``grid_map_core/GridMapMath.cpp``, ``grid_map_ros/GridMapRosConverter.cpp``
and ``GridMapMsgHelpers.hpp``), which :func:`grid_map_layers` applies:

- Each layer is an Eigen matrix M of (x cells) x (y cells): index (i, j) is the cell whose centre is
  ``x = centre_x + length_x / 2 - (i + 0.5) * res``, ``y = centre_y + length_y / 2 - (j + 0.5) * res``,
  so (0, 0) is the top-left cell (largest x and y), the map's x axis runs along the rows. Our grid's
  ``[row = y, col = x]`` arrays relate by ``M = layer[::-1, ::-1].T``.
- A layer goes into a ``std_msgs/Float32MultiArray`` in Eigen's column-major order, with
  ``layout.dim = [("column_index", size = y cells, stride = x * y cells), ("row_index", size = x cells,
  stride = x cells)]`` and ``data_offset`` 0; ``outer_start_index`` and ``inner_start_index`` (the
  circular buffer's start) are 0.
- ``info``: ``resolution`` (m/cell), ``length_x``/``length_y`` (m), ``pose`` the map centre (identity
  rotation, z = 0); ``header``: ``frame_id`` and the stamp.

Values are float32; NaN is grid_map's "no data". Integer layers are written as their values, but
-1 in a signed layer (class unknown, never seen) becomes NaN, and comes back as -1 when read. The
bag (rosbag2 version 9, sqlite3, as ``GridMapRosConverter::saveToBag`` writes) holds the
message definitions, so any reader decodes it; the vehicle, the cost rule and the local origin go into
its ``custom_data``.
"""

from __future__ import annotations

import os
import shutil
import tempfile
import time
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from perception import InputError

from ._grid import LAYERS, CostGrid

__all__ = [
    "GRID_MAP_MSGTYPE",
    "GRID_MAP_TOPIC",
    "grid_map_layers",
    "load_grid_map_bag",
    "save_grid_map_bag",
]

#: The message type, as ROS 2 names it.
GRID_MAP_MSGTYPE = "grid_map_msgs/msg/GridMap"

#: Default topic of :func:`save_grid_map_bag`.
GRID_MAP_TOPIC = "/grid_map"

# grid_map_msgs (ROS 2: ros2 branch of grid_map), with full type names for rosbags' parser.
_MSG_DEFINITIONS = {
    "grid_map_msgs/msg/GridMapInfo": (
        "float64 resolution\nfloat64 length_x\nfloat64 length_y\ngeometry_msgs/Pose pose\n"
    ),
    GRID_MAP_MSGTYPE: (
        "std_msgs/Header header\n"
        "grid_map_msgs/GridMapInfo info\n"
        "string[] layers\n"
        "string[] basic_layers\n"
        "std_msgs/Float32MultiArray[] data\n"
        "uint16 outer_start_index\n"
        "uint16 inner_start_index\n"
    ),
}
_COLUMN, _ROW = "column_index", "row_index"  # grid_map's storageIndexNames
_META = "trav_stack."  # prefix of the bag's custom_data keys


def _typestore():
    from rosbags.typesys import Stores, get_types_from_msg, get_typestore

    store = get_typestore(Stores.LATEST)
    if GRID_MAP_MSGTYPE not in store.types:
        types = {}
        for name, text in _MSG_DEFINITIONS.items():
            types.update(get_types_from_msg(text, name))
        store.register(types)
    return store


def grid_map_layers(grid: CostGrid, layers: Sequence[str] | None = None) -> dict[str, np.ndarray]:
    """Each layer as grid_map's column-major float32 data (what goes into ``Float32MultiArray.data``).

    Parameters
    ----------
    grid : CostGrid
    layers : sequence of str, optional
        Default: every layer of the grid, in its order.

    Returns
    -------
    dict of str to (H * W,) float32 ndarray
        ``data[i + j * W]`` is M(i, j), the cell at ``x = x_max - (i + 0.5) res``, ``y = y_max - (j + 0.5) res``.
    """
    names = list(grid.layers) if layers is None else list(layers)
    missing = [n for n in names if n not in grid.layers]
    if missing:
        raise InputError(f"grid has no layer(s) {', '.join(missing)} (layers: {', '.join(grid.layers)})")
    out = {}
    for name in names:
        a = np.asarray(grid.layers[name])
        values = a.astype(np.float32)
        if np.issubdtype(a.dtype, np.signedinteger):
            values[a == -1] = np.nan
        # column-major M = (layer[::-1, ::-1]).T is the C-order flattening of layer[::-1, ::-1]
        out[name] = np.ascontiguousarray(values[::-1, ::-1]).reshape(-1)
    return out


def _message(store, grid: CostGrid, layers: Sequence[str] | None, stamp_ns: int):
    t = store.types
    h, w = grid.shape
    res = grid.resolution_m
    x0, y0 = (float(v) for v in grid.origin_xy_m)
    data = grid_map_layers(grid, layers)
    dims = [
        t["std_msgs/msg/MultiArrayDimension"](label=_COLUMN, size=h, stride=h * w),
        t["std_msgs/msg/MultiArrayDimension"](label=_ROW, size=w, stride=w),
    ]
    arrays = [
        t["std_msgs/msg/Float32MultiArray"](
            layout=t["std_msgs/msg/MultiArrayLayout"](dim=dims, data_offset=0), data=values
        )
        for values in data.values()
    ]
    pose = t["geometry_msgs/msg/Pose"](
        position=t["geometry_msgs/msg/Point"](x=x0 + w * res / 2, y=y0 + h * res / 2, z=0.0),
        orientation=t["geometry_msgs/msg/Quaternion"](x=0.0, y=0.0, z=0.0, w=1.0),
    )
    stamp = t["builtin_interfaces/msg/Time"](sec=stamp_ns // 10**9, nanosec=stamp_ns % 10**9)
    return t[GRID_MAP_MSGTYPE](
        header=t["std_msgs/msg/Header"](stamp=stamp, frame_id=grid.frame_id),
        info=t["grid_map_msgs/msg/GridMapInfo"](
            resolution=res, length_x=w * res, length_y=h * res, pose=pose
        ),
        layers=list(data),
        basic_layers=[],
        data=arrays,
        outer_start_index=0,
        inner_start_index=0,
    )


def save_grid_map_bag(
    path: str | Path,
    grid: CostGrid,
    *,
    topic: str = GRID_MAP_TOPIC,
    layers: Sequence[str] | None = None,
    stamp_ns: int | None = None,
) -> Path:
    """Write ``grid`` as a ROS 2 bag folder with one ``grid_map_msgs/msg/GridMap`` message.

    Parameters
    ----------
    path : path
        The bag folder (rosbag2: ``metadata.yaml`` and ``<name>.db3``). An existing bag there is
        replaced once the new one is complete; anything else there is an error.
    grid : CostGrid
    topic : str
    layers : sequence of str, optional
        Default every layer.
    stamp_ns : int, optional
        Header stamp and bag time, ns since the epoch; default now.

    Returns
    -------
    Path

    Raises
    ------
    InputError
        A path that is a file or a folder other than a bag, a bad topic or layer name, an empty grid.
    """
    from rosbags.rosbag2 import StoragePlugin, Writer

    path = Path(path)
    if not topic.startswith("/") or any(c.isspace() for c in topic):
        raise InputError(f"grid_map topic must be an absolute ROS name such as /grid_map, got {topic!r}")
    if path.exists() and not (path.is_dir() and (path / "metadata.yaml").is_file()):
        raise InputError(f"grid_map bag {path}: exists and is not a ROS 2 bag folder; choose another path")
    if 0 in grid.shape:
        raise InputError("grid_map bag: the grid has no cells")
    store = _typestore()
    stamp = time.time_ns() if stamp_ns is None else int(stamp_ns)
    msg = _message(store, grid, layers, stamp)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp_dir = Path(tempfile.mkdtemp(prefix=f".{path.name}.", dir=path.parent))
    try:
        new = tmp_dir / path.name  # rosbags names the .db3 after the folder
        with Writer(new, version=9, storage_plugin=StoragePlugin.SQLITE3) as writer:
            origin = ",".join(repr(float(v)) for v in grid.local_origin_m)
            for key, value in (
                ("vehicle", grid.vehicle),
                ("cost_rule", grid.cost_rule),
                ("local_origin_m", origin),
            ):
                writer.set_custom_data(_META + key, value)
            conn = writer.add_connection(topic, GRID_MAP_MSGTYPE, typestore=store)
            writer.write(conn, stamp, bytes(store.serialize_cdr(msg, GRID_MAP_MSGTYPE)))
        old = None
        if path.exists():  # swap: the old bag is removed only once the new one is in place
            old = tmp_dir / ".old"
            os.replace(path, old)
        os.replace(new, path)
    finally:
        shutil.rmtree(tmp_dir, ignore_errors=True)
    return path


def _layer_from_message(array, w: int, h: int, start: tuple[int, int], name: str) -> np.ndarray:
    dims = list(array.layout.dim)
    labels = [d.label for d in dims]
    if len(dims) != 2 or labels not in ([_COLUMN, _ROW], [_ROW, _COLUMN]):
        raise InputError(f"grid_map layer '{name}': layout labels {labels}, expected column_index/row_index")
    values = np.asarray(array.data, dtype=np.float32)[int(array.layout.data_offset) :]
    if labels[0] == _COLUMN:  # column-major: dim 0 counts the y cells, dim 1 the x cells
        rows_x, cols_y = int(dims[1].size), int(dims[0].size)
    else:
        rows_x, cols_y = int(dims[0].size), int(dims[1].size)
    if (rows_x, cols_y) != (w, h) or len(values) < w * h:
        raise InputError(f"grid_map layer '{name}': {rows_x} x {cols_y} cells, the geometry says {w} x {h}")
    m = values[: w * h].reshape((h, w)).T if labels[0] == _COLUMN else values[: w * h].reshape((w, h))
    m = np.roll(m, (-start[0], -start[1]), axis=(0, 1))  # unwrap the circular buffer
    return np.ascontiguousarray(m.T[::-1, ::-1])


def _custom_data(path: Path) -> dict[str, str]:
    """The ``custom_data`` of a rosbag2 folder's ``metadata.yaml`` (rosbag2 format version >= 6)."""
    import yaml

    try:
        doc = yaml.safe_load((path / "metadata.yaml").read_text())
        custom = doc["rosbag2_bagfile_information"].get("custom_data") or {}
    except (OSError, yaml.YAMLError, KeyError, TypeError, AttributeError):
        return {}
    return {str(k): str(v) for k, v in custom.items()} if isinstance(custom, dict) else {}


def load_grid_map_bag(path: str | Path, *, topic: str | None = None) -> CostGrid:
    """Read the last ``grid_map_msgs/msg/GridMap`` of a ROS 2 bag back into a :class:`CostGrid`.

    Layers named in :data:`LAYERS` get their dtypes back (NaN -> -1 in signed integer layers); others
    stay float32. Metadata written by :func:`save_grid_map_bag` is restored from ``custom_data``.

    Raises
    ------
    InputError
        No such bag, no GridMap topic (or not ``topic``), a rotated map, bad layouts.
    """
    from rosbags.rosbag2 import Reader, ReaderError

    path = Path(path)
    if not path.exists():
        raise InputError(f"grid_map bag {path} does not exist")
    store = _typestore()
    msg = None
    try:
        with Reader(path) as reader:
            conns = [c for c in reader.connections if c.msgtype == GRID_MAP_MSGTYPE]
            if topic is not None:
                conns = [c for c in conns if c.topic == topic]
            if not conns:
                which = f"topic {topic} of type {GRID_MAP_MSGTYPE}" if topic else f"{GRID_MAP_MSGTYPE} topic"
                raise InputError(f"grid_map bag {path}: no {which}")
            for conn, _, raw in reader.messages(connections=conns[:1]):
                msg = store.deserialize_cdr(raw, conn.msgtype)
    except ReaderError as exc:
        raise InputError(f"grid_map bag {path}: unreadable ({exc})") from None
    if msg is None:
        raise InputError(f"grid_map bag {path}: the topic has no message")
    custom = _custom_data(path)
    q = msg.info.pose.orientation
    if not np.allclose([q.x, q.y, q.z, abs(q.w)], [0, 0, 0, 1]):
        raise InputError(f"grid_map bag {path}: the map is rotated; grid_map maps are axis-aligned")
    res = float(msg.info.resolution)
    w, h = round(msg.info.length_x / res), round(msg.info.length_y / res)
    start = (int(msg.outer_start_index), int(msg.inner_start_index))
    layers = {}
    for name, array in zip(msg.layers, msg.data, strict=True):
        m = _layer_from_message(array, w, h, start, name)
        dtype = LAYERS[name][0] if name in LAYERS else np.dtype(np.float32)
        if np.issubdtype(dtype, np.signedinteger):
            m = np.where(np.isnan(m), -1, m)
        layers[name] = m.astype(dtype)
    origin = (msg.info.pose.position.x - w * res / 2, msg.info.pose.position.y - h * res / 2)
    try:
        local = [float(v) for v in custom.get(_META + "local_origin_m", "0,0,0").split(",")]
    except ValueError:
        raise InputError(f"grid_map bag {path}: bad {_META}local_origin_m in its custom_data") from None
    return CostGrid(
        np.array(origin),
        res,
        layers,
        custom.get(_META + "vehicle", ""),
        custom.get(_META + "cost_rule", ""),
        msg.header.frame_id or "world",
        np.array(local),
    )
