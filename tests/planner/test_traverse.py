"""Exact cell traversal: lengths, cells, the validity rule, and the fast single-segment path."""

from __future__ import annotations

import math
from collections import Counter

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from planner import CellCosts, traverse

coord = st.floats(0.0, 12.0, allow_nan=False, allow_infinity=False)


@settings(max_examples=30, deadline=None)
@given(coord, coord, coord, coord)
def test_pieces_match_dense_sampling(u0, v0, u1, v1):
    p0, p1 = np.array([u0, v0]), np.array([u1, v1])
    tr = traverse(p0[None], p1[None])
    length = float(np.hypot(*(p1 - p0)))
    assert tr.length.sum() == pytest.approx(length, abs=1e-9)
    assert np.all(np.diff(tr.t0) >= 0) and np.all(tr.t1 >= tr.t0)
    # the share of dense samples per cell equals each piece's share of the length
    ts = (np.arange(20000) + 0.5) / 20000
    cells = Counter(map(tuple, np.floor((p0 + ts[:, None] * (p1 - p0))[:, ::-1]).astype(int).tolist()))
    for r, c, piece in zip(tr.row, tr.col, tr.length, strict=True):
        assert cells[(r, c)] / len(ts) * length == pytest.approx(piece, abs=2e-3 * max(1.0, length))
    assert sum(cells.values()) == sum(cells[(r, c)] for r, c in set(zip(tr.row, tr.col, strict=True)))


def test_batch_keeps_segments_apart():
    p0 = np.array([[0.5, 0.5], [3.2, 1.1], [2.0, 2.0]])
    p1 = np.array([[4.5, 0.5], [1.2, 3.7], [2.0, 2.0]])
    tr = traverse(p0, p1)
    for k in range(3):
        assert tr.length[tr.seg == k].sum() == pytest.approx(np.hypot(*(p1[k] - p0[k])))
    # the zero-length segment has one piece, in its own cell
    assert (tr.row[tr.seg == 2], tr.col[tr.seg == 2]) == ([2], [2])


def test_cost_is_line_integral():
    cost = np.array([[1.0, 3.0], [2.0, 5.0]])
    cc = CellCosts(cost)
    # from the middle of cell (0, 0) to the middle of cell (0, 1): half in each
    c, ok = cc.segments(np.array([[0.5, 0.5]]), np.array([[1.5, 0.5]]))
    assert ok[0] and c[0] == pytest.approx(0.5 * 1.0 + 0.5 * 3.0)
    assert cc.segment(0.5, 0.5, 1.5, 0.5) == pytest.approx(2.0)
    # a diagonal through the vertex: half in (0, 0), half in (1, 1)
    assert cc.segment(0.5, 0.5, 1.5, 1.5) == pytest.approx(math.sqrt(2) / 2 * (1.0 + 5.0))


def test_no_squeezing_between_diagonal_obstacles():
    cost = np.ones((2, 2))
    cost[0, 1] = cost[1, 0] = np.inf
    cc = CellCosts(cost)
    assert math.isinf(cc.segment(0.5, 0.5, 1.5, 1.5))
    _, ok = cc.segments(np.array([[0.5, 0.5]]), np.array([[1.5, 1.5]]))
    assert not ok[0]
    # one free side is not enough either: the vertex touches both
    cost[1, 0] = 1.0
    assert math.isinf(CellCosts(cost).segment(0.5, 0.5, 1.5, 1.5))


def test_grid_lines_and_borders_touch_both_sides():
    cost = np.ones((3, 3))
    cost[0, 0] = np.inf
    cc = CellCosts(cost)
    # running up the line u = 1, beside the lethal cell (0, 0)
    assert math.isinf(cc.segment(1.0, 0.2, 1.0, 2.5))
    assert math.isfinite(cc.segment(1.5, 0.2, 1.5, 2.5))
    # an endpoint on the border of the lethal cell
    assert math.isinf(cc.segment(1.0, 0.5, 2.5, 0.5))
    # leaving the grid
    assert math.isinf(cc.segment(2.5, 2.5, 3.5, 2.5))
    assert not cc.point_valid(np.array([[-0.1, 1.0], [0.5, 0.5], [1.5, 1.5]])).tolist()[0]
    assert cc.point_valid(np.array([[1.5, 1.5]]))[0]


def test_unknown_cells_follow_the_policy():
    cost = np.ones((1, 3))
    cost[0, 1] = np.nan
    assert math.isinf(CellCosts(cost).segment(0.5, 0.5, 2.5, 0.5))
    assert CellCosts(cost, unknown_cost=4.0).segment(0.5, 0.5, 2.5, 0.5) == pytest.approx(0.5 + 4.0 + 0.5)


@pytest.mark.parametrize("dtype", [np.float32, np.float64])
def test_single_segment_path_agrees_with_batch(dtype):
    rng = np.random.default_rng(7)
    cost = rng.uniform(1, 3, (30, 30)).astype(dtype)
    cost[rng.random((30, 30)) < 0.15] = np.inf
    cc = CellCosts(cost)
    for k in range(1000):
        kind = k % 4
        if kind == 0:
            p0, p1 = rng.uniform(0, 30, 2), rng.uniform(0, 30, 2)
        elif kind == 1:  # cell centres: diagonals through vertices
            p0, p1 = rng.integers(0, 30, 2) + 0.5, rng.integers(0, 30, 2) + 0.5
        elif kind == 2:  # grid vertices and lines
            p0 = rng.integers(0, 30, 2) * 1.0
            p1 = p0 + rng.integers(-3, 4, 2)
        else:
            p0, p1 = rng.integers(0, 60, 2) * 0.5, rng.integers(0, 60, 2) * 0.5
        batch, ok = cc.segments(p0[None], p1[None])
        single = cc.segment(*p0, *p1)
        assert ok[0] == math.isfinite(single), (p0, p1)
        if ok[0]:
            assert single == pytest.approx(batch[0], rel=1e-9, abs=1e-12)


@settings(max_examples=80, deadline=None)
@given(n=st.integers(1, 200), seed=st.integers(0, 2**16), ties=st.booleans())
def test_the_breakpoints_sort_as_lexsort_does(n, seed, ties):
    """The fast order (by t, then a stable radix sort by segment) gives lexsort's (segment, t) sequence,
    equal t included."""
    from planner._traverse import _by_segment_then_t

    rng = np.random.default_rng(seed)
    seg = np.concatenate([np.arange(n), np.arange(n), np.sort(rng.integers(0, n, 3 * n))])
    t = np.concatenate([np.zeros(n), np.ones(n), rng.random(3 * n)])
    if ties:
        t = np.round(t * 4) / 4
    order, expect = _by_segment_then_t(seg, t, n), np.lexsort((t, seg))
    assert np.array_equal(seg[order], seg[expect]) and np.array_equal(t[order], t[expect])
