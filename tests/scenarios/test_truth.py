"""Ground truth from geometry: flat is flat, a ramp has its angle, steps, overhangs and ground types."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import assume, given, settings
from hypothesis import strategies as st

from perception import load_vehicle
from scenarios import WorldSpec, build_world, compute_truth
from scenarios.sim._objects import BoxObject, Branch, Canopy, Tree
from scenarios.sim._terrain import Patch, Ramp, Step


def test_flat_world_has_slope_zero_and_nothing_lethal():
    w = build_world(WorldSpec(size_m=(8.0, 6.0)), seed=0)
    for name in ("rover", "tall", "tractor", "forklift"):
        t = compute_truth(w, load_vehicle(name))
        assert t.shape == (60, 80)
        assert np.nanmax(np.abs(t.layers["slope_deg"])) < 1e-6
        assert not t.layers["lethal"].any() and np.nanmax(t.layers["step_m"]) == 0
        assert np.all(np.isnan(t.layers["gap_m"]))


@pytest.mark.parametrize("angle", [5.0, 15.0, 28.0])
def test_ramp_slope_equals_its_angle(angle):
    w = build_world(
        WorldSpec(size_m=(20.0, 10.0), terrain=(Ramp((10.0, 5.0), 6.0, 5.0, angle, yaw_deg=0.0),)), seed=0
    )
    t = compute_truth(w, load_vehicle("tall"))
    sl = t.layers["slope_deg"]
    xy = t.index_to_world(*np.nonzero(np.ones(t.shape, bool)))
    on_ramp = (np.abs(xy[:, 0] - 10.0) < 2.5) & (np.abs(xy[:, 1] - 5.0) < 2.0)
    np.testing.assert_allclose(sl.ravel()[on_ramp], angle, atol=1e-6)
    assert not t.layers["dont_care"].ravel()[on_ramp].any()
    lethal_on_ramp = t.layers["lethal"].ravel()[on_ramp].any()
    assert lethal_on_ramp == (angle > 30.0)


def test_ramp_yaw_and_geometry_alignment():
    w = build_world(
        WorldSpec(size_m=(10.0, 10.0), terrain=(Ramp((5.0, 5.0), 4.0, 4.0, 20.0, yaw_deg=45.0),)), seed=0
    )
    t = compute_truth(w, load_vehicle("tall"), origin_xy_m=(4.0, 4.0), resolution_m=0.2, shape=(10, 10))
    assert t.shape == (10, 10) and t.resolution_m == 0.2
    np.testing.assert_allclose(t.layers["slope_deg"][2:8, 2:8], 20.0, atol=1e-6)


@pytest.mark.parametrize(("height", "lethal"), [(0.08, False), (0.2, True)])
def test_step_is_lethal_on_its_edge_above_h_max(height, lethal):
    w = build_world(WorldSpec(size_m=(10.0, 6.0), terrain=(Step((7.5, 3.0), (5.0, 6.0), height),)), seed=0)
    t = compute_truth(w, load_vehicle("rover"))  # h_max = 0.12
    cols = np.nonzero(t.layers["lethal"].any(axis=0))[0]
    if lethal:
        assert set(cols) <= {48, 49, 50, 51} and len(cols) >= 1  # the edge at x = 5.0 m
        assert np.nanmax(t.layers["step_m"]) == pytest.approx(height, abs=1e-6)
    else:
        assert len(cols) == 0
    assert t.layers["dont_care"][:, 50].all() and not t.layers["dont_care"][:, 20].any()


def test_overhangs_by_vehicle_height():
    tree = Tree(
        (5.0, 5.0), 6.0, canopy_radius_m=1.0, canopy_base_m=4.0, branches=(Branch(1.2, 3.0, 0.0, 0.05),)
    )
    canopy = Canopy((5.0, 15.0), (4.0, 3.0), 2.4)
    w = build_world(WorldSpec(size_m=(10.0, 20.0), objects=(tree, canopy)), seed=0)
    under_branch, under_canopy = np.array([[7.0, 5.0]]), np.array([[5.0, 15.0]])
    for name, branch_lethal, canopy_lethal in (
        ("rover", False, False),
        ("tall", True, False),
        ("forklift", True, False),
        ("tractor", True, True),
    ):
        v = load_vehicle(name)
        tb = compute_truth(w, v, origin_xy_m=(6.0, 4.0), shape=(20, 20))  # around the branch
        tc = compute_truth(w, v, origin_xy_m=(4.0, 14.0), shape=(20, 20))  # under the canopy
        assert tb.sample("gap_m", under_branch)[0] == pytest.approx(1.2, abs=0.02)
        assert tc.sample("gap_m", under_canopy)[0] == pytest.approx(2.4, abs=0.02)
        assert bool(tb.sample("lethal", under_branch)[0]) == branch_lethal, name
        assert bool(tc.sample("lethal", under_canopy)[0]) == canopy_lethal, name


def test_ground_class_and_traversability():
    w = build_world(
        WorldSpec(
            size_m=(10.0, 4.0),
            label="asphalt",
            terrain=(Patch("water", center_m=(7.5, 2.0), size_m=(5.0, 4.0)),),
        ),
        seed=0,
    )
    rover = load_vehicle("rover")  # g(asphalt) = 0, g(water) = 1
    t = compute_truth(w, rover)
    np.testing.assert_allclose(t.sample("traversability", np.array([[2.0, 2.0]])), 1.0)
    assert t.sample("lethal", np.array([[8.0, 2.0]]))[0] == 1
    blind = compute_truth(w, rover, use_classes=False)
    assert not blind.layers["lethal"].any()


def test_object_top_is_the_support():
    w = build_world(
        WorldSpec(size_m=(10.0, 10.0), objects=(BoxObject((5.0, 5.0), (3.0, 3.0, 0.5), label="concrete"),)),
        seed=0,
    )
    t = compute_truth(w, load_vehicle("tall"))
    assert t.sample("height", np.array([[5.0, 5.0]]))[0] == pytest.approx(0.5, abs=1e-6)
    assert t.sample("step_m", np.array([[6.5, 5.0]]))[0] == pytest.approx(0.5, abs=1e-6)
    assert t.sample("lethal", np.array([[6.5, 5.0]]))[0] and not t.sample("lethal", np.array([[5.0, 5.0]]))[0]


@settings(max_examples=8, deadline=None)
@given(angle=st.floats(2.0, 40.0), yaw=st.floats(0.0, 360.0))
def test_any_ramp_any_direction_has_its_angle(angle, yaw):
    # at the tall vehicle's theta_max itself (30 deg) the computed slope is 30 +- 1e-6 and lethal
    # either way: the boundary is float rounding, not a rule
    assume(abs(angle - 30.0) > 1e-4)
    ramp = Ramp((4.0, 4.0), 5.0, 5.0, angle, yaw_deg=yaw)
    w = build_world(WorldSpec(size_m=(8.0, 8.0), resolution_m=0.05, terrain=(ramp,)), seed=0)
    t = compute_truth(w, load_vehicle("tall"), origin_xy_m=(3.0, 3.0), shape=(20, 20))
    np.testing.assert_allclose(t.layers["slope_deg"], angle, atol=1e-6)
    assert t.layers["lethal"].all() == (angle > 30.0) and t.layers["lethal"].any() == (angle > 30.0)
