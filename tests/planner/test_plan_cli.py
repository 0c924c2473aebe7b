"""``trav plan`` through scenarios.cli.main."""

from __future__ import annotations

import json

import numpy as np
import pytest

from costmap import CostGrid, save_grid
from scenarios.cli import main


@pytest.fixture
def grid_file(tmp_path):
    cost = np.ones((30, 30), np.float32)
    cost[10:20, 10:20] = np.inf
    cost[2:9, 20:29] = np.inf
    cost[3:8, 21:28] = 1.0  # a walled-off room, large enough for the rover's body
    return save_grid(tmp_path / "g.npz", CostGrid([0.0, 0.0], 0.5, {"cost": cost}))


def test_plan_writes_plan_json(grid_file, tmp_path, capsys):
    out = tmp_path / "PLAN.json"
    argv = ["plan", str(grid_file), "--vehicle", "rover", "--start", "1,1", "--goal", "14,14,0.5"]
    assert main([*argv, "-o", str(out), "--time", "0.2", "--seed", "3"]) == 0
    d = json.loads(out.read_text())
    assert d["status"] == "ok" and d["planner"] == "bitstar" and d["statistics"]["seed"] == 3
    assert set(d["speed_profile"]) >= {"s", "t", "v", "a", "v_limit", "time_ratio", "max_overspeed_mps"}
    assert d["poses"][0][:2] == [1.0, 1.0] and d["poses"][-1][:2] == [14.0, 14.0]
    assert "m, cost" in capsys.readouterr().err


def test_no_path_exits_1(grid_file, tmp_path, capsys):
    out = tmp_path / "PLAN.json"
    argv = ["plan", str(grid_file), "--vehicle", "rover", "--start", "1,1", "--goal", "12.25,2.75"]
    assert main([*argv, "-o", str(out), "--time", "0.2"]) == 1
    assert json.loads(out.read_text())["status"] == "no_path"
    assert "no_path" in capsys.readouterr().err


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["--start", "1,1", "--goal", "7.5,7.5"], "lethal"),
        (["--start", "1,1", "--goal", "4.8,7.5"], "footprint touches an obstacle at every heading"),
        (["--start=-3,1", "--goal", "7.5,2"], "outside the grid"),
        (["--start", "1,1", "--goal", "2,2", "--planner", "prm"], "deadlocks"),
        (["--start", "1,1", "--goal", "2,2", "--time", "-1"], "time_limit_s"),
    ],
)
def test_user_errors_exit_2(grid_file, tmp_path, capsys, args, message):
    out = tmp_path / "PLAN.json"
    assert main(["plan", str(grid_file), "--vehicle", "rover", *args, "-o", str(out)]) == 2
    err = capsys.readouterr().err
    assert err.startswith("trav plan: error:") and message in err and err.count("\n") == 1
    assert not out.exists()


def test_bad_vehicle_and_grid(grid_file, tmp_path, capsys):
    out = str(tmp_path / "PLAN.json")
    assert (
        main(["plan", str(grid_file), "--vehicle", "boat", "--start", "1,1", "--goal", "2,2", "-o", out]) == 2
    )
    assert "boat" in capsys.readouterr().err
    missing = str(tmp_path / "none.npz")
    assert main(["plan", missing, "--vehicle", "rover", "--start", "1,1", "--goal", "2,2", "-o", out]) == 2
    assert "does not exist" in capsys.readouterr().err


def test_unknown_cost_tolerance_and_png(tmp_path, capsys):
    from PIL import Image

    cost = np.ones((30, 30), np.float32)
    cost[0:30, 12:15] = np.nan  # a band of unknown cells across the grid
    cost[24:28, 24:28] = np.inf  # a block round the goal
    grid_file = save_grid(tmp_path / "g.npz", CostGrid([0.0, 0.0], 0.5, {"cost": cost}))
    out, png = tmp_path / "PLAN.json", tmp_path / "PLAN.png"
    argv = ["plan", str(grid_file), "--vehicle", "rover", "--start", "2,2", "--goal", "13,13", "-o", str(out)]
    assert main(argv) == 2  # the goal is in a lethal cell, and the unknown band walls it off
    assert "lethal" in capsys.readouterr().err
    assert main([*argv, "--tolerance", "2.5"]) == 2  # free cells near it, but walled off by the unknown
    assert "no cell within the tolerance of 2.5 m" in capsys.readouterr().err
    assert main([*argv, "--tolerance", "2.5", "--unknown-cost", "3", "--png", str(png), "--seed", "2"]) == 0
    text = capsys.readouterr().err  # the summary goes to stderr
    d = json.loads(out.read_text())
    snap = d["statistics"]["snapped"]["goal"]
    assert "goal moved" in text and snap["distance_m"] <= 2.5 and d["poses"][-1][:2] == snap["used"]
    assert d["goal"][:2] == [13.0, 13.0]
    with Image.open(png) as im:
        assert im.format == "PNG" and im.size[0] > 400
    assert main([*argv[:2], "--vehicle", "rover", "--start", "2,2", "--goal", "6.5,2", "-o", str(out)]) == 2
    assert "--unknown-cost" in capsys.readouterr().err  # the error names the option that helps
    assert main([*argv, "--tolerance", "-1"]) == 2
    assert "--tolerance" in capsys.readouterr().err
    assert main([*argv, "--png", str(tmp_path / "p.jpg")]) == 2
    assert ".png" in capsys.readouterr().err
