"""The oriented footprint (``planner._footprint``, docs/planner.md "Footprint"): the exact cells of a
rectangle, the checks of the parameters, the masks' guarantees (never optimistic; conservative by a
bounded margin), their memoisation, and ``plan(..., footprint=...)`` end to end."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from costmap import CostGrid, LethalReason
from perception import ConfigError, InputError, load_vehicle
from planner import (
    MAX_HEADINGS,
    CellCosts,
    Footprint,
    FootprintMasks,
    PlanStatus,
    SmoothParams,
    footprint_masks,
    obstacle_cells,
    plan,
    rectangle_cells,
)
from planner._footprint import _CACHE_SIZE, MAX_SUBCELL_COUNT

FAST = SmoothParams(max_sweeps=60)
ORIGIN = np.zeros(2)
SQRT2 = math.sqrt(2.0)
#: A long, narrow 2-D vehicle: 3.0 x 1.0 m, turns on the spot (circumradius 1.58 m).
LONG = dataclasses.replace(load_vehicle("rover"), name="long", length=3.0, width=1.0)


def _grid(cost: np.ndarray, res: float = 0.25, **layers: np.ndarray) -> CostGrid:
    return CostGrid([0.0, 0.0], res, {"cost": cost.astype(np.float32), **layers})


def _cell_set(poses, length, width, *, res=1.0, origin=ORIGIN, shape=(10, 10)) -> set[tuple[int, int]]:
    """(row, col) of the in-grid cells covered by the rectangles at ``poses`` (m, m, rad)."""
    _, flat, _ = rectangle_cells(
        np.asarray(poses, dtype=np.float64).reshape(-1, 3),
        length_m=length,
        width_m=width,
        origin_xy_m=np.asarray(origin, dtype=np.float64),
        resolution_m=res,
        shape=shape,
    )
    return {(int(f) // shape[1], int(f) % shape[1]) for f in flat[flat >= 0]}


def _touches(
    obs: np.ndarray,
    poses_m: np.ndarray,
    length_m: float,
    width_m: float,
    res: float,
    *,
    outside_free: bool = True,
) -> np.ndarray:
    """(N,) bool: the rectangle at each pose (m, m, rad; grid origin 0) covers an obstacle cell, or
    (unless ``outside_free``) a cell beyond the grid."""
    p = np.asarray(poses_m, dtype=np.float64).reshape(-1, 3)
    pose, flat, _ = rectangle_cells(
        p, length_m=length_m, width_m=width_m, origin_xy_m=ORIGIN, resolution_m=res, shape=obs.shape
    )
    inside = flat >= 0
    out = np.zeros(len(p), bool)
    out[pose[inside][obs.ravel()[flat[inside]]]] = True
    if not outside_free:
        out[pose[~inside]] = True
    return out


def _swept(
    poses: np.ndarray, *, on_the_spot: bool, step_m: float = 0.04, turn_deg: float = 1.0
) -> np.ndarray:
    """(M, 3) poses of the body along a path (K, 3), m and rad.

    ``on_the_spot`` (2-D vehicles): along segment k the yaw is pose k's, and at each inner vertex the
    body turns from the previous yaw to its own the shorter way. Otherwise (car-like, dense poses)
    position and yaw both move linearly between consecutive poses (the yaw the shorter way)."""
    p = np.asarray(poses, dtype=np.float64)
    out = []
    for k in range(len(p) - 1):
        a, b = p[k, :2], p[k + 1, :2]
        turn = float(np.angle(np.exp(1j * (p[k + 1, 2] - p[k, 2]))))
        n = max(1, math.ceil(math.hypot(*(b - a)) / step_m))
        if not on_the_spot:
            n = max(n, math.ceil(abs(turn) / math.radians(turn_deg)))
        t = np.arange(n + 1) / n
        yaw = np.full(n + 1, p[k, 2]) if on_the_spot else p[k, 2] + t * turn
        out.append(np.column_stack([a + t[:, None] * (b - a), yaw]))
        if on_the_spot and k + 1 < len(p) - 1:
            m = max(1, math.ceil(abs(turn) / math.radians(turn_deg)))
            out.append(np.column_stack([np.repeat(b[None], m + 1, 0), p[k, 2] + turn * np.arange(m + 1) / m]))
    return np.vstack(out)


def _body_hits(grid: CostGrid, poses: np.ndarray, veh, *, on_the_spot: bool) -> int:
    """Obstacle cells (:func:`obstacle_cells`) the body covers along a plan's poses, with repeats."""
    obs = obstacle_cells(grid)
    s = _swept(poses, on_the_spot=on_the_spot)
    _, flat, _ = rectangle_cells(
        s,
        length_m=veh.length,
        width_m=veh.width,
        origin_xy_m=grid.origin_xy_m,
        resolution_m=grid.resolution_m,
        shape=grid.shape,
    )
    return int(obs.ravel()[flat[flat >= 0]].sum())


