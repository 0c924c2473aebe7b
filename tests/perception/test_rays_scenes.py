"""Permeable vegetation and ray-cast clearing, end to end through ``TraversabilityAnalyser.update``
with the sensor origin (``perception/_rays.py``, ``_ground.py``, ``_analyser.py``, ``_region.py``).

The scenes are seen by a synthetic spinning LiDAR: rays from an origin 0.6-1.5 m up, in rings of
fixed elevation, ending on the nearest of a set of solid axis-aligned boxes (the ground is a slab,
a grass blade a 2 cm x 2 cm stem, an object a box). Rays that miss every blade pass between them to
the ground, as through sparse grass.
"""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from perception import AnalysisParams, TraversabilityAnalyser, class_id, load_vehicle
from perception._fusion import voxelise
from perception._ray_ceiling import ray_ceiling

GROUND = (-30.0, 30.0, -30.0, 30.0, -2.0, 0.0)  # the ground: a slab whose top is z = 0
LOW = np.array([0.0, 0.0, 0.6])  # a low sensor (a small rover's)
HIGH = np.array([0.0, 0.0, 1.5])


def _lidar(
    origin,
    boxes,
    *,
    azimuth_deg=(-45.0, 45.0),
    elevation_deg=(-30.0, 10.0),
    beams=64,
    columns=360,
    range_m=12.0,
) -> np.ndarray:
    """Returns of a LiDAR sector at ``origin`` against solid boxes ``(x0, x1, y0, y1, z0, z1)``; (N, 3)."""
    o = np.asarray(origin, dtype=np.float64)
    el = np.radians(np.linspace(*elevation_deg, beams))
    az = np.radians(np.linspace(*azimuth_deg, columns))
    el, az = (a.ravel() for a in np.meshgrid(el, az))
    d = np.stack([np.cos(el) * np.cos(az), np.cos(el) * np.sin(az), np.sin(el)], axis=1)
    with np.errstate(divide="ignore"):
        inv = 1.0 / d  # +-inf along an axis the ray is parallel to
    t = np.full(len(d), np.inf)
    b = np.asarray(boxes, dtype=np.float64)
    for k in range(0, len(b), 16):  # slab test, 16 boxes at a time
        lo, hi = b[k : k + 16, [0, 2, 4]], b[k : k + 16, [1, 3, 5]]
        with np.errstate(invalid="ignore"):
            t1 = np.nan_to_num((lo[None] - o) * inv[:, None], nan=-np.inf)
            t2 = np.nan_to_num((hi[None] - o) * inv[:, None], nan=np.inf)
        t_in = np.minimum(t1, t2).max(axis=2)
        t_out = np.maximum(t1, t2).min(axis=2)
        t = np.minimum(t, np.where((t_in <= t_out) & (t_in > 0), t_in, np.inf).min(axis=1))
    ok = t <= range_m
    return o + t[ok, None] * d[ok]


def _blades(seed, rect, n, height=(0.1, 0.3), width=0.02) -> list[tuple[float, ...]]:
    """``n`` grass blades (thin solid stems from the ground) at random in ``rect`` (x0, x1, y0, y1)."""
    rng = np.random.default_rng(seed)
    x0, x1, y0, y1 = rect
    xy = rng.uniform([x0, y0], [x1 - width, y1 - width], (n, 2))
    h = rng.uniform(*height, n)
    return [(x, x + width, y, y + width, 0.0, hh) for (x, y), hh in zip(xy, h, strict=True)]


def _inside(cloud, rect, pad=0.0) -> np.ndarray:
    x0, x1, y0, y1 = rect
    x, y = cloud.xyz[:, 0], cloud.xyz[:, 1]
    return (x >= x0 - pad) & (x < x1 + pad) & (y >= y0 - pad) & (y < y1 + pad)


