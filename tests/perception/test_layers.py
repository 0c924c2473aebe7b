"""Layer recognition (Eq. 1), the surface flag and the free height, per column and on whole scenes."""

from __future__ import annotations

import numpy as np
from analysis_synth import column_mask, forklift, surface
from scipy import ndimage

from perception import TraversabilityAnalyser
from perception._layers import recognise_layers


def _column(z, **kw):
    z = np.asarray(z, dtype=float)
    return recognise_layers(np.zeros(len(z), np.int64), z, **kw)


def test_eq1_layers_gaps_and_surface_in_one_column():
    # ground, grass, a gap of 1.5 (in [1.2, 2.5]), a canopy, a gap of 3.0 (> 2.5), a roof
    z = [0.0, 0.1, 0.2, 1.7, 1.8, 4.8]
    lay = _column(z, height_min=1.2, height_max=2.5, gap_min_m=0.5)
    np.testing.assert_array_equal(lay.layer, [1, 1, 1, 1, 1, 2])
    np.testing.assert_array_equal(lay.surface, [True, True, True, False, False, False])
    np.testing.assert_allclose(lay.gap_m, 1.5)
    fixed = _column(z, height_min=2.0, height_max=2.0, gap_min_m=0.5)
    np.testing.assert_array_equal(fixed.layer, [1, 1, 1, 1, 1, 2])
    np.testing.assert_array_equal(fixed.surface, [True] * 5 + [False])  # 1.5 < 2: an obstacle
    np.testing.assert_allclose(fixed.gap_m, 1.5)
    short = _column(z, height_min=0.6, height_max=0.6, gap_min_m=0.5)
    np.testing.assert_array_equal(short.layer, [1, 1, 1, 2, 2, 3])
    np.testing.assert_array_equal(short.surface, [True, True, True, False, False, False])


def test_columns_are_independent_and_no_gap_is_nan():
    cols = np.array([5, 5, 5, 9, 9, 11])
    z = np.array([0.0, 0.1, 3.5, 0.0, 0.3, 1.0])
    lay = recognise_layers(cols, z, height_min=2.0, height_max=2.0, gap_min_m=0.5)
    np.testing.assert_array_equal(lay.layer, [1, 1, 2, 1, 1, 1])
    np.testing.assert_array_equal(lay.surface, [True, True, False, True, True, True])
    np.testing.assert_allclose(lay.gap_m, [3.4, 3.4, 3.4, np.nan, np.nan, np.nan])
    assert lay.layer.dtype == np.int8 and lay.gap_m.dtype == np.float32


def _overhang_scene(z_slab):
    ground = surface(0, 4, 0, 4, 0.0)
    slab = surface(1.5, 2.5, 1.5, 2.5, z_slab)
    return np.concatenate([ground, slab])


def test_overhang_at_3m_is_a_second_layer_for_a_2m_vehicle():
    ana = TraversabilityAnalyser("tall")
    ana.update(_overhang_scene(3.0))
    c = ana.cloud
    under = column_mask(c, 1.5, 2.5, 1.5, 2.5)
    slab = under & (c.xyz[:, 2] > 2.9)
    ground = under & (c.xyz[:, 2] < 0.1)
    assert slab.sum() == 100 and ground.sum() == 100
    assert np.all(c.layer[slab] == 2) and not c.surface[slab].any()
    assert np.all(np.isnan(c.traversability[slab])) and np.all(np.isnan(c.slope_deg[slab]))
    assert np.all(c.layer[ground] == 1) and c.surface[ground].all()
    np.testing.assert_allclose(c.gap_m[under], 3.0, atol=1e-6)
    assert np.all(c.traversability[ground] == 1.0)  # drives under it: no edge, flat
    assert np.all(np.isnan(c.gap_m[~under]))


def test_overhang_at_1_5m_is_an_obstacle_for_a_2m_vehicle():
    ana = TraversabilityAnalyser("tall")
    ana.update(_overhang_scene(1.5))
    c = ana.cloud
    under = column_mask(c, 1.5, 2.5, 1.5, 2.5)
    slab = under & (c.xyz[:, 2] > 1.4)
    assert np.all(c.layer[under] == 1) and c.surface[slab].all()
    np.testing.assert_allclose(c.gap_m[under], 1.5, atol=1e-6)
    edges = c.surface & (c.step_m > 0)
    np.testing.assert_allclose(c.step_m[edges & (c.step_m > 1.2)], 1.5, atol=0.02)
    assert np.all(c.traversability[edges] == 0.0)
    # the lethal edges enclose the slab: no 4-connected way in through traversable columns
    lethal = np.zeros((40, 40), dtype=bool)
    ij = np.floor(c.xyz[:, :2] / 0.1).astype(int)
    sel = c.surface & (c.traversability == 0)
    lethal[ij[sel, 0], ij[sel, 1]] = True
    labels, _ = ndimage.label(~lethal)
    assert labels[20, 20] != labels[5, 5] and labels[5, 5] > 0


def test_overhang_at_1_5m_is_a_stored_free_height_for_a_variable_height_vehicle():
    ana = TraversabilityAnalyser(forklift(1.2, 2.5))
    ana.update(_overhang_scene(1.5))
    c = ana.cloud
    under = column_mask(c, 1.5, 2.5, 1.5, 2.5)
    slab = under & (c.xyz[:, 2] > 1.4)
    ground = under & (c.xyz[:, 2] < 0.1)
    assert np.all(c.layer[slab] == 1) and not c.surface[slab].any()  # bounds the height, not driven on
    np.testing.assert_allclose(c.gap_m[under], 1.5, atol=1e-6)
    assert c.surface[ground].all() and np.all(c.traversability[ground] == 1.0)
    assert not np.any(c.step_m[c.surface] > 0)  # the max-height image holds the ground only
