"""Ray evidence of one scan: how low its rays passed over each voxel column (``perception/_ray_ceiling.py``, ``_rays.py``)."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from perception._fusion import pack_keys
from perception._ray_ceiling import RayCeiling, ray_ceiling
from perception._rays import attached, beside, free_below

V = 0.1  # voxel edge, m


def _ceiling(returns, origin, *, reach_m=3.0, range_m=30.0, voxel_m=V) -> RayCeiling:
    """``ray_ceiling`` of returns given as points (one voxel each, its key from the point)."""
    p = np.atleast_2d(np.asarray(returns, dtype=np.float64))
    keys = pack_keys(np.floor(p / voxel_m).astype(np.int64))
    return ray_ceiling(
        keys, p, np.asarray(origin, dtype=np.float64), voxel_m=voxel_m, reach_m=reach_m, range_m=range_m
    )


def _cols(c: RayCeiling) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """World columns (i, j) of the window pixels a ray passed over, with their ceilings."""
    ii, jj = np.nonzero(np.isfinite(c.ceiling))
    return ii + c.i0, jj + c.j0, c.ceiling[ii, jj]


# A ray along +x: sensor 1 m up over column (0, 0), its return on the ground 2.05 m ahead (column 20).
ORIGIN = np.array([0.0, 0.05, 1.0])
RETURN = np.array([2.05, 0.05, 0.0])


def test_a_ray_passes_over_the_columns_before_its_return_at_its_own_height():
    c = _ceiling(RETURN, ORIGIN)
    i, j, z = _cols(c)
    # one sample a voxel edge apart from the return back to one voxel short of the sensor: the
    # columns 19 (just before the return) down to 1 (the one next to the sensor's)
    np.testing.assert_array_equal(np.sort(i), np.arange(1, 20))
    assert np.all(j == 0)
    # the ray's height there: it falls 1 m over 2.05 m, so 0.1 (20 - i) / 2.05 m over column i
    np.testing.assert_allclose(z, 0.1 * (20 - i) / 2.05, atol=1e-5)
    assert c.at(np.array([20]), np.array([0]))[0] == np.inf  # the return's own column
    assert c.at(np.array([0]), np.array([0]))[0] == np.inf  # the sensor's column
    # every sample is listed with its pixel and height
    assert len(c.sample_z) == 19
    np.testing.assert_allclose(np.sort(c.sample_z), np.sort(z), atol=1e-6)


def test_the_lowest_ray_over_a_column_is_its_ceiling():
    near, far = RETURN, np.array([3.05, 0.05, 0.0])
    c = _ceiling([near, far], ORIGIN)
    i, _, _ = _cols(c)
    # over column 15 (x = 1.5..1.6) the near ray is at 0.244 m, the far one at 0.492 m
    z15 = c.at(np.array([15]), np.array([0]))[0]
    assert z15 == pytest.approx((2.05 - 1.55) / 2.05, abs=1e-5)
    # over column 20 only the far ray passes (the near one ends there, its own column)
    assert c.at(np.array([20]), np.array([0]))[0] == pytest.approx((3.05 - 2.05) / 3.05, abs=1e-5)
    assert np.sort(i).tolist() == list(range(1, 30))
    assert len(c.sample_z) == 19 + 29


def test_the_returns_own_column_is_skipped():
    """A diagonal ray's first step back (0.1 m along it) stays in the return's column: no sample there."""
    ret = np.array([2.09, 2.09, 0.0])  # column (20, 20); 0.1 m back along the diagonal is (2.02, 2.02)
    c = _ceiling(ret, [0.0, 0.0, 1.0])
    assert c.at(np.array([20]), np.array([20]))[0] == np.inf
    assert np.isfinite(c.at(np.array([19]), np.array([19]))[0])
    i, j, _ = _cols(c)
    assert not np.any((i == 20) & (j == 20))


def test_returns_too_close_or_beyond_range_are_not_traced():
    assert _ceiling([0.15, 0.05, 0.0], ORIGIN).ceiling.size == 0  # 0.15 m away: under two voxels
    assert _ceiling(RETURN, ORIGIN, range_m=2.0).ceiling.size == 0  # 2.05 m away, range 2 m
    assert _ceiling(RETURN, ORIGIN, range_m=2.1).ceiling.size > 0
    # a traced return beside untraced ones: only its own columns
    c = _ceiling([RETURN, [0.1, 0.1, 0.0], [0.05, 5.05, 0.0]], ORIGIN, range_m=4.0)
    i, j, _ = _cols(c)
    assert np.all(j == 0) and np.sort(i).tolist() == list(range(1, 20))
    assert RayCeiling.none().ceiling.shape == (0, 0)
    assert _ceiling(np.zeros((0, 3)), ORIGIN).ceiling.size == 0


def test_reach_limits_how_far_back_a_ray_is_followed():
    c = _ceiling(RETURN, ORIGIN, reach_m=0.5)
    i, _, z = _cols(c)
    assert np.sort(i).tolist() == [15, 16, 17, 18, 19]  # five voxel edges back
    assert z.max() == pytest.approx(0.5 / 2.05, abs=1e-5)
    assert _ceiling(RETURN, ORIGIN, reach_m=0.05).ceiling.size == 0  # shorter than a voxel: nothing


def test_at_outside_the_window_is_no_evidence():
    c = _ceiling(RETURN, ORIGIN)
    out = c.at(np.array([-5, 0, 100, 10]), np.array([0, 7, 0, -1]))
    assert np.all(out == np.inf) and out.dtype == np.float32


def test_at_on_no_evidence_is_inf():
    out = RayCeiling.none().at(np.array([1, -3]), np.array([1, 2]))
    np.testing.assert_array_equal(out, [np.inf, np.inf])


def test_below_in_voxel_asks_for_a_ray_inside_the_points_own_voxel():
    """Over column 10 the ray is at 0.4878 m, in layer 4 (0.4-0.5 m)."""
    c = _ceiling(RETURN, ORIGIN)
    z_ray = 1.0 / 2.05
    i = np.full(5, 10)
    j = np.zeros(5, dtype=np.int64)
    z = np.array([0.499, 0.45, 0.55, 0.499, z_ray - 0.001])
    margin = np.array([0.005, 0.005, 0.005, 0.05, 0.0])
    got = [bool(c.below_in_voxel(i[k : k + 1], j[k : k + 1], z[k : k + 1], margin[k])[0]) for k in range(5)]
    # above it in its voxel by the margin; lower than the ray; in the voxel above (the ceiling says
    # "passed below" there, the voxel test does not); not by the margin; just below the ray
    assert got == [True, False, False, False, False]
    # the ceiling test of the layer above does say "below"
    assert c.at(i[2:3], j[2:3])[0] + 0.005 < z[2]
    # vectorised, and outside the window or with no samples: False
    np.testing.assert_array_equal(
        c.below_in_voxel(np.array([10, 10, 50]), np.array([0, 0, 0]), np.array([0.499, 0.55, 0.499]), 0.005),
        [True, False, False],
    )
    assert not RayCeiling.none().below_in_voxel(np.array([10]), np.array([0]), np.array([0.5]), 0.0).any()
    assert c.below_in_voxel(np.zeros(0, np.int64), np.zeros(0, np.int64), np.zeros(0), 0.0).shape == (0,)


def test_below_in_voxel_takes_the_lowest_ray_in_the_voxel():
    """Two rays through column 15, both in layer 2 (0.2-0.3 m): the lower one decides."""
    c = _ceiling([RETURN, [2.35, 0.05, -0.1]], ORIGIN)  # over x = 1.55: 0.244 m and 0.293 m
    low = (2.05 - 1.55) / 2.05
    high = -0.1 + 1.1 * (2.35 - 1.55) / 2.35
    assert 0.2 < low < high < 0.3
    i, j = np.array([15]), np.array([0])
    assert c.below_in_voxel(i, j, np.array([0.299]), 0.299 - low - 0.01)[0]
    assert not c.below_in_voxel(i, j, np.array([0.299]), 0.299 - low + 0.01)[0]


_coord = st.floats(-6.0, 6.0, allow_nan=False)


@settings(max_examples=60, deadline=None)
@given(
    ox=_coord,
    oy=_coord,
    oz=st.floats(0.6, 2.0),
    px=_coord,
    py=_coord,
    pz=st.floats(-0.5, 0.3),
    reach=st.floats(0.1, 4.0),
)
def test_every_sample_lies_on_the_ray_inside_its_column(ox, oy, oz, px, py, pz, reach):
    """Soundness of one ray: each column's ceiling is the ray's height at a point of the segment that
    lies in that column, within reach of the return, at least a voxel short of the sensor, never in
    the return's column; so it lies between the heights of the segment's ends."""
    o, p = np.array([ox, oy, oz]), np.array([px, py, pz])
    c = _ceiling(p, o, reach_m=reach)
    i, j, z = _cols(c)
    dh = float(np.hypot(*(p - o)[:2]))
    if dh < 2 * V or reach < V:
        assert len(z) == 0
        return
    if dh >= 3.5 * V and reach >= 2 * V:
        assert len(z) > 0  # two voxel edges back is another column
    assert np.all(z >= pz - 1e-5) and np.all(z <= oz + 1e-5)
    s = (pz - z.astype(np.float64)) / (pz - oz)  # fraction of the way back from the return
    xy = p[:2] + s[:, None] * (o - p)[:2]
    tol = 1e-3
    assert np.all(xy[:, 0] >= i * V - tol) and np.all(xy[:, 0] <= (i + 1) * V + tol)
    assert np.all(xy[:, 1] >= j * V - tol) and np.all(xy[:, 1] <= (j + 1) * V + tol)
    assert np.all(s * dh <= reach + tol) and np.all(s * dh >= V - tol)
    assert np.all((1 - s) * dh >= V - tol)
    pi, pj = np.floor(p[:2] / V).astype(np.int64)
    assert not np.any((i == pi) & (j == pj))


@settings(max_examples=40, deadline=None)
@given(
    rays=st.lists(st.tuples(_coord, _coord, st.floats(-0.3, 0.3)), min_size=1, max_size=8),
    shift=st.tuples(st.floats(-5e3, 5e3), st.floats(-5e3, 5e3)),
    reach=st.floats(0.1, 4.0),
)
def test_the_window_holds_every_sample_far_from_the_world_origin(rays, shift, reach):
    """The window is fixed from the returns before tracing (each sample within reach of its return):
    every sample's pixel lies inside it (a negative one would wrap silently), and the ceiling there
    is at most the sample's height."""
    dx, dy = shift
    o = np.array([0.3 + dx, -0.2 + dy, 1.2])
    c = _ceiling(np.array(rays) + np.array([dx, dy, 0.0]), o, reach_m=reach)
    if c.ceiling.size == 0:
        assert len(c.sample_z) == 0
        return
    assert c.sample_pix.min() >= 0 and c.sample_pix.max() < c.ceiling.size
    assert np.all(c.ceiling.ravel()[c.sample_pix] <= c.sample_z)