def _columns_of(cloud, mask) -> np.ndarray:
    """Rows of ``cloud`` in the voxel columns of the rows in ``mask``."""
    ij = np.floor(cloud.xyz[:, :2] / 0.1).astype(np.int64)
    key = ij[:, 0] * 100_000 + ij[:, 1]
    return np.isin(key, key[mask])


def _passed_below(ana, pts, origin) -> np.ndarray:
    """Database rows a ray of the scan ``pts`` passed below in their column by ``ray_margin_m``,
    among the confirmed voxels the scan hit (from the scan alone, not from the analyser's state)."""
    p, s = ana.params, ana._store
    vox = voxelise(pts, p.voxel_m, inverse=False)
    rows = s.lookup(vox.keys)
    trusted = s.confirmed[rows]
    ceil = ray_ceiling(
        vox.keys[trusted],
        vox.means[trusted],
        origin,
        voxel_m=p.voxel_m,
        reach_m=p.ray_reach_m,
        range_m=p.ray_range_m,
    )
    ij = np.floor(s.xyz[rows, :2] / p.voxel_m).astype(np.int64)
    under = s.xyz[rows, 2] > ceil.at(ij[:, 0], ij[:, 1]) + p.ray_margin_m
    out = np.zeros(s.n, dtype=bool)
    out[rows[under & trusted]] = True
    return out


@settings(max_examples=6, deadline=None)
@given(
    x=st.floats(-1.0, 1.0),
    y=st.floats(-1.0, 1.0),
    height=st.floats(0.4, 2.0),
    ground=st.floats(-0.5, 0.5),
    heading=st.floats(-180.0, 180.0),
)
def test_rays_over_bare_ground_make_nothing_transparent_and_clear_nothing(x, y, height, ground, heading):
    """Soundness: no ray of a scan of bare flat ground passes below it, from anywhere above it."""
    slab = (-30.0, 30.0, -30.0, 30.0, ground - 2.0, ground)
    view = {"azimuth_deg": (heading - 30.0, heading + 30.0), "columns": 120, "beams": 32}
    ana = TraversabilityAnalyser("rover")
    for dx in (0.0, 0.3):
        o = np.array([x + dx, y, ground + height])
        ana.update(_lidar(o, [slab], **view), origin=o)
    s = ana._store
    assert s.n > 100
    assert not s.transparent[: s.n].any()
    assert not s.cleared[: s.n].any()
    np.testing.assert_array_equal(s.misses[: s.n], 0)


# -- grass: seen through, not a wall ------------------------------------------------------------------

PATCH = (2.5, 3.5, -0.5, 0.5)  # a 1 m x 1 m patch of grass, 2.5 m ahead of the low sensor
_GRASS_VIEW = {"azimuth_deg": (-30.0, 30.0), "columns": 240}  # 0.25 degrees apart, as for the others


@pytest.mark.parametrize("seed", [0, 5])
def test_sparse_grass_is_seen_through_and_is_no_wall(seed):
    """40 blades 0.1-0.3 m tall on a square metre, seen from 0.6 m up: the rays to the ground between
    and behind them pass below their tips, so the tips are transparent, the support of their columns
    is the ground, their height is vegetation, and the rover drives through (slowed, not stopped)."""
    pts = _lidar(LOW, [GROUND, *_blades(seed, PATCH, 40)], **_GRASS_VIEW)
    ana = TraversabilityAnalyser("rover")
    ana.update(pts, origin=LOW)
    c, s = ana.cloud, ana._store
    transparent = s.transparent[: s.n]
    # exactly the points a ray of the same scan passed below are transparent
    np.testing.assert_array_equal(transparent, _passed_below(ana, pts, LOW))
    patch = _inside(c, PATCH) & c.surface
    blade = patch & (c.xyz[:, 2] >= 0.1)
    assert blade.sum() >= 30
    assert transparent[blade].mean() >= 0.8
    assert not transparent[c.xyz[:, 2] < 0.05].any()  # ground is never seen through
    # the support is the ground (within the voxel the stems' feet share with it), not the tips
    assert np.nanmax(np.abs(c.ground_m[patch])) < 0.08
    seen = blade & transparent
    assert np.all((c.vegetation_m[seen] >= 0.05) & (c.vegetation_m[seen] <= 0.31))
    far = (np.abs(c.xyz[:, 1]) > 1.5) & c.surface  # bare ground away from the grass
    np.testing.assert_array_equal(c.vegetation_m[far], 0.0)
    # no step from the grass, and the rover pushes through: 0 < T <= 1 - w v / v_max (0.5 / 0.5)
    rover = ana.vehicle
    assert np.nanmax(c.step_m[patch]) < rover.h_max
    assert np.all(c.traversability[patch] > 0)
    assert np.all(c.traversability[seen] <= 1 - c.vegetation_m[seen] + 1e-5)
    # without the ray evidence the same scan stands the support on the tips: a wall of steps
    off = TraversabilityAnalyser("rover", AnalysisParams(ray_reach_m=0.0))
    off.update(pts, origin=LOW)
    co = off.cloud
    assert not off._store.transparent[: off._store.n].any()
    assert np.nanmax(co.ground_m[_inside(co, PATCH) & co.surface]) > 0.1
    assert np.nanmin(co.traversability[_inside(co, PATCH) & co.surface]) == 0.0


