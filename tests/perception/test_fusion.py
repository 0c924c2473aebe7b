"""Voxelisation, the four fusion cases and the Point-Update-State rule of the analyser."""

from __future__ import annotations

import numpy as np
import pytest
from analysis_synth import box, ground_without, surface
from hypothesis import given, settings
from hypothesis import strategies as st

from perception import FIELDS, AnalysisParams, InputError, TraversabilityAnalyser
from perception._fusion import column_keys, fuse, pack_keys, unpack_keys, voxelise
from perception._store import VoxelStore

ANALYSIS_FIELDS = [f for f in FIELDS if f not in ("updated", "last_seen")]


def test_grid_is_world_aligned_and_means_are_exact():
    pts = np.array([[0.01, 0.02, 0.03], [0.09, 0.08, 0.07], [0.11, 0.0, 0.0], [-0.01, 0.0, 0.0]])
    vox = voxelise(pts, 0.1)
    i, j, k = unpack_keys(vox.keys)
    assert sorted(zip(i.tolist(), j.tolist(), k.tolist(), strict=True)) == [(-1, 0, 0), (0, 0, 0), (1, 0, 0)]
    row = np.flatnonzero((i == 0) & (j == 0))[0]
    np.testing.assert_allclose(vox.means[row], [0.05, 0.05, 0.05])
    assert vox.counts[row] == 2
    np.testing.assert_array_equal(vox.keys[vox.inverse], pack_keys(np.floor(pts / 0.1).astype(np.int64)))
    # the grid does not move with the cloud's minimum (open3d's legacy voxel_down_sample would)
    shifted = voxelise(pts[:3], 0.1)
    assert set(shifted.keys) <= set(vox.keys)


@given(st.lists(st.tuples(*[st.integers(-(2**20), 2**20 - 1)] * 3), min_size=1, max_size=50))
def test_keys_round_trip_and_sort_by_column_then_height(ijk):
    ijk = np.array(ijk, dtype=np.int64)
    keys = pack_keys(ijk)
    np.testing.assert_array_equal(np.stack(unpack_keys(keys), 1), ijk)
    order = np.argsort(keys, kind="stable")
    np.testing.assert_array_equal(ijk[order], ijk[np.lexsort((ijk[:, 2], ijk[:, 1], ijk[:, 0]))])
    assert np.all(column_keys(keys) == column_keys(pack_keys(ijk * [1, 1, 0])))


def test_points_beyond_the_grid_are_an_input_error():
    with pytest.raises(InputError, match="beyond the voxel grid"):
        voxelise(np.array([[2e5, 0.0, 0.0]]), 0.1)


def test_the_four_fusion_cases():
    store = VoxelStore(capacity=2)
    first = voxelise(np.array([[0.05, 0.05, 0.05], [0.35, 0.05, 0.05], [0.65, 0.05, 0.05]]), 0.1)
    fu = fuse(store, first, 0.03)
    assert len(fu.new) == 3 and fu.old == 0 and len(store.keys[: store.n]) == 3
    # voxel a: same (moved 0.01), voxel b: changed (moved 0.04), voxel c: old, voxel d: new
    second = voxelise(np.array([[0.06, 0.05, 0.05], [0.35, 0.09, 0.05], [0.95, 0.05, 0.05]]), 0.1)
    fu2 = fuse(store, second, 0.03)
    assert fu2.old == 1 and len(fu2.same) == 1 and len(fu2.changed) == 1 and len(fu2.new) == 1
    np.testing.assert_allclose(store.xyz[fu2.same[0]], [0.05, 0.05, 0.05])  # stored point kept
    np.testing.assert_allclose(store.xyz[fu2.changed[0]], [0.35, 0.09, 0.05])  # replaced
    assert fu2.new[0] == 3  # appended: indices are stable
    np.testing.assert_array_equal(store.lookup(store.keys[:4]), np.arange(4))


def _scene_with_box(x0, y0):
    holes = [(x0, x0 + 0.5, y0, y0 + 0.5)]
    return np.concatenate([ground_without(0, 6, 0, 6, holes), box(x0, x0 + 0.5, y0, y0 + 0.5, 0.0, 0.5)])


