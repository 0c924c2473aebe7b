"""The robustness stage: point support per scan, held-back voxels, and confirmation by later scans."""

from __future__ import annotations

import numpy as np
import pytest
from analysis_synth import surface
from hypothesis import given, settings
from hypothesis import strategies as st

from perception import UNCONFIRMED_LAYER, AnalysisParams, InputError, TraversabilityAnalyser, _support
from perception._fusion import pack_keys, unpack_keys
from perception._support import ball_columns, near_columns, scan_confirmed, support_radius_px

ANALYSIS = ("traversability", "slope_deg", "roughness", "step_m", "layer", "surface", "gap_m")
OFF = AnalysisParams(support_min_points=0)


def _keys(cloud):
    return pack_keys(np.floor(cloud.xyz / cloud.voxel_m).astype(np.int64))


def _by_key(cloud, keys):
    """Rows of ``cloud`` holding the voxels ``keys`` (all present)."""
    own = _keys(cloud)
    order = np.argsort(own)
    return order[np.searchsorted(own, keys, sorter=order)]


def _brute_support(keys, counts, query, radius):
    """Other scan points within the ball of each query, by brute force over every pair."""
    ijk = np.stack(unpack_keys(keys), axis=1)
    d2 = ((ijk[query, None, :] - ijk[None, :, :]) ** 2).sum(axis=2)
    inside = d2 <= (radius[:, None] ** 2)
    return (inside * counts[None, :]).sum(axis=1) - 1


def test_ball_columns_are_the_voxel_ball():
    for r in range(0, 6):
        cols = ball_columns(r)
        offsets = {(di, dj, dk) for di, dj, kz in cols.tolist() for dk in range(-kz, kz + 1)}
        g = np.mgrid[-r : r + 1, -r : r + 1, -r : r + 1].reshape(3, -1).T
        assert offsets == {tuple(o) for o in g[(g**2).sum(axis=1) <= r * r].tolist()}
    assert len(ball_columns(1)) == 5 and ball_columns(1)[:, 2].tolist().count(1) == 1  # the 6 face neighbours


def test_near_columns_is_a_square_reach_at_any_height():
    keys = pack_keys(np.array([[0, 0, 0], [3, 3, 50], [4, 0, 0], [-3, 2, -9], [10, 10, 0]]))
    np.testing.assert_array_equal(near_columns(keys, np.array([0]), np.arange(5), 3), [1, 1, 0, 1, 0])
    assert not near_columns(keys, np.zeros(0, np.int64), np.arange(5), 3).any()


def test_support_radius_grows_with_range_and_is_zero_near_the_sensor():
    kw = dict(voxel_m=0.1, radius_m=0.1, radius_per_m=0.04, radius_max_m=0.8, near_m=1.0)
    r = support_radius_px(np.array([0.5, 1.0, 2.0, 5.0, 10.0, 15.0, 100.0]), **kw)
    assert r.tolist() == [0, 1, 1, 2, 4, 6, 8]


@pytest.mark.parametrize("dense", [16, 0])  # columns through the dense image / by search
@settings(max_examples=40, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), n=st.integers(1, 60), min_points=st.integers(0, 5))
def test_scan_confirmed_counts_the_ball_exactly(dense, seed, n, min_points):
    rng = np.random.default_rng(seed)
    ijk = np.unique(rng.integers(-6, 7, (n, 3)), axis=0)
    keys = pack_keys(ijk)
    order = np.argsort(keys)
    keys, ijk = keys[order], ijk[order]
    counts = rng.integers(1, 4, len(keys))
    query = np.sort(rng.choice(len(keys), rng.integers(1, len(keys) + 1), replace=False))
    radius = rng.integers(0, 5, len(query))
    expected = _brute_support(keys, counts, query, radius) >= min_points
    old, _support._DENSE = _support._DENSE, dense
    try:
        got = scan_confirmed(keys, counts, query, radius, min_points=min_points)
    finally:
        _support._DENSE = old
    np.testing.assert_array_equal(got, expected)


