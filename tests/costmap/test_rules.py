"""The cost rules, their order, the unknown policy and the parameters."""

from __future__ import annotations

import numpy as np
import pytest
from costmap_synth import make_cloud, plane
from hypothesis import given, settings
from hypothesis import strategies as st

from costmap import (
    RULES,
    Combine,
    CostmapParams,
    LethalReason,
    UnknownPolicy,
    build_costmap,
    combine,
    fill_unseen,
    footprint_disk,
    inflation_lethal,
    obstacle_distance,
    traversability_cost,
    unknown_cost,
)
from perception import ConfigError, load_vehicle

unit = st.floats(0.0, 1.0, allow_nan=False, width=32)  # the T layer is float32


@settings(max_examples=200, deadline=None)
@given(a=unit, b=unit, weight=st.floats(0.01, 50.0), exponent=st.floats(0.1, 4.0))
def test_cost_is_monotone_in_t(a, b, weight, exponent):
    lo, hi = min(a, b), max(a, b)
    c = traversability_cost(np.array([lo, hi, 1.0], np.float32), weight=weight, exponent=exponent)
    assert c[0] >= c[1]  # higher T, lower (or equal) cost
    assert c[2] == pytest.approx(1.0)  # perfect ground costs 1 per metre
    if hi > 0:
        assert np.isfinite(c[1]) and c[1] >= 1.0
    if lo == 0:
        assert np.isposinf(c[0])


@pytest.mark.parametrize("dtype", [np.float32, np.float64])
def test_cost_values_and_unknown(dtype):
    t = np.array([[1.0, 0.5, 0.25], [0.0, np.nan, 0.1]], dtype)
    c = traversability_cost(t)
    assert c.dtype == np.float32 and c.shape == t.shape
    np.testing.assert_allclose(c[0], [1.0, 2.0, 4.0])
    assert np.isposinf(c[1, 0]) and np.isnan(c[1, 1])
    c2 = traversability_cost(t, weight=2.0, exponent=2.0, lethal_at=0.2)
    np.testing.assert_allclose(c2[0], [1.0, 7.0, 31.0])
    assert np.isposinf(c2[1, 2])  # T = 0.1 <= 0.2
    assert not np.shares_memory(c, t)


@pytest.mark.parametrize(
    ("policy", "expected"),
    [
        (UnknownPolicy.KEEP, np.nan),
        (UnknownPolicy.LETHAL, np.inf),
        (UnknownPolicy.FIXED, 4.5),
        (UnknownPolicy.FREE, 1.0),
    ],
)
def test_unknown_policy(policy, expected):
    ground = plane(0, 4, 0, 4)
    known = ground[:, 0] < 2.0  # the right half has no points at all
    cloud = make_cloud(ground[known], traversability=0.5)
    params = CostmapParams(unknown_policy=policy, unknown_cost_per_m=4.5, decay_radius_m=0.0)
    grid = build_costmap(cloud, "rover", params, origin_xy_m=(0, 0), shape=(20, 20))
    np.testing.assert_array_equal(grid.cost[:, 15:], np.full((20, 5), expected, np.float32))
    np.testing.assert_allclose(grid.cost[:, :8], 2.0)  # known cells untouched by the policy
    bit = (grid.layers["lethal"][:, 15:] & LethalReason.UNKNOWN) != 0
    assert bit.all() == (policy is UnknownPolicy.LETHAL) and bit.any() == (policy is UnknownPolicy.LETHAL)
    layer = unknown_cost(grid.layers["traversability"], policy=policy, fixed_cost=4.5)
    assert np.isnan(layer[:, :10]).all()


def test_inflate_unknown_only_when_asked():
    ground = plane(0, 4, 0, 4)
    cloud = make_cloud(ground[ground[:, 0] < 2.0])
    lethal = CostmapParams(unknown_policy="lethal", decay_radius_m=0.0)
    plain = build_costmap(cloud, "tall", lethal, origin_xy_m=(0, 0), shape=(20, 20))
    assert np.isfinite(plain.cost[:, :10]).all()
    inflated = build_costmap(
        cloud,
        "tall",
        CostmapParams(unknown_policy="lethal", inflate_unknown=True, decay_radius_m=0.0),
        origin_xy_m=(0, 0),
        shape=(20, 20),
    )
    k = int(0.8 / 0.2)  # tall: half-width 0.8 m
    assert np.isposinf(inflated.cost[:, 10 - k : 10]).all() and np.isfinite(inflated.cost[:, : 10 - k]).all()


