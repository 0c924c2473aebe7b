"""plan(): the issue's behaviours (narrow gap, cheaper detour, walled-off goal, turning radius) and bad
inputs."""

from __future__ import annotations

import dataclasses
import math
import time

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from costmap import CostGrid
from perception import InputError, load_vehicle
from planner import (
    EXCLUDED_PLANNERS,
    CellCosts,
    Footprint,
    GridPath,
    MovingAIQuery,
    OptimalProfile,
    Plan,
    PlanStatus,
    RuckigProfile,
    SmoothParams,
    SpeedLimits,
    SpeedProfile,
    Traversal,
    clear_caches,
    footprint_masks,
    load_plan,
    obstacle_cells,
    plan,
    plan_to_dict,
    save_plan,
)

FAST = SmoothParams(max_sweeps=60)


def _grid(cost: np.ndarray, res: float = 0.25, **layers: np.ndarray) -> CostGrid:
    return CostGrid([0.0, 0.0], res, {"cost": cost.astype(np.float32), **layers})


def _valid(grid: CostGrid, poses: np.ndarray) -> bool:
    uv = (poses[:, :2] - grid.origin_xy_m) / grid.resolution_m
    _, ok = CellCosts(grid.cost).polyline(uv)
    return ok


def test_goes_through_the_narrow_gap():
    cost = np.ones((40, 40))
    cost[:, 19:21] = np.inf
    cost[30:33, 19:21] = 1.0  # a gap 3 cells (0.75 m) wide, far from the straight line
    grid = _grid(cost)
    # the centre line alone (the rover's 0.67 m body does not fit the model's one-cell margin)
    p = plan(
        grid,
        (1.0, 2.0),
        (9.0, 2.0),
        vehicle="rover",
        time_limit_s=0.5,
        seed=1,
        smoothing=FAST,
        footprint="point",
    )
    assert p.ok, p.reason
    assert _valid(grid, p.poses)
    assert p.poses[:, 1].max() > 30 * 0.25  # through the gap
    assert p.poses[0, :2] == pytest.approx([1.0, 2.0]) and p.poses[-1, :2] == pytest.approx([9.0, 2.0])
    assert p.length_m == pytest.approx(p.cost)  # uniform cost 1: cost integral = length


@pytest.mark.parametrize(("band_cost", "detours"), [(8.0, True), (1.3, False)])
def test_cheaper_detour_over_good_ground(band_cost, detours):
    cost = np.ones((40, 40))
    cost[0:28, 18:22] = band_cost  # poor ground across the straight line, good ground round its end
    t = np.where(cost > 1, 0.2, 1.0)
    grid = _grid(cost, traversability=t.astype(np.float32))
    p = plan(grid, (1.0, 2.0), (9.0, 2.0), vehicle="rover", time_limit_s=0.6, seed=2, smoothing=FAST)
    assert p.ok and _valid(grid, p.poses)
    straight = 1.0 * 4.0 + band_cost * 1.0 + 1.0 * 3.0  # 8 m, 1 m of it on the band
    went_round = p.poses[:, 1].max() > 28 * 0.25
    assert went_round == detours
    assert p.cost <= straight + 1e-6
    if detours:
        assert p.length_m > 8.5  # longer, yet cheaper
        assert p.profile.v.max() > 0.9 * load_vehicle("rover").v_max  # good ground: fast


def test_walled_off_goal_is_no_path(tmp_path):
    cost = np.ones((20, 20))
    cost[8:13, 8:13] = np.inf
    cost[10, 10] = 1.0  # a free cell inside a closed box
    grid = _grid(cost)
    p = plan(grid, (0.6, 0.6), (2.6, 2.6), vehicle="rover", time_limit_s=0.3, seed=1, footprint="point")
    assert p.status is PlanStatus.NO_PATH and not p.ok
    assert "walled off" in p.reason
    assert len(p.poses) == 0 and math.isinf(p.traversal_time_s) and p.profile is None
    d = plan_to_dict(load_plan(save_plan(tmp_path / "PLAN.json", p)))
    assert d["status"] == "no_path" and d["speed_profile"] is None