# -- rectangle_cells: exact cells ----------------------------------------------------------------


@pytest.mark.parametrize(
    ("pose", "length", "width", "cells"),
    [
        # x in [4.8, 5.8], y in [4.95, 5.45]: inside 2 x 2 cells
        ((5.3, 5.2, 0.0), 1.0, 0.5, {(4, 4), (4, 5), (5, 4), (5, 5)}),
        # the same turned by 90 degrees: x in [5.05, 5.55], y in [4.7, 5.7]
        ((5.3, 5.2, math.pi / 2), 1.0, 0.5, {(4, 5), (5, 5)}),
        # on cell borders: x in [4, 6], y in [4.5, 5.5]; cells are half-open, so x = 6 lies in
        # column 6 and x = 4 not in column 3
        ((5.0, 5.0, 0.0), 2.0, 1.0, {(r, c) for r in (4, 5) for c in (4, 5, 6)}),
        ((5.5, 5.5, 0.0), 2.0, 1.0, {(r, c) for r in (5, 6) for c in (4, 5, 6)}),
        # a square turned by 45 degrees, |x - 5.5| + |y - 5.5| <= 1: the centre cell, its four
        # neighbours, and (6, 6), whose lower-left corner (6, 6) is on the square's edge
        ((5.5, 5.5, math.pi / 4), SQRT2, SQRT2, {(5, 5), (4, 5), (6, 5), (5, 4), (5, 6), (6, 6)}),
        # a thin bar along the diagonal through the grid vertices (5, 5) and (6, 6): the cells on
        # the diagonal and those beside each vertex it crosses
        (
            (5.5, 5.5, math.pi / 4),
            2.0,
            0.2,
            {(4, 4), (5, 5), (6, 6), (4, 5), (5, 4), (5, 6), (6, 5)},
        ),
    ],
)
def test_rectangle_cells_by_hand(pose, length, width, cells):
    assert _cell_set([pose], length, width) == cells


def test_rectangle_cells_geometry_and_outside_cells():
    # 0.5 m cells from (-1, 2): x in [-0.5, 0.5] -> u in [1, 3]; y in [2.8, 3.2] -> v in [1.6, 2.4]
    assert _cell_set([(0.0, 3.0, 0.0)], 1.0, 0.4, res=0.5, origin=(-1.0, 2.0)) == {
        (r, c) for r in (1, 2) for c in (1, 2, 3)
    }
    # a 2 x 2 square on the grid's corner: 3 x 3 cells, 5 of them outside (-1)
    pose, flat, count = rectangle_cells(
        np.array([[0.0, 0.0, 0.0], [5.5, 5.5, 0.0]]),
        length_m=2.0,
        width_m=2.0,
        origin_xy_m=ORIGIN,
        resolution_m=1.0,
        shape=(10, 10),
    )
    assert count.tolist() == [9, 9]
    assert sorted(flat[pose == 0].tolist()) == [-1] * 5 + [0, 1, 10, 11]
    assert sorted(flat[pose == 1].tolist()) == [r * 10 + c for r in (4, 5, 6) for c in (4, 5, 6)]


@settings(max_examples=25, deadline=None)
@given(
    st.floats(1.0, 9.0),
    st.floats(1.0, 9.0),
    st.floats(-math.pi, math.pi),
    st.floats(0.05, 3.0),
    st.floats(0.05, 3.0),
)
def test_rectangle_cells_match_dense_points(x, y, yaw, length, width):
    """Every cell holding a point of the rectangle is found (shrunk by 1e-6 cell: a point on a border
    is one rounding from either side), and every cell found holds a point of the rectangle grown by
    0.02 cell (dense points, 0.005 cell apart, on the body's axes)."""

    def filled(grow: float) -> set[tuple[int, int]]:
        a = np.linspace(-length / 2 - grow, length / 2 + grow, math.ceil((length + 2 * grow) / 0.005) + 1)
        b = np.linspace(-width / 2 - grow, width / 2 + grow, math.ceil((width + 2 * grow) / 0.005) + 1)
        ga, gb = (g.ravel() for g in np.meshgrid(a, b))
        px = x + ga * math.cos(yaw) - gb * math.sin(yaw)
        py = y + ga * math.sin(yaw) + gb * math.cos(yaw)
        rows, cols = np.floor(py).astype(int), np.floor(px).astype(int)
        inside = (rows >= 0) & (rows < 12) & (cols >= 0) & (cols < 12)
        return set(zip(rows[inside].tolist(), cols[inside].tolist(), strict=True))

    cells = _cell_set([(x, y, yaw)], length, width, shape=(12, 12))
    assert filled(-1e-6) <= cells <= filled(0.02)