def test_rule_order_is_pinned():
    assert [name for name, _ in RULES] == [
        "fill_unseen",
        "traversability",
        "unknown",
        "height_gap",
        "inflation",
        "decay",
    ]
    assert [how for _, how in RULES] == [None, None, Combine.MAX, Combine.MAX, Combine.MAX, Combine.ADD]


def test_rule_order_regression():
    """Decay is added after the unknown policy (an unknown cell near a wall costs fixed + decay),
    and height-gap obstacles are inflated like T = 0 ones."""
    ground = plane(0, 6, 0, 2)
    gap = np.where((ground[:, 0] >= 3.0) & (ground[:, 0] < 3.2), 0.4, np.nan)  # rover: 0.6 m
    keep = (ground[:, 0] < 2.0) | (ground[:, 0] >= 3.0)  # x in [2, 3) unknown
    cloud = make_cloud(ground[keep], gap_m=gap[keep])
    params = CostmapParams(
        unknown_policy="fixed",
        unknown_cost_per_m=3.0,
        decay_radius_m=1.0,
        decay_cost_per_m=1.0,
        decay_rate_per_m=3.0,
    )
    grid = build_costmap(cloud, "rover", params, origin_xy_m=(0, 0), shape=(10, 30))
    r = load_vehicle("rover").half_width
    assert grid.layers["lethal"][5, 15] == LethalReason.HEIGHT_GAP
    assert grid.layers["lethal"][5, 14] == LethalReason.INFLATION  # 0.2 m <= r from the gap cell
    d = 0.2 * (15 - 12)  # cell 12: unknown, 0.6 m from the gap obstacle
    assert grid.cost[5, 12] == pytest.approx(3.0 + np.exp(-3.0 * (d - r)), rel=1e-5)


def test_combine_semantics():
    cost = np.array([1.0, np.nan, np.inf, 2.0], np.float32)
    layer = np.array([np.nan, 3.0, 1.0, np.inf], np.float32)
    np.testing.assert_array_equal(combine(cost, layer, Combine.MAX), [1.0, 3.0, np.inf, np.inf])
    add = np.array([0.5, 0.5, 0.5, np.nan], np.float32)
    np.testing.assert_array_equal(combine(cost, add, Combine.ADD), [1.5, np.nan, np.inf, 2.0])


def test_distance_and_disk_agree():
    obstacle = np.zeros((21, 21), bool)
    obstacle[10, 10] = True
    d = obstacle_distance(obstacle, resolution_m=0.2)
    assert d[10, 10] == 0 and d[10, 13] == pytest.approx(0.6) and d[13, 14] == pytest.approx(1.0)
    disk = footprint_disk(0.65, 0.2)
    within = inflation_lethal(d, radius_m=0.65) | obstacle
    np.testing.assert_array_equal(within[7:14, 7:14], disk.astype(bool))
    assert np.isposinf(obstacle_distance(np.zeros((3, 3), bool), resolution_m=0.2)).all()


@pytest.mark.parametrize(
    ("field", "value"),
    [
        ("resolution_m", 0.0),
        ("resolution_m", float("nan")),
        ("margin_m", -1.0),
        ("cost_weight", 0.0),
        ("cost_exponent", -1.0),
        ("lethal_traversability", 1.0),
        ("unknown_policy", "maybe"),
        ("unknown_cost_per_m", 0.5),
        ("inflation_radius_m", -0.1),
        ("decay_radius_m", -1.0),
        ("grow_step_cells", 0),
        ("inflate_unknown", "yes"),
    ],
)
def test_params_validation_names_the_field(field, value):
    with pytest.raises(ConfigError, match=field):
        CostmapParams(**{field: value}).validate()


