"""Slope and roughness by PCA from summed voxel moments: exactness, planes, lines and poles."""

from __future__ import annotations

import numpy as np
import pytest
from analysis_synth import column_mask, surface
from hypothesis import given, settings
from hypothesis import strategies as st

from perception import AnalysisParams, TraversabilityAnalyser
from perception._fusion import unpack_keys, voxelise
from perception._slope import (
    PlaneTest,
    adaptive_pca,
    adaptive_pca_from,
    disc_offsets,
    level_reach_px,
    local_pca,
)


def test_disc_offsets():
    assert len(disc_offsets(2.0)) == 13 and len(disc_offsets(2.5)) == 21 and len(disc_offsets(3.0)) == 29
    assert {tuple(o) for o in disc_offsets(1.0)} == {(0, 0), (1, 0), (-1, 0), (0, 1), (0, -1)}


def _brute_force(xyz, ijk, q, radius, kz):
    """Covariance-based slope and roughness of query ``q`` over the same discrete cylinder."""
    d = ijk[:, :2] - ijk[q, :2]
    inside = (d[:, 0] ** 2 + d[:, 1] ** 2 <= radius**2 + 1e-9) & (np.abs(ijk[:, 2] - ijk[q, 2]) <= kz)
    pts = xyz[inside]
    w, v = np.linalg.eigh(np.cov(pts.T, bias=True))
    return len(pts), np.degrees(np.arccos(abs(v[2, 0]))), np.sqrt(max(w[0], 0.0)), w


@settings(max_examples=20, deadline=None)
@given(st.integers(0, 2**31 - 1), st.sampled_from([1.5, 2.0, 2.5, 3.0]))
def test_summed_moments_equal_brute_force_pca(seed, radius):
    rng = np.random.default_rng(seed)
    n = 400
    xy = rng.uniform(0, 1.5, (n, 2))
    z = 0.3 * xy[:, 0] + 0.1 * np.sin(5 * xy[:, 1]) + rng.normal(0, 0.02, n)
    extra = rng.uniform([0, 0, -0.3], [1.5, 1.5, 1.0], (60, 3))  # clutter at other heights
    vox = voxelise(np.concatenate([np.c_[xy, z], extra]), 0.1)
    i, j, k = unpack_keys(vox.keys)
    ijk = np.stack([i, j, k], 1)
    pad = 4
    shape = (i.max() - i.min() + 1 + 2 * pad, j.max() - j.min() + 1 + 2 * pad)
    pix = (i - i.min() + pad) * shape[1] + (j - j.min() + pad)
    offs = disc_offsets(radius)
    kz = int(np.floor(radius))
    res = local_pca(
        pix,
        k,
        vox.means,
        pix,
        k,
        n_pix=shape[0] * shape[1],
        offsets=offs[:, 0] * shape[1] + offs[:, 1],
        kz=kz,
        plane=PlaneTest(min_neighbours=3, min_spread_m=0.0),
    )
    for q in rng.choice(len(pix), 15, replace=False):
        n_q, slope, rough, w = _brute_force(vox.means, ijk, q, radius, kz)
        assert res.count[q] == n_q
        if n_q >= 3 and w[1] > 1e-6 and w[1] - w[0] > 1e-6:  # a well-defined normal
            assert res.slope_deg[q] == pytest.approx(slope, abs=0.05)
            assert res.roughness[q] == pytest.approx(rough, abs=1e-4)


@pytest.mark.parametrize("deg", [10.0, 25.0])
def test_tilted_plane_slope_within_one_degree(deg):
    rng = np.random.default_rng(1)
    t = np.tan(np.radians(deg))
    pts = surface(0, 4, 0, 4, lambda x, y: t * (0.8 * x + 0.6 * y))
    pts[:, 2] += rng.normal(0, 0.005, len(pts))
    ana = TraversabilityAnalyser("tall")
    ana.update(pts)
    c = ana.cloud
    inner = column_mask(c, 0.5, 3.5, 0.5, 3.5) & c.surface
    assert np.all(np.abs(c.slope_deg[inner] - deg) < 1.0)
    v = ana.vehicle
    expected = (1 - v.ground_factor(-1)) * (1 - v.w_theta * deg / v.theta_max_deg)  # unlabelled ground
    flat = inner & (c.step_m == 0)
    assert flat.sum() > 0.95 * inner.sum()
    np.testing.assert_allclose(c.traversability[flat], expected, atol=v.w_theta / v.theta_max_deg)
    assert np.all(c.roughness[inner] < 0.02)