def _curvature(poses: np.ndarray) -> np.ndarray:
    """Yaw change per chord length, on chords away from reversals (a cusp falls inside a chord,
    which is then shorter than the arc it spans)."""
    d = np.diff(poses[:, :2], axis=0)
    length = np.hypot(*d.T)
    dyaw = np.abs(np.angle(np.exp(1j * np.diff(poses[:, 2]))))
    forward = np.cos(np.arctan2(d[:, 1], d[:, 0]) - poses[:-1, 2]) > 0
    flip = np.flatnonzero(forward[1:] != forward[:-1])
    keep = length > 1e-6
    keep[flip] = keep[flip + 1] = False
    return dyaw[keep] / length[keep]


@pytest.mark.parametrize("reverse", [True, False])
def test_car_respects_the_turning_radius(reverse):
    veh = dataclasses.replace(load_vehicle("forklift"), reverse=reverse)
    cost = np.ones((60, 60))
    cost[20:40, 25:35] = np.inf
    grid = _grid(cost)
    p = plan(
        grid, (2.0, 7.5, 0.0), (11.0, 7.5, math.pi), vehicle=veh, time_limit_s=1.0, seed=3, smoothing=FAST
    )
    assert p.ok, p.reason
    assert _valid(grid, p.poses)
    kappa = _curvature(p.poses)
    # chords are a little shorter than their arcs: allow 1 %
    assert kappa.max() <= 1.0 / veh.min_turning_radius * 1.01
    assert p.poses[-1, 2] == pytest.approx(math.pi, abs=1e-6) or p.poses[-1, 2] == pytest.approx(
        -math.pi, abs=1e-6
    )
    heading = np.arctan2(*np.diff(p.poses[:, :2], axis=0).T[::-1])
    forward = np.cos(heading - p.poses[:-1, 2]) > 0
    if not reverse:
        assert forward.all()  # Dubins: never backwards
    assert p.profile.v[0] == 0.0 and p.profile.v[-1] == 0.0


def test_profile_never_above_the_limit_and_rests_at_the_ends():
    rng = np.random.default_rng(5)
    cost = 1.0 + 3.0 * rng.random((40, 40))
    t = (4.0 - cost) / 3.0
    grid = _grid(
        cost, traversability=t.astype(np.float32), slope_deg=(25 * rng.random((40, 40))).astype(np.float32)
    )
    p = plan(grid, (0.6, 0.6), (9.4, 9.4), vehicle="rover", time_limit_s=0.4, seed=4, smoothing=FAST)
    prof = p.profile
    assert prof.v[0] == 0.0 and prof.v[-1] == 0.0 and prof.s[0] == 0.0
    assert prof.s[-1] == pytest.approx(p.length_m)
    assert np.all(prof.v <= prof.v_limit + 1e-6) and prof.max_overspeed_mps <= 1e-6
    assert np.all(np.abs(prof.a) <= load_vehicle("rover").a_max + 1e-9)
    assert np.all(np.diff(prof.t) > 0) and np.all(np.diff(prof.s) >= -1e-12)
    assert 1.0 <= prof.time_ratio <= 1.3 and p.traversal_time_s == prof.traversal_time_s


def test_same_seed_same_path():
    rng = np.random.default_rng(1)
    cost = 1.0 + rng.random((30, 30))
    cost[5:25, 14] = np.inf
    grid = _grid(cost)
    a = plan(grid, (0.6, 3.0), (7.0, 3.0), vehicle="rover", time_limit_s=0.2, seed=11, simplify=False)
    b = plan(grid, (0.6, 3.0), (7.0, 3.0), vehicle="rover", time_limit_s=0.2, seed=11, simplify=False)
    assert a.statistics["seed"] == 11
    # BIT* iterates as long as its time allows, so equal seeds give equal paths up to that count
    if a.statistics["iterations"] == b.statistics["iterations"]:
        np.testing.assert_array_equal(a.poses, b.poses)
    assert a.cost == pytest.approx(b.cost, rel=0.05)