# every number of CostmapParams, its range at the default resolution (0.2 m) and how the message says it
_RANGES = [
    ("margin_m", 0.0, 100.0, r"\[0, 500 cells\] \(\[0, 100\] m\)"),
    ("grow_step_cells", 1, 1024, r"an integer in \[1, 1024\]"),
    ("cost_weight", 0.01, 100.0, r"\[0\.01, 100\]"),
    ("cost_exponent", 0.1, 4.0, r"\[0\.1, 4\]"),
    ("unknown_cost_per_m", 1.0, 1e6, r"\[1, 1e\+06\]"),
    ("fill_unseen_m", 0.0, 10.0, r"\[0, 10\] m"),
    ("inflation_radius_m", 0.0, 15.0, r"None \(half the vehicle width\) or in \[0, 15\] m"),
    ("decay_radius_m", 0.0, 15.0, r"\[0, 15\] m"),
    ("decay_cost_per_m", 0.0, 100.0, r"\[0, 100\]"),
    ("decay_rate_per_m", 0.0, 80 / 15, r"\[0, 5\.33333\] per m .*give inflation_radius_m"),
]


@pytest.mark.parametrize(("field", "least", "most", "text"), _RANGES, ids=[r[0] for r in _RANGES])
def test_params_bounds_name_the_key_and_the_range(field, least, most, text):
    CostmapParams(**{field: least}).validate()
    CostmapParams(**{field: most}).validate()
    big = most + 1 if isinstance(most, int) else most * 1.01
    small = least - 1 if isinstance(least, int) else least * 0.99 if least > 0 else -1e-3
    for bad in (big, small, 10**9 if isinstance(most, int) else 1e300):
        with pytest.raises(ConfigError, match=rf"^costmap parameter '{field}' must be .*{text}"):
            CostmapParams(**{field: bad}).validate()


def test_the_decay_rate_follows_the_inflation_radius():
    # exp(-rate (d - r)) at an obstacle (d = 0) is e^(rate r): at most e^80 in float32
    CostmapParams(inflation_radius_m=0.5, decay_rate_per_m=100.0).validate()
    with pytest.raises(ConfigError, match=r"'decay_rate_per_m' must be in \[0, 40\] per m .*\(2 m\)"):
        CostmapParams(inflation_radius_m=2.0, decay_rate_per_m=41.0).validate()
    CostmapParams(decay_radius_m=0.0, decay_rate_per_m=100.0).validate()  # the decay off: any rate
    with pytest.raises(ConfigError, match=r"'decay_rate_per_m' must be in \[0, 100\]"):
        CostmapParams(inflation_radius_m=0.0, decay_rate_per_m=101.0).validate()


@pytest.mark.parametrize(
    "changes",
    [
        {"cost_weight": 100.0, "cost_exponent": 4.0},
        {"cost_weight": 0.01, "cost_exponent": 0.1},
        {
            "inflation_radius_m": 15.0,
            "decay_radius_m": 15.0,
            "decay_cost_per_m": 100.0,
            "decay_rate_per_m": 5.3,
        },
        {"inflation_radius_m": 0.0, "decay_cost_per_m": 100.0, "decay_rate_per_m": 100.0},
        {"unknown_policy": "fixed", "unknown_cost_per_m": 1e6, "margin_m": 50.0, "grow_step_cells": 1024},
    ],
)
def test_the_extreme_valid_params_give_finite_ordered_costs(changes):
    """No overflow at the ends of the ranges (warnings are errors): the known cells' costs stay finite,
    at least 1, and still fall as T rises."""
    t = np.repeat(np.array([1e-7, 1e-6, 0.1, 0.5, 0.9, 1.0], np.float32), 40)
    xyz = plane(0, 6, 0, 4)[: len(t)]
    cloud = make_cloud(xyz, traversability=t)
    params = CostmapParams(resolution_m=0.1, fill_unseen_m=0.0, **changes)
    grid = build_costmap(cloud, "rover", params, origin_xy_m=(-1.0, -1.0), shape=(60, 80))
    cost = grid.layers["cost"]
    known = np.isfinite(grid.layers["traversability"])
    assert known.any() and np.all(cost[known & np.isfinite(cost)] >= 1.0)
    assert not np.isinf(cost[known & (grid.layers["lethal"] == 0)]).any()
    c = traversability_cost(np.array([1e-6, 0.5, 0.99, 1.0], np.float32), **_rule(params))
    assert np.isfinite(c).all() and c[0] > c[1] > c[2] > c[3] == 1.0


def _rule(p: CostmapParams) -> dict[str, float]:
    return {"weight": p.cost_weight, "exponent": p.cost_exponent}