def test_roughness_is_the_rms_distance_to_the_plane():
    rng = np.random.default_rng(2)
    pts = surface(0, 4, 0, 4, 0.0, spacing=0.1)  # one sample per voxel, at its centre
    pts[:, 2] = rng.choice([-0.02, 0.02], len(pts)) + 0.05
    # (a single return per voxel near the default origin: the robustness stage would hold it back)
    ana = TraversabilityAnalyser("tall", AnalysisParams(slope_radius_m=0.3, support_min_points=0))
    ana.update(pts)
    c = ana.cloud
    inner = column_mask(c, 0.5, 3.5, 0.5, 3.5)
    assert np.median(c.roughness[inner]) == pytest.approx(0.02, abs=0.003)
    assert np.all(c.slope_deg[inner] < 10)


def test_a_single_ring_has_no_slope_and_a_pole_is_a_step():
    ring = np.c_[np.linspace(0, 3, 300), np.full(300, 1.05), np.zeros(300)]  # one LiDAR line on flat ground
    ana = TraversabilityAnalyser("tall")
    ana.update(ring)
    c = ana.cloud
    assert np.all(np.isnan(c.slope_deg)) and np.all(np.isnan(c.traversability))
    pole = np.c_[np.full(200, 1.05), np.full(200, 1.05), np.linspace(0, 1.0, 200)]
    ana = TraversabilityAnalyser("tall")
    ana.update(np.concatenate([pole, surface(0, 2, 0, 2, 0.0)]))
    c = ana.cloud
    # the pole's column is a 1 m step on the support: lethal, its slope not evaluated (the paper)
    in_pole = column_mask(c, 1.0, 1.1, 1.0, 1.1) & c.surface
    assert in_pole.sum() >= 10
    np.testing.assert_allclose(c.step_m[in_pole], 1.0, atol=0.06)
    assert np.all(c.traversability[in_pole] == 0.0) and np.all(np.isnan(c.slope_deg[in_pole]))
    # the ground round it is not the pole: flat and free
    around = column_mask(c, 0.8, 1.3, 0.8, 1.3) & ~column_mask(c, 1.0, 1.1, 1.0, 1.1)
    flat = np.float32(1 - ana.vehicle.ground_factor(-1))  # unlabelled flat ground
    assert np.all(c.step_m[around] == 0.0) and np.all(c.traversability[around] == flat)


def test_too_few_neighbours_give_nan():
    pts = np.array([[0.05, 0.05, 0.0], [0.15, 0.05, 0.0], [0.05, 0.15, 0.01]])
    ana = TraversabilityAnalyser("tall")
    ana.update(pts)
    assert np.all(np.isnan(ana.cloud.slope_deg)) and np.all(np.isnan(ana.cloud.roughness))


def _rings(deg=0.0, gap=0.4, n=3):
    """``n`` LiDAR-like lines along y on a plane tilted ``deg`` along x, ``gap`` m apart (dense along y)."""
    t = np.tan(np.radians(deg))
    y = np.arange(0.0125, 4, 0.025)
    lines = [
        np.c_[np.full(len(y), 1.0 + k * gap + 0.013), y, np.full(len(y), t * (1.0 + k * gap + 0.013))]
        for k in range(n)
    ]
    return np.concatenate(lines)


@pytest.mark.parametrize("deg", [0.0, 10.0])
def test_rings_too_far_apart_for_one_disc_get_their_plane_from_the_grown_disc(deg):
    pts = _rings(deg)
    grown = TraversabilityAnalyser("rover")  # 0.25 m, then 1 m
    grown.update(pts)
    c = grown.cloud
    inner = column_mask(c, 0.0, 5.0, 1.0, 3.0)
    assert inner.sum() == 60  # 3 rings x 20 columns
    np.testing.assert_allclose(c.slope_deg[inner], deg, atol=1.0)
    assert np.all(c.traversability[inner] > 0)
    single = TraversabilityAnalyser("rover", AnalysisParams(slope_radius_growth=1.0, slope_radius_far_m=0.0))
    single.update(pts)  # each 0.25 m disc holds one ring: a line, no plane
    assert np.all(np.isnan(single.cloud.slope_deg[inner])) and np.all(
        np.isnan(single.cloud.traversability[inner])
    )


