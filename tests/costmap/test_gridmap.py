"""grid_map export: the bag decoded with the definitions it carries, indexed the way grid_map does.

The decoder here follows grid_map's sources, not costmap's: ``GridMapMath.cpp`` (``getIndexFromPosition``:
index = truncation of ``(centre + length / 2 - position) / resolution`` per axis, x along the rows) and
``GridMapMsgHelpers.hpp`` (column-major ``Float32MultiArray``: element (row, col) at
``row + col * dim[1].size``, ``dim[0].label == "column_index"``).
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest
from costmap_synth import concat, make_cloud, plane, with_overhang

from costmap import (
    GRID_MAP_MSGTYPE,
    LAYERS,
    build_costmap,
    load_grid_map_bag,
    save_grid_map_bag,
)
from perception import InputError

PROBES = [(0.3, 10.3), (1.45, 12.85), (2.9, 13.1), (4.61, 15.77), (-0.95, 14.2)]  # world x, y, m


def _grid():
    ground = with_overhang(-1.0, 5.0, 10.0, 16.0, z=1.5, region=(2.0, 3.0, 12.0, 14.0))
    post = plane(1.3, 1.5, 12.7, 12.9, z=0.5)  # a post: T = 0, one class
    n = len(ground)
    rng = np.random.default_rng(3)

    t = np.where(ground.surface, rng.uniform(0.2, 1.0, n), np.nan).astype(np.float32)
    ids = np.where(ground.surface, rng.integers(-1, 25, n), -1)

    ground = replace(
        ground, traversability=t, class_id=ids, slope_deg=rng.uniform(0, 20, n).astype(np.float32)
    )
    cloud = replace(concat(ground, make_cloud(post, traversability=0.0, class_id=7)), vehicle="rover")
    grid = build_costmap(cloud, "rover")
    return grid.with_layers(
        traversability=np.where(grid.layers["count"] > 3, grid.layers["traversability"], np.nan)
    )


def _decode(bag):
    """The message, through the definitions stored in the bag (an empty typestore knows nothing)."""
    from rosbags.highlevel import AnyReader
    from rosbags.typesys import Stores, get_typestore

    with AnyReader([bag], default_typestore=get_typestore(Stores.EMPTY)) as reader:
        (conn,) = reader.connections
        assert conn.msgtype == GRID_MAP_MSGTYPE and conn.topic == "/terrain"
        (msgs,) = [(reader.deserialize(raw, conn.msgtype), t) for _, t, raw in reader.messages()]
    return msgs


def _value(msg, layer, x, y):
    info = msg.info
    i = int((info.pose.position.x + info.length_x / 2 - x) / info.resolution)
    j = int((info.pose.position.y + info.length_y / 2 - y) / info.resolution)
    array = msg.data[msg.layers.index(layer)]
    dim = array.layout.dim
    assert [d.label for d in dim] == ["column_index", "row_index"] and array.layout.data_offset == 0
    assert dim[0].stride == dim[0].size * dim[1].size and dim[1].stride == dim[1].size
    return array.data[i + j * dim[1].size]


def test_grid_map_bag_holds_every_layer_at_its_world_position(tmp_path):
    grid = _grid()
    bag = save_grid_map_bag(tmp_path / "terrain", grid, topic="/terrain", stamp_ns=1_700_000_000_250_000_000)
    msg, bag_time = _decode(bag)
    assert bag_time == 1_700_000_000_250_000_000
    assert (msg.header.stamp.sec, msg.header.stamp.nanosec) == (1_700_000_000, 250_000_000)
    assert msg.header.frame_id == grid.frame_id
    assert list(msg.layers) == list(grid.layers) and set(LAYERS) <= set(msg.layers)
    assert (msg.outer_start_index, msg.inner_start_index) == (0, 0)
    h, w = grid.shape
    res = grid.resolution_m
    assert msg.info.resolution == res and (msg.info.length_x, msg.info.length_y) == (w * res, h * res)
    x0, y0 = grid.origin_xy_m
    assert (msg.info.pose.position.x, msg.info.pose.position.y) == (x0 + w * res / 2, y0 + h * res / 2)
    assert msg.info.pose.orientation.w == 1.0
    checked = 0
    for x, y in PROBES:
        for layer, arr in grid.layers.items():
            want = float(grid.sample(layer, np.array([[x, y]]))[0])
            if np.issubdtype(arr.dtype, np.signedinteger) and want == -1:
                want = np.nan  # grid_map's "no data"
            got = _value(msg, layer, x, y)
            assert (np.isnan(got) and np.isnan(want)) or got == np.float32(want), (layer, x, y, got, want)
            checked += 1
    assert checked == len(PROBES) * len(grid.layers)
    assert _value(msg, "cost", 1.4, 12.8) == np.inf  # the post is lethal where it stands
    assert _value(msg, "cost", -0.5, 15.5) < np.inf  # open ground far from it is not


def test_grid_map_bag_reads_back_into_the_same_grid(tmp_path):
    grid = _grid()
    back = load_grid_map_bag(save_grid_map_bag(tmp_path / "b", grid))
    assert back.shape == grid.shape and back.frame_id == grid.frame_id and back.vehicle == "rover"
    np.testing.assert_allclose(back.origin_xy_m, grid.origin_xy_m, atol=1e-9)
    for name, arr in grid.layers.items():
        assert back.layers[name].dtype == arr.dtype, name
        np.testing.assert_array_equal(back.layers[name], arr, err_msg=name)
    again = save_grid_map_bag(tmp_path / "b", grid.with_layers(cost=grid.cost * 2))  # replaces the bag
    np.testing.assert_array_equal(load_grid_map_bag(again).cost, grid.cost * 2)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["b"]


def test_grid_map_bag_errors(tmp_path):
    grid = _grid()
    (tmp_path / "file").write_text("x")
    with pytest.raises(InputError, match="not a ROS 2 bag"):
        save_grid_map_bag(tmp_path / "file", grid)
    with pytest.raises(InputError, match="absolute ROS name"):
        save_grid_map_bag(tmp_path / "b", grid, topic="grid map")
    with pytest.raises(InputError, match="no layer"):
        save_grid_map_bag(tmp_path / "b", grid, layers=["cost", "elevation"])
    with pytest.raises(InputError, match="does not exist"):
        load_grid_map_bag(tmp_path / "none")
    save_grid_map_bag(tmp_path / "b", grid)
    with pytest.raises(InputError, match="no topic /other"):
        load_grid_map_bag(tmp_path / "b", topic="/other")