def test_same_scan_twice_analyses_nothing_and_changes_no_value():
    pts = _scene_with_box(2.0, 2.0)
    ana = TraversabilityAnalyser("tall")
    first = ana.update(pts)
    before = ana.cloud
    assert first.stats.new == len(ana) == first.stats.analysed
    second = ana.update(pts)
    after = ana.cloud
    s = second.stats
    assert (s.new, s.changed, s.analysed, s.same, s.old) == (0, 0, 0, len(ana), 0)
    assert len(second.analysed) == 0 and not after.updated.any() and second.bbox_xy_m is None
    for name in ANALYSIS_FIELDS:
        np.testing.assert_array_equal(getattr(after, name), getattr(before, name), err_msg=name)
    assert np.all(after.last_seen == 1) and np.all(before.last_seen == 0)


def test_moving_one_box_reanalyses_only_voxels_near_it():
    params = AnalysisParams()
    ana = TraversabilityAnalyser("tall", params)
    ana.update(_scene_with_box(1.0, 1.0))
    before = ana.cloud
    res = ana.update(_scene_with_box(1.0, 3.5))  # the box moved 2.5 m along y
    after = ana.cloud
    assert 0 < res.stats.analysed < 0.3 * len(ana)
    np.testing.assert_array_equal(np.flatnonzero(after.updated), res.analysed)
    # every analysed point lies within the dependency reach of a new or changed voxel
    sources = np.concatenate([res.new, res.changed])
    reach = params.zone_px * params.voxel_m
    src_xy = after.xyz[sources, :2]
    d = np.abs(after.xyz[res.analysed, None, :2] - src_xy[None]).max(axis=2).min(axis=1)
    assert d.max() <= reach
    # everything else kept its values, and indices are stable
    n0 = len(before)
    untouched = np.setdiff1d(np.arange(n0), res.analysed)
    for name in ANALYSIS_FIELDS:
        np.testing.assert_array_equal(getattr(after, name)[untouched], getattr(before, name)[untouched])
    np.testing.assert_array_equal(after.xyz[:n0][~np.isin(np.arange(n0), res.changed)],
                                  before.xyz[~np.isin(np.arange(n0), res.changed)])  # fmt: skip
    # the new box stands at y = 3.5: lethal edges around it; far ground untouched and free
    far = np.hypot(after.xyz[:, 0] - 5.0, after.xyz[:, 1] - 5.0) < 0.5
    flat = np.float32(1 - ana.vehicle.ground_factor(-1))  # unlabelled flat ground
    assert np.all(after.traversability[far] == flat) and not after.updated[far].any()


def test_empty_scan_is_a_no_op_and_bad_rows_are_dropped_and_counted():
    ana = TraversabilityAnalyser("rover")
    res = ana.update(np.zeros((0, 3)))
    assert res.stats.points_in == 0 and res.stats.voxels == 0 and len(ana) == 0
    pts = surface(0, 1, 0, 1, 0.0)
    bad = np.array([[np.nan, 0, 0], [0, np.inf, 0], [0, 0, -np.inf]])
    res = ana.update(np.concatenate([pts, bad]))
    assert res.stats.points_in == len(pts) + 3 and res.stats.points_dropped == 3
    assert res.stats.scan_index == 1 and len(ana) == 100
    before = ana.cloud
    res = ana.update(np.full((5, 3), np.nan))
    assert res.stats.points_dropped == 5 and res.stats.analysed == 0 and len(ana) == 100
    for name in ANALYSIS_FIELDS:
        np.testing.assert_array_equal(getattr(ana.cloud, name), getattr(before, name))
    assert not ana.cloud.updated.any()