GRASS_BOX = (2.50123, 3.50123, -0.49877, 0.50123, 0.0, 0.25)  # a solid box as tall as the grass


def _box_columns(cloud, box):
    """Surface rows on top of ``box`` in the columns whose centre lies on it (a column that
    straddles its side holds free space too, where rays beside the box pass below its top)."""
    centre = (np.floor(cloud.xyz[:, :2] / 0.1) + 0.5) * 0.1
    x0, x1, y0, y1 = box[:4]
    inside = (centre[:, 0] > x0) & (centre[:, 0] < x1) & (centre[:, 1] > y0) & (centre[:, 1] < y1)
    return inside & cloud.surface & (cloud.xyz[:, 2] > box[5] - 0.05)


def test_a_solid_box_as_tall_as_the_grass_is_a_wall():
    """A solid 0.25 m box where the grass stood, seen from 1 m up: no ray passes below its top (it
    hides the ground behind it), so none of it is transparent, it carries no vegetation and its near
    edge is a lethal step for the rover."""
    origin = np.array([0.0, 0.0, 1.0])
    ana = TraversabilityAnalyser("rover")
    ana.update(_lidar(origin, [GROUND, GRASS_BOX]), origin=origin)
    c, s = ana.cloud, ana._store
    on = _box_columns(c, GRASS_BOX)
    assert on.sum() >= 40
    assert not s.transparent[: s.n][_inside(c, GRASS_BOX[:4])].any()
    np.testing.assert_array_equal(c.vegetation_m[on], 0.0)
    np.testing.assert_allclose(c.ground_m[on], c.xyz[on, 2], atol=0.06)
    near_edge = on & (c.xyz[:, 0] < 2.6)
    assert near_edge.sum() >= 8
    np.testing.assert_array_equal(c.traversability[near_edge], 0.0)
    assert np.nanmax(c.step_m[on]) >= 0.2


