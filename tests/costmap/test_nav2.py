"""The Nav2 profile: the map_server files read back the way Nav2 reads them, by code written here.

The reader below follows Nav2's sources, not costmap's: ``nav2_map_server/src/map_io.cpp``
(``loadMapFromFile``, raw mode: ``round(shade * 255)``, 0-100 kept, the rest -1; image row y goes to
``data[width * (height - y - 1) + x]``), ``nav2_costmap_2d/plugins/static_layer.cpp``
(``interpretValue``) and ``Costmap2D::worldToMap`` (``mx = (int)((wx - origin_x) / resolution)``).
"""

from __future__ import annotations

import numpy as np
import pytest
import yaml
from costmap_synth import make_cloud, plane
from PIL import Image

from costmap import build_costmap, nav2_costs, nav2_params_path, save_ros_map, static_layer_costs

POST_XY = (1.4, 12.8)  # centre of a 0.2 m post (T = 0), world frame, m


def _cloud():
    ground = plane(-3.0, 5.0, 10.0, 16.0)
    hole = (ground[:, 0] > 3.0) & (ground[:, 1] > 14.5)  # never seen: unknown
    post = (np.abs(ground[:, 0] - POST_XY[0]) < 0.1) & (np.abs(ground[:, 1] - POST_XY[1]) < 0.1)
    t = np.where(post, 0.0, 0.5)
    return make_cloud(ground[~hole], traversability=t[~hole], vehicle="rover")


def _map_server_raw(yaml_path):
    """nav_msgs/OccupancyGrid data (row 0 = the lowest y) and info, as Nav2's map_server loads it."""
    doc = yaml.safe_load(yaml_path.read_text())
    assert doc["mode"] == "raw"
    img = Image.open(yaml_path.parent / doc["image"])
    assert img.mode == "L"
    pixels = np.asarray(img, dtype=np.float64)  # one channel: the channel mean is the pixel
    shade = pixels / 255.0
    occ_percent = np.round(shade * 255)
    cell = np.where((occ_percent >= 0) & (occ_percent <= 100), occ_percent, -1).astype(np.int8)
    h, w = cell.shape
    data = np.empty(h * w, np.int8)
    for y in range(h):  # data[width * (height - y - 1) + x] = the pixel of image row y
        data[w * (h - y - 1) : w * (h - y)] = cell[y]
    return data.reshape(h, w), doc


def _interpret(value, p, *, inscribed=True):
    """StaticLayer::interpretValue on one unsigned byte."""
    unknown = p["unknown_cost_value"] & 0xFF
    lethal_threshold = max(min(p["lethal_cost_threshold"], 100), 0)
    if p["track_unknown_space"] and value == unknown:
        return 255
    if not p["track_unknown_space"] and value == unknown:
        return 0
    if inscribed and value == p["inscribed_obstacle_cost_value"]:
        return 253
    if value >= lethal_threshold:
        return 254
    if p["trinary_costmap"]:
        return 0
    return int(value / lethal_threshold * 254)


def _static_layer(data, p, *, inscribed=True):
    return np.vectorize(lambda v: _interpret(int(v) & 0xFF, p, inscribed=inscribed))(data).astype(np.uint8)


def _world_to_map(wx, wy, doc):
    ox, oy, _ = doc["origin"]
    return int((wx - ox) / doc["resolution"]), int((wy - oy) / doc["resolution"])


def test_nav2_reads_the_obstacle_at_its_world_position(tmp_path):
    grid = build_costmap(_cloud(), "rover")
    written = save_ros_map(tmp_path / "site.yaml", grid)
    data, doc = _map_server_raw(tmp_path / "site.yaml")
    assert data.shape == grid.shape
    params_file = nav2_params_path(tmp_path / "site.yaml")
    assert written.nav2_params == params_file
    params = yaml.safe_load(params_file.read_text())
    node = params["global_costmap"]["global_costmap"]["ros__parameters"]
    assert node["trinary_costmap"] is False and node["track_unknown_space"] is True
    assert node["resolution"] == doc["resolution"] == grid.resolution_m
    assert params["map_server"]["ros__parameters"]["yaml_filename"] == "site.yaml"
    assert node["static_layer"]["plugin"] == "nav2_costmap_2d::StaticLayer"
    cost = _static_layer(data, node)
    np.testing.assert_array_equal(cost, nav2_costs(grid))  # the library's profile is what Nav2 holds

    mx, my = _world_to_map(*POST_XY, doc)
    assert cost[my, mx] == 254  # the post, lethal, where it stands
    lethal = np.argwhere(cost == 254)
    centres = np.asarray(doc["origin"][:2]) + (lethal[:, ::-1] + 0.5) * doc["resolution"]
    assert np.abs(centres - POST_XY).max() <= 0.1 + doc["resolution"]  # and nowhere else
    half = 0.3  # a point within the rover's inflation radius (its half-width) of the post: inscribed
    mx, my = _world_to_map(POST_XY[0] + half, POST_XY[1], doc)
    assert cost[my, mx] == 253
    mx, my = _world_to_map(-2.0, 11.0, doc)
    assert cost[my, mx] == int(50 / 100 * 254)  # T = 0.5: cost 2 per metre, occupancy 50, Nav2 127
    mx, my = _world_to_map(4.5, 15.5, doc)
    assert cost[my, mx] == 255  # never seen

    # the static layer's default trinary_costmap: true would flatten every graded cell to free
    flat = _static_layer(data, {**node, "trinary_costmap": True})
    assert set(np.unique(flat)) <= {0, 253, 254, 255}
    # before Nav2 Lyrical there is no inscribed_obstacle_cost_value: 99 loads as 251
    old = _static_layer(data, node, inscribed=False)
    assert old[cost == 253].tolist() == [251] * int((cost == 253).sum())
    np.testing.assert_array_equal(old, static_layer_costs(data, inscribed_obstacle_cost_value=None))


@pytest.mark.parametrize("trinary", [False, True])
def test_static_layer_costs_follow_nav2_on_every_byte(trinary):
    values = np.arange(-128, 128, dtype=np.int8).reshape(16, 16)
    p = {
        "unknown_cost_value": 255,
        "lethal_cost_threshold": 100,
        "track_unknown_space": True,
        "inscribed_obstacle_cost_value": 99,
        "trinary_costmap": trinary,
    }
    np.testing.assert_array_equal(
        static_layer_costs(values, trinary_costmap=trinary), _static_layer(values, p)
    )
    p["track_unknown_space"] = False
    got = static_layer_costs(values, trinary_costmap=trinary, track_unknown_space=False)
    np.testing.assert_array_equal(got, _static_layer(values, p))
