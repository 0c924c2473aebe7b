"""A known surface's range noise is no new surface (``AnalysisParams.noise_tolerance_m``,
``_fusion.noise_voxels``); a real new surface beside a known one stays new."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from perception import AnalysisParams, ConfigError, TraversabilityAnalyser
from perception._fusion import noise_voxels, voxelise

_XY = np.stack(np.meshgrid(np.arange(0.01, 3, 0.02), np.arange(0.01, 3, 0.02)), -1).reshape(-1, 2)


def _floor(z: float, sigma: float = 0.0, seed: int = 0) -> np.ndarray:
    """A level 3 m x 3 m floor at height ``z`` (2 cm grid, 25 points a voxel), Gaussian height noise."""
    noise = np.random.default_rng(seed).normal(0.0, sigma, len(_XY)) if sigma else np.zeros(len(_XY))
    return np.c_[_XY, z + noise]


def _mapped(z: float, tolerance: float = 0.03) -> TraversabilityAnalyser:
    ana = TraversabilityAnalyser("tall", AnalysisParams(noise_tolerance_m=tolerance))
    ana.update(_floor(z))
    return ana


def test_a_noisy_rescan_of_a_floor_near_a_voxel_boundary_analyses_nothing():
    ana = _mapped(0.095)  # 5 mm below the boundary at 0.1 m: 1 cm noise puts returns above it
    before = ana.cloud
    res = ana.update(_floor(0.095, sigma=0.01, seed=1))
    assert res.stats.noise > 100 and res.stats.new == 0 and res.stats.analysed == 0
    after = ana.cloud
    for name, arr in before.arrays().items():
        if name in ("updated", "last_seen"):  # the update's flags and scan index
            continue
        assert np.array_equal(arr, after.arrays()[name], equal_nan=True), name


def test_without_the_rule_the_same_rescan_brings_new_voxels():
    ana = _mapped(0.095, tolerance=0.0)
    res = ana.update(_floor(0.095, sigma=0.01, seed=1))
    assert res.stats.noise == 0 and res.stats.new > 100 and res.stats.analysed > 0


@pytest.mark.parametrize("floor_z", [0.005, 0.095])
def test_a_plate_put_down_0_1_m_above_a_known_floor_is_new(floor_z):
    """Its top lies in the voxels above the floor's (just above the boundary for the low floor), but
    0.1 m from the floor's points: a new surface, analysed, not noise."""
    ana = _mapped(floor_z)
    plate = _floor(floor_z + 0.1, sigma=0.002, seed=2)
    plate = plate[(plate[:, 0] > 1.0) & (plate[:, 0] < 2.0) & (plate[:, 1] > 1.0) & (plate[:, 1] < 2.0)]
    floor = _floor(floor_z, seed=3)
    floor = floor[~((floor[:, 0] > 1.0) & (floor[:, 0] < 2.0) & (floor[:, 1] > 1.0) & (floor[:, 1] < 2.0))]
    res = ana.update(np.concatenate([floor, plate]))
    assert res.stats.noise == 0
    assert res.stats.new >= 100  # the plate's 10 x 10 voxels
    c = ana.cloud
    top = (
        (c.xyz[:, 2] > floor_z + 0.09) & (np.abs(c.xyz[:, 0] - 1.5) < 0.4) & (np.abs(c.xyz[:, 1] - 1.5) < 0.4)
    )
    assert top.sum() >= 64 and c.updated[top].all() and c.surface[top].all()


def test_noise_needs_a_measured_voxel_straight_above_or_below():
    ana = _mapped(0.095)
    s = ana._store
    # beside the floor (the next column over, outside it) and 2 voxels up: no known voxel next to them
    pts = np.array([[3.05, 1.5, 0.095], [1.5, 1.5, 0.205], [1.51, 1.51, 0.105]])
    vox = voxelise(pts, 0.1)
    noise = noise_voxels(s, vox, 0.03)
    z = vox.means[:, 2]
    np.testing.assert_array_equal(noise, np.isclose(z, 0.105))  # only the one 1 cm above the floor
    assert not noise_voxels(s, vox, 0.0).any()
    cleared = s.lookup(voxelise(np.array([[1.51, 1.51, 0.095]]), 0.1).keys)
    s.cleared[cleared] = True  # a voxel that has gone is no known surface
    assert not noise_voxels(s, vox, 0.03).any()


@pytest.mark.parametrize("value", [-0.01, 0.06, float("nan")])
def test_a_bad_noise_tolerance_is_refused_by_name(value):
    with pytest.raises(ConfigError, match="noise_tolerance_m"):
        replace(AnalysisParams(), noise_tolerance_m=value).validate()


def test_a_steep_or_unassessed_known_surface_has_no_noise():
    """Voxels above and below a face (a wall, a ditch's side) are the face itself: new ones stay new."""
    ana = _mapped(0.095)
    s = ana._store
    vox = voxelise(_floor(0.095, sigma=0.01, seed=1), 0.1)
    assert noise_voxels(s, vox, 0.03).any()
    for slope in (45.0, np.nan):
        s.slope_deg[: s.n] = slope
        assert not noise_voxels(s, vox, 0.03).any()
