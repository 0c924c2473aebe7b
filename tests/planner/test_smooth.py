"""Post-processing never raises the cost and never enters an invalid cell."""

from __future__ import annotations

import numpy as np
import pytest

from costmap import CostGrid
from planner import CellCosts, Footprint, SmoothParams, footprint_masks, grid_optimum, smooth_polyline
from planner._smooth import (
    _STALL,
    RIVAL_MARGIN,
    _densify,
    _relax,
    _relax_pass,
    _shortcut,
    _stride,
    shortcut_curved,
)


def _random_valid_polyline(costs: CellCosts, rng: np.random.Generator, n: int) -> np.ndarray:
    """A random walk through valid cells (each step checked exactly)."""
    h, w = costs.shape
    pts = [np.array([w / 2, h / 2]) + rng.uniform(-0.4, 0.4, 2)]
    while len(pts) < n:
        q = pts[-1] + rng.normal(0, 2.5, 2)
        if costs.segments(pts[-1][None], q[None])[1][0]:
            pts.append(q)
    return np.array(pts)


@pytest.mark.parametrize("seed", range(5))
def test_never_costlier_never_invalid(seed):
    rng = np.random.default_rng(seed)
    cost = 1.0 + 4.0 * rng.random((40, 40))
    cost[rng.random((40, 40)) < 0.12] = np.inf
    cost[18:22, 18:22] = 1.0  # the walk starts in free cells
    costs = CellCosts(cost)
    raw = _random_valid_polyline(costs, rng, 25)
    before, ok = costs.polyline(raw)
    assert ok
    out = smooth_polyline(costs, raw, SmoothParams(max_sweeps=100))
    after, ok = costs.polyline(out)
    assert ok and after <= before * (1 + 1e-9)
    np.testing.assert_array_equal(out[0], raw[0])
    np.testing.assert_array_equal(out[-1], raw[-1])


def test_straightens_a_detour_on_uniform_ground():
    costs = CellCosts(np.ones((20, 20)))
    zigzag = np.array([[1.5, 1.5], [5.0, 9.0], [9.0, 2.0], [14.0, 12.0], [18.5, 1.5]])
    out = smooth_polyline(costs, zigzag)
    assert costs.polyline(out)[0] == pytest.approx(17.0, abs=1e-6)  # the straight line


def test_keeps_round_an_obstacle_corner():
    cost = np.ones((20, 20))
    cost[0:15, 9:11] = np.inf
    costs = CellCosts(cost)
    around = np.array([[2.5, 2.5], [2.5, 17.0], [17.5, 17.0], [17.5, 2.5]])
    out = smooth_polyline(costs, around)
    c, ok = costs.polyline(out)
    assert ok and c < costs.polyline(around)[0]
    # taut round the wall's end (9..11, 15): at least the length through its corners
    assert c >= np.hypot(9 - 2.5, 15 - 2.5) + 2 + np.hypot(17.5 - 11, 15 - 2.5) - 1e-6


def test_curved_shortcut_only_takes_cheaper_connections():
    v = np.array([[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [2.0, 0.0, 0.0], [3.0, 0.0, 0.0]])

    def connect(a, b):  # straight-line cost, except that (0 -> 3) is invalid
        return np.inf if a[0] == 0.0 and b[0] == 3.0 else float(np.hypot(*(b[:2] - a[:2])))

    out = shortcut_curved(v, connect)
    assert out[:, 0].tolist() == [0.0, 2.0, 3.0]


def _relax_every_vertex(costs: CellCosts, p: np.ndarray, params: SmoothParams) -> np.ndarray:
    """The relaxation without the active set: every vertex examined in every sweep."""
    p = _densify(p, params.spacing)
    seg = costs.segments(p[:-1], p[1:])[0]
    step, sweeps = params.step, 0
    while step >= params.min_step and sweeps < params.max_sweeps:
        before = float(seg.sum())
        for parity in range(_stride(costs)):
            _relax_pass(costs, p, seg, step, parity, np.ones(len(p), bool))
        sweeps += 1
        if before - float(seg.sum()) <= _STALL * before:
            step *= 0.5
    return p


@pytest.mark.parametrize(("seed", "body"), [(0, False), (1, False), (2, True), (3, True)])
def test_the_active_set_changes_nothing(seed, body):
    rng = np.random.default_rng(seed)
    cost = 1.0 + 4.0 * rng.random((40, 40))
    cost[rng.random((40, 40)) < 0.05] = np.inf
    cost[16:24, 16:24] = 1.0
    masks = footprint_masks(np.isinf(cost), Footprint(0.6, 0.3), 0.25) if body else None
    costs = CellCosts(cost, footprint=masks)
    if body:  # the grid optimum's cell centres: valid for the body, turns included
        grid = CostGrid(np.zeros(2), 0.25, {"cost": cost})
        ref = grid_optimum(grid, np.array([4.1, 4.1]), np.array([5.9, 5.9]), connectivity=8, footprint=masks)
        raw = ref.xy[1:-1] / 0.25
    else:
        raw = _random_valid_polyline(costs, rng, 12)
    assert costs.polyline(raw)[1] and len(raw) >= 4
    params = SmoothParams(max_sweeps=10_000)
    expected = _relax_every_vertex(costs, raw.copy(), params)
    np.testing.assert_array_equal(_relax(costs, raw.copy(), params, np.inf), expected)


def test_the_budget_is_counted_not_timed():
    rng = np.random.default_rng(7)
    cost = 1.0 + 4.0 * rng.random((40, 40))
    costs = CellCosts(cost)
    raw = _random_valid_polyline(costs, rng, 25)
    a = smooth_polyline(costs, raw, SmoothParams(max_sweeps=5))
    b = smooth_polyline(costs, raw, SmoothParams(max_sweeps=5))
    np.testing.assert_array_equal(a, b)
    longer = smooth_polyline(costs, raw, SmoothParams(max_sweeps=200))
    assert costs.polyline(longer)[0] <= costs.polyline(a)[0] * (1 + 1e-12)
    for bad in ({"max_sweeps": -1}, {"max_sweeps": 2.5}, {"max_sweeps": True}, {"time_limit_s": 0.0}):
        with pytest.raises(ValueError, match="SmoothParams"):
            SmoothParams(**bad).validate()
    SmoothParams(time_limit_s=None).validate()


def test_a_path_far_above_its_rival_is_only_shortcut():
    rng = np.random.default_rng(8)
    costs = CellCosts(1.0 + 4.0 * rng.random((40, 40)))
    raw = _random_valid_polyline(costs, rng, 25)
    full = smooth_polyline(costs, raw)
    cut = _shortcut(costs, raw)
    far = smooth_polyline(costs, raw, rival_cost=costs.polyline(cut)[0] / 2.0)
    np.testing.assert_array_equal(far, cut)  # more than RIVAL_MARGIN above: not relaxed
    near = smooth_polyline(costs, raw, rival_cost=costs.polyline(cut)[0] / (1.0 + RIVAL_MARGIN / 2))
    np.testing.assert_array_equal(near, full)