@settings(max_examples=25, deadline=None)
@given(
    rays=st.lists(st.tuples(_coord, _coord, st.floats(-0.3, 0.3)), min_size=2, max_size=8),
    oz=st.floats(0.5, 2.0),
)
def test_the_ceiling_of_a_scan_is_the_lowest_of_its_rays(rays, oz):
    """Rays do not interact: the scan's ceiling over each column is the least of its rays' ceilings."""
    o = np.array([0.3, -0.2, oz])
    pts = np.array(rays)
    whole = _ceiling(pts, o)
    lowest: dict[tuple[int, int], float] = {}
    for q in pts:
        i, j, z = _cols(_ceiling(q, o))
        for key, zz in zip(zip(i.tolist(), j.tolist(), strict=True), z.tolist(), strict=True):
            lowest[key] = min(lowest.get(key, np.inf), zz)
    i, j, z = _cols(whole)
    assert dict(zip(zip(i.tolist(), j.tolist(), strict=True), z.tolist(), strict=True)) == pytest.approx(
        lowest
    )


@settings(max_examples=40, deadline=None)
@given(
    ground=st.floats(-1.0, 1.0),
    oz=st.floats(0.3, 2.5),
    seed=st.integers(0, 2**31 - 1),
)
def test_rays_onto_flat_ground_never_pass_below_it(ground, oz, seed):
    """No ray of a scan of flat ground passes below a ground point by the margin, in its column or
    in its voxel: flat ground is never made transparent nor missed."""
    rng = np.random.default_rng(seed)
    xy = rng.uniform(-5.0, 5.0, (300, 2))
    pts = np.column_stack([xy, np.full(len(xy), ground)])
    o = np.array([*rng.uniform(-1.0, 1.0, 2), ground + oz])
    c = _ceiling(pts, o)
    i, j = np.floor(xy / V).astype(np.int64).T
    z = pts[:, 2]
    assert c.ceiling.size > 0
    assert not np.any(z > c.at(i, j) + 0.05)
    assert not c.below_in_voxel(i, j, z, 0.05).any()
    assert np.all(c.sample_z >= ground - 1e-5)