def test_plan_json_round_trip(tmp_path):
    grid = _grid(np.ones((40, 40)))
    p = plan(grid, (2.0, 2.0), (7.0, 4.5), vehicle="tall", time_limit_s=0.2, seed=1, smoothing=FAST)
    q = load_plan(save_plan(tmp_path / "PLAN.json", p))
    assert q.status is PlanStatus.OK and q.planner == "bitstar" and q.vehicle == "tall"
    np.testing.assert_allclose(q.poses, p.poses)
    np.testing.assert_allclose(q.profile.v, p.profile.v)
    assert q.traversal_time_s == pytest.approx(p.traversal_time_s)
    assert np.isnan(q.start[2]) and q.statistics["seed"] == 1


def test_bad_inputs():
    cost = np.ones((20, 20))
    cost[5, 5] = np.inf
    cost[6, 6] = np.nan
    grid = _grid(cost)
    kw = {"vehicle": "rover", "time_limit_s": 0.2, "seed": 1, "footprint": "point"}
    with pytest.raises(InputError, match="outside the grid"):
        plan(grid, (-1.0, 1.0), (2.0, 2.0), **kw)
    with pytest.raises(InputError, match="lethal"):
        plan(grid, (1.0, 1.0), (1.3, 1.3), **kw)
    with pytest.raises(InputError, match="unknown"):
        plan(grid, (1.0, 1.0), (1.6, 1.6), **kw)
    p = plan(grid, (4.0, 4.0), (1.6, 1.6), unknown_cost=3.0, smoothing=FAST, **kw)
    assert p.ok
    p = plan(grid, (-1.0, 1.0), (2.0, 2.0), raise_on_invalid=False, **kw)
    assert p.status is PlanStatus.INVALID_START and "outside" in p.reason
    p = plan(grid, (1.0, 1.0), (1.3, 1.3), raise_on_invalid=False, **kw)
    assert p.status is PlanStatus.INVALID_GOAL
    with pytest.raises(InputError, match="unknown planner 'astar'"):
        plan(grid, (1.0, 1.0), (4.0, 4.0), vehicle="rover", planner="astar")
    for name in EXCLUDED_PLANNERS:
        with pytest.raises(InputError, match="not supported"):
            plan(grid, (1.0, 1.0), (4.0, 4.0), vehicle="rover", planner=name)
    for bad in (0, True, "1"):
        with pytest.raises(InputError, match="time_limit_s"):
            plan(grid, (1.0, 1.0), (4.0, 4.0), vehicle="rover", time_limit_s=bad)
    for bad in ("2", 0.5, float("nan")):
        with pytest.raises(InputError, match="unknown_cost"):
            plan(grid, (1.0, 1.0), (4.0, 4.0), vehicle="rover", unknown_cost=bad)
    with pytest.raises(InputError, match="start must be"):
        plan(grid, (1.0,), (4.0, 4.0), vehicle="rover")
    with pytest.raises(InputError, match="seed"):
        plan(grid, (1.0, 1.0), (4.0, 4.0), vehicle="rover", seed=-3)
    with pytest.raises(InputError, match="per metre"):
        plan(_grid(np.full((5, 5), 0.5)), (0.1, 0.1), (1.0, 1.0), vehicle="rover")
    with pytest.raises(InputError, match="CostGrid"):
        plan(cost, (0.1, 0.1), (1.0, 1.0), vehicle="rover")