def test_params_from_mapping():
    p = CostmapParams.from_mapping({"resolution_m": 0.1, "unknown_policy": "lethal"}, source="scenario.toml")
    assert p.resolution_m == 0.1 and p.unknown_policy is UnknownPolicy.LETHAL
    with pytest.raises(ConfigError, match=r"scenario\.toml: unknown key 'resolution'"):
        CostmapParams.from_mapping({"resolution": 0.1}, source="scenario.toml")
    with pytest.raises(ConfigError, match=r"scenario\.toml: costmap parameter 'decay_cost_per_m'"):
        CostmapParams.from_mapping({"decay_cost_per_m": -2}, source="scenario.toml")
    assert CostmapParams().inflation_radius_for(load_vehicle("tall")) == pytest.approx(0.8)
    assert CostmapParams(inflation_radius_m=1.2).inflation_radius_for(load_vehicle("tall")) == 1.2


def _rings(gap_cells: int, *, rings: int = 6, t: float = 0.8, margin: int = 3):
    """Known rows (rings, 20 cells long) of T ``t`` with ``gap_cells`` unseen rows between them,
    ``margin`` unseen cells all round (the builder's margin: the fill never reaches the grid's edge)."""
    rows = (rings - 1) * (gap_cells + 1) + 1
    tt = np.full((rows + 2 * margin, 20 + 2 * margin), np.nan, dtype=np.float32)
    tt[margin : margin + rows : gap_cells + 1, margin:-margin] = t
    count = np.isfinite(tt).astype(np.int32)
    return tt, count, np.where(np.isfinite(tt), 0.0, np.nan).astype(np.float32)


@pytest.mark.parametrize("gap", [1, 2, 3, 4])
def test_gaps_between_rings_up_to_2k_cells_take_the_lowest_t_around(gap):
    t, count, ground = _rings(gap)
    t[3, 8] = 0.3  # a worse cell on the first ring
    filled, t_filled = fill_unseen(t, count, ground, reach_cells=2, max_rise_m=0.2)
    inside = np.zeros_like(filled)
    inside[3:-3, 3:-3] = np.isnan(t[3:-3, 3:-3])
    assert np.array_equal(filled, inside)  # every gap between rings, nothing beyond them
    assert np.all(t_filled[filled] <= 0.8) and np.isnan(t_filled[~filled]).all()
    assert t_filled[4, 8] == pytest.approx(0.3)  # the worse neighbour wins


def test_wider_gaps_cells_with_points_the_shadow_of_an_obstacle_and_steps_stay_unknown():
    t, count, ground = _rings(5)
    filled, _ = fill_unseen(t, count, ground, reach_cells=2, max_rise_m=0.2)
    assert not filled.any()  # 5 cells: wider than 2k
    t, count, ground = _rings(2)  # rings on rows 3, 6, 9, ...; columns 3-22
    count[4:6, 3:7] = 1  # points whose T is unknown (no plane): not unseen
    t[3, 13] = 0.0  # a lethal cell: the gap beside it is a shadow
    ground[9, 17:23] = 0.5  # a ring 0.5 m higher there: a step may hide in the gaps beside it
    filled, _ = fill_unseen(t, count, ground, reach_cells=2, max_rise_m=0.2)
    assert not filled[4:6, 3:7].any()
    assert not filled[4:6, 11:16].any()
    assert not filled[7:9, 19:23].any() and not filled[10:12, 19:23].any()
    assert filled[4:6, 7:11].all() and filled[7:9, 3:14].all()


def test_filled_cells_are_a_layer_and_plannable_but_never_lethal():
    floor = plane(0.0, 6.0, 0.0, 6.0)
    rings = floor[(np.floor(floor[:, 1] / 0.2).astype(int) % 3) == 0]  # 2 empty cells of 3
    grid = build_costmap(make_cloud(rings, traversability=0.7), "rover", origin_xy_m=(0, 0), shape=(30, 30))
    filled = grid.layers["filled"].astype(bool)
    assert filled.sum() > 400
    assert np.all(grid.layers["traversability"][filled] == pytest.approx(0.7))
    assert np.all(np.isfinite(grid.layers["cost"][filled])) and not grid.layers["lethal"][filled].any()
    off = build_costmap(
        make_cloud(rings, traversability=0.7),
        "rover",
        CostmapParams(fill_unseen_m=0.0),
        origin_xy_m=(0, 0),
        shape=(30, 30),
    )
    assert not off.layers["filled"].any() and np.isnan(off.layers["traversability"][filled]).all()
