"""The exact grid reference (Dijkstra with exact edge costs) and the MovingAI readers."""

from __future__ import annotations

import math

import numpy as np
import pytest

from costmap import CostGrid
from perception import InputError
from planner import grid_optimum, read_movingai_map, read_movingai_scenarios
from planner._reference import grid_offsets


@pytest.mark.parametrize(("conn", "reach"), [(8, 1), (16, 2), (32, 3)])
def test_offsets(conn, reach):
    off = grid_offsets(conn)
    assert len(off) == conn and np.abs(off).max() == reach
    assert np.all(np.gcd(off[:, 0], off[:, 1]) == 1)


def test_free_grid_octile_and_any_angle():
    grid = CostGrid([0.0, 0.0], 0.5, {"cost": np.ones((20, 20), np.float32)})
    start, goal = grid.index_to_world([1], [1])[0], grid.index_to_world([4], [13])[0]
    ref8 = grid_optimum(grid, start, goal, connectivity=8)
    # octile distance: 3 diagonal and 9 straight steps of 0.5 m
    assert ref8.cost == pytest.approx(0.5 * (3 * math.sqrt(2) + 9))
    ref32 = grid_optimum(grid, start, goal, connectivity=32)
    assert ref32.cost < ref8.cost and ref32.cost >= 0.5 * math.hypot(3, 12) - 1e-9
    assert ref32.xy[0] == pytest.approx(start) and ref32.xy[-1] == pytest.approx(goal)


def test_costly_band_is_avoided_when_cheaper():
    cost = np.ones((30, 30), np.float32)
    cost[:, 14:16] = 50.0  # a costly band with a cheap gap at the top
    cost[27:, 14:16] = 1.0
    grid = CostGrid([0.0, 0.0], 1.0, {"cost": cost})
    ref = grid_optimum(grid, (2.5, 2.5), (27.5, 2.5), connectivity=16)
    assert ref.found and ref.xy[:, 1].max() > 26  # goes round through the gap
    assert ref.cost < 25 * 50


def test_unreachable_and_bad_inputs():
    cost = np.ones((10, 10), np.float32)
    cost[:, 5] = np.inf
    grid = CostGrid([0.0, 0.0], 1.0, {"cost": cost})
    assert not grid_optimum(grid, (1.5, 1.5), (8.5, 8.5)).found
    with pytest.raises(InputError, match="connectivity"):
        grid_optimum(grid, (1.5, 1.5), (2.5, 1.5), connectivity=12)
    with pytest.raises(InputError, match="start"):
        grid_optimum(grid, (5.5, 1.5), (2.5, 1.5))


def test_movingai_reader_matches_the_files_optima(shared_data):
    folder = shared_data / "movingai"
    grid = read_movingai_map(folder / "arena.map")
    assert grid.shape == (49, 49) and grid.resolution_m == 1.0
    queries = read_movingai_scenarios(folder / "arena.map.scen")
    assert len(queries) == 130  # the citation block after the scenarios is not a query
    for q in queries[::13]:
        ref = grid_optimum(grid, q.start_xy_m, q.goal_xy_m, connectivity=8)
        assert ref.length_m == pytest.approx(q.optimal_length_m, abs=1e-6)


def test_movingai_bad_files(tmp_path):
    bad = tmp_path / "x.map"
    bad.write_text("type octile\nheight 2\nwidth 3\nmap\n...\n")
    with pytest.raises(InputError, match="rows"):
        read_movingai_map(bad)
    scen = tmp_path / "x.scen"
    scen.write_text("version 1\n0\tx.map\t3\t2\t0\t0\t1\n")
    with pytest.raises(InputError, match="9 columns"):
        read_movingai_scenarios(scen)