def test_movingai_queries_stay_in_free_cells(shared_data):
    from planner import read_movingai_map, read_movingai_scenarios

    folder = shared_data / "movingai"
    grid = read_movingai_map(folder / "Berlin_0_256.map")
    queries = read_movingai_scenarios(folder / "Berlin_0_256.map.scen")
    costs = CellCosts(grid.cost)
    for q in queries[100:400:100]:
        p = plan(
            grid, q.start_xy_m, q.goal_xy_m, vehicle="rover", time_limit_s=0.3, seed=1, with_profile=False,
            footprint="point",
        )  # fmt: skip
        assert p.ok and costs.polyline(p.poses[:, :2])[1]
        # dense samples (1 cm) all in free cells, independently of the exact check
        d = np.diff(p.poses[:, :2], axis=0)
        n = np.maximum(2, np.ceil(np.hypot(*d.T) / 0.01).astype(int))
        for a, step, k in zip(p.poses[:-1, :2], d, n, strict=True):
            pts = a + np.linspace(0, 1, k)[:, None] * step
            assert costs.point_valid(pts).all()
        assert p.length_m <= q.optimal_length_m * 1.05


@pytest.mark.parametrize("footprint", ["vehicle", "point"])
def test_out_of_time_gives_the_grid_reference_path_when_it_is_valid(footprint):
    cost = np.ones((40, 40))
    cost[18:22, 0:34] = np.inf  # a wall with a gap at its right end
    grid = _grid(cost)
    kw = {"vehicle": "rover", "seed": 1, "with_profile": False, "footprint": footprint}
    p = plan(grid, (1.0, 1.0), (1.0, 9.0), time_limit_s=1e-3, **kw)  # far too little for OMPL
    assert p.ok and p.statistics["source"] == "grid_reference"
    assert _valid(grid, p.poses) and p.poses[:, 0].max() > 8.5  # through the gap, not the wall
    np.testing.assert_allclose(p.poses[[0, -1], :2], [[1.0, 1.0], [1.0, 9.0]])
    assert p.cost >= p.length_m - 1e-9  # cost >= 1 per metre
    done = plan(grid, (1.0, 1.0), (1.0, 9.0), time_limit_s=2.0, stop_ratio=None, **kw)
    assert done.ok and done.statistics["source"] in ("ompl", "grid_reference")
    assert done.cost <= p.cost * (1 + 1e-9)  # never costlier than the post-processed reference


def test_result_types_are_keyword_only():
    """Plan and planner's other result types take keywords only (issue 15: 13 positional fields)."""
    for cls in (
        Plan,
        GridPath,
        MovingAIQuery,
        OptimalProfile,
        RuckigProfile,
        SpeedLimits,
        SpeedProfile,
        Traversal,
    ):
        assert all(f.kw_only for f in dataclasses.fields(cls)), cls.__name__
    with pytest.raises(TypeError):
        Plan(PlanStatus.OK, np.zeros((0, 3)), 0.0, 0.0, None, 0.0, "bitstar")  # type: ignore[misc]


def _wall_grid() -> CostGrid:
    """A wall with a gap and costly ground beside the straight line (20 x 12 m, 0.25 m cells)."""
    rng = np.random.default_rng(3)
    cost = 1.0 + 2.0 * rng.random((48, 80))
    cost[0:36, 40:42] = np.inf
    return _grid(cost)


def test_never_costlier_than_the_post_processed_grid_optimum():
    grid = _wall_grid()
    for seed in (1, 2):
        p = plan(grid, (1.0, 1.0), (19.0, 1.0), vehicle="rover", seed=seed, with_profile=False)
        st = p.statistics
        assert p.ok and st["source"] in ("ompl", "grid_reference") and _valid(grid, p.poses)
        assert p.cost <= st["reference_cost"] * (1 + 1e-12)
        assert p.cost <= st["grid8_cost"] * (1 + 1e-12)  # never above the 8-connected optimum
        assert 0 < st["first_path_time_s"] <= st["total_time_s"]