def _plane_with_outliers(seed=0, n=25):
    """A flat 6 m x 6 m floor and n isolated points 0.3-1.5 m above it, >= 1 m apart."""
    rng = np.random.default_rng(seed)
    floor = surface(0, 6, 0, 6, 0.0)
    cells = rng.choice(36, n, replace=False)
    xy = np.c_[cells // 6, cells % 6] + rng.uniform(0.3, 0.7, (n, 2))
    out = np.c_[xy, rng.uniform(0.3, 1.5, n)]
    return floor, out


@pytest.mark.parametrize("vehicle", ["tall", "rover", "forklift"])
def test_isolated_outliers_above_a_plane_make_no_steps_or_free_heights(vehicle):
    floor, out = _plane_with_outliers()
    origin = np.array([3.0, 3.0, 1.8])
    clean = TraversabilityAnalyser(vehicle)
    clean.update(floor, origin=origin)
    ana = TraversabilityAnalyser(vehicle)
    res = ana.update(np.concatenate([floor, out]), origin=origin)
    c = ana.cloud
    held = c.layer == UNCONFIRMED_LAYER
    out_keys = pack_keys(np.floor(out / 0.1).astype(np.int64))
    np.testing.assert_array_equal(np.sort(_keys(c)[held]), np.sort(out_keys))
    assert res.stats.unconfirmed == len(out) and not c.updated[held].any()
    assert (
        not c.surface[held].any() and np.isnan(c.traversability[held]).all() and np.isnan(c.gap_m[held]).all()
    )
    assert np.all(c.step_m[~held] == 0) and np.isnan(c.gap_m).all()  # no steps, no free heights
    rows = _by_key(c, _keys(clean.cloud))  # everything else exactly as without the outliers
    for name in ANALYSIS:
        np.testing.assert_array_equal(getattr(c, name)[rows], getattr(clean.cloud, name), err_msg=name)
    # without the stage the same points do harm: steps (or, above a low vehicle, free heights)
    off = TraversabilityAnalyser(vehicle, OFF)
    off.update(np.concatenate([floor, out]), origin=origin)
    assert (off.cloud.step_m > 0).sum() > len(out) or np.isfinite(off.cloud.gap_m).sum() > 0


def _rings(ranges, origin, *, steps=1024, arc=(0.0, 1.0)):
    """LiDAR rings on flat ground: circles of the given ranges around ``origin``, ``steps`` per turn."""
    az = np.arange(int(steps * arc[0]), int(steps * arc[1])) * (2 * np.pi / steps)
    return np.concatenate(
        [np.c_[origin[0] + r * np.cos(az), origin[1] + r * np.sin(az), np.zeros(len(az))] for r in ranges]
    )


def test_a_sparse_far_surface_is_not_held_back():
    origin = np.array([0.0, 0.0, 1.0])
    # rings of an Ouster's 1024 azimuth steps 15-25 m out (0.09-0.15 m apart: about one point per
    # voxel) and a wall at 25 m seen with 0.15 m x 0.3 m spacing
    ground = _rings([15.0, 18.5, 22.0, 25.0], origin, arc=(0.0, 0.25))
    yz = np.stack(np.meshgrid(np.arange(0.0, 6.0, 0.15), np.arange(0.05, 2.0, 0.3)), -1).reshape(-1, 2)
    wall = np.c_[np.full(len(yz), 25.03), yz]
    ana = TraversabilityAnalyser("tall")
    res = ana.update(np.concatenate([ground, wall]), origin=origin)
    assert res.stats.unconfirmed == 0 and res.stats.voxels > 1000
    # the radius that grows with range is what keeps them: a fixed one-voxel ball holds most back
    fixed = TraversabilityAnalyser(
        "tall", AnalysisParams(support_radius_per_m=0.0, support_density_max_m=0.0)
    )
    assert (
        fixed.update(np.concatenate([ground, wall]), origin=origin).stats.unconfirmed > 0.5 * res.stats.voxels
    )


def test_a_sparse_airborne_tile_is_assessed_and_its_birds_are_not():
    """An airborne tile (0.9 points per m^2 on gently rolling ground, the sensor 1 km up: every
    range is the same) with returns from birds 3-20 m above it: the ball grows to what the tile's own
    density needs, so the ground is confirmed, while the birds, alone in the air, stay held back."""
    rng = np.random.default_rng(7)
    n = int(0.9 * 60 * 60)
    xy = rng.uniform(0, 60, (n, 2))
    z = 0.4 * np.sin(xy[:, 0] / 9.0) + 0.3 * np.cos(xy[:, 1] / 7.0)
    birds = np.c_[rng.uniform(5, 55, (20, 2)), rng.uniform(3, 20, 20)]
    origin = np.array([30.0, 30.0, 1000.0])
    ana = TraversabilityAnalyser("tall")
    ana.update(np.concatenate([np.c_[xy, z], birds]), origin=origin)
    c = ana.cloud
    held = c.layer == UNCONFIRMED_LAYER
    air = c.xyz[:, 2] > 2.0
    assert held[~air].mean() < 0.05 and held[air].all()
    assert np.mean(np.isfinite(c.traversability[~air])) > 0.8  # the ground gets a T
    # without the density rule the range rule's 0.8 m ball holds the ground back
    fixed = TraversabilityAnalyser("tall", AnalysisParams(support_density_max_m=0.0))
    fixed.update(np.concatenate([np.c_[xy, z], birds]), origin=origin)
    assert np.mean(fixed.cloud.layer[~air] == UNCONFIRMED_LAYER) > 0.5


def test_near_the_sensor_only_a_voxels_own_points_count():
    origin = np.array([0.0, 0.0, 1.0])
    # four lone points 0.1 m apart, 0.6 m from the sensor: none counts for the others ...
    pts = origin + np.array([[0.6, 0.05, 0.05], [0.6, 0.15, 0.05], [0.6, -0.05, 0.05], [0.6, 0.05, 0.15]])
    far = pts + np.array([5.0, 0.0, 0.0])  # ... 5.6 m out (a 2-voxel ball) the 3 others confirm each
    ana = TraversabilityAnalyser("tall")
    assert ana.update(pts, origin=origin).stats.unconfirmed == 4
    assert TraversabilityAnalyser("tall").update(far, origin=origin).stats.unconfirmed == 0
    dense = np.repeat(pts[:1], 4, axis=0)  # four returns in one voxel: confirmed on their own
    assert TraversabilityAnalyser("tall").update(dense, origin=origin).stats.unconfirmed == 0


def _batch(cloud, vehicle):
    """The analysis of the final database's confirmed voxels, in one update, without the stage."""
    keep = cloud.layer != UNCONFIRMED_LAYER
    ana = TraversabilityAnalyser(vehicle, OFF)
    ana.update(cloud.xyz[keep])
    return keep, ana.cloud


def test_confirmation_by_a_later_scan_reanalyses_exactly_what_depends_on_it():
    params = AnalysisParams()
    floor = surface(0, 6, 0, 6, 0.0)
    origin = np.array([3.0, 3.0, 1.8])
    p = np.array([[2.05, 2.05, 0.55]])  # a lone return 0.55 m over the floor
    ana = TraversabilityAnalyser("tall", params)
    first = ana.update(np.concatenate([floor, p]), origin=origin)
    before = ana.cloud
    (row,) = np.flatnonzero(before.layer == UNCONFIRMED_LAYER)
    assert first.stats.unconfirmed == 1 and np.all(
        before.traversability[before.surface] == np.float32(1 - ana.vehicle.ground_factor(-1))
    )
    # the next scan sees four returns beside it (a thin object): they confirm it; they have
    # one neighbour each (it) and stay held back themselves
    beside = p + np.array([[0.1, 0, 0], [-0.1, 0, 0], [0, 0.1, 0], [0, -0.1, 0]])
    res = ana.update(np.concatenate([floor, p, beside]), origin=origin)
    after = ana.cloud
    np.testing.assert_array_equal(res.confirmed, [row])
    assert res.stats.confirmed == 1 and res.stats.unconfirmed == 4 and res.stats.new == 4
    assert row in res.analysed and after.surface[row] and after.layer[row] == 1
    # it now hangs 0.55 m over the floor in the tall vehicle's way: its column stands on a 0.55 m step
    # (the step's upper side); the floor beside it stays free ground
    lethal = res.analysed[after.traversability[res.analysed] == 0.0]
    assert len(lethal) >= 2 and after.step_m[lethal].min() > 0.5
    col = np.all(np.floor(after.xyz[:, :2] / 0.1) == np.floor(p[0, :2] / 0.1), axis=1)
    assert np.all(after.traversability[col & after.surface] == 0.0)
    # exactly what depends on it was analysed: within the dependency reach, nothing else changed
    reach = (params.edge_reach_px + 2 * params.slope_radius_px + 2) * params.voxel_m
    assert np.abs(after.xyz[res.analysed, :2] - p[0, :2]).max() <= reach
    untouched = np.setdiff1d(np.arange(len(before)), res.analysed)
    for name in ANALYSIS:
        np.testing.assert_array_equal(getattr(after, name)[untouched], getattr(before, name)[untouched])
    changed = np.zeros(len(before), bool)
    for name in ("traversability", "step_m", "slope_deg"):
        a, b = getattr(after, name)[: len(before)], getattr(before, name)
        changed |= (a != b) & ~(np.isnan(a) & np.isnan(b))
    assert changed[res.analysed].sum() >= 1  # the step in its column
    # and the incremental result is the batch analysis of the final database
    keep, batch = _batch(after, "tall")
    rows = _by_key(batch, _keys(after)[keep])
    for name in ANALYSIS:
        np.testing.assert_allclose(
            getattr(after, name)[keep], getattr(batch, name)[rows], atol=1e-5, equal_nan=True
        )
    # the same scan again analyses nothing and confirms nothing
    again = ana.update(np.concatenate([floor, p, beside]), origin=origin)
    assert again.stats.analysed == 0 and len(again.confirmed) == 0 and again.stats.unconfirmed == 4


def test_more_returns_in_the_voxel_confirm_it_too():
    floor = surface(0, 4, 0, 4, 0.0)
    origin = np.array([2.0, 2.0, 1.8])
    p = np.array([[1.05, 1.05, 0.55]])
    ana = TraversabilityAnalyser("tall")
    ana.update(np.concatenate([floor, p]), origin=origin)
    res = ana.update(np.concatenate([floor, np.repeat(p, 4, axis=0)]), origin=origin)  # 3 more points
    assert res.stats.confirmed == 1 and res.stats.unconfirmed == 0


@settings(max_examples=10, deadline=None)
@given(st.integers(0, 2**31 - 1), st.integers(1, 20))
def test_held_back_points_never_change_the_analysis_of_the_others(seed, n):
    rng = np.random.default_rng(seed)
    amp, freq = rng.uniform(0, 0.3), rng.uniform(0.5, 2.0)
    floor = surface(0, 6, 0, 6, lambda x, y: amp * np.sin(freq * x) * np.cos(y))
    cells = rng.choice(36, n, replace=False)
    xy = np.c_[cells // 6, cells % 6] + rng.uniform(0.3, 0.7, (n, 2))
    out = np.c_[xy, amp + rng.uniform(0.3, 2.5, n)]  # isolated: >= 0.6 m apart, above the floor
    origin = np.array([3.0, 3.0, 3.0]) + rng.uniform(-1, 1, 3)  # > support_near_m above the floor
    clean = TraversabilityAnalyser("tractor")
    clean.update(floor, origin=origin)
    ana = TraversabilityAnalyser("tractor")
    ana.update(np.concatenate([floor, out]), origin=origin)
    c = ana.cloud
    assert np.count_nonzero(c.layer == UNCONFIRMED_LAYER) == len(np.unique(np.floor(out / 0.1), axis=0))
    rows = _by_key(c, _keys(clean.cloud))
    for name in ANALYSIS:
        np.testing.assert_array_equal(getattr(c, name)[rows], getattr(clean.cloud, name), err_msg=name)


def test_stage_off_confirms_everything():
    floor, out = _plane_with_outliers()
    ana = TraversabilityAnalyser("tall", OFF)
    res = ana.update(np.concatenate([floor, out]))
    assert res.stats.unconfirmed == 0 and not (ana.cloud.layer == UNCONFIRMED_LAYER).any()
    assert res.stats.timings_ms["support"] >= 0


@pytest.mark.parametrize(
    "origin, match",
    [(np.zeros(2), r"\(3,\)"), (np.zeros((1, 3)), r"\(3,\)"), (np.array([0.0, np.nan, 0.0]), "finite"),
     (np.array(["a", "b", "c"]), r"\(3,\)")],
)  # fmt: skip
def test_bad_origin_is_an_input_error(origin, match):
    with pytest.raises(InputError, match=match):
        TraversabilityAnalyser("tall").update(surface(0, 1, 0, 1, 0.0), origin=origin)