@settings(max_examples=15, deadline=None)
@given(st.integers(0, 2**31 - 1))
def test_repeating_any_scan_changes_nothing(seed):
    rng = np.random.default_rng(seed)
    pts = np.concatenate([surface(0, 2, 0, 2, lambda x, y: 0.1 * np.sin(3 * x) * y),
                          rng.uniform([0, 0, 0], [2, 2, 1.5], (300, 3))])  # fmt: skip
    ana = TraversabilityAnalyser("tractor")
    ana.update(pts)
    before = ana.cloud
    assert ana.update(pts[rng.permutation(len(pts))]).stats.analysed == 0
    for name in ANALYSIS_FIELDS:
        np.testing.assert_array_equal(getattr(ana.cloud, name), getattr(before, name))


def _keyed(cloud):
    """The cloud's rows in voxel-key order (rows of two databases line up by voxel)."""
    return np.argsort(pack_keys(np.floor(cloud.xyz / 0.1).astype(np.int64)))


@settings(max_examples=8, deadline=None)
@given(
    st.lists(
        st.tuples(st.floats(0.3, 4.5), st.floats(0.3, 4.5), st.floats(0.1, 0.6)), min_size=2, max_size=4
    ),
    st.booleans(),
    st.integers(0, 2**31 - 1),
)
def test_incremental_updates_equal_one_analysis_of_the_final_database(boxes, stage, seed):
    """The PUS rule is complete: re-analysing only what changed gives what analysing it all gives.

    With the robustness stage on, every scan also carries lone returns in the air (held back, some
    of them later confirmed by a neighbour from another scan): the confirmed voxels of the final
    database, analysed at once without the stage, give the same values, and the held-back ones
    carry none.
    """
    rng = np.random.default_rng(seed)
    # without ray evidence (its transparent and cleared voxels depend on every scan's rays, not on
    # the final database alone: test_incremental_updates_equal_a_full_reanalysis_with_their_evidence)
    ana = TraversabilityAnalyser(
        "tall", AnalysisParams(support_min_points=3 if stage else 0, ray_reach_m=0.0)
    )
    around = np.array([[0, 0, 0], [0.1, 0, 0], [-0.1, 0, 0], [0, 0.1, 0], [0, -0.1, 0]])
    lone = np.zeros((0, 3))
    for k, (x0, y0, h) in enumerate(boxes):
        # off the voxel boundaries: a mean of points on a boundary may round into the next voxel
        x0, y0, h = x0 + 0.00123, y0 + 0.00123, h + 0.00123
        ground = ground_without(0, 6 + k, 0, 6, [(x0, x0 + 0.5, y0, y0 + 0.5)])
        ground[:, 2] += 0.05 * np.sin(ground[:, 0])
        scan = [ground, box(x0, x0 + 0.5, y0, y0 + 0.5, 0.0, h)]
        if stage:  # lone returns; one of the previous scan's seen again with four beside it
            again = (lone[:1] + around) if len(lone) else lone
            lone = np.floor(rng.uniform([0, 0, 3], [60, 60, 12], (12, 3))) * 0.1 + 0.05
            scan += [lone, again]
        ana.update(np.concatenate(scan), origin=np.array([3.0, 3.0, 4.0]))
    inc = ana.cloud
    keep = inc.layer != 0
    assert stage or keep.all()
    held = ~keep
    assert not inc.surface[held].any() and np.isnan(inc.traversability[held]).all()
    batch_ana = TraversabilityAnalyser("tall", AnalysisParams(support_min_points=0))
    batch_ana.update(inc.xyz[keep])  # one point per voxel: exactly the database's confirmed points
    batch = batch_ana.cloud
    a, b = _keyed(inc)[keep[_keyed(inc)]], _keyed(batch)
    np.testing.assert_array_equal(inc.xyz[a], batch.xyz[b])
    for name in ANALYSIS_FIELDS:
        x, y = getattr(inc, name)[a], getattr(batch, name)[b]
        if x.dtype.kind == "f":  # equal up to float rounding (other windows, other reference points)
            np.testing.assert_allclose(x, y, atol=1e-5, equal_nan=True, err_msg=name)
        else:
            np.testing.assert_array_equal(x, y, err_msg=name)