def test_ompl_stops_at_its_first_path_unless_told_to_run_on():
    grid = _wall_grid()
    kw = {"vehicle": "rover", "seed": 1, "with_profile": False, "footprint": "point", "time_limit_s": 1.5}
    first = plan(grid, (1.0, 1.0), (19.0, 1.0), **kw)  # default: stop_ratio = inf
    assert first.statistics["solve_time_s"] < 1.0
    full = plan(grid, (1.0, 1.0), (19.0, 1.0), stop_ratio=None, **kw)
    assert full.statistics["solve_time_s"] >= 1.4 and full.cost <= first.statistics["reference_cost"] + 1e-9
    for bad in (0.0, -1.0, float("nan"), "1", True):
        with pytest.raises(InputError, match="stop_ratio"):
            plan(grid, (1.0, 1.0), (19.0, 1.0), stop_ratio=bad, **kw)


def test_a_seed_gives_the_same_plan_whatever_the_time_limit():
    """Post-processing is counted in sweeps and BIT* stops at its first path: no clock in the result."""
    grid = _wall_grid()
    kw = {"vehicle": "rover", "seed": 7, "with_profile": False}
    a = plan(grid, (1.0, 1.0), (19.0, 1.0), time_limit_s=3.0, **kw)  # BIT*'s first path: ~0.2-0.8 s
    clear_caches()
    b = plan(grid, (1.0, 1.0), (19.0, 1.0), time_limit_s=6.0, **kw)
    assert a.statistics["solve_time_s"] < 3.0  # stopped at its first path, not by the clock
    np.testing.assert_array_equal(a.poses, b.poses)
    assert a.statistics["iterations"] == b.statistics["iterations"]


def test_the_grid_reference_is_memoised_per_query():
    grid = _wall_grid()
    clear_caches()
    kw = {"vehicle": "rover", "with_profile": False, "footprint": "point"}
    a = plan(grid, (1.0, 1.0), (19.0, 1.0), seed=1, **kw)
    b = plan(grid, (1.0, 1.0), (19.0, 1.0), seed=2, **kw)
    assert not a.statistics["reference_memoised"] and b.statistics["reference_memoised"]
    assert a.statistics["reference_cost"] == b.statistics["reference_cost"]
    other = _grid(np.asarray(grid.cost) * 1.5)  # other content: computed anew
    assert not plan(other, (1.0, 1.0), (19.0, 1.0), seed=1, **kw).statistics["reference_memoised"]


def test_the_first_path_is_timed_in_wall_and_cpu_time_memoised_or_not():
    grid = _wall_grid()
    clear_caches()
    kw = {"vehicle": "rover", "with_profile": False}
    for seed in (1, 2):  # the second plan reads the memoised grid reference
        cpu = time.process_time()
        p = plan(grid, (1.0, 1.0), (19.0, 1.0), seed=seed, **kw)
        cpu = time.process_time() - cpu
        st = p.statistics
        assert st["reference_memoised"] == (seed == 2)
        assert 0 < st["first_path_time_s"] <= st["total_time_s"]
        assert 0 < st["first_path_cpu_s"] <= cpu  # the process's CPU time within the call