# -- parameters ----------------------------------------------------------------------------------


@pytest.mark.parametrize("field", ["length_m", "width_m", "max_sweep_error_m", "max_position_error_m"])
@pytest.mark.parametrize("bad", [0.0, -1.0, math.nan, math.inf])
def test_footprint_sizes_must_be_positive(field, bad):
    with pytest.raises(InputError, match=rf"Footprint\.{field} must be a finite number > 0"):
        dataclasses.replace(Footprint(1.0, 0.5), **{field: bad}).validate()


@pytest.mark.parametrize("bad", [-0.1, math.nan, math.inf])
def test_footprint_margin_must_be_non_negative(bad):
    with pytest.raises(InputError, match=r"Footprint\.margin_m must be a finite number >= 0"):
        Footprint(1.0, 0.5, margin_m=bad).validate()
    assert Footprint(1.0, 0.5, margin_m=0.0).validate() == Footprint(1.0, 0.5)


def test_footprint_of_a_vehicle():
    fp = Footprint.of(load_vehicle("tall"), margin_m=0.1)
    assert (fp.length_m, fp.width_m, fp.margin_m) == (3.0, 1.6, 0.1)
    assert fp.circumradius_m == pytest.approx(math.hypot(1.6, 0.9))
    with pytest.raises(InputError, match=r"Footprint\.width_m"):
        Footprint(3.0, 0.0).validate()
    with pytest.raises(ConfigError, match="key 'width'"):  # no such vehicle can be made (issue 15)
        dataclasses.replace(LONG, width=0.0)
    with pytest.raises(InputError, match=r"Footprint\.max_sweep_error_m"):
        Footprint.of(LONG, max_sweep_error_m=math.nan)


def test_masks_check_their_inputs():
    with pytest.raises(InputError, match="2-D"):
        FootprintMasks(np.zeros(5, bool), Footprint(1.0, 0.5), 0.2)
    for res in (0.0, -0.2, math.nan):
        with pytest.raises(InputError, match="resolution_m"):
            FootprintMasks(np.zeros((5, 5), bool), Footprint(1.0, 0.5), res)
    with pytest.raises(InputError, match=r"Footprint\.length_m"):
        FootprintMasks(np.zeros((5, 5), bool), Footprint(-1.0, 0.5), 0.2)


@pytest.mark.parametrize("name", ["rover", "tall", "tractor", "forklift"])
@pytest.mark.parametrize("res", [0.1, 0.2])
def test_bins_and_subcells_are_the_fewest_meeting_the_bounds(name, res):
    fp = Footprint.of(load_vehicle(name))
    m = FootprintMasks(np.zeros((4, 4), bool), fp, res)
    rho = fp.circumradius_m

    def sweep(k: int) -> float:
        return 2.0 * rho * math.sin(math.pi / k / 4.0)

    k, s = m.headings, m.subcells
    assert m.bin_rad == pytest.approx(math.pi / k)
    assert m.sweep_error_m == pytest.approx(sweep(k))
    if k < MAX_HEADINGS:
        assert sweep(k) <= fp.max_sweep_error_m + 1e-12 < sweep(k - 1)
    else:  # the cap binds (the tractor): the actual, larger error is reported
        assert sweep(k) > fp.max_sweep_error_m and sweep(k - 1) > fp.max_sweep_error_m
    assert m.position_error_m == pytest.approx(res / s) and res / s <= fp.max_position_error_m + 1e-12
    assert s == 1 or res / (s - 1) > fp.max_position_error_m
    d = m.describe()
    assert (d["headings"], d["subcells"], d["length_m"]) == (k, s, fp.length_m)