@pytest.mark.xfail(
    strict=True,
    reason="support_surface's tuft opening (_ground._opening) ignores unknown (NaN) columns; seen from "
    "0.6 m up the rings hit the box's face and near edge but little of its top, so the box is a strip one "
    "column wide with unknown columns behind it, narrower than the 3 x 3 opening, whose rise (0.24 m) lies "
    "in peak_min..peak_max (0.06..0.3 m for the rover): it is opened to the ground in front, its rise "
    "becomes vegetation (0.24 m, below vegetation_max_m) and the in-column face rule reads the opened "
    "support, so the edge of a solid 0.25 m box (twice the rover's h_max) gets T 0.66-0.67. Reading a hole "
    "as possibly as high as the known columns beside it (the erosion in every window) fixes this scene but "
    "keeps real tufts whose shadow is unseen: bench/real_terrain.py then gave seq00_fused rover ground "
    "lethal 3.2 % (from 2.3 %, above the 2 % target), tradr_2022's 6 m plan failed and husky lost 15 m2 "
    "of free area; one scan cannot tell a box's unseen top from a tuft's shadow by geometry alone",
)
def test_a_solid_box_seen_from_a_low_sensor_is_a_wall():
    ana = TraversabilityAnalyser("rover")
    ana.update(_lidar(LOW, [GROUND, GRASS_BOX]), origin=LOW)
    c = ana.cloud
    near_edge = _inside(c, (2.5, 2.6, -0.4, 0.4)) & c.surface & (c.xyz[:, 2] > 0.2)
    assert near_edge.sum() >= 6
    np.testing.assert_array_equal(c.vegetation_m[near_edge], 0.0)
    np.testing.assert_array_equal(c.traversability[near_edge], 0.0)


def test_vegetation_taller_than_the_vehicle_pushes_through_is_lethal():
    """The same grass, 0.2-0.3 m tall: the rover (vegetation_max_m 0.5) pushes through, the forklift
    (0.15) does not; bare ground stays open for both."""
    assert load_vehicle("forklift").vegetation_max_m == 0.15
    pts = _lidar(LOW, [GROUND, *_blades(3, PATCH, 40, height=(0.2, 0.3))], **_GRASS_VIEW)
    out = {}
    for name in ("rover", "forklift"):
        ana = TraversabilityAnalyser(name)
        ana.update(pts, origin=LOW)
        out[name] = ana
    rover, fork = out["rover"].cloud, out["forklift"].cloud
    np.testing.assert_array_equal(rover.xyz, fork.xyz)
    seen = (
        _inside(rover, PATCH)
        & rover.surface
        & fork.surface
        & (rover.xyz[:, 2] >= 0.15)
        & out["forklift"]._store.transparent[: len(rover)]
    )
    assert seen.sum() >= 20
    assert np.all(fork.vegetation_m[seen] > 0.15)
    # lethal by the vegetation, not by a step: its support is the ground
    assert np.all(fork.step_m[seen] <= out["forklift"].vehicle.h_max)
    np.testing.assert_array_equal(fork.traversability[seen], 0.0)
    assert np.all(rover.traversability[seen] > 0.4)
    far = (np.abs(rover.xyz[:, 1]) > 1.5) & rover.surface & (rover.xyz[:, 0] > 2.0)
    assert far.sum() > 100
    flat = {n: 1 - out[n].vehicle.ground_factor(-1) for n in out}  # unlabelled flat ground
    assert np.all(fork.traversability[far] > 0.9 * flat["forklift"])
    assert np.all(rover.traversability[far] > 0.9 * flat["rover"])


def test_grass_makes_no_drop():
    """Sparse grass (50 blades per square metre) on flat ground: no drop is proven at a blade the
    rays showed permeable."""
    rect = (2.5, 4.5, -1.0, 1.0)
    on_grass = []
    for seed in range(3):
        ana = TraversabilityAnalyser("rover")
        ana.update(_lidar(LOW, [GROUND, *_blades(seed, rect, 200)], **_GRASS_VIEW), origin=LOW)
        rows, _ = ana.drops()
        on_grass.append(int(ana._store.transparent[rows].sum()))
    assert on_grass == [0, 0, 0]


# -- what leaves is cleared ----------------------------------------------------------------------------

BOX = (3.00123, 4.00123, -0.49877, 0.50123, 0.0, 1.00123)  # a 1 m box 3 m ahead
EMPTY_FROM = [HIGH + np.array(d) for d in [(0, 0.3, 0), (-0.3, -0.2, -0.1), (0.2, 0.1, 0.1), (0.1, -0.3, 0)]]


