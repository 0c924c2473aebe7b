"""2-D vehicles with a body: the turn-move-turn SE(2) search (``planner._ompl``), its scalar turn check,
the reference's turn groups (``planner._reference``) and plans through passages narrower than the
circle round the body (docs/planner.md, "Footprint")."""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest
from test_footprint import LONG, _body_hits, _grid, _swept

from costmap import CostGrid
from perception import InputError, load_vehicle
from planner import (
    CellCosts,
    Footprint,
    FootprintMasks,
    SmoothParams,
    footprint_masks,
    grid_optimum,
    obstacle_cells,
    plan,
    random_cost_grid,
)
from planner._ompl import solve_ompl
from planner._ompl_core import _Problem
from planner._reference import _turn_groups, grid_offsets

FAST = SmoothParams(max_sweeps=60)


def _gap_grid() -> CostGrid:
    """docs/planner.md's reproducer: a 1 m thick wall (y 5.5-6.5 m) with a 2 m gap (x 4-6 m); the
    3 x 1 m body (circle 3.16 m) passes it lengthwise only."""
    cost = np.ones((48, 40))
    cost[22:26, :] = np.inf
    cost[22:26, 16:24] = 1.0
    return _grid(cost)


def _hairpin() -> CostGrid:
    """Two lanes 2.6 m wide (wider than the 1.6 m body, narrower than its 3.4 m circle), each with a
    14 degree dogleg, joined by a 7 x 9 m turning area; 0.2 m cells."""
    res = 0.2
    h, w = 60, 120
    y, x = (np.indices((h, w)) + 0.5) * res
    lane = np.array(
        [(0.5, 3.0), (8, 3.0), (12, 4.0), (17, 4.0), (17, 9.0), (12, 9.0), (8, 10.0), (0.5, 10.0)]
    )
    free = (x >= 15.5) & (x <= 22.5) & (y >= 2.0) & (y <= 11.0)
    for a, b in itertools.pairwise(lane):
        d = b - a
        t = np.clip(((x - a[0]) * d[0] + (y - a[1]) * d[1]) / (d @ d), 0.0, 1.0)
        free |= np.hypot(x - a[0] - t * d[0], y - a[1] - t * d[1]) <= 1.3
    return CostGrid([0.0, 0.0], res, {"cost": np.where(free, 1.0, np.inf).astype(np.float32)})


def _max_turn_deg(poses: np.ndarray) -> float:
    """Largest turn on the spot at an inner vertex of a 2-D plan, degrees."""
    turn = np.angle(np.exp(1j * np.diff(poses[:-1, 2])))
    return float(np.degrees(np.abs(turn)).max()) if len(turn) else 0.0


# -- the turn check --------------------------------------------------------------------------------


def _random_masks(seed: int) -> FootprintMasks:
    rng = np.random.default_rng(seed)
    obs = rng.random((24, 28)) < 0.02
    return FootprintMasks(obs, Footprint(float(rng.uniform(0.5, 2.0)), float(rng.uniform(0.2, 0.8))), 0.25)