def test_fewer_subcells_on_large_grids():
    m = FootprintMasks(np.zeros((1000, 1000), bool), Footprint(1.0, 0.5), 0.2, outside_free=True)
    assert m.subcells == math.isqrt(MAX_SUBCELL_COUNT // 1000**2) == 2
    assert m.flat.shape == ((2 * 1000 + 2) ** 2,) and not m.flat.any()


# -- obstacle cells --------------------------------------------------------------------------------


def test_obstacle_cells_are_lethal_cells_except_inflation_only():
    cost = np.ones((2, 4))
    lethal = np.zeros((2, 4), np.uint8)
    cost[0, :] = np.inf
    lethal[0] = [
        LethalReason.TRAVERSABILITY,
        LethalReason.INFLATION,
        LethalReason.INFLATION | LethalReason.HEIGHT_GAP,
        LethalReason.UNKNOWN,
    ]
    cost[1, 0] = np.nan  # unknown: not an obstacle
    got = obstacle_cells(_grid(cost, lethal=lethal))
    assert got.tolist() == [[True, False, True, True], [False, False, False, False]]
    # without a lethal layer every lethal cell is an obstacle
    assert obstacle_cells(_grid(cost)).tolist() == [[True, True, True, True], [False] * 4]


# -- the masks' guarantees (random grids, rectangles and poses) ------------------------------------


@st.composite
def _cases(draw):
    """(obstacles, footprint, resolution m, extra cells, seed, outside_free): sizes and bounds drawn in
    cells; the space beyond the grid an obstacle or free."""
    h, w = draw(st.integers(3, 10)), draw(st.integers(3, 10))
    res = draw(st.sampled_from([0.1, 0.25, 1.0]))
    fp = Footprint(
        length_m=draw(st.floats(0.2, 4.0)) * res,
        width_m=draw(st.floats(0.1, 3.0)) * res,
        margin_m=draw(st.sampled_from([0.0, 0.0, 0.3])) * res,
        max_sweep_error_m=draw(st.floats(0.03, 0.6)) * res,
        max_position_error_m=draw(st.floats(0.15, 1.5)) * res,
    )
    extra = draw(st.sampled_from([0.0, 0.0, 0.01, 0.2]))
    density = draw(st.sampled_from([0.03, 0.1, 0.25]))
    seed = draw(st.integers(0, 2**31))
    obs = np.random.default_rng(seed).random((h, w)) < density
    return obs, fp, res, extra, seed, draw(st.booleans())


def _random_points(rng: np.random.Generator, m: FootprintMasks, n: int) -> np.ndarray:
    """(n, 2) cell units in the closed grid; a third snapped to half sub-cells (sub-cell borders and
    centres, the grid's outer border included)."""
    h, w = m.shape
    uv = rng.uniform((0.0, 0.0), (w, h), (n, 2))
    snap = rng.random(n) < 1 / 3
    q = 2 * m.subcells
    uv[snap] = np.round(uv[snap] * q) / q
    return uv


def _random_yaws(rng: np.random.Generator, m: FootprintMasks, n: int) -> np.ndarray:
    """(n,) rad in [-2 pi, 2 pi]; a third on bin borders."""
    yaw = rng.uniform(-2 * math.pi, 2 * math.pi, n)
    edge = rng.random(n) < 1 / 3
    yaw[edge] = (rng.integers(-2 * m.headings, 2 * m.headings, int(edge.sum())) + 0.5) * m.bin_rad
    return yaw


def _body(fp: Footprint) -> tuple[float, float]:
    """The checked rectangle (grown by the margin), m."""
    return fp.length_m + 2 * fp.margin_m, fp.width_m + 2 * fp.margin_m


@settings(max_examples=40, deadline=None)
@given(_cases())
def test_masks_are_never_optimistic(case):
    """Whatever the masks call free -- a pose, a segment at its heading, a chord over a yaw range, a
    turn on the spot -- the exact rectangle there (dense poses) covers no obstacle cell (nor, unless the
    space beyond the grid is free, a cell beyond it)."""
    obs, fp, res, extra, seed, outside_free = case
    m = FootprintMasks(obs, fp, res, extra_cells=extra, outside_free=outside_free)
    length, width = _body(fp)
    rng = np.random.default_rng(seed + 1)
    h, w = obs.shape

    def clear(uv: np.ndarray, yaw: np.ndarray) -> np.ndarray:
        poses = np.column_stack([uv * res, yaw])
        return ~_touches(obs, poses, length, width, res, outside_free=outside_free)

    # poses at the bin of their yaw
    uv, yaw = _random_points(rng, m, 300), _random_yaws(rng, m, 300)
    assert [m.bin_of(float(a)) for a in yaw] == m.bins(yaw).tolist()
    free = m.points_free(uv, m.bits[m.bins(yaw)])
    assert clear(uv[free], yaw[free]).all()

    # segments at their heading: CellCosts.segments (batch) and CellCosts.segment (OMPL's) agree
    costs = CellCosts(np.ones((h, w)), footprint=m)
    p0 = _random_points(rng, m, 40)
    p1 = np.clip(p0 + rng.uniform(-3.0, 3.0, (40, 2)), 1e-3, np.array([w, h]) - 1e-3)
    _, ok = costs.segments(p0, p1)
    fast = [math.isfinite(costs.segment(*a, *b)) for a, b in zip(p0, p1, strict=True)]
    assert ok.tolist() == fast
    t = np.linspace(0.0, 1.0, 151)
    for a, b in zip(p0[ok], p1[ok], strict=True):
        heading = math.atan2(b[1] - a[1], b[0] - a[0])
        assert clear(a + t[:, None] * (b - a), np.full(len(t), heading)).all()

    # chords of a curve: every position along the chord at every yaw of the (widened) turn
    y0 = rng.uniform(-math.pi, math.pi, 40)
    y1 = y0 + rng.uniform(-0.6, 0.6, 40)
    widen = float(rng.uniform(0.0, 0.4))
    p1 = np.clip(p0 + rng.uniform(-1.0, 1.0, (40, 2)), 1e-3, np.array([w, h]) - 1e-3)
    _, ok = costs.segments(p0, p1, yaw0=y0, yaw1=y1, widen_rad=widen)
    tc = np.linspace(0.0, 1.0, 21)
    for a, b, ya, yb in zip(p0[ok], p1[ok], y0[ok], y1[ok], strict=True):
        ys = np.linspace(min(ya, yb) - widen, max(ya, yb) + widen, 41)
        pts = np.repeat(a + tc[:, None] * (b - a), len(ys), axis=0)
        assert clear(pts, np.tile(ys, len(tc))).all()

    # turns on the spot at a vertex, from prev -> vertex to vertex -> next, the shorter way
    vert = _random_points(rng, m, 80)
    prev = vert - rng.uniform(-2.0, 2.0, (80, 2))
    nxt = vert + rng.uniform(-2.0, 2.0, (80, 2))
    ok = costs.turns(prev, vert, nxt)
    for a, v, c in zip(prev[ok], vert[ok], nxt[ok], strict=True):
        h0, h1 = math.atan2(v[1] - a[1], v[0] - a[0]), math.atan2(c[1] - v[1], c[0] - v[0])
        turn = float(np.angle(np.exp(1j * (h1 - h0))))
        ys = h0 + turn * np.linspace(0.0, 1.0, max(2, math.ceil(abs(turn) / math.radians(0.5)) + 1))
        assert clear(np.repeat(v[None], len(ys), 0), ys).all()

    # turning at any heading, or at some heading
    every = np.radians(np.arange(0.0, 180.0, 0.5))
    for v in vert:
        body = clear(np.repeat(v[None], len(every), 0), every)
        if m.point_turn_free(*v, every=True):
            assert body.all()
        if m.point_turn_free(*v, every=False):
            assert body.any()  # a free bin is >= 180/64 deg wide: some sample lies in it


@settings(max_examples=40, deadline=None)
@given(_cases())
def test_masks_are_conservative_by_a_bounded_margin(case):
    """A pose whose rectangle is farther than sqrt(2) (p + e + x) + e from every obstacle cell is free
    (p = res / S, e the sweep error, x the extra growth, all in cells): the positions of a sub-cell
    are at most sqrt(2) p apart; the bin's centre heading moves the body by at most e, and growing
    its half-sizes by e + x moves its corners by sqrt(2) (e + x). Unless the space beyond the grid is
    free, its cells count as obstacle cells."""
    obs, fp, res, extra, seed, outside_free = case
    m = FootprintMasks(obs, fp, res, extra_cells=extra, outside_free=outside_free)
    length, width = _body(fp)
    rng = np.random.default_rng(seed + 2)
    uv, yaw = _random_points(rng, m, 300), _random_yaws(rng, m, 300)
    e = m.sweep_error_m / res
    d = (SQRT2 * (1.0 / m.subcells + e + extra) + e + 1e-6) * res
    kw = {"outside_free": outside_free}
    far = ~_touches(obs, np.column_stack([uv * res, yaw]), length + 2 * d, width + 2 * d, res, **kw)
    free = m.points_free(uv, m.bits[m.bins(yaw)])
    assert free[far].all()
    # the same at every heading (1 deg apart: between samples the grown body moves by < step)
    every = np.radians(np.arange(0.0, 180.0, 1.0))
    step = 2.0 * math.hypot(length / 2 + d, width / 2 + d) * math.sin(math.radians(0.25))
    for v in uv[far][:20]:
        poses = np.column_stack([np.repeat(v[None] * res, len(every), 0), every])
        if not _touches(obs, poses, length + 2 * (d + step), width + 2 * (d + step), res, **kw).any():
            assert m.point_turn_free(*v, every=True)


def test_masks_block_exactly_the_poses_near_one_obstacle():
    """One obstacle cell, an axis-aligned body: free exactly where the grown body misses the cell."""
    obs = np.zeros((9, 9), bool)
    obs[4, 4] = True  # the square [4, 5] x [4, 5]
    fp = Footprint(2.0, 1.0, max_sweep_error_m=0.01, max_position_error_m=0.25)
    m = FootprintMasks(obs, fp, 1.0, outside_free=True)  # the obstacle alone (the edge: below)
    assert m.subcells == 4 and m.headings == MAX_HEADINGS
    # at yaw 0 the body spans u +- 1 (+ e), v +- 0.5 (+ e); sub-cell centres along v = 4.5 + 0.125
    u = np.arange(0.125, 9.0, 0.25)
    free = m.points_free(np.column_stack([u, np.full(len(u), 4.625)]), m.bits[0])
    # blocked when [u - 1 - e, u + 1 + e] widened by the sub-cell (1/8 each side) meets [4, 5]
    e = m.sweep_error_m
    expect = (u + 1 + e + 0.125 < 4) | (u - 1 - e - 0.125 > 5)
    assert free.tolist() == expect.tolist()
    # lengthwise the body reaches the obstacle farther than across: at yaw 90 deg, u = 2.875 is free
    assert not m.points_free(np.array([[2.875, 4.625]]), m.bits[0])[0]
    assert m.points_free(np.array([[2.875, 4.625]]), m.bits[m.bin_of(math.pi / 2)])[0]
    # a point on a sub-cell border lies in both closed squares: the free one (left) will do
    assert m.points_free(np.array([[2.75, 4.625], [2.75 + 1e-6, 4.625]]), m.bits[0]).tolist() == [True, False]


def test_the_grids_edge_is_an_obstacle_for_the_body_unless_the_outside_is_free():
    """The body never leaves the grid: beyond the edge counts as obstacle cells (closed squares, so a
    body touching the edge is blocked too), unless ``outside_free``; the padding ring agrees."""
    fp = Footprint(2.0, 1.0, max_sweep_error_m=0.01, max_position_error_m=0.25)
    walled = FootprintMasks(np.zeros((9, 9), bool), fp, 1.0)
    open_ = FootprintMasks(np.zeros((9, 9), bool), fp, 1.0, outside_free=True)
    assert not open_.flat.any() and open_.some_heading_free().all()
    # at yaw 0 the body spans u +- 1 (+ e): blocked when it comes within a sub-cell of the edge
    u = np.arange(0.125, 9.0, 0.25)
    e = walled.sweep_error_m
    free = walled.points_free(np.column_stack([u, np.full(len(u), 4.625)]), walled.bits[0])
    assert free.tolist() == ((u - 1 - e - 0.125 > 0) & (u + 1 + e + 0.125 < 9)).tolist()
    assert open_.points_free(np.column_stack([u, np.full(len(u), 4.625)]), open_.bits[0]).all()
    # across the edge the narrow side fits: at yaw 90 deg u = 0.875 is free, at yaw 0 not
    assert walled.points_free(np.array([[0.875, 4.625]]), walled.bits[walled.bin_of(math.pi / 2)])[0]
    assert not walled.points_free(np.array([[0.875, 4.625]]), walled.bits[0])[0]
    ring = walled.flat.reshape(4 * 9 + 2, 4 * 9 + 2)
    assert (ring[0] == walled.full).all() and (ring[:, -1] == walled.full).all()
    assert walled.blocking(0.875, 4.625) == "leaves the grid"
    assert walled.blocking(4.5, 4.5) == "touches an obstacle"  # neither here: the default wording
    obs = np.zeros((9, 9), bool)
    obs[4, 1] = True
    assert FootprintMasks(obs, fp, 1.0).blocking(0.875, 4.625) == "touches an obstacle or leaves the grid"
    assert open_.blocking(0.875, 4.625) == "touches an obstacle"


def test_plan_keeps_the_body_on_the_grid_unless_unknown_cells_may_be_entered():
    """A start whose body sticks out at every heading is refused with the remedies; with a tolerance
    it moves to where the body turns freely; with an unknown cost the body may hang over the edge.
    The planned body stays on the grid (every pose along the path and its turns)."""
    grid = _grid(np.ones((24, 60)), res=0.25)  # 15 x 6 m
    kw = {"vehicle": LONG, "seed": 1, "with_profile": False, "smoothing": FAST}
    with pytest.raises(InputError, match=r"leaves the grid at every heading.*tolerance_m.*unknown_cost"):
        plan(grid, (0.4, 3.0), (12.0, 3.0), **kw)
    p = plan(grid, (0.4, 3.0), (12.0, 3.0), tolerance_m=2.0, **kw)
    assert p.ok and p.statistics["snapped"]["start"]["used"][0] >= 1.5  # the 3 m body turns there
    swept = _swept(p.poses, on_the_spot=True)
    assert not _touches(np.zeros((24, 60), bool), swept, 3.0, 1.0, 0.25, outside_free=False).any()
    loose = plan(grid, (0.4, 3.0), (12.0, 3.0), unknown_cost=2.0, **kw)
    assert loose.ok and loose.poses[0, 0] == 0.4


@pytest.mark.parametrize(("v", "toward"), [(3.2, 1.0), (5.8, -1.0)])
def test_chords_are_checked_over_the_widened_yaw_range(v, toward):
    """A chord at yaw 0 below (above) an obstacle: clear at its own yaw, but not once the yaw range
    is widened towards the obstacle by 0.6 rad, where the body's front end enters the obstacle."""
    obs = np.zeros((9, 9), bool)
    obs[4, 4] = True  # the square [4, 5] x [4, 5]
    fp = Footprint(3.0, 0.4, max_sweep_error_m=0.02, max_position_error_m=0.25)
    costs = CellCosts(np.ones((9, 9)), footprint=FootprintMasks(obs, fp, 1.0))
    p0, p1, zero = np.array([[3.0, v]]), np.array([[3.2, v]]), np.zeros(1)
    assert costs.segments(p0, p1, yaw0=zero, yaw1=zero)[1][0]
    assert _touches(obs, np.array([[3.2, v, 0.6 * toward]]), 3.0, 0.4, 1.0)[0]
    assert not costs.segments(p0, p1, yaw0=zero, yaw1=zero, widen_rad=0.6)[1][0]


# -- memoisation ----------------------------------------------------------------------------------


def test_masks_are_memoised_on_the_obstacles_content():
    obs = np.random.default_rng(3).random((6, 8)) < 0.2
    fp = Footprint(1.0, 0.5)
    free = {"outside_free": True}  # (a 1.6 x 1.2 m grid: the edge would block the body everywhere)
    a = footprint_masks(obs, fp, 0.2, **free)
    assert footprint_masks(obs.copy(), fp, 0.2, **free) is a
    assert footprint_masks(obs.astype(np.uint8), fp, 0.2, **free) is a  # same cells, another dtype
    changed = obs.copy()
    changed[0, 0] = ~changed[0, 0]
    others = [
        footprint_masks(changed, fp, 0.2, **free),
        footprint_masks(obs.reshape(8, 6), fp, 0.2, **free),  # same bits, another shape
        footprint_masks(obs, Footprint(1.0, 0.6), 0.2, **free),
        footprint_masks(obs, fp, 0.25, **free),
        footprint_masks(obs, fp, 0.2, extra_cells=0.01, **free),
        footprint_masks(obs, fp, 0.2),  # the edge an obstacle
    ]
    assert all(o is not a for o in others) and len({id(o) for o in others}) == len(others)
    assert not np.array_equal(others[0].flat, a.flat) and not np.array_equal(others[-1].flat, a.flat)
    # only the last few are kept
    assert len(others) > _CACHE_SIZE and footprint_masks(obs, fp, 0.2, **free) is not a
    assert footprint_masks(obs, fp, 0.2) is others[-1]


# -- plan(..., footprint=...) end to end ----------------------------------------------------------


def test_the_body_turns_the_corner_clear_of_the_wall():
    cost = np.ones((40, 40))
    cost[0:25, 16:24] = np.inf  # a wall block from the bottom edge: x 4-6 m, y 0-6.25 m
    grid = _grid(cost)
    kw = {"vehicle": LONG, "time_limit_s": 0.5, "seed": 1, "smoothing": FAST, "with_profile": False}
    point = plan(grid, (2.0, 2.0), (8.0, 2.0), footprint="point", **kw)
    body = plan(grid, (2.0, 2.0), (8.0, 2.0), **kw)  # footprint="vehicle", the default
    assert point.ok and body.ok, (point.reason, body.reason)
    # the centre line hugs the wall's corner: the body sweeps over the wall
    assert _body_hits(grid, point.poses, LONG, on_the_spot=True) > 0
    assert _body_hits(grid, body.poses, LONG, on_the_spot=True) == 0
    assert body.poses[:, 1].max() > point.poses[:, 1].max()
    # the cost stays the centre line's (uniform cost 1: the length)
    assert body.cost == pytest.approx(body.length_m)
    st_fp = body.statistics["footprint"]
    assert (st_fp["length_m"], st_fp["width_m"]) == (3.0, 1.0) and st_fp["headings"] > 4
    assert "footprint" not in point.statistics


@pytest.mark.parametrize("end", ["start", "goal"])
def test_an_end_where_the_body_fits_at_no_heading_is_invalid(end):
    cost = np.ones((40, 40))
    cost[18:23, 18:23] = np.inf
    cost[20, 20:] = 1.0  # a one-cell corridor from the right edge to the middle of the block
    grid = _grid(cost)
    pocket, out = (5.125, 5.125), (4.0, 1.0)  # out: the 3 m body fits along the bottom edge
    s, g = (pocket, out) if end == "start" else (out, pocket)
    kw = {"vehicle": LONG, "time_limit_s": 0.3, "seed": 1, "smoothing": FAST, "with_profile": False}
    p = plan(grid, s, g, raise_on_invalid=False, **kw)
    status = PlanStatus.INVALID_START if end == "start" else PlanStatus.INVALID_GOAL
    assert p.status is status and not p.ok
    assert "3 x 1 m footprint touches an obstacle at every heading" in p.reason
    assert p.reason.startswith(f"{end} (5.125, 5.125)")
    with pytest.raises(InputError, match="footprint touches an obstacle"):
        plan(grid, s, g, **kw)
    # the centre line alone reaches the pocket through the corridor
    assert plan(grid, s, g, footprint="point", **kw).ok


def test_a_gap_narrower_than_the_body_walls_the_goal_off_for_it():
    cost = np.ones((48, 40))
    cost[22:26, :] = np.inf
    cost[22:26, 18:21] = 1.0  # a gap 0.75 m wide in a 1 m thick wall: the 1 m wide body cannot pass
    grid = _grid(cost)
    kw = {"vehicle": LONG, "time_limit_s": 0.3, "seed": 1, "smoothing": FAST, "with_profile": False}
    p = plan(grid, (2.0, 2.0), (8.0, 10.0), **kw)
    assert p.status is PlanStatus.NO_PATH
    assert p.reason == "the goal is walled off for the body: no cells where it fits connect it to the start"
    assert plan(grid, (2.0, 2.0), (8.0, 10.0), footprint="point", **kw).ok


def test_a_gap_wider_than_the_body_passes_it_lengthwise():
    """A 2 m gap: wider than the 1 m width, narrower than the 3 m length and than the 3.16 m circle
    round the body (a disk model would wall it off)."""
    cost = np.ones((48, 40))
    cost[22:26, :] = np.inf  # the wall, y 5.5-6.5 m
    cost[22:26, 16:24] = 1.0  # the gap, x 4-6 m
    grid = _grid(cost)
    p = plan(grid, (3.0, 2.0), (7.0, 10.0), vehicle=LONG, time_limit_s=0.5, seed=1, smoothing=FAST)
    assert p.ok, p.reason
    assert _body_hits(grid, p.poses, LONG, on_the_spot=True) == 0
    body = _swept(p.poses, on_the_spot=True)
    in_gap = (body[:, 1] > 5.5 - 1.5) & (body[:, 1] < 6.5 + 1.5)  # the body's centre near the wall
    assert in_gap.any()
    # in the gap the long side is closer to the gap's axis (y) than to the wall (x)
    assert np.all(np.abs(np.sin(body[in_gap, 2])) > math.sin(math.radians(45)))


def test_a_car_body_clears_the_block():
    fk = load_vehicle("forklift")  # 3.2 x 1.3 m, R = 2.2 m, Reeds-Shepp
    cost = np.ones((48, 48))
    cost[0:26, 20:28] = np.inf  # a block from the bottom edge: x 5-7 m, y 0-6.5 m
    grid = _grid(cost)
    kw = {"vehicle": fk, "time_limit_s": 1.0, "seed": 1, "planner": "rrtconnect", "with_profile": False}
    s, g = (2.0, 2.0, math.pi / 2), (10.0, 2.0, -math.pi / 2)
    point = plan(grid, s, g, footprint="point", smoothing=FAST, **kw)
    body = plan(grid, s, g, smoothing=FAST, **kw)
    assert point.ok and body.ok, (point.reason, body.reason)
    assert _body_hits(grid, point.poses, fk, on_the_spot=False) > 0
    assert _body_hits(grid, body.poses, fk, on_the_spot=False) == 0
    # a goal whose yaw puts the body on the block is invalid at that yaw, not at another
    p = plan(grid, s, (6.0, 7.5, math.pi / 2), raise_on_invalid=False, **kw)
    assert p.status is PlanStatus.INVALID_GOAL
    assert "3.2 x 1.3 m footprint touches an obstacle at that yaw" in p.reason
    assert plan(grid, s, (6.0, 7.5, 0.0), raise_on_invalid=False, **kw).status is not PlanStatus.INVALID_GOAL


def test_plan_checks_the_footprint_argument():
    grid = _grid(np.ones((10, 10)))
    with pytest.raises(InputError, match=r"footprint must be 'vehicle', 'point' or a planner\.Footprint"):
        plan(grid, (0.5, 0.5), (2.0, 2.0), vehicle="rover", footprint="disk")
    with pytest.raises(InputError, match=r"Footprint\.width_m"):
        plan(grid, (0.5, 0.5), (2.0, 2.0), vehicle="rover", footprint=Footprint(1.0, 0.0))
