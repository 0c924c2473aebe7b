"""The incremental builder: only affected cells are recomputed, and the result equals a full rebuild."""

from __future__ import annotations

import numpy as np
import pytest
from costmap_synth import make_cloud, plane

from costmap import LAYERS, CostmapBuilder, CostmapParams, UnknownPolicy, build_costmap
from perception import AnalysedCloud, InputError


def _assert_same(a, b):
    assert a.shape == b.shape
    np.testing.assert_array_equal(a.origin_xy_m, b.origin_xy_m)
    for name in LAYERS:
        np.testing.assert_array_equal(a.layers[name], b.layers[name], err_msg=name)


def _random_fields(rng, n):
    return {
        "traversability": np.where(rng.random(n) < 0.05, 0.0, rng.uniform(0, 1, n)),
        "surface": rng.random(n) < 0.85,
        "gap_m": np.where(rng.random(n) < 0.1, rng.uniform(0.3, 4.0, n), np.nan),
        "class_id": rng.integers(-1, 25, n),
        "slope_deg": rng.uniform(0, 30, n),
        "step_m": rng.uniform(0, 0.3, n),
        "roughness": rng.uniform(0, 0.1, n),
        "last_seen": rng.integers(0, 9, n),
    }


def _next_state(rng, cloud, *, spread):
    """Re-analyse the points of a random disk, move a few, append new ones (some outside)."""
    arrays = {k: v.copy() for k, v in cloud.arrays().items()}
    centre, radius = rng.uniform(0, 10, 2), rng.uniform(0.2, 2.0)
    sel = np.flatnonzero(np.linalg.norm(arrays["xyz"][:, :2] - centre, axis=1) < radius)
    for k, v in _random_fields(rng, len(sel)).items():
        arrays[k][sel] = v
    arrays["xyz"][sel[:3], :2] += rng.normal(0, 0.3, (len(sel[:3]), 2))
    arrays["updated"] = np.zeros(len(cloud), bool)
    arrays["updated"][sel] = True
    # points seen again without a change: the analyser raises last_seen but does not re-analyse them
    again = np.flatnonzero(np.linalg.norm(arrays["xyz"][:, :2] - rng.uniform(0, 10, 2), axis=1) < 3.0)
    arrays["last_seen"][again] = arrays["last_seen"].max() + 1
    k = int(rng.integers(0, 150))
    new = make_cloud(
        np.c_[rng.uniform(-spread, 10 + spread, (k, 2)), rng.uniform(0, 3, k)], **_random_fields(rng, k)
    )
    grown = AnalysedCloud(**{f: np.concatenate([arrays[f], getattr(new, f)]) for f in arrays})
    return grown, np.r_[sel, np.arange(len(cloud), len(grown))]


@pytest.mark.parametrize("seed", range(12))
def test_incremental_equals_full_rebuild(seed):
    rng = np.random.default_rng(seed)
    n = 1500
    cloud = make_cloud(np.c_[rng.uniform(0, 10, (n, 2)), rng.uniform(0, 3, n)], **_random_fields(rng, n))
    vehicle = ("rover", "tall", "forklift")[seed % 3]
    params = CostmapParams(unknown_policy=list(UnknownPolicy)[seed % 4], inflate_unknown=seed % 2 == 1)
    fixed = {"origin_xy_m": (-1.0, -1.0), "shape": (60, 55)} if seed % 4 == 0 else {}
    builder = CostmapBuilder(vehicle, params, **fixed)
    builder.update(cloud)
    for step in range(5):
        before = builder.grid
        cloud, analysed = _next_state(rng, cloud, spread=2.0 if step == 2 else 0.0)
        change = builder.update(cloud, analysed if step % 2 else None)  # indices or cloud.updated
        grid = builder.grid
        full = build_costmap(cloud, vehicle, params, origin_xy_m=grid.origin_xy_m, shape=grid.shape)
        _assert_same(grid, full)
        if not change.grew:  # the reported cells are exactly the cells that changed
            diff = np.zeros(grid.shape, bool)
            for name in LAYERS:
                a, b = before.layers[name], grid.layers[name]
                diff |= ~((a == b) | (np.isnan(a) & np.isnan(b))) if a.dtype.kind == "f" else a != b
            np.testing.assert_array_equal(change.changed_mask(grid.shape), diff)


def _field():
    ground = plane(0, 20, 0, 20)
    return make_cloud(ground, traversability=0.8, updated=False)


def test_one_changed_point_touches_one_cell():
    cloud = _field()
    builder = CostmapBuilder("rover", CostmapParams(decay_radius_m=0.0), origin_xy_m=(0, 0), shape=(100, 100))
    builder.update(cloud)
    arrays = cloud.arrays()
    idx = int(
        np.flatnonzero((np.abs(cloud.xyz[:, 0] - 10.05) < 1e-6) & (np.abs(cloud.xyz[:, 1] - 10.05) < 1e-6))[0]
    )
    arrays["traversability"][idx] = 0.4
    change = builder.update(AnalysedCloud(**arrays), np.array([idx]))
    assert change.cells_touched == 1 and not change.full
    rows, cols = change.changed_cells
    assert list(zip(rows.tolist(), cols.tolist(), strict=True)) == [(50, 50)]
    assert builder.grid.cost[50, 50] == pytest.approx(2.5)
    r0, r1, c0, c1 = change.window
    assert (r1 - r0) * (c1 - c0) < 200  # the rules ran on a small block, not the 100 x 100 grid