def test_free_below_marks_what_stands_over_a_free_gap():
    """Two columns: a 1 m box face (contiguous from the ground) and a plate 1.2 m over the ground
    with two voxels at its height; only the plate hangs, and a column's lowest voxel never does."""
    face = [(3, 0, k) for k in range(10)]
    plate = [(4, 0, 0), (4, 0, 12), (4, 0, 13)]
    ijk = np.array(face + plate)
    z = ijk[:, 2] * V + 0.05
    order = np.argsort(pack_keys(ijk))
    got = free_below(pack_keys(ijk)[order], z[order], 0.5)
    want = np.zeros(len(ijk), dtype=bool)
    want[[11, 12]] = True
    np.testing.assert_array_equal(got, want[order])
    assert not free_below(pack_keys(ijk[:1]), z[:1], 0.5).any()


def test_attached_follows_links_within_reach_to_a_seed():
    """A chain of points 0.3 m apart joins a seed 0.3 m from its end; a point 0.8 m away, or one
    a voxel and a half higher than the chain, does not."""
    chain = np.array([[x, 0.0, 1.0] for x in (0.0, 0.3, 0.6, 0.9)])
    far = np.array([[2.5, 0.0, 1.0], [0.3, 0.0, 1.2]])
    seed = np.array([[-0.3, 0.0, 1.0]])
    got = attached(np.r_[chain, far], seed, reach_m=0.5, rise_m=0.15)
    np.testing.assert_array_equal(got, [True, True, True, True, False, False])
    assert not attached(chain, seed[:0], reach_m=0.5, rise_m=0.15).any()


