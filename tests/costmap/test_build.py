"""The issue's scenarios: overhangs, a canopy over a forklift, a wall inflated, the cell formula."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from costmap_synth import concat, make_cloud, plane, with_overhang

from costmap import LAYERS, CostmapParams, LethalReason, build_costmap, load_grid, save_grid
from perception import InputError, load_vehicle


def _fixed(name: str, height: float):
    return dataclasses.replace(load_vehicle("rover"), name=name, height_min=height, height_max=height)


def _cell(grid, x, y):
    rows, cols, inside = grid.world_to_index(np.array([[x, y]]))
    assert inside[0]
    return rows[0], cols[0]


@pytest.mark.parametrize("overhead_surface", [False, True])
def test_overhang_lethal_for_tall_free_for_low(overhead_surface):
    # a slab at 1.5 m over x in [3, 5): a 2 m vehicle cannot pass under it, a 1.2 m one can
    cloud = with_overhang(0, 8, 0, 8, z=1.5, region=(3, 5, 0, 8), overhead_surface=overhead_surface)
    tall = build_costmap(cloud, _fixed("tall2", 2.0))
    low = build_costmap(cloud, _fixed("low", 1.2))
    i, j = _cell(tall, 4.05, 4.05)
    assert np.isposinf(tall.cost[i, j])
    assert tall.layers["lethal"][i, j] & LethalReason.HEIGHT_GAP
    assert tall.layers["gap_m"][i, j] == pytest.approx(1.5)
    if not overhead_surface:  # (a T = 0 slab seen as surface is lethal for any vehicle)
        assert low.cost[i, j] == pytest.approx(1.0)
        assert low.layers["lethal"][i, j] == 0
    # ground far from the slab is free for both
    i, j = _cell(tall, 0.55, 4.05)
    assert tall.cost[i, j] == pytest.approx(1.0) and low.cost[i, j] == pytest.approx(1.0)


def test_forklift_under_canopy_gets_max_height():
    fork = load_vehicle("forklift")  # height 1.8 - 3.5 m
    cloud = with_overhang(0, 10, 0, 10, z=3.0, region=(3, 7, 3, 7))
    grid = build_costmap(cloud, fork)
    i, j = _cell(grid, 5.05, 5.05)
    assert grid.layers["max_height"][i, j] == pytest.approx(3.0)
    assert np.isfinite(grid.cost[i, j]) and grid.layers["lethal"][i, j] == 0
    # far from the canopy there is no limit
    i, j = _cell(grid, 0.55, 0.55)
    assert np.isnan(grid.layers["max_height"][i, j])
    # the limit covers the footprint: a cell within half the width of the canopy edge is limited too
    r = fork.half_width
    i, j = _cell(grid, 3.0 - r + 0.05, 5.05)
    assert grid.layers["max_height"][i, j] == pytest.approx(3.0)
    i, j = _cell(grid, 3.0 - r - 0.25, 5.05)
    assert np.isnan(grid.layers["max_height"][i, j])
    # fixed-height vehicles never get a max_height; a 2 m one fits under 3 m
    tall = build_costmap(cloud, "tall")
    assert np.isnan(tall.layers["max_height"]).all()
    i, j = _cell(tall, 5.05, 5.05)
    assert tall.cost[i, j] == pytest.approx(1.0)


def test_forklift_under_low_canopy_is_lethal_and_high_canopy_unlimited():
    low = build_costmap(with_overhang(0, 6, 0, 6, z=1.6, region=(2, 4, 2, 4)), "forklift")
    assert np.isposinf(low.cost[_cell(low, 3.05, 3.05)])
    high = build_costmap(with_overhang(0, 6, 0, 6, z=4.0, region=(2, 4, 2, 4)), "forklift")
    assert np.isnan(high.layers["max_height"]).all()
    assert high.cost[_cell(high, 3.05, 3.05)] == pytest.approx(1.0)


@pytest.mark.parametrize("vehicle", ["rover", "tall", "tractor"])
def test_inflation_widens_wall_by_half_width(vehicle):
    veh = load_vehicle(vehicle)
    ground = plane(0, 12, 0, 4)
    wall = (ground[:, 0] >= 6.0) & (ground[:, 0] < 6.2)  # one 0.2 m column of cells
    cloud = make_cloud(ground, traversability=np.where(wall, 0.0, 1.0))
    params = CostmapParams(decay_radius_m=0.0)
    grid = build_costmap(cloud, veh, params, origin_xy_m=(0.0, 0.0), shape=(20, 60))
    lethal_cols = np.flatnonzero(np.isposinf(grid.cost[10]))
    k = int(np.floor(veh.half_width / 0.2 + 1e-9))  # cells whose centre is within the half-width
    assert lethal_cols.tolist() == list(range(30 - k, 31 + k))
    assert grid.layers["lethal"][10, 30] == LethalReason.TRAVERSABILITY
    assert (grid.layers["lethal"][10, 30 - k : 30] == LethalReason.INFLATION).all()
    assert grid.cost[10, 30 - k - 1] == pytest.approx(1.0)
    # uninflated obstacles for the simulator's scoring: only the wall itself
    assert np.flatnonzero(grid.lethal_mask(inflated=False)[10]).tolist() == [30]


def test_decay_falls_off_beyond_the_radius():
    ground = plane(0, 12, 0, 4)
    cloud = make_cloud(
        ground, traversability=np.where((ground[:, 0] >= 6.0) & (ground[:, 0] < 6.2), 0.0, 1.0)
    )
    params = CostmapParams(decay_radius_m=1.0, decay_cost_per_m=2.0, decay_rate_per_m=3.0)
    grid = build_costmap(cloud, "rover", params, origin_xy_m=(0.0, 0.0), shape=(20, 60))
    row = grid.cost[10, :30]
    finite = row[np.isfinite(row)]
    assert np.all(np.diff(finite) >= 0)  # rising towards the wall
    r = load_vehicle("rover").half_width
    d = 0.2 * (30 - np.arange(30))
    expected = np.where((d > r) & (d <= r + 1.0), 1 + 2.0 * np.exp(-3.0 * (d - r)), 1.0)
    np.testing.assert_allclose(row[d > r], expected[d > r], rtol=1e-5)


def test_one_untraversable_point_makes_the_cell_lethal():
    ground = plane(0, 2, 0, 2)
    t = np.ones(len(ground))
    t[0] = 0.0
    grid = build_costmap(make_cloud(ground, traversability=t), "rover", origin_xy_m=(0, 0), shape=(10, 10))
    assert np.isposinf(grid.cost[0, 0]) and grid.layers["traversability"][0, 0] == 0.0


def test_npz_contract_point_lands_in_formula_cell(tmp_path):
    origin, res = np.array([-3.0, 7.0]), 0.5
    x, y = 1.3, 9.7  # j = floor((1.3 + 3) / 0.5) = 8, i = floor((9.7 - 7) / 0.5) = 5
    cloud = make_cloud(np.array([[x, y, 0.2]]), traversability=0.5, class_id=3, last_seen=7)
    grid = build_costmap(cloud, "rover", CostmapParams(resolution_m=res), origin_xy_m=origin, shape=(12, 16))
    path = save_grid(tmp_path / "g.npz", grid)
    with np.load(path) as z:
        np.testing.assert_array_equal(z["origin"], origin)
        assert float(z["resolution"]) == res and str(z["vehicle"]) == "rover"
        assert "T^-1" in str(z["cost_rule"])
        t = z["traversability"]
        assert t.shape == (12, 16)
        assert np.argwhere(~np.isnan(t)).tolist() == [[5, 8]]
        assert t[5, 8] == pytest.approx(0.5) and z["cost"][5, 8] == pytest.approx(2.0)
        assert z["class_id"][5, 8] == 3 and z["count"][5, 8] == 1 and z["last_seen"][5, 8] == 7
        assert set(LAYERS) <= set(z.files)
    back = load_grid(path)
    assert back.layers["count"].dtype == np.int32 and back.layers["lethal"].dtype == np.uint8


def test_automatic_extent_covers_cloud_with_margin_on_the_lattice():
    cloud = make_cloud(np.array([[0.33, -2.71, 0.0], [5.05, 1.01, 0.0]]))
    grid = build_costmap(cloud, "rover", CostmapParams(resolution_m=0.2, margin_m=1.0))
    x0, x1, y0, y1 = grid.extent_m
    assert x0 <= 0.33 - 1.0 and x1 >= 5.05 + 1.0 and y0 <= -2.71 - 1.0 and y1 >= 1.01 + 1.0
    np.testing.assert_allclose(grid.origin_xy_m / 0.2, np.round(grid.origin_xy_m / 0.2), atol=1e-9)
    assert int(grid.layers["count"].sum()) == 2


def test_points_outside_a_fixed_extent_and_nonfinite_points_are_ignored():
    xyz = np.array([[0.5, 0.5, 0.0], [50.0, 0.5, 0.0], [np.nan, 0.5, 0.0]])
    grid = build_costmap(make_cloud(xyz), "rover", origin_xy_m=(0, 0), shape=(5, 5))
    assert int(grid.layers["count"].sum()) == 1


def test_empty_cloud_gives_an_empty_grid():
    grid = build_costmap(make_cloud(np.zeros((0, 3))), "rover")
    assert grid.shape == (0, 0)
    fixed = build_costmap(make_cloud(np.zeros((0, 3))), "rover", origin_xy_m=(0, 0), shape=(3, 4))
    assert fixed.shape == (3, 4) and np.isnan(fixed.cost).all() and (fixed.layers["class_id"] == -1).all()


def test_cloud_of_another_vehicle_is_refused():
    cloud = make_cloud(plane(0, 1, 0, 1), vehicle="tractor")
    with pytest.raises(InputError, match="tractor"):
        build_costmap(cloud, "rover")
    assert build_costmap(cloud, "tractor").vehicle == "tractor"


def test_far_away_point_is_refused_not_allocated():
    cloud = concat(make_cloud(plane(0, 1, 0, 1)), make_cloud(np.array([[1e7, 0.0, 0.0]])))
    with pytest.raises(InputError, match="far-away"):
        build_costmap(cloud, "rover")