def test_mostly_reanalysed_cloud_is_rebuilt_and_reports_exact_changes():
    cloud = _field()
    builder = CostmapBuilder("rover", origin_xy_m=(0, 0), shape=(100, 100))
    builder.update(cloud)
    arrays = cloud.arrays()
    arrays["traversability"][:] = 0.8
    arrays["traversability"][:10] = 0.5  # the first row of points, x < 1 m at y = 0.05
    change = builder.update(AnalysedCloud(**arrays), np.arange(len(cloud)))  # all re-analysed
    assert change.full and not change.grew
    rows, cols = change.changed_cells
    assert set(rows.tolist()) == {0} and set(cols.tolist()) == set(range(5))


def test_same_cloud_again_changes_nothing():
    cloud = _field()
    builder = CostmapBuilder("tall")
    builder.update(cloud)
    change = builder.update(cloud)  # updated is all False
    assert change.cells_touched == 0 and change.cells_changed == 0 and not change.full


def test_wall_appearing_inflates_around_it_only():
    cloud = _field()
    builder = CostmapBuilder("tall", CostmapParams(decay_radius_m=0.0), origin_xy_m=(0, 0), shape=(100, 100))
    builder.update(cloud)
    arrays = cloud.arrays()
    wall = np.flatnonzero((np.abs(cloud.xyz[:, 0] - 10.05) < 0.06) & (cloud.xyz[:, 1] < 5))
    arrays["traversability"][wall] = 0.0
    change = builder.update(AnalysedCloud(**arrays), wall)
    grid = builder.grid
    assert np.isposinf(grid.cost[10, 46:55]).all() and np.isfinite(grid.cost[10, [45, 55]]).all()
    rows, cols = change.changed_cells
    assert rows.max() < 25 + 4 and cols.min() == 46 and cols.max() == 54


def test_point_moving_out_of_a_cell_empties_it():
    cloud = make_cloud(np.array([[0.5, 0.5, 0.0], [3.5, 3.5, 0.0]]))
    builder = CostmapBuilder(
        "rover", origin_xy_m=(0, 0), shape=(5, 5), params=CostmapParams(resolution_m=1.0)
    )
    builder.update(cloud)
    arrays = cloud.arrays()
    arrays["xyz"][0] = [2.5, 0.5, 0.0]
    change = builder.update(AnalysedCloud(**arrays), np.array([0]))
    assert change.cells_touched == 2
    grid = builder.grid
    assert grid.layers["count"][0, 0] == 0 and np.isnan(grid.cost[0, 0]) and grid.layers["count"][0, 2] == 1


def test_growth_rebuilds_and_keeps_the_lattice():
    builder = CostmapBuilder("rover", CostmapParams(grow_step_cells=8))
    builder.update(make_cloud(plane(0, 2, 0, 2)))
    origin = builder.origin_xy_m
    far = make_cloud(np.r_[plane(0, 2, 0, 2), [[9.05, -4.05, 0.0]]])
    change = builder.update(far)
    assert change.full and change.grew
    assert builder.origin_xy_m[1] < origin[1] and builder.origin_xy_m[0] == origin[0]
    np.testing.assert_allclose(((builder.origin_xy_m - origin) / 0.2) % 1, 0, atol=1e-9)
    assert builder.grid.sample("count", np.array([[9.05, -4.05]]))[0] == 1


def test_shrunk_cloud_rebuilds():
    builder = CostmapBuilder("rover")
    builder.update(make_cloud(plane(0, 2, 0, 2)))
    change = builder.update(make_cloud(plane(0, 1, 0, 1)))
    assert change.full and int(builder.grid.layers["count"].sum()) == 100


def test_bad_analysed_argument():
    cloud = _field()
    builder = CostmapBuilder("rover")
    builder.update(cloud)
    with pytest.raises(InputError, match="analysed indices"):
        builder.update(cloud, np.array([len(cloud)]))
    with pytest.raises(InputError, match="mask has shape"):
        builder.update(cloud, np.zeros(3, bool))
    with pytest.raises(InputError, match="dtype"):
        builder.update(cloud, np.array([0.5]))
    with pytest.raises(InputError, match="AnalysedCloud"):
        builder.update(cloud.xyz)
    with pytest.raises(InputError, match="both origin_xy_m and shape"):
        CostmapBuilder("rover", origin_xy_m=(0, 0))
    with pytest.raises(InputError, match="shape"):
        CostmapBuilder("rover", origin_xy_m=(0, 0), shape=(0, 4))


def test_index_is_resorted_after_many_new_points():
    rng = np.random.default_rng(3)
    cloud = make_cloud(np.c_[rng.uniform(0, 10, (200, 2)), np.zeros(200)])
    builder = CostmapBuilder("rover", origin_xy_m=(0, 0), shape=(50, 50))
    builder.update(cloud)
    for _ in range(4):  # each scan adds far more points than the cloud had: the CSR index is re-sorted
        k = 3000
        new = make_cloud(np.c_[rng.uniform(0, 10, (k, 2)), np.zeros(k)], traversability=rng.random(k))
        cloud = AnalysedCloud(
            **{f: np.concatenate([getattr(cloud, f), getattr(new, f)]) for f in cloud.arrays()}
        )
        builder.update(cloud, np.arange(len(cloud) - k, len(cloud)))
        assert len(builder._extra) <= max(4096, len(cloud) // 8)
        _assert_same(builder.grid, build_costmap(cloud, "rover", origin_xy_m=(0, 0), shape=(50, 50)))