@settings(max_examples=40, deadline=None)
@given(st.integers(0, 2**31 - 1))
def test_attached_equals_the_components_of_every_link(seed):
    """Against a brute-force graph of every pair within the ellipsoid (seeds joined to nothing but
    candidates): the same candidates are joined to a seed, whatever the seeds far from them."""
    rng = np.random.default_rng(seed)
    cand = rng.uniform([0, 0, 0], [4, 4, 0.6], (rng.integers(1, 60), 3))
    seeds = rng.uniform([-2, -2, 0], [6, 6, 0.6], (rng.integers(1, 200), 3))
    reach, rise = 0.5, 0.15
    pts = np.r_[cand, seeds] * [1.0, 1.0, reach / rise]
    link = np.linalg.norm(pts[:, None] - pts[None], axis=2) <= reach
    nc = len(cand)
    link[nc:, nc:] = False  # a link between two seeds joins nothing
    joined = np.zeros(len(pts), dtype=bool)
    joined[nc:] = True
    while True:  # grow from the seeds through the links
        more = joined | link[joined].any(axis=0)
        more[nc:] = True
        if (more == joined).all():
            break
        joined = more
    np.testing.assert_array_equal(attached(cand, seeds, reach_m=reach, rise_m=rise), joined[:nc])


def test_beside_takes_one_link_only():
    """Unlike ``attached``, a point 0.3 m beyond another candidate is not reached through it."""
    pts = np.array([[0.3, 0.0, 1.0], [0.6, 0.0, 1.0], [0.3, 0.0, 1.3]])
    seed = np.array([[0.0, 0.0, 1.0]])
    np.testing.assert_array_equal(beside(pts, seed, reach_m=0.4, rise_m=0.15), [True, False, False])
    np.testing.assert_array_equal(attached(pts, seed, reach_m=0.4, rise_m=0.15), [True, True, False])