@pytest.mark.parametrize("seed", range(4))
def test_the_scalar_turn_check_is_the_batch_rule_never_more_lenient(seed):
    m = _random_masks(seed)
    rng = np.random.default_rng(100 + seed)
    n = 400
    uv = rng.uniform((0.0, 0.0), (28.0, 24.0), (n, 2))
    uv[: n // 4] = np.round(uv[: n // 4] * m.subcells) / m.subcells  # on sub-cell corners
    y0 = rng.uniform(-2 * math.pi, 2 * math.pi, n)
    y1 = y0 + rng.uniform(-math.pi, math.pi, n)
    y1[: n // 8] = y0[: n // 8] + math.pi  # half turns
    fast = np.array([m.turn_free(*p, a, b) for p, a, b in zip(uv, y0, y1, strict=True)])
    batch = m.points_free(uv, m.sweep_masks(y0, y1))
    assert not (fast & ~batch).any()  # never more lenient
    inner = np.all(np.abs(uv * m.subcells - np.round(uv * m.subcells)) > 1e-6, axis=1)
    assert np.array_equal(fast[inner], batch[inner]) and fast[inner].any() and (~fast[inner]).any()
    # a turn of 0 is the bin of the yaw
    same = np.array([m.turn_free(*p, a, a) for p, a in zip(uv, y0, strict=True)])
    assert np.array_equal(same[inner], m.points_free(uv, m.bits[m.bins(y0)])[inner])


@pytest.mark.parametrize("seed", range(3))
def test_a_turn_via_the_vertex_yaw_sweeps_every_bin_of_the_direct_turn(seed):
    """The soundness of the positions-only output: incoming heading -> state yaw -> outgoing heading
    (each the shorter way, widened by 1e-9 rad) sweeps at least the bins of the direct turn, angles on
    bin borders included."""
    m = _random_masks(seed)
    rng = np.random.default_rng(200 + seed)
    n = 3000
    a = rng.uniform(-math.pi, math.pi, (3, n))
    border = rng.random((3, n)) < 0.3
    a[border] = (rng.integers(-2 * m.headings, 2 * m.headings, int(border.sum())) + 0.5) * m.bin_rad
    h_in, yaw, h_out = a
    via = m.sweep_masks(h_in, yaw, 1e-9) | m.sweep_masks(yaw, h_out, 1e-9)
    direct = m.sweep_masks(h_in, h_out)
    assert np.all((direct & ~via) == 0)


# -- the OMPL problem ------------------------------------------------------------------------------


def test_a_motion_turns_at_both_ends_and_drives_forward():
    cost = np.ones((40, 40))
    cost[0:16, 19:21] = np.inf  # a post from the bottom edge: x 4.75-5.25 m, y 0-4 m
    grid = _grid(cost)
    m = footprint_masks(obstacle_cells(grid), Footprint.of(LONG), grid.resolution_m)
    costs = CellCosts(cost, footprint=m)
    a, b = (10.0, 20.0), (20.0, 20.0)  # cell units: y = 5 m, x 2.5 -> 5 m, the body clear of the post
    seg = costs.segment(*a, *b)
    assert math.isfinite(seg)
    far = ((2.0, 36.0), (38.0, 36.0))  # start and goal away from the motion
    prob = _Problem(costs, "turn_move_turn", 0.0, endpoints=far)
    at_goal = _Problem(costs, "turn_move_turn", 0.0, endpoints=(far[0], b))
    try:

        def cost_of(ya: float, yb: float, p: tuple = a, q: tuple = b, pr: _Problem = prob) -> float:
            return pr.motion_cost(pr.make_state(*p, ya), pr.make_state(*q, yb)) * pr.scale

        assert cost_of(0.0, 0.0) == pytest.approx(seg)
        # at the start of the motion the body turns from 90 deg to 0: free (x 2.5 m, far from the post)
        assert cost_of(math.pi / 2, 0.0) == pytest.approx(seg)
        # at its end (above the post) a turn to -90 deg would put the body on it
        assert not m.turn_free(*b, 0.0, -math.pi / 2)
        assert cost_of(0.0, -math.pi / 2) == math.inf
        # backwards (heading 180 deg) the turns differ: from 0 deg at a the body turns by a half turn
        assert cost_of(math.pi, math.pi, b, a) == pytest.approx(seg)
        assert cost_of(0.0, math.pi, b, a) == math.inf
        # pure turns: free where the body turns clear, blocked where it would hit the post
        assert cost_of(0.0, math.pi / 2, a, a) == 0.0
        assert cost_of(0.0, -math.pi / 2, b, b) == math.inf
        # the states: valid where the body fits at the yaw
        assert prob.state_valid(prob.make_state(*b, 0.0))
        assert not prob.state_valid(prob.make_state(20.0, 18.4, math.pi / 2))  # lengthwise on the post
        # no turn at the goal (nor the start): its yaw is free, some heading must fit
        assert cost_of(0.0, -math.pi / 2, pr=at_goal) == pytest.approx(seg)
        assert at_goal.state_valid(at_goal.make_state(*b, -math.pi / 2))
    finally:
        prob.close()
        at_goal.close()


def test_the_spaces_need_the_right_footprint():
    cost = np.ones((20, 20))
    m = footprint_masks(np.zeros((20, 20), bool), Footprint(1.0, 0.5), 0.25)
    with pytest.raises(InputError, match="turn_move_turn space, not '2d'"):
        solve_ompl(CellCosts(cost, footprint=m), (2.0, 2.0, 0.0), (15.0, 15.0, 0.0), space="2d")
    with pytest.raises(InputError, match="needs a footprint"):
        solve_ompl(CellCosts(cost), (2.0, 2.0, 0.0), (15.0, 15.0, 0.0), space="turn_move_turn")


# -- the reference's turn groups -------------------------------------------------------------------


def test_turn_groups_split_a_passage_by_direction():
    cost = np.ones((48, 40))
    cost[22:26, :] = np.inf
    cost[22:26, 16:24] = 1.0
    grid = _grid(cost)
    m = footprint_masks(obstacle_cells(grid), Footprint.of(LONG), grid.resolution_m)
    off = grid_offsets(8)
    group, count = _turn_groups(m, off, np.isfinite(cost))
    w = cost.shape[1]
    assert count[10 * w + 20] == 1  # open ground: one node
    gap = 24 * w + 20  # in the gap: up and down are two groups, sideways no heading fits
    assert count[gap] >= 2
    up, down = (int(np.flatnonzero((off == d).all(1))[0]) for d in ((1, 0), (-1, 0)))
    assert group[up, gap] != group[down, gap]
    # the reference now crosses the gap with bends (each node only needs the turn it makes)
    ref = grid_optimum(grid, (2.0, 3.0), (8.0, 9.0), connectivity=16, footprint=Footprint.of(LONG))
    assert ref.found
    uv = (ref.xy - grid.origin_xy_m) / grid.resolution_m
    c, ok = CellCosts(cost, footprint=m).polyline(np.vstack([uv[0], uv[2:-2], uv[-1]]))
    assert ok and c * grid.resolution_m <= ref.cost + 1e-9
    assert _body_hits(grid, np.column_stack([ref.xy, _headings(ref.xy)]), LONG, on_the_spot=True) == 0


def _headings(xy: np.ndarray) -> np.ndarray:
    d = np.diff(xy, axis=0)
    h = np.arctan2(d[:, 1], d[:, 0])
    return np.append(h, h[-1])


# -- plans -----------------------------------------------------------------------------------------


@pytest.mark.parametrize("seed", [1, 2, 3])
def test_a_gap_narrower_than_the_circle_is_passed_with_a_bend(seed):
    """Before, every vertex needed the whole circle (3.16 m) free: the 2 m gap could only be passed on
    one straight segment, which here does not lead to the goal."""
    grid = _gap_grid()
    p = plan(
        grid, (2.0, 3.0), (8.0, 9.0), vehicle=LONG, planner="rrtconnect", time_limit_s=2.0, seed=seed,
        smoothing=FAST, with_profile=False,
    )  # fmt: skip
    assert p.ok, p.reason
    assert p.statistics["state_space"] == "turn_move_turn"
    assert math.isfinite(p.statistics["grid8_cost"])  # the reference bounds the search again
    assert _body_hits(grid, p.poses, LONG, on_the_spot=True) == 0
    assert _max_turn_deg(p.poses) > 20.0  # it bends
    body = _swept(p.poses, on_the_spot=True)
    in_gap = (body[:, 1] > 5.5) & (body[:, 1] < 6.5)
    assert in_gap.any() and np.all(np.abs(body[in_gap, 0] - 5.0) < 1.0)


@pytest.mark.parametrize("seed", [1, 2])
def test_the_tall_body_takes_the_hairpin(seed):
    grid = _hairpin()
    tall = "tall"  # 3.0 x 1.6 m, drive diff
    p = plan(
        grid, (2.5, 3.0), (2.5, 10.0), vehicle=tall, planner="rrtconnect", time_limit_s=2.0, seed=seed,
        smoothing=FAST, with_profile=False,
    )  # fmt: skip
    assert p.ok, p.reason
    veh = load_vehicle(tall)
    assert _body_hits(grid, p.poses, veh, on_the_spot=True) == 0
    assert p.poses[:, 0].max() > 15.5  # round through the turning area
    assert _max_turn_deg(p.poses) > 5.0  # the doglegs


@pytest.mark.parametrize("seed", [3, 4, 5])
def test_plans_with_the_body_cover_no_obstacle_cell(seed):
    """Seeded random grids: whatever plan() calls valid sweeps no obstacle cell, turns included."""
    grid = random_cost_grid(
        (60, 60), seed=seed, resolution_m=0.25, obstacle_fraction=0.1, obstacle_size_cells=5
    )
    m = footprint_masks(obstacle_cells(grid), Footprint.of(LONG), grid.resolution_m)
    rng = np.random.default_rng(seed)
    free = np.argwhere(np.isfinite(grid.cost) & m.some_heading_free())
    found = 0
    for planner in ("rrtconnect", "bitstar"):
        a, b = free[rng.integers(len(free), size=2)]
        s, g = grid.index_to_world([a[0], b[0]], [a[1], b[1]])
        p = plan(
            grid, s, g, vehicle=LONG, planner=planner, time_limit_s=0.5, seed=seed, smoothing=FAST,
            with_profile=False, raise_on_invalid=False,
        )  # fmt: skip
        if p.ok:
            found += 1
            assert _body_hits(grid, p.poses, LONG, on_the_spot=True) == 0
    assert found