def _box_scanned_then_gone(n_empty):
    """The tall vehicle (2 m: a 1 m box is in its way) scans the box, then the empty place
    ``n_empty`` times from other origins; returns the analyser and the box's rows."""
    ana = TraversabilityAnalyser("tall")
    ana.update(_lidar(HIGH, [GROUND, BOX]), origin=HIGH)
    c = ana.cloud
    box_rows = np.flatnonzero(_inside(c, BOX[:4], pad=0.01) & (c.xyz[:, 2] > 0.1))
    for o in EMPTY_FROM[:n_empty]:
        ana.update(_lidar(o, [GROUND]), origin=o)
    return ana, box_rows


def test_an_object_that_leaves_is_cleared_after_clear_misses_scans():
    assert AnalysisParams().clear_misses == 4
    ana, box_rows = _box_scanned_then_gone(0)
    s = ana._store
    assert len(box_rows) > 50
    for n in range(5):
        if n:
            ana.update(_lidar(EMPTY_FROM[n - 1], [GROUND]), origin=EMPTY_FROM[n - 1])
        c = ana.cloud
        if n == 4:
            break
        assert not s.cleared[box_rows].any(), n
        face = box_rows[c.xyz[box_rows, 0] < BOX[0] + 0.1]
        np.testing.assert_array_equal(c.traversability[face[c.surface[face]]], 0.0)
        if n:
            # still there: every column that holds a box voxel is lethal (the ground under it, seen
            # since, is the foot of a 1 m face in the column)
            cols = _columns_of(c, np.isin(np.arange(len(c)), box_rows)) & c.surface & (c.layer > 0)
            np.testing.assert_array_equal(c.traversability[cols], 0.0)
            np.testing.assert_array_equal(s.misses[box_rows], n)
    assert s.cleared[box_rows].all()
    np.testing.assert_array_equal(c.layer[box_rows], 0)
    assert np.isnan(c.traversability[box_rows]).all()
    assert not c.surface[box_rows].any()
    # the ground where it stood is open
    where = _inside(c, BOX[:4]) & c.surface & (c.layer > 0)
    assert where.sum() > 50
    assert np.all(c.traversability[where] > 0.5)
    # a scan that hits the place again brings the box back: lethal again
    again = HIGH + np.array([0.1, 0.0, 0.0])
    scan = _lidar(again, [GROUND, BOX])
    res = ana.update(scan, origin=again)
    c = ana.cloud
    back = box_rows[np.isin(box_rows, s.lookup(voxelise(scan, 0.1).keys))]
    assert len(back) > 0.5 * len(box_rows)
    assert not s.cleared[back].any()
    assert np.all(c.layer[back] > 0)
    np.testing.assert_array_equal(c.traversability[back], 0.0)
    assert np.isin(back, res.analysed).all()


def test_where_an_object_stood_is_as_traversable_as_the_ground_around():
    ana, _ = _box_scanned_then_gone(4)
    c = ana.cloud
    where = _inside(c, BOX[:4], pad=0.2) & c.surface & (c.layer > 0)
    around = _inside(c, (1.5, 6.0, -2.0, 2.0)) & ~_inside(c, BOX[:4], pad=0.5) & c.surface
    assert where.sum() > 50 and around.sum() > 500
    assert np.nanmin(c.traversability[where]) >= np.nanmedian(c.traversability[around]) - 0.05


# -- the drop rule and clearing ------------------------------------------------------------------------

# A 0.8 m deep ditch from y = 5 to y = 6.6 across the view, seen from 1.5 m up looking along +y.
DITCH = [
    (-30.0, 30.0, -30.0, 5.00123, -2.0, 0.0),
    (-30.0, 30.0, 5.00123, 6.60123, -2.0, -0.8),
    (-30.0, 30.0, 6.60123, 30.0, -2.0, 0.0),
]
_DITCH_VIEW = {"azimuth_deg": (60.0, 120.0), "elevation_deg": (-16.6, 16.6), "columns": 240}