def test_a_ring_with_a_few_points_above_it_is_no_plane_and_grows():
    rng = np.random.default_rng(3)
    pts = _rings(0.0)
    grass = pts[rng.choice(len(pts), 60, replace=False)]  # short tufts beside the rings, 4-8 cm (< h_max)
    grass += np.c_[
        rng.uniform(-0.15, 0.15, len(grass)), np.zeros(len(grass)), rng.uniform(0.04, 0.08, len(grass))
    ]
    one = AnalysisParams(slope_radius_growth=1.0, slope_radius_far_m=0.0, support_min_points=0)
    ana = TraversabilityAnalyser("rover", one)
    ana.update(np.concatenate([pts, grass]))
    base = ana.cloud.slope_deg
    ana = TraversabilityAnalyser("rover", AnalysisParams(support_min_points=0))
    ana.update(np.concatenate([pts, grass]))
    c = ana.cloud
    ground = column_mask(c, 0.0, 5.0, 1.0, 3.0) & (c.xyz[:, 2] < 0.05)
    # one disc: a ring plus tufts is a tilted or thick "plane" (no slope, or a wrong one); grown: flat
    assert np.mean(np.isnan(base[ground]) | (base[ground] > 5)) > 0.5
    assert np.nanmedian(c.slope_deg[ground]) < 3 and np.mean(c.traversability[ground] > 0) > 0.85


def test_a_heap_of_clutter_is_ringed_by_lethal_steps():
    rng = np.random.default_rng(4)
    floor = surface(0, 3, 0, 3, 0.0)
    heap = rng.uniform([1.0, 1.0, 0.0], [2.0, 2.0, 0.6], (6000, 3))  # a brush heap, 0.6 m high
    ana = TraversabilityAnalyser("rover")  # h_max 0.12 m; no sensor origin: no ray shows it permeable
    ana.update(np.concatenate([floor, heap]))
    c = ana.cloud
    # its outer columns stand on a 0.6 m step: lethal (its top is a plateau, as a box's would be)
    rim = column_mask(c, 0.95, 2.05, 0.95, 2.05) & ~column_mask(c, 1.1, 1.9, 1.1, 1.9) & c.surface
    rim &= c.xyz[:, 2] > 0.3
    assert rim.sum() > 50 and np.mean(c.traversability[rim] == 0) > 0.9
    far = column_mask(c, 0.3, 0.7, 0.3, 2.7)
    assert np.all(c.traversability[far] == np.float32(1 - ana.vehicle.ground_factor(-1)))


def test_adaptive_pca_first_disc_is_local_pca_and_grow_is_respected():
    pts = _rings(5.0)
    vox = voxelise(pts, 0.1)
    i, j, k = unpack_keys(vox.keys)
    order = np.lexsort((k, j, i))
    i, j, k, xyz = i[order], j[order], k[order], vox.means[order]
    ij = np.stack([i, j], 1)
    kw = {
        "kz": 2,
        "plane": PlaneTest(min_neighbours=5, min_spread_m=0.03, max_plane_ratio=0.1, min_plane_aspect=0.1),
    }
    one = adaptive_pca(ij, k, xyz, ij, k, radii_px=(2.5,), **kw)
    pad = 4
    width = j.max() - j.min() + 1 + 2 * pad
    pix = (i - i.min() + pad) * width + (j - j.min() + pad)
    d = disc_offsets(2.5)
    ref = local_pca(
        pix,
        k,
        xyz,
        pix,
        k,
        n_pix=int(pix.max() + pad * width + pad + 1),
        offsets=d[:, 0] * width + d[:, 1],
        **kw,
    )
    np.testing.assert_array_equal(one.slope_deg, ref.slope_deg)
    np.testing.assert_array_equal(one.level, ref.level)
    assert np.all(one.level == -1)  # one ring per disc
    grown = adaptive_pca(ij, k, xyz, ij, k, radii_px=(2.5, 10.0), **kw)
    assert np.all(grown.level == 1) and np.allclose(grown.slope_deg, 5.0, atol=1.0)
    held = adaptive_pca(ij, k, xyz, ij, k, radii_px=(2.5, 10.0), grow=np.arange(len(k)) % 2 == 0, **kw)
    assert np.all(held.level[1::2] == -1) and np.all(held.level[::2] == 1)
    with pytest.raises(ValueError, match="increasing"):
        adaptive_pca(ij, k, xyz, ij, k, radii_px=(5.0, 2.5), **kw)