def test_a_slope_redone_far_from_a_change_keeps_the_coarse_step():
    """A regression hypothesis found: a lone return at the database's edge, (-0.05, 4.05, 1.15), has
    no plane, and the coarse step rule gives it step 0.33 and T 0. The third scan changes columns 1.5 m
    away: within the reach of the wider slope discs (the slope there is redone) but beyond the
    coarse rule's square. The update wrote the redone row's step without the coarse rule (step 0,
    T NaN); the coarse rule now decides on every row whose slope is redone."""
    test_incremental_updates_equal_one_analysis_of_the_final_database.hypothesis.inner_test(
        boxes=[(1.0, 1.0, 0.5), (1.0, 1.0, 0.5), (1.0, 2.0, 0.5)], stage=True, seed=432469403
    )


@settings(max_examples=12, deadline=None)
@given(
    st.lists(
        st.tuples(st.floats(0.3, 4.5), st.floats(0.3, 4.5), st.floats(0.1, 0.6)), min_size=2, max_size=4
    ),
    st.integers(0, 2**31 - 1),
)
def test_incremental_updates_equal_a_full_reanalysis_with_their_evidence(boxes, seed):
    """The zone of an update is wide enough: with the ray evidence, the footprint fill and grass
    that some scans label, re-analysing the whole final database (with the evidence the scans left)
    gives what the updates gave, value for value."""
    from perception._region import analyse_region

    rng = np.random.default_rng(seed)
    ana = TraversabilityAnalyser("rover")
    for k, (x0, y0, h) in enumerate(boxes):
        x0, y0, h = x0 + 0.00123, y0 + 0.00123, h + 0.00123
        ground = ground_without(0, 6 + k, 0, 6, [(x0, x0 + 0.5, y0, y0 + 0.5)])
        ground[:, 2] += 0.05 * np.sin(ground[:, 0])
        tufts = rng.uniform([0, 0, 0.05], [6, 6, 0.3], (300, 3))  # grass, some of it seen through
        pts = np.concatenate([ground, box(x0, x0 + 0.5, y0, y0 + 0.5, 0.0, h), tufts])
        ids = np.where(np.arange(len(pts)) >= len(pts) - len(tufts), 3, -1)  # the tufts are grass
        base = np.eye(4)
        base[:3, 3] = [3.0 + 0.3 * k, 3.0, 0.0]
        ana.update(pts, class_ids=ids, origin=np.array([3.0 + 0.3 * k, 3.0, 0.6]), base_pose=base)
    inc = ana.cloud
    s = ana._store
    rows = np.flatnonzero(s.confirmed[: s.n] & ~s.cleared[: s.n])
    analyse_region(s, rows, ana.vehicle, ana.params, ana._g_table)
    full = ana.cloud
    for name in ANALYSIS_FIELDS:
        x, y = getattr(inc, name), getattr(full, name)
        if x.dtype.kind == "f":
            np.testing.assert_allclose(x, y, atol=1e-5, equal_nan=True, err_msg=name)
        else:
            np.testing.assert_array_equal(x, y, err_msg=name)


def test_pixel_rows_give_each_pixels_lowest_and_highest_masked_row():
    """Rows in key order (bottom-up within a pixel): per pixel the first and the last masked row's
    value, NaN where a pixel has none, also when no row is masked at all."""
    from perception._region import _PixelRows

    rows = np.array([10, 11, 12, 13, 14, 15])
    pix = np.array([0, 0, 0, 2, 2, 3])
    values = np.array([1.0, 2.0, 3.0, 4.0, 5.0, 6.0])
    field = np.arange(20.0) * 10  # a store field, by database row
    at = _PixelRows(rows, pix, np.array([True, False, True, False, True, False]), 4)
    np.testing.assert_array_equal(at.lowest(values), [1.0, np.nan, 5.0, np.nan])
    np.testing.assert_array_equal(at.highest(values), [3.0, np.nan, 5.0, np.nan])
    np.testing.assert_array_equal(at.highest_of(field), [120.0, np.nan, 140.0, np.nan])
    none = _PixelRows(rows, pix, np.zeros(6, dtype=bool), 4)
    assert np.isnan(none.highest(values)).all() and np.isnan(none.lowest(values)).all()
    assert np.isnan(none.highest_of(field)).all()