def test_clearing_does_not_undo_a_proven_drop():
    """The sensor stands before the ditch; a person walks past beyond it and leaves. The person is
    cleared; the ditch's rim stays proven, and lethal, scan after scan."""
    person = (0.30123, 0.70123, 8.00123, 8.40123, 0.0, 1.7)
    ana = TraversabilityAnalyser("tall")
    ana.update(_lidar(HIGH, [*DITCH, person], **_DITCH_VIEW), origin=HIGH)
    rim, _ = ana.drops()
    c = ana.cloud
    assert len(rim) >= 10
    assert np.all((c.xyz[rim, 1] > 4.5) & (c.xyz[rim, 1] < 5.01))
    walker = np.flatnonzero(_inside(c, person[:4], pad=0.01) & (c.xyz[:, 2] > 0.15))
    assert len(walker) > 10
    empty = _lidar(HIGH, DITCH, **_DITCH_VIEW)
    for k in range(6):
        ana.update(empty, origin=HIGH)
        rows, _ = ana.drops()
        assert np.isin(rim, rows).all(), k
        np.testing.assert_array_equal(ana.cloud.traversability[rim], 0.0)
    assert ana._store.cleared[walker].all()


def test_a_rim_that_leaves_takes_its_proof_with_it():
    """A 0.5 m crate seen from 1.5 m up: the rays over its top into its shadow prove its far edge a
    drop. Once the crate is cleared, no proof is left on its rows."""
    crate = (3.00123, 3.60123, -0.49877, 0.50123, 0.0, 0.50123)
    ana = TraversabilityAnalyser("tall")
    ana.update(_lidar(HIGH, [GROUND, crate]), origin=HIGH)
    c = ana.cloud
    rows = np.flatnonzero(_inside(c, crate[:4], pad=0.01) & (c.xyz[:, 2] > 0.1))
    rims, _ = ana.drops()
    assert np.isin(rims, rows).sum() >= 5
    for o in EMPTY_FROM:
        ana.update(_lidar(o, [GROUND]), origin=o)
    assert ana._store.cleared[rows].all()
    rims, _ = ana.drops()
    assert not np.isin(rims, rows).any()
    assert np.isnan(ana._store.drop_m[rows]).all()


def test_an_object_that_stood_beyond_a_rim_does_not_hide_the_drop_after_it_left():
    """A crate stood in the ditch against its near wall, 0.2 m above the rim; it is taken away. Once
    it is cleared the rim is proven a drop where a fresh analysis of the empty ditch proves one."""
    crate = (1.00123, 2.00123, 5.00123, 5.60123, -0.8, 0.2)
    fresh = TraversabilityAnalyser("tall")
    empty = _lidar(HIGH, DITCH, **_DITCH_VIEW)
    fresh.update(empty, origin=HIGH)
    rows, _ = fresh.drops()
    x = fresh.cloud.xyz[rows, 0]
    want = fresh._store.keys[rows[(x > 1.1) & (x < 1.9)]]
    assert len(want) >= 4
    ana = TraversabilityAnalyser("tall")
    ana.update(_lidar(HIGH, [*DITCH, crate], **_DITCH_VIEW), origin=HIGH)
    c = ana.cloud
    crate_rows = np.flatnonzero(_inside(c, crate[:4], pad=0.01) & (c.xyz[:, 2] > 0.0))
    for k in range(6):
        o = HIGH + np.array([0.02 * (k % 2), 0.0, 0.0])  # not the same scan twice
        ana.update(_lidar(o, DITCH, **_DITCH_VIEW), origin=o)
    rows, _ = ana.drops()
    assert np.isin(want, ana._store.keys[rows]).all()
    assert ana._store.cleared[crate_rows].all()


# -- transparent and overhead points ------------------------------------------------------------------


def _grid_scan(x0, x1, y0, y1, *, spacing=0.025) -> np.ndarray:
    """Returns on the ground z = 0 at the nodes of a grid (a synthetic sensor: one ray to each)."""
    xs = np.arange(x0 + spacing / 2, x1, spacing)
    ys = np.arange(y0 + spacing / 2, y1, spacing)
    gx, gy = (a.ravel() for a in np.meshgrid(xs, ys))
    return np.column_stack([gx, gy, np.zeros(gx.size)])


