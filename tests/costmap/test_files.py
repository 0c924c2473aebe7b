"""ROS map_server files and PNG pictures."""

from __future__ import annotations

import numpy as np
import pytest
import yaml
from costmap_synth import make_cloud, plane, with_overhang

from costmap import CostGrid, build_costmap, load_ros_map, occupancy_from_cost, save_png, save_ros_map
from perception import ConfigError, InputError


def _grid():
    cost = np.array(
        [[1.0, 1.25, 2.0, 4.0], [np.inf, np.nan, 1.0, 1e9], [1.0, 1.0, np.nan, np.inf]], np.float32
    )  # row 0 = lowest y
    return CostGrid(np.array([-2.0, 5.0]), 0.25, {"cost": cost}, "rover", "1/T")


def test_occupancy_from_cost():
    occ = occupancy_from_cost(_grid().cost)
    np.testing.assert_array_equal(occ, [[0, 20, 50, 75], [100, -1, 0, 98], [0, 0, -1, 100]])
    assert occ.dtype == np.int8
    lethal = np.zeros((3, 4), np.uint8)
    lethal[1, 0], lethal[2, 3] = 4, 4 | 1  # inflation only -> inscribed (99); an obstacle stays 100
    occ = occupancy_from_cost(_grid().cost, lethal)
    assert occ[1, 0] == 99 and occ[2, 3] == 100


def test_raw_ros_files_load_back_with_the_values_written(tmp_path):
    grid = _grid()
    written = save_ros_map(tmp_path / "map.yaml", grid)
    loaded = load_ros_map(tmp_path / "map.yaml")
    np.testing.assert_array_equal(loaded.occupancy, written.occupancy)
    np.testing.assert_array_equal(loaded.occupancy, occupancy_from_cost(grid.cost))
    assert loaded.resolution_m == 0.25 and loaded.mode == "raw" and loaded.origin_yaw == 0.0
    np.testing.assert_array_equal(loaded.origin_xy_m, [-2.0, 5.0])
    doc = yaml.safe_load((tmp_path / "map.yaml").read_text())
    assert doc["image"] == "map.pgm" and doc["origin"] == [-2.0, 5.0, 0.0] and doc["negate"] == 0
    assert {"occupied_thresh", "free_thresh"} <= set(doc)


def test_pgm_top_row_is_the_top_of_the_map(tmp_path):
    save_ros_map(tmp_path / "map.yaml", _grid())
    data = (tmp_path / "map.pgm").read_bytes()
    assert data.startswith(b"P5")
    pixels = np.frombuffer(data[-12:], np.uint8).reshape(3, 4)
    np.testing.assert_array_equal(pixels[0], [0, 0, 255, 100])  # the grid's row 2 (highest y)
    np.testing.assert_array_equal(pixels[2], [0, 20, 50, 75])


def test_trinary_ros_files(tmp_path):
    written = save_ros_map(tmp_path / "t.yaml", _grid(), mode="trinary")
    np.testing.assert_array_equal(written.occupancy, [[0, 0, -1, 100], [100, -1, 0, 100], [0, 0, -1, 100]])
    loaded = load_ros_map(tmp_path / "t.yaml")
    np.testing.assert_array_equal(loaded.occupancy, written.occupancy)
    pixels = set(np.frombuffer((tmp_path / "t.pgm").read_bytes()[-12:], np.uint8).tolist())
    assert pixels == {0, 205, 254}


def test_ros_bad_arguments(tmp_path):
    with pytest.raises(InputError, match=r"\.yaml"):
        save_ros_map(tmp_path / "map.pgm", _grid())
    with pytest.raises(ConfigError, match="mode"):
        save_ros_map(tmp_path / "m.yaml", _grid(), mode="scale")
    with pytest.raises(ConfigError, match="free_thresh"):
        save_ros_map(tmp_path / "m.yaml", _grid(), mode="trinary", free_thresh=0.25)
    with pytest.raises(InputError, match="does not exist"):
        load_ros_map(tmp_path / "none.yaml")
    (tmp_path / "bad.yaml").write_text("image: x.pgm\nresolution: 0.1\n")
    with pytest.raises(InputError, match="origin"):
        load_ros_map(tmp_path / "bad.yaml")
    (tmp_path / "noimg.yaml").write_text("image: x.pgm\nresolution: 0.1\norigin: [0, 0, 0]\nmode: raw\n")
    with pytest.raises(InputError, match="unreadable"):
        load_ros_map(tmp_path / "noimg.yaml")


def test_reads_a_classic_trinary_map_with_negate(tmp_path):
    import cv2

    img = np.array([[0, 254], [205, 128]], np.uint8)  # top row first
    cv2.imwrite(str(tmp_path / "n.pgm"), img)
    (tmp_path / "n.yaml").write_text(
        "image: n.pgm\nresolution: 0.05\norigin: [1.0, 2.0, 0.0]\nnegate: 1\n"
        "occupied_thresh: 0.65\nfree_thresh: 0.196\n"
    )
    m = load_ros_map(tmp_path / "n.yaml")  # negate: occ = shade
    np.testing.assert_array_equal(m.occupancy, [[100, -1], [0, 100]])
    assert m.mode == "trinary"


@pytest.mark.parametrize("layer", ["cost", "traversability", "class_id", "max_height", "lethal", "last_seen"])
def test_png_of_any_layer(tmp_path, layer):
    cloud = with_overhang(0, 6, 0, 6, z=3.0, region=(2, 4, 2, 4))
    t = np.ones(len(cloud.xyz))
    t[:30] = 0.0
    cloud = make_cloud(
        cloud.xyz,
        traversability=np.where(cloud.surface, t, np.nan),
        surface=cloud.surface,
        gap_m=cloud.gap_m,
        class_id=np.arange(len(cloud.xyz)) % 4,
    )
    grid = build_costmap(cloud, "forklift")
    path = save_png(tmp_path / f"{layer}.png", grid, layer)
    data = path.read_bytes()
    assert data.startswith(b"\x89PNG") and len(data) > 5000
    assert not list(tmp_path.glob(".*tmp*"))


def test_png_bad_arguments(tmp_path):
    grid = build_costmap(make_cloud(plane(0, 1, 0, 1)), "rover")
    with pytest.raises(InputError, match="no layer 'height'"):
        save_png(tmp_path / "a.png", grid, "height")
    with pytest.raises(InputError, match=r"\.png"):
        save_png(tmp_path / "a.jpg", grid)