def test_level_reach_covers_every_column_a_disc_reads():
    """A grown disc of radius r sums whole blocks of f columns: the farthest column it reads lies
    floor(r / f) * f + f - 1 columns from the query, along either axis."""
    radii = (2.5, 10.0, 20.0)
    reach = level_reach_px(radii)
    assert reach == (2, 11, 23) == AnalysisParams().slope_level_reach_px
    for lv, r in enumerate(radii):
        f = 1 if lv == 0 else round(r / radii[0])
        far = 0
        for q in range(f):  # every query position within its block
            blocks = disc_offsets(r / f)[:, 0]
            cols = (q // f + blocks)[:, None] * f + np.arange(f)[None, :]
            far = max(far, int(np.abs(cols - q).max()))
        assert far == reach[lv]


def test_candidates_asked_per_disc_give_the_result_of_all_candidates():
    """adaptive_pca_from asks each disc only for the candidates within its reach of the queries still
    undecided; with a source that gives just those, the result is adaptive_pca's over all of them
    (the moments' rounding aside), though the far candidates (another patch, trees) are never read."""
    near = _rings(5.0)  # sparse rings: the grown discs decide them
    rng = np.random.default_rng(3)
    far = np.c_[rng.uniform(8, 12, (3000, 2)), rng.uniform(0, 3, 3000)]  # a wood 4 m beyond
    vox = voxelise(np.concatenate([near, far]), 0.1)
    i, j, k = unpack_keys(vox.keys)
    order = np.lexsort((k, j, i))
    i, j, k, xyz = i[order], j[order], k[order], vox.means[order]
    ij = np.stack([i, j], 1)
    q = np.flatnonzero(xyz[:, 0] < 3)  # the queries: the rings
    kw = {
        "kz": 2,
        "plane": PlaneTest(min_neighbours=5, min_spread_m=0.03, max_plane_ratio=0.1, min_plane_aspect=0.1),
    }
    radii = (2.5, 10.0, 20.0)
    every = adaptive_pca(ij, k, xyz, ij[q], k[q], radii_px=radii, **kw)
    asked = []

    def source(todo, reach_px):
        d = np.abs(ij[:, None, :] - ij[q[todo]][None, :, :]).max(axis=2).min(axis=1)
        sel = d <= reach_px
        asked.append((len(todo), reach_px, int(sel.sum())))
        return ij[sel], k[sel], xyz[sel]

    some = adaptive_pca_from(source, ij[q], k[q], radii_px=radii, **kw)
    np.testing.assert_array_equal(some.level, every.level)
    np.testing.assert_array_equal(some.count, every.count)
    np.testing.assert_allclose(some.slope_deg, every.slope_deg, atol=1e-4, equal_nan=True)
    np.testing.assert_allclose(some.roughness, every.roughness, atol=1e-6, equal_nan=True)
    assert np.all(every.level >= 1)  # the grown discs were asked for, each with its reach
    assert [a[1] for a in asked] == [2, 11]
    assert asked[0][0] == len(q) and all(a[2] < len(k) for a in asked)


def test_a_new_lowest_voxel_gives_the_same_result_as_one_analysis():
    # rings 0.4 m apart; one column gets ground seen 0.5 m below its ring voxel later: the update must
    # give what one analysis of all the points gives
    pts = _rings(0.0) + np.array([0.0, 0.0, 0.5])
    below = np.array([[1.413, 2.05, 0.0], [1.41, 2.06, 0.0], [1.42, 2.04, 0.01]])
    ana = TraversabilityAnalyser("rover", AnalysisParams(support_min_points=0))
    ana.update(pts)
    ana.update(np.concatenate([pts, below]))
    batch = TraversabilityAnalyser("rover", AnalysisParams(support_min_points=0))
    batch.update(np.concatenate([pts, below]))
    a, b = ana.cloud, batch.cloud
    ia, ib = np.lexsort(a.xyz.T), np.lexsort(b.xyz.T)  # rows in another order: new ones are appended
    np.testing.assert_array_equal(a.xyz[ia], b.xyz[ib])
    np.testing.assert_allclose(a.slope_deg[ia], b.slope_deg[ib], atol=1e-4, equal_nan=True)
    column = column_mask(a, 1.4, 1.5, 2.0, 2.1) & (a.xyz[:, 2] > 0.4)
    assert column.sum() == 1
