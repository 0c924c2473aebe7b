"""Geo-referenced input: a LAS tile in UTM is analysed near zero and every output maps back to UTM."""

from __future__ import annotations

import json

import numpy as np
import pytest

from costmap import load_grid
from perception import InputError, load_analysed
from perception._origin import parse_origin, resolve_origin
from scenarios.cli import main

X0, Y0, Z0 = 273_512.347, 5_274_488.912, 312.5  # the tile's south-west corner, UTM zone 33N, m
BOX = (X0 + 11.0, Y0 + 7.0)  # centre of a 0.6 m box, 0.5 m tall, UTM


def _utm_tile(path):
    import laspy

    xs, ys = np.meshgrid(np.arange(0.05, 20.0, 0.1), np.arange(0.05, 16.0, 0.1))
    x, y = X0 + xs.ravel(), Y0 + ys.ravel()
    z = np.full(x.shape, Z0) + 0.02 * (xs.ravel() / 20.0)  # nearly flat
    on_box = (np.abs(x - BOX[0]) < 0.3) & (np.abs(y - BOX[1]) < 0.3)
    z[on_box] += 0.5
    header = laspy.LasHeader(point_format=3, version="1.2")
    header.scales = np.array([0.001, 0.001, 0.001])
    header.offsets = np.array([273_000.0, 5_274_000.0, 0.0])
    las = laspy.LasData(header)
    las.x, las.y, las.z = x, y, z
    las.write(str(path))
    return path


def test_parse_and_resolve_origin():
    assert parse_origin("AUTO") == "auto" and parse_origin("none") == "none"
    assert parse_origin("273500, 5274500,0") == (273500.0, 5274500.0, 0.0)
    for bad in ("1,2", "a,b,c", "1,2,nan", ""):
        with pytest.raises(InputError, match="--origin"):
            parse_origin(bad)
    local = np.random.default_rng(0).uniform(-60, 60, (100, 3))
    np.testing.assert_array_equal(resolve_origin("auto", local), [0, 0, 0])  # a local frame stays put
    utm = local + np.array([273_512.3, 5_274_488.9, 312.0])
    np.testing.assert_array_equal(resolve_origin("auto", utm), [273_500.0, 5_274_500.0, 0.0])
    np.testing.assert_array_equal(resolve_origin(None, utm), [0, 0, 0])


def test_a_utm_las_tile_is_analysed_and_every_output_records_the_origin(tmp_path, capsys):
    tile = _utm_tile(tmp_path / "tile.las")
    # without a local origin the tile lies beyond the voxel grid's range
    argv = ["analyse", str(tile), "--vehicle", "rover", "-o"]
    assert main([*argv, str(tmp_path / "x.npz"), "--origin", "none"]) == 2
    assert "5.27" in capsys.readouterr().err

    assert main([*argv, str(tmp_path / "a.ply")]) == 0
    assert "local origin [273500.0, 5274500.0, 0.0]" in capsys.readouterr().err
    cloud = load_analysed(tmp_path / "a.ply")
    np.testing.assert_array_equal(cloud.local_origin_m, [273_500.0, 5_274_500.0, 0.0])
    utm = cloud.xyz + cloud.local_origin_m  # back in the input's coordinates, float64
    assert np.all(np.abs(cloud.xyz[:, :2]) < 50) and utm[:, 0].min() > X0 and utm[:, 1].min() > Y0
    np.testing.assert_allclose(np.median(utm[:, 2]), Z0, atol=0.02)  # elevations stay elevations
    top = utm[:, 2] > Z0 + 0.4
    np.testing.assert_allclose(utm[top, :2].mean(axis=0), BOX, atol=0.05)  # the box where it stands

    grid_file = tmp_path / "g.npz"
    argv = ["costmap", str(tmp_path / "a.ply"), "--vehicle", "rover", "-o", str(grid_file)]
    assert main([*argv, "--ros-map", str(tmp_path / "g.yaml")]) == 0
    grid = load_grid(grid_file)
    np.testing.assert_array_equal(grid.local_origin_m, cloud.local_origin_m)
    box_local = np.array([BOX]) - grid.local_origin_m[:2]
    assert np.isposinf(grid.sample("cost", box_local)[0])
    assert "273500.0" in (tmp_path / "g.yaml").read_text().splitlines()[0]

    start = np.array([X0 + 3.0, Y0 + 7.0]) - grid.local_origin_m[:2]
    goal = np.array([X0 + 17.0, Y0 + 7.0]) - grid.local_origin_m[:2]
    ends = ["--start", ",".join(map(str, start)), "--goal", ",".join(map(str, goal))]
    argv = ["plan", str(grid_file), "--vehicle", "rover", *ends, "-o", str(tmp_path / "plan.json")]
    assert main([*argv, "--time", "0.5"]) == 0
    plan = json.loads((tmp_path / "plan.json").read_text())
    assert plan["local_origin_m"] == [273_500.0, 5_274_500.0, 0.0]
    poses_utm = np.asarray(plan["poses"])[:, :2] + np.asarray(plan["local_origin_m"][:2])
    np.testing.assert_allclose(poses_utm[0], [X0 + 3.0, Y0 + 7.0], atol=1e-6)
    np.testing.assert_allclose(poses_utm[-1], [X0 + 17.0, Y0 + 7.0], atol=1e-6)
    near_box = np.hypot(*(poses_utm - BOX).T).min()
    assert near_box > 0.3 + 0.25  # the path goes round the box (its half-size plus the rover's half-width)


def test_shift_frame_moves_points_pose_and_cameras_together():
    from perception import CameraModel
    from perception._origin import shift_frame
    from perception.io import CameraImage, Frame

    origin = np.array([273_500.0, 5_274_500.0, 300.0])
    pose = np.eye(4)
    pose[:3, 3] = origin + np.array([3.0, 4.0, 1.0])
    points = origin + np.random.default_rng(1).uniform(-5, 5, (50, 3)) + [10.0, 4.0, 0.0]
    T_cam_from_world = np.eye(4)
    T_cam_from_world[:3, :3] = [[0, -1, 0], [0, 0, -1], [1, 0, 0]]  # looking along +x
    T_cam_from_world[:3, 3] = -T_cam_from_world[:3, :3] @ pose[:3, 3]
    cam = CameraModel(
        640, 480, np.array([[500.0, 0, 320], [0, 500, 240], [0, 0, 1]]), T_cam_from_ref=T_cam_from_world
    )
    frame = Frame(
        0, 0, points, "utm", "lidar", pose, images=(CameraImage(np.zeros((480, 640, 3), np.uint8), cam, 0),)
    )
    moved = shift_frame(frame, origin)
    np.testing.assert_allclose(moved.points, points - origin, atol=1e-9)
    np.testing.assert_allclose(moved.T_world_from_sensor[:3, 3], [3.0, 4.0, 1.0], atol=1e-9)
    before = cam.to_camera_frame(points)
    after = moved.images[0].camera.to_camera_frame(moved.points)
    np.testing.assert_allclose(after, before, atol=1e-6)  # the camera sees the same picture
    assert shift_frame(frame, np.zeros(3)) is frame