def test_the_tolerance_moves_a_blocked_goal_to_the_nearest_valid_cell():
    cost = np.ones((40, 40))
    cost[20:26, 20:26] = np.inf  # a block round the requested goal
    grid = _grid(cost)
    kw = {"vehicle": "rover", "seed": 1, "with_profile": False, "footprint": "point"}
    with pytest.raises(InputError, match="lethal"):
        plan(grid, (1.0, 1.0), (5.6, 5.6), **kw)
    p = plan(grid, (1.0, 1.0), (5.6, 5.6), tolerance_m=1.0, **kw)
    snap = p.statistics["snapped"]["goal"]
    assert p.ok and "start" not in p.statistics["snapped"]
    assert snap["requested"] == [5.6, 5.6] and snap["distance_m"] <= 1.0
    np.testing.assert_allclose(p.poses[-1, :2], snap["used"])
    r, c, _ = grid.world_to_index(np.array(snap["used"]))
    assert np.isfinite(cost[r[0], c[0]]) and p.goal[:2].tolist() == [5.6, 5.6]  # goal: as requested
    # the nearest free centre: the block spans 5.0-6.5 m, the centres beside it are 4.875 and 6.625
    assert snap["distance_m"] == pytest.approx(np.hypot(5.6 - 4.875, 0.0), abs=0.13)
    with pytest.raises(InputError, match="lethal"):
        plan(grid, (1.0, 1.0), (5.6, 5.6), tolerance_m=0.3, **kw)  # nothing valid within 0.3 m
    for bad in (-0.1, float("inf"), "1"):
        with pytest.raises(InputError, match="tolerance_m"):
            plan(grid, (1.0, 1.0), (5.6, 5.6), tolerance_m=bad, **kw)


def test_the_tolerance_moves_a_walled_off_goal_to_where_the_start_reaches():
    cost = np.ones((40, 40))
    cost[10:30, 10] = cost[10:30, 29] = cost[10, 10:30] = cost[29, 10:30] = np.inf  # a closed room
    grid = _grid(cost)
    kw = {"vehicle": "rover", "seed": 1, "with_profile": False, "footprint": "point"}
    inside = (5.0, 5.0)  # the room spans 2.5-7.5 m
    assert plan(grid, (1.0, 1.0), inside, **kw).status is PlanStatus.NO_PATH
    p = plan(grid, (1.0, 1.0), (2.9, 5.0), tolerance_m=0.6, **kw)  # inside, 0.525 m from the centres outside
    assert p.ok and p.poses[-1, 0] < 2.5 and p.statistics["snapped"]["goal"]["distance_m"] <= 0.6
    start_only = plan(grid, (0.9, 0.9), (1.0, 9.0), tolerance_m=0.6, **kw)
    assert start_only.ok and "snapped" not in start_only.statistics  # nothing to move


def test_the_tolerance_checks_the_body_where_it_moves_to():
    cost = np.ones((40, 40))
    cost[0:40, 16] = np.inf  # a wall: the rover's body does not fit next to it
    grid = _grid(cost)
    kw = {"vehicle": "rover", "seed": 1, "with_profile": False}
    with pytest.raises(InputError, match="footprint"):
        plan(grid, (1.0, 5.0), (3.9, 5.0), **kw)
    p = plan(grid, (1.0, 5.0), (3.9, 5.0), tolerance_m=0.8, **kw)
    masks = footprint_masks(obstacle_cells(grid), Footprint.of(load_vehicle("rover")), grid.resolution_m)
    uv = (p.poses[:, :2] - grid.origin_xy_m) / grid.resolution_m
    assert p.ok and CellCosts(grid.cost, footprint=masks).polyline(uv)[1] and p.poses[-1, 0] < 3.9


@settings(max_examples=60, deadline=None)
@given(
    shape=st.tuples(st.integers(1, 40), st.integers(1, 40)),
    fill=st.floats(0.1, 0.9),
    seed=st.integers(0, 2**16),
    connectivity=st.sampled_from([4, 8]),
)
def test_reachability_labels_are_scipy_s_components(shape, fill, seed, connectivity):
    """The reachability labels (OpenCV) partition the cells as ``scipy.ndimage.label`` does."""
    from scipy import ndimage

    from planner._bound import _labels

    mask = np.random.default_rng(seed).random(shape) < fill
    ours = _labels(mask, connectivity)
    theirs = ndimage.label(mask, structure=np.ones((3, 3), bool) if connectivity == 8 else None)[0]
    assert np.array_equal(ours == 0, theirs == 0)
    pairs = set(zip(ours.ravel().tolist(), theirs.ravel().tolist(), strict=True))
    assert len(pairs) == len({a for a, _ in pairs}) == len({b for _, b in pairs})  # a bijection