def _mown(sensor_z):
    """Grass heads 0.28-0.29 m up in a row of columns at x = 3.0-3.1, over ground seen through
    them from the low sensor; then mown, and the place scanned six times from ``sensor_z`` up.
    Returns the analyser, the heads' rows and the cleared flags after each of the six scans."""
    ys = np.arange(-0.45, 0.5, 0.1)
    heads = np.array(
        [
            [3.0 + dx, y + dy, 0.285 + dz]
            for y in ys
            for dx, dy, dz in [
                (0.03, -0.02, -0.004),
                (0.07, 0.02, 0.004),
                (0.05, 0.0, 0.0),
                (0.04, 0.03, 0.002),
            ]
        ]
    )
    ground = _grid_scan(1.0, 7.0, -1.0, 1.0)
    ana = TraversabilityAnalyser("rover")
    ana.update(np.concatenate([ground, heads]), origin=LOW)
    c = ana.cloud
    tips = np.flatnonzero(_inside(c, (3.0, 3.1, -0.5, 0.5)) & (c.xyz[:, 2] > 0.2))
    flags = []
    for k in range(6):
        o = np.array([0.0, 0.01 * (k % 3), sensor_z])
        ana.update(ground, origin=o)
        flags.append(ana._store.cleared[tips].copy())
    return ana, tips, flags


def test_a_transparent_point_is_cleared_only_by_rays_through_its_own_voxel():
    """Mown grass. From 0.6 m up the rays to the ground 1.5-1.8 m behind the heads cross their
    column inside the heads' voxels (0.2-0.3 m), below the heads: after clear_misses such scans
    they are gone. From 0.3 m up every ray passes far below those voxels (under 0.15 m within the
    3 m a ray is followed): evidence against a solid point, none against a transparent one."""
    ana, tips, flags = _mown(0.6)
    assert len(tips) == 10
    assert ana._store.transparent[tips].all()
    assert not flags[2].any() and flags[3].all()
    ana, tips, flags = _mown(0.3)
    assert ana._store.transparent[tips].all()
    assert not flags[-1].any()
    assert np.all(ana.cloud.layer[tips] > 0)
    np.testing.assert_array_equal(ana._store.misses[tips], 0)


@pytest.mark.parametrize("vehicle", ["rover", "tall"])
def test_a_person_who_walked_past_leaves_no_wall(vehicle):
    x = 3.00123
    legs_and_body = [
        (x, x + 0.2, -0.22877, -0.06877, 0.0, 0.9),
        (x, x + 0.2, 0.07123, 0.23123, 0.0, 0.9),
        (x, x + 0.25, -0.25877, 0.26123, 0.9, 1.75),
    ]
    ana = TraversabilityAnalyser(vehicle)
    ana.update(_lidar(HIGH, [GROUND, *legs_and_body]), origin=HIGH)
    c = ana.cloud
    person = np.flatnonzero(_inside(c, (x - 0.01, x + 0.26, -0.27, 0.27)) & (c.xyz[:, 2] > 0.1))
    assert len(person) > 60
    for k in range(8):
        o = HIGH + np.array([-0.1 * k, 0.05 * (k % 3), 0.0])
        ana.update(_lidar(o, [GROUND]), origin=o)
    c = ana.cloud
    where = _inside(c, (x - 0.2, x + 0.45, -0.45, 0.45)) & c.surface & (c.layer > 0)
    assert where.sum() > 30
    assert np.all(c.traversability[where] > 0.5)
    assert ana._store.cleared[person].all()


