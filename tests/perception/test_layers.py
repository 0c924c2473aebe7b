"""Layer recognition (Eq. 1), the surface flag and the free height, per column and on whole scenes."""

from __future__ import annotations

import numpy as np
import pytest
from analysis_synth import box, column_mask, forklift, ground_without, surface
from scipy import ndimage

from perception import AnalysisParams, TraversabilityAnalyser
from perception._layers import overhead_only_columns, recognise_layers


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
    # drives under it: no edge, flat (unlabelled ground: 1 - ground.unknown)
    assert np.all(c.traversability[ground] == np.float32(1 - ana.vehicle.ground_factor(-1)))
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


def test_overhead_only_columns_on_images():
    nan = np.nan
    height = np.array([[0.0, 0.0, 2.4, 2.4, 2.4, 2.4, 2.4], [0.0, 2.0, 2.4, 2.4, 2.4, 2.4, 2.4]])
    lowest = np.array([[0.0, 0.0, 2.4, 2.4, 2.4, 2.4, 2.4], [0.0, 0.0, 2.4, 2.4, 2.4, 2.4, 2.4]])
    kernel = np.ones((3, 3), np.uint8)  # radius 1 column
    got = overhead_only_columns(height, lowest, kernel=kernel, clearance_m=2.0)
    # the canopy beside the ground floats; a wall (column 1, row 1: lowest at the ground) does not;
    # canopy columns with only canopy around them have nothing to compare with
    expected = np.zeros(height.shape, dtype=bool)
    expected[:, 2] = True
    np.testing.assert_array_equal(got, expected)
    assert not overhead_only_columns(height, lowest, kernel=kernel, clearance_m=2.5).any()
    assert not overhead_only_columns(
        np.full((2, 2), nan), np.full((2, 2), nan), kernel=kernel, clearance_m=1.0
    ).any()


def _canopy_scene():
    """Ground 6 m x 4 m, unseen below half of a canopy slab at 2.4-2.6 m (x 2-4, y 1-3)."""
    ground = ground_without(0, 6, 0, 4, [(3.0, 4.0, 1.0, 3.0)])  # the sensor never saw the ground there
    slab = np.concatenate([surface(2.0, 4.0, 1.0, 3.0, z) for z in (2.425, 2.475, 2.525, 2.575)])
    return np.concatenate([ground, slab])


@pytest.mark.parametrize("vehicle", ["tall", "forklift"])  # 2 m; 1.8-3.5 m (passes lowered)
def test_canopy_over_unseen_ground_is_overhead_not_a_step(vehicle):
    for radius, floating in ((0.3, True), (0.0, False)):  # the rule on, and off (the old reading)
        ana = TraversabilityAnalyser(vehicle, AnalysisParams(overhead_radius_m=radius))
        ana.update(_canopy_scene())
        c = ana.cloud
        # the canopy over the unseen ground within the rule's 0.3 m of seen ground (farther in, with
        # nothing known around it, it stays a surface: docs/method.md)
        canopy_unseen = column_mask(c, 3.0, 3.3, 1.0, 3.0)
        canopy_seen = column_mask(c, 2.0, 3.0, 1.0, 3.0) & (c.xyz[:, 2] > 2)
        beside = column_mask(c, 2.5, 3.0, 1.2, 2.8) & (c.xyz[:, 2] < 0.1)  # ground next to the unseen patch
        assert canopy_unseen.sum() > 50 and beside.sum() > 50
        assert not c.surface[canopy_seen].any()  # Eq. 1: above a 2.4 m gap (>= height_min)
        if floating:
            assert not c.surface[canopy_unseen].any() and np.all(np.isnan(c.traversability[canopy_unseen]))
            # its free height: at least its height over the ground beside it less the slope margin,
            # never above the true 2.425 m, never below the vehicle's height_min (it floats above that)
            gap = c.gap_m[canopy_unseen]
            assert np.all((gap >= ana.vehicle.height_min) & (gap <= 2.425)) and np.all(gap > 2.0)
            assert np.all(c.step_m[beside] < 0.1) and np.all(
                c.traversability[beside] > 0.5 * (1 - ana.vehicle.ground_factor(-1))
            )
        else:  # read as a driving surface the canopy is a 2.4 m step beside the ground (on its side)
            assert c.surface[canopy_unseen].all() and np.any(c.traversability[canopy_unseen] == 0)
            assert np.any(c.step_m[canopy_unseen] > 2.0)


@pytest.mark.parametrize("vehicle", ["rover", "tall"])
def test_a_box_and_a_wall_that_reach_the_ground_stay_lethal(vehicle):
    # a 1 m box and a 2.5 m wall 0.2 m thick; their top faces float above the ground 0.3 m away for the
    # rover (0.6 m), but their sides reach down to it in their own columns
    holes = [(1.0, 2.0, 1.0, 2.0), (3.5, 3.7, 0.5, 3.5)]
    pts = np.concatenate(
        [
            ground_without(0, 5, 0, 4, holes),
            box(1.0, 2.0, 1.0, 2.0, 0.0, 1.0),
            box(3.5, 3.7, 0.5, 3.5, 0.0, 2.5),
        ]
    )
    ana = TraversabilityAnalyser(vehicle)
    ana.update(pts)
    c = ana.cloud
    for x0, x1, y0, y1 in holes:
        sides = column_mask(c, x0 - 0.05, x1 + 0.05, y0 - 0.05, y1 + 0.05) & ~column_mask(
            c, x0 + 0.1, x1 - 0.1, y0 + 0.1, y1 - 0.1
        )
        low = sides & (c.xyz[:, 2] > 0.2) & (c.xyz[:, 2] < 0.8)  # the sides at the vehicle's height
        assert low.sum() > 20 and c.surface[low].all() and np.all(c.traversability[low] == 0)
    # the box's top face beside its side columns, 0.1-0.3 m in: the ground 0.3 m away is 1 m below, so
    # for the rover (0.6 m) it is overhead (a 1 m roof it would pass under; its sides stay lethal),
    # for the 2 m vehicle a surface
    top_edge = column_mask(c, 1.1, 1.9, 1.1, 1.9) & ~column_mask(c, 1.3, 1.7, 1.3, 1.7) & (c.xyz[:, 2] > 0.95)
    assert top_edge.sum() > 20 and c.surface[top_edge].all() == (vehicle == "tall")
    assert c.surface[top_edge].any() == (vehicle == "tall")
