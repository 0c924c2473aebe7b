"""The drop rule: rims whose unseen far side the scan's rays prove steep (``perception/_drops.py``)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from perception import CLASS_NAMES, AnalysisParams, ConfigError, TraversabilityAnalyser, load_vehicle

ORIGIN = np.array([0.0, 0.0, 1.5])


def _scan(
    height,
    origin=ORIGIN,
    *,
    azimuth_deg=(60.0, 120.0),
    elevation_deg=(-16.6, 16.6),
    beams=64,
    columns=240,
    reach_m=12.0,
):
    """Returns of a 64-beam LiDAR (elevations -16.6..16.6 degrees) over a height field ``height(x, y)``.

    Each ray is marched in 0.02 m steps and its first step below the ground refined by bisection.
    """
    el = np.radians(np.linspace(*elevation_deg, beams))
    az = np.radians(np.linspace(*azimuth_deg, columns))
    el, az = (a.ravel() for a in np.meshgrid(el, az))
    d = np.stack([np.cos(el) * np.cos(az), np.cos(el) * np.sin(az), np.sin(el)], axis=1)
    t = np.arange(0.3, reach_m, 0.02)
    p = origin + t[None, :, None] * d[:, None, :]
    below = p[..., 2] < height(p[..., 0], p[..., 1])
    hit = below.any(axis=1)
    k = np.argmax(below, axis=1)[hit]
    lo, hi = t[k - 1], t[k]
    dd = d[hit]
    for _ in range(12):
        mid = 0.5 * (lo + hi)
        q = origin + mid[:, None] * dd
        under = q[:, 2] < height(q[:, 0], q[:, 1])
        hi, lo = np.where(under, mid, hi), np.where(under, lo, mid)
    return origin + hi[:, None] * dd


def _ditch(x, y):
    """Flat ground with a 0.8 m deep ditch from y = 5 to y = 6.6 (vertical walls)."""
    return np.where((y >= 5.0) & (y <= 6.6), -0.8, 0.0)


def _bank(x, y):
    """Flat ground that drops by 0.3 m at y = 6 (a causeway's far edge), away from the sensor."""
    return np.where(y >= 6.0, -0.3, 0.0)


def _analyser(vehicle="tall", **kw):
    return TraversabilityAnalyser(load_vehicle(vehicle), params=AnalysisParams(**kw))


def test_a_rim_over_an_unseen_ditch_is_a_drop():
    ana = _analyser()
    ana.update(_scan(_ditch), origin=ORIGIN)
    rows, drop = ana.drops()
    cloud = ana.cloud
    xyz = cloud.xyz[rows]
    assert len(rows) >= 10
    # every drop is on the near rim (the last ground before y = 5), none beyond
    assert np.all((xyz[:, 1] > 4.6) & (xyz[:, 1] < 5.0)), xyz[:, 1].min()
    assert np.all(np.abs(xyz[:, 2]) < 0.05)
    assert np.all(drop >= 0.05)
    assert np.all(cloud.traversability[rows] == 0)
    # the rim is a drop across the whole sector's width
    assert np.ptp(xyz[:, 0]) > 2.0


def test_a_causeway_edge_seen_from_behind_is_a_drop():
    ana = _analyser()
    ana.update(_scan(_bank), origin=ORIGIN)
    rows, _ = ana.drops()
    y = ana.cloud.xyz[rows, 1]
    assert len(rows) >= 10 and np.all((y > 5.6) & (y < 6.0))


@settings(max_examples=12, deadline=None)
@given(
    slope=st.floats(0.0, 9.0),
    crest=st.floats(2.0, 8.0),
    heading=st.floats(-20.0, 20.0),
)
def test_a_slope_gentler_than_the_limit_is_never_a_drop(slope, crest, heading):
    """Soundness: ground that falls away at less than ``drop_slope_deg`` (10 degrees) beyond a crest
    is partly unseen (the rays graze at 3-17 degrees) and has gaps between the beam rings, but no
    ray passes below it, so nothing is proven."""
    g = math.tan(math.radians(slope))
    c, s = math.cos(math.radians(heading)), math.sin(math.radians(heading))

    def height(x, y):
        along = -s * x + c * y  # distance along the fall line, m
        return -g * np.maximum(along - crest, 0.0)

    ana = _analyser()
    ana.update(_scan(height), origin=ORIGIN)
    assert len(ana.drops()[0]) == 0


def test_the_rule_needs_the_sensor_origin_and_can_be_turned_off():
    pts = _scan(_ditch)
    ana = _analyser()
    ana.update(pts)  # no origin: the rays are unknown
    assert len(ana.drops()[0]) == 0
    off = _analyser(drop_range_m=0.0)
    off.update(pts, origin=ORIGIN)
    assert len(off.drops()[0]) == 0


def test_a_steeper_limit_finds_fewer_drops_and_the_vehicle_limit_caps_it():
    pts = _scan(_ditch)
    counts = []
    for deg in (5.0, 10.0, 16.0):
        ana = _analyser(drop_slope_deg=deg)
        ana.update(pts, origin=ORIGIN)
        counts.append(len(ana.drops()[0]))
    assert counts[0] >= counts[1] >= counts[2]
    assert counts[0] > 0
    # beyond the steepest ray (16.6 degrees) nothing can be proven on a straight rim
    steep = _analyser(drop_slope_deg=40.0)
    steep.update(pts, origin=ORIGIN)
    assert len(steep.drops()[0]) <= counts[2]


def test_a_filled_ditch_refutes_the_drop():
    """The world changes: the ditch is filled level. Its columns, measured now (as the sensor backs
    off), lie level with the rim: the evidence is cleared and the rim is ordinary ground again."""
    ana = _analyser()
    ana.update(_scan(_ditch), origin=ORIGIN)
    rows, _ = ana.drops()
    assert len(rows) > 0
    for dy in (-0.1, -0.2, -0.3, -0.4, -0.5):  # the vehicle backs off: the beam rings sweep every column
        o = ORIGIN + np.array([0.05, dy, 0.0])
        ana.update(_scan(lambda x, y: np.zeros_like(x), o), origin=o)
    left, _ = ana.drops()
    assert len(np.intersect1d(left, rows)) == 0
    assert np.all(ana.cloud.traversability[rows] > 0.5)
    s = ana._store  # the rows the drop rule keeps as its evidence went
    assert np.array_equal(s.drop_rows(), np.flatnonzero(np.isfinite(s.view("drop_m"))))


def test_seeing_the_face_of_the_drop_keeps_it():
    """A second sensor beyond the ditch sees the top of its near wall (in the unseen column beside
    the rim) but not its floor: the wall's lowest point lies far below the rim, which confirms the
    drop, and the rim stays lethal."""
    ana = _analyser()
    ana.update(_scan(_ditch), origin=ORIGIN)
    rows, _ = ana.drops()
    far = np.array([0.0, 12.0, 1.5])
    ana.update(_scan(_ditch, far, azimuth_deg=(240.0, 300.0)), origin=far)
    left, _ = ana.drops()
    assert len(np.intersect1d(left, rows)) >= 0.8 * len(rows)
    assert np.nanmax(ana.cloud.traversability[rows]) == 0


def test_the_same_scan_again_analyses_nothing():
    ana = _analyser()
    pts = _scan(_ditch)
    ana.update(pts, origin=ORIGIN)
    again = ana.update(pts, origin=ORIGIN)
    assert again.stats.analysed == 0
    assert "drops" in again.stats.timings_ms


def test_a_ray_under_a_canopy_proves_nothing():
    """An overhead plate at 2 m from y = 3 to 3.4 over flat ground: rays pass under it and over
    it; the plate is no rim of the ground beyond it."""
    plate = _scan(lambda x, y: np.zeros_like(x))
    # add the plate's underside returns (rays from below hit it)
    xs, ys = np.meshgrid(np.arange(-1.0, 1.0, 0.05), np.arange(3.0, 3.4, 0.05))
    under = np.c_[xs.ravel(), ys.ravel(), np.full(xs.size, 2.0)]
    ana = _analyser()
    ana.update(np.r_[plate, under], origin=ORIGIN)
    assert len(ana.drops()[0]) == 0


@pytest.mark.parametrize(
    ("kw", "key"),
    [
        ({"drop_slope_deg": 0.0}, "drop_slope_deg"),
        ({"drop_slope_deg": 95.0}, "drop_slope_deg"),
        ({"drop_min_m": -0.1}, "drop_min_m"),
        ({"drop_permeable_m": -0.1}, "drop_permeable_m"),
        ({"drop_range_m": -1.0}, "drop_range_m"),
        ({"drop_window_m": 0.0}, "drop_window_m"),
        ({"drop_reach_m": 50.0}, "drop_reach_m"),
    ],
)
def test_bad_drop_params_name_the_key(kw, key):
    with pytest.raises(ConfigError, match=key):
        AnalysisParams(**kw).validate()


def test_empty_and_tiny_scans_with_an_origin():
    ana = _analyser()
    assert ana.update(np.zeros((0, 3)), origin=ORIGIN).stats.analysed == 0
    ana.update(np.array([[1.0, 1.0, 0.0]]), origin=ORIGIN)  # one return: nothing to trace against
    assert len(ana.drops()[0]) == 0
    short = _analyser(drop_reach_m=0.1)  # under two voxels: nothing is traced
    short.update(_scan(_ditch), origin=ORIGIN)
    assert len(short.drops()[0]) == 0


# -- a rim of a permeable class: a plant's tip, its ground up to drop_permeable_m lower -----------

GRASS, DIRT = (CLASS_NAMES.index(n) for n in ("grass", "dirt"))


def _tufts(x, y):
    """Flat ground with a band of grass tips 0.1 m high from y = 3 to y = 3.3 (no ray gets below)."""
    return np.where((y >= 3.0) & (y <= 3.3), 0.1, 0.0)


def _tufts_then_ditch(x, y):
    """The grass band, then the 0.8 m ditch right behind it (y = 3.3 to 4.9)."""
    return np.where((y > 3.3) & (y <= 4.9), -0.8, _tufts(x, y))


def _band_ids(pts):
    return np.where((pts[:, 1] > 2.95) & (pts[:, 1] < 3.35) & (pts[:, 2] > 0.05), GRASS, DIRT)


def _band_rims(ana):
    rows, _ = ana.drops()
    y = ana.cloud.xyz[rows, 1]
    return rows[(y > 2.95) & (y < 3.35)]


def _steep_scan(height):
    """Beams down to -45 degrees: the ground from 1.5 m out, rays steep enough to prove falls."""
    return _scan(height, elevation_deg=(-45.0, 0.0), beams=96)


def _dirt_ids(pts):
    """Every return a ground class (dirt): the band's tips taken for bare ground."""
    return np.full(len(pts), DIRT)


def test_a_grass_tip_proves_no_fall_that_its_own_height_explains():
    pts = _steep_scan(_tufts)
    solid = _analyser()
    solid.update(pts, class_ids=_dirt_ids(pts), origin=ORIGIN)
    assert len(_band_rims(solid)) >= 10  # tips taken for dirt: the shadow behind them is a 0.1 m fall
    seen = _analyser()
    seen.update(pts, class_ids=_band_ids(pts), origin=ORIGIN)
    assert len(_band_rims(seen)) == 0
    # no class at all (no camera saw the band): a rim that may be a plant's tip, as grass
    blind = _analyser()
    blind.update(pts, origin=ORIGIN)
    assert len(_band_rims(blind)) == 0
    # the grass class arriving after the scan (a camera's votes): the drops go, T comes back
    rims = _band_rims(solid)
    solid.add_class_votes(rims, np.full(len(rims), GRASS), np.full(len(rims), 1e3))
    assert len(_band_rims(solid)) == 0
    assert np.all(solid.cloud.traversability[rims] > 0)


def test_a_ditch_behind_grass_is_still_a_drop():
    pts = _steep_scan(_tufts_then_ditch)
    for ids in (_band_ids(pts), None):  # grass, or no class at all: the same allowance
        ana = _analyser()
        ana.update(pts, class_ids=ids, origin=ORIGIN)
        rims = _band_rims(ana)
        assert len(rims) >= 10
        assert np.all(ana.cloud.traversability[rims] == 0)
    # the fall is counted from the lowest return within 0.2 m of the rim (here the band's front
    # face, about 0.07 m up: no lower than the ground, 0.1 m below the tips; the allowance is 0.15 m)
    solid = _analyser()
    solid.update(pts, class_ids=_dirt_ids(pts), origin=ORIGIN)
    rows, drop = ana.drops()
    brows, bdrop = solid.drops()
    both, i, k = np.intersect1d(rows, brows, return_indices=True)
    assert len(np.intersect1d(both, rims)) >= 10
    less = bdrop[k] - drop[i]
    assert np.all((less > 0.02) & (less <= 0.1 + 1e-3)), less
    # a class arriving late takes the hidden ground off the fall, but 0.8 m stays proven
    late = _analyser()
    late.update(pts, class_ids=_dirt_ids(pts), origin=ORIGIN)
    rims = _band_rims(late)
    late.add_class_votes(rims, np.full(len(rims), GRASS), np.full(len(rims), 1e3))
    assert len(_band_rims(late)) == len(rims)
    # proven with no class, the fall already had the allowance taken off: grass arriving later
    # takes nothing more
    blind = _analyser()
    blind.update(pts, origin=ORIGIN)
    rows0, drop0 = blind.drops()
    rims = _band_rims(blind)
    blind.add_class_votes(rims, np.full(len(rims), GRASS), np.full(len(rims), 1e3))
    rows1, drop1 = blind.drops()
    np.testing.assert_array_equal(rows1, rows0)
    np.testing.assert_array_equal(drop1, drop0)