def _plate_seen_from_above(vehicle, n_low=6):
    """A plate 1.2-1.3 m up (a table top, a roof), first seen from 2.5 m up (no ray passes below it),
    then scanned ``n_low`` times by a low sensor looking down (0.6 m up, elevations -30..0 degrees):
    it never hits the plate, and its rays pass below it to the ground under and beyond."""
    plate = (2.00123, 3.00123, -0.49877, 0.50123, 1.2, 1.3)
    ana = TraversabilityAnalyser(vehicle)
    top = np.array([0.0, 0.0, 2.5])
    ana.update(_lidar(top, [GROUND, plate]), origin=top)
    c = ana.cloud
    rows = np.flatnonzero(_inside(c, plate[:4], pad=0.01) & (c.xyz[:, 2] > 1.1))
    assert len(rows) > 30
    # no ray passed below it but beside it, in the columns that straddle its sides
    assert ana._store.transparent[rows].mean() < 0.1
    for k in range(n_low):
        o = LOW + np.array([0.05 * k, 0.0, 0.0])
        ana.update(_lidar(o, [GROUND], elevation_deg=(-30.0, 0.0)), origin=o)
    return ana, rows, plate


def test_overhead_points_are_not_cleared_by_rays_passing_below_them():
    """For the rover (0.6 m tall) the plate is overhead: the rays below it say nothing about it."""
    ana, rows, plate = _plate_seen_from_above("rover")
    s, c = ana._store, ana.cloud
    assert not s.cleared[rows].any()
    assert np.all(c.layer[rows] > 0) and not c.surface[rows].any()
    # the ground under it was seen, and the rover drives under the plate
    under = _inside(c, plate[:4]) & c.surface
    assert under.sum() > 30
    assert np.all(c.traversability[under] > 0.9 * (1 - ana.vehicle.ground_factor(-1)))


def test_a_hanging_obstacle_in_the_vehicles_way_is_not_cleared_by_rays_passing_below_it():
    """For the tall vehicle (2 m) the same plate is in its way; rays that pass below it without
    hitting it do not prove it gone."""
    ana, rows, plate = _plate_seen_from_above("tall")
    s, c = ana._store, ana.cloud
    assert not s.cleared[rows].any()
    under = _inside(c, plate[:4]) & c.surface & (c.layer > 0)
    assert np.all(c.traversability[under] == 0)


def test_the_feet_of_an_object_that_left_lose_its_class_and_its_points():
    """The voxels under a cleared object (its face's lowest points, level with the ground) held the
    object's class votes and points: once it has left they take the ground's class and the later
    scans' points, whether or not the clearing scan saw them."""
    gravel, crate = class_id("gravel"), class_id("container/generic-object")

    def labelled(pts):
        x, y = pts[:, 0], pts[:, 1]
        on_box = (x >= BOX[0] - 0.01) & (x < BOX[1] + 0.01) & (y >= BOX[2] - 0.01) & (y < BOX[3] + 0.01)
        on_box &= pts[:, 2] > 0.005
        return np.where(on_box, crate, gravel).astype(np.int16)

    ana = TraversabilityAnalyser("tall")
    scan = _lidar(HIGH, [GROUND, BOX])
    ana.update(scan, class_ids=labelled(scan), origin=HIGH)
    c = ana.cloud
    feet = np.flatnonzero(_inside(c, BOX[:4], pad=0.01) & (c.xyz[:, 2] <= 0.1) & (c.class_id == crate))
    assert len(feet) > 5
    for o in (*EMPTY_FROM, *EMPTY_FROM):
        scan = _lidar(o, [GROUND])
        ana.update(scan, class_ids=labelled(scan), origin=o)
    c = ana.cloud
    kept = feet[c.layer[feet] > 0]  # seen again since: back in the analysis
    assert len(kept) > 0.5 * len(feet)
    np.testing.assert_array_equal(c.class_id[kept], gravel)
    # the object's votes went with it
    np.testing.assert_array_equal(ana._store.votes.dense(kept)[:, crate], 0.0)
    assert np.all(np.abs(c.xyz[kept, 2]) < 0.03)  # the ground's points, not the face's 0-0.1 m
    assert np.all(c.traversability[kept] > 0.5)
