"""``trav costmap`` through scenarios.cli.main."""

from __future__ import annotations

import numpy as np
from costmap_synth import with_overhang

from costmap import load_grid, load_grid_map_bag, load_ros_map
from perception import save_analysed
from scenarios.cli import main


def _analysed(tmp_path, suffix=".npz", vehicle=""):
    cloud = with_overhang(0, 6, 0, 6, z=1.5, region=(2, 4, 0, 6))
    if vehicle:
        from dataclasses import replace

        cloud = replace(cloud, vehicle=vehicle)
    return save_analysed(tmp_path / f"a{suffix}", cloud)


def test_costmap_verb_writes_all_files(tmp_path, capsys):
    src = _analysed(tmp_path)
    out = tmp_path / "out" / "grid.npz"
    code = main(
        [
            "costmap",
            str(src),
            "--vehicle",
            "tall",
            "-o",
            str(out),
            "--resolution",
            "0.25",
            "--png",
            str(tmp_path / "grid.png"),
            "--ros-map",
            str(tmp_path / "grid.yaml"),
        ]
    )
    assert code == 0
    assert "cells at 0.25 m" in capsys.readouterr().err
    grid = load_grid(out)
    assert grid.resolution_m == 0.25 and grid.vehicle == "tall"
    assert np.isposinf(grid.sample("cost", np.array([[3.0, 3.0]]))[0])  # under the 1.5 m slab
    assert (tmp_path / "grid.png").stat().st_size > 0
    ros = load_ros_map(tmp_path / "grid.yaml")
    assert ros.occupancy.shape == grid.shape and (ros.occupancy == 100).any()


def test_costmap_verb_reads_ply(tmp_path):
    src = _analysed(tmp_path, ".ply", vehicle="rover")
    assert main(["costmap", str(src), "--vehicle", "rover", "-o", str(tmp_path / "g.npz")]) == 0
    assert load_grid(tmp_path / "g.npz").vehicle == "rover"


def test_costmap_verb_user_errors_exit_2(tmp_path, capsys):
    src = _analysed(tmp_path, vehicle="rover")
    cases = [
        (
            ["costmap", str(tmp_path / "none.npz"), "--vehicle", "rover", "-o", str(tmp_path / "g.npz")],
            "does not exist",
        ),
        (["costmap", str(src), "--vehicle", "hovercraft", "-o", str(tmp_path / "g.npz")], "hovercraft"),
        (["costmap", str(src), "--vehicle", "rover", "-o", str(tmp_path / "g.tif")], ".npz suffix"),
        (
            ["costmap", str(src), "--vehicle", "tall", "-o", str(tmp_path / "g.npz")],
            "made for vehicle 'rover'",
        ),
        (
            ["costmap", str(src), "--vehicle", "rover", "-o", str(tmp_path / "g.npz"), "--resolution", "0"],
            "resolution_m",
        ),
        (
            [
                "costmap",
                str(src),
                "--vehicle",
                "rover",
                "-o",
                str(tmp_path / "g.npz"),
                "--ros-map",
                str(tmp_path / "m.pgm"),
            ],
            ".yaml",
        ),
        (
            [
                "costmap",
                str(src),
                "--vehicle",
                "rover",
                "-o",
                str(tmp_path / "g.npz"),
                "--png",
                str(tmp_path / "p.png"),
                "--png-layer",
                "height",
            ],
            "PNG layer 'height'",
        ),
        (
            [
                "costmap",
                str(src),
                "--vehicle",
                "rover",
                "-o",
                str(tmp_path / "g.npz"),
                "--grid-map",
                str(src),
            ],
            "not a ROS 2 bag",
        ),
    ]
    for argv, message in cases:
        assert main(argv) == 2, argv
        err = capsys.readouterr().err.strip()
        assert err.startswith("trav costmap: error:") and message in err and "\n" not in err
    assert not (tmp_path / "g.npz").exists()


def test_costmap_verb_writes_the_nav2_profile_and_the_grid_map_bag(tmp_path):
    src = _analysed(tmp_path, vehicle="rover")
    argv = [
        "costmap",
        str(src),
        "--vehicle",
        "rover",
        "-o",
        str(tmp_path / "g.npz"),
        "--ros-map",
        str(tmp_path / "m.yaml"),
        "--ros-mode",
        "trinary",
        "--grid-map",
        str(tmp_path / "bag"),
        "--grid-map-topic",
        "/terrain",
    ]
    assert main(argv) == 0
    assert load_ros_map(tmp_path / "m.yaml").mode == "trinary"
    assert (tmp_path / "m_nav2_params.yaml").is_file()
    back = load_grid_map_bag(tmp_path / "bag", topic="/terrain")
    np.testing.assert_array_equal(back.cost, load_grid(tmp_path / "g.npz").cost)


def test_a_cloud_analysed_for_other_limits_is_refused(tmp_path, capsys):
    """An analysed cloud records the limits it was analysed for; a vehicle TOML that keeps the name
    but changes them (h_max) gets no grid, one whose changes the analysis never reads (v_max) does."""
    from dataclasses import replace

    from perception import load_analysed, load_vehicle

    rover = load_vehicle("rover")
    for suffix in (".npz", ".ply"):
        cloud = replace(
            with_overhang(0, 6, 0, 6, z=1.5, region=(2, 4, 0, 6)),
            vehicle="rover",
            vehicle_params=rover.analysis_params(),
        )
        src = save_analysed(tmp_path / f"a{suffix}", cloud)
        assert load_analysed(src).vehicle_params == rover.analysis_params()
        steeper = tmp_path / "steeper.toml"
        steeper.write_text(replace(rover, h_max=1.0).to_toml())
        out = tmp_path / "g.npz"
        assert main(["costmap", str(src), "--vehicle", str(steeper), "-o", str(out)]) == 2
        err = capsys.readouterr().err.strip()
        assert "with other limits than the one given (h_max 0.12 -> 1.0)" in err and "\n" not in err
        assert not out.exists()
        faster = tmp_path / "faster.toml"
        faster.write_text(replace(rover, v_max=3.0).to_toml())
        assert main(["costmap", str(src), "--vehicle", str(faster), "-o", str(out)]) == 0
        capsys.readouterr()
        out.unlink()
