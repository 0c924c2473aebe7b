"""The vehicle's own place in its scan (``perception/_footprint.py``): its body's returns are dropped,
the ground it stands on is known."""

from __future__ import annotations

import math

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from perception import TraversabilityAnalyser, load_vehicle
from perception._footprint import body_returns, ground_fill

ROVER = load_vehicle("rover")


def _pose(x: float, y: float, yaw: float, z: float = 0.0) -> np.ndarray:
    c, s = math.cos(yaw), math.sin(yaw)
    t = np.eye(4)
    t[:3, :3] = [[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]]
    t[:3, 3] = [x, y, z]
    return t


def _ring_scan(*, blind_m: float, reach_m: float = 6.0, ground_z: float = 0.0, step_m: float = 0.04):
    """Flat ground at ``ground_z`` seen from 0.6 m up, nothing within ``blind_m`` of the sensor (the
    body and the lowest beam hide it), plus a few returns off the vehicle's own body."""
    g = np.arange(-reach_m, reach_m, step_m) + step_m / 2
    xx, yy = np.meshgrid(g, g, indexing="ij")
    r = np.hypot(xx, yy)
    keep = (r >= blind_m) & (r <= reach_m)
    ground = np.c_[xx[keep], yy[keep], np.full(keep.sum(), ground_z)]
    rng = np.random.default_rng(0)
    body = np.c_[rng.uniform(-0.4, 0.4, 300), rng.uniform(-0.3, 0.3, 300), rng.uniform(0.2, 0.55, 300)]
    return ground, body


def test_the_bodys_returns_are_dropped_with_or_without_no_return_rows():
    ground, body = _ring_scan(blind_m=1.2)
    scan = np.vstack([ground, body])
    origin = np.array([0.0, 0.0, 0.6])
    with_nan = np.vstack([scan, np.full((50, 3), np.nan)])
    clouds = []
    for pts in (scan, with_nan):
        ana = TraversabilityAnalyser(ROVER)
        res = ana.update(pts, origin=origin, base_pose=np.eye(4))
        assert res.stats.points_own == len(body)
        clouds.append(ana.cloud)
    a, b = clouds
    assert len(a.xyz) == len(b.xyz) and np.array_equal(a.xyz, b.xyz)
    np.testing.assert_array_equal(a.traversability, b.traversability)
    # nothing of the body is left as a point above the ground under the vehicle
    under = (np.abs(a.xyz[:, 0]) < 0.5) & (np.abs(a.xyz[:, 1]) < 0.35)
    assert under.any() and np.all(np.abs(a.xyz[under, 2]) < 0.06)


def test_without_the_pose_the_body_is_an_obstacle_and_the_start_unknown():
    """What the footprint rule fixes: the same scan read without the vehicle's pose."""
    ground, body = _ring_scan(blind_m=1.2)
    ana = TraversabilityAnalyser(ROVER)
    ana.update(np.vstack([ground, body]), origin=np.array([0.0, 0.0, 0.6]))
    c = ana.cloud
    under = (np.abs(c.xyz[:, 0]) < 0.5) & (np.abs(c.xyz[:, 1]) < 0.35) & c.surface
    assert np.all(c.xyz[under, 2] > 0.1)  # only the body is there


def test_the_vehicle_stands_on_known_traversable_ground():
    # the real ground lies 4 cm below the contact plane (mulch, a calibration offset): the filled
    # blind zone meets it without a step
    ground, body = _ring_scan(blind_m=1.5, ground_z=-0.04)
    ana = TraversabilityAnalyser(ROVER)
    ana.update(np.vstack([ground, body]), origin=np.array([0.0, 0.0, 0.6]), base_pose=np.eye(4))
    c = ana.cloud
    near = (np.hypot(c.xyz[:, 0], c.xyz[:, 1]) < 2.0) & c.surface
    assert near.sum() > 300
    flat = 1 - ROVER.ground_factor(-1)  # unlabelled flat ground
    assert np.all(c.traversability[near] > 0.9 * flat), np.sort(c.traversability[near])[:5]
    assert np.nanmax(c.step_m[near]) < ROVER.h_max


def test_a_wall_beside_the_vehicle_stays_a_wall():
    """The fill joins ground-like returns only: an obstacle in the blind ring is no membrane support."""
    ground, body = _ring_scan(blind_m=1.5)
    wy = np.arange(-0.6, 0.6, 0.04)
    wz = np.arange(0.0, 0.8, 0.04)
    yy, zz = np.meshgrid(wy, wz, indexing="ij")
    wall = np.c_[np.full(yy.size, 1.65), yy.ravel(), zz.ravel()]  # in the columns at 1.6-1.7 m
    ana = TraversabilityAnalyser(ROVER)
    ana.update(np.vstack([ground, body, wall]), origin=np.array([0.0, 0.0, 0.6]), base_pose=np.eye(4))
    c = ana.cloud
    at_wall = (np.floor(c.xyz[:, 0] / 0.1) == 16) & (np.abs(c.xyz[:, 1]) < 0.5) & c.surface
    assert at_wall.any() and np.all(c.traversability[at_wall] == 0)
    between = (c.xyz[:, 0] > 0.6) & (c.xyz[:, 0] < 1.3) & (np.abs(c.xyz[:, 1]) < 0.3) & c.surface
    assert between.any() and np.all(np.abs(c.xyz[between, 2]) < 0.06)  # no ramp up to the wall's top


def test_real_returns_replace_the_filled_ground():
    ground, body = _ring_scan(blind_m=1.5, ground_z=-0.04)
    origin = np.array([0.0, 0.0, 0.6])
    ana = TraversabilityAnalyser(ROVER)
    ana.update(np.vstack([ground, body]), origin=origin, base_pose=np.eye(4))
    # the vehicle drives 3 m on: it now sees the ground where it stood
    moved = _pose(3.0, 0.0, 0.0)
    g2, b2 = _ring_scan(blind_m=1.5, ground_z=-0.04)
    shift = np.array([3.0, 0.0, 0.0])
    ana.update(np.vstack([g2, b2]) + shift, origin=origin + shift, base_pose=moved)
    c = ana.cloud
    where_it_stood = (np.abs(c.xyz[:, 0]) < 0.4) & (np.abs(c.xyz[:, 1]) < 0.3) & c.surface
    assert where_it_stood.any()
    np.testing.assert_allclose(c.xyz[where_it_stood, 2], -0.04, atol=1e-6)  # the real ground only


@settings(max_examples=40, deadline=None)
@given(
    x=st.floats(-50, 50),
    y=st.floats(-50, 50),
    yaw=st.floats(-math.pi, math.pi),
    u=st.floats(-1.0, 1.0),
    v=st.floats(-1.0, 1.0),
    h=st.floats(-0.2, 1.0),
)
def test_a_point_is_the_bodys_exactly_when_it_lies_in_the_box(x, y, yaw, u, v, h):
    pose = _pose(x, y, yaw)
    local = np.array([u, v, h])
    world = pose[:3, :3] @ local + pose[:3, 3]
    inside = body_returns(world[None], pose, length_m=1.0, width_m=0.6, height_m=0.6, margin_m=0.05)[0]
    expect = abs(u) <= 0.55 and abs(v) <= 0.35 and 0.05 < h <= 0.65
    if min(abs(abs(u) - 0.55), abs(abs(v) - 0.35), abs(h - 0.05), abs(h - 0.65)) > 1e-9:
        assert inside == expect


def test_the_fill_covers_the_footprint_on_its_contact_plane_and_leaves_real_columns_alone():
    pose = _pose(2.0, -1.0, 0.7, z=0.3)
    real = np.array([[20, -10], [21, -10]])  # two columns near the footprint hold real returns
    ij, z = ground_fill(
        pose, length_m=1.0, width_m=0.6, fill_m=0.0, voxel_m=0.1, real_ij=real, real_z=np.array([0.3, 0.3])
    )
    assert len(ij) > 0.9 * (1.0 * 0.6) / 0.01  # about every column under the 1 x 0.6 m footprint
    np.testing.assert_allclose(z, 0.3, atol=1e-9)  # a level contact plane at the pose's height
    assert not {tuple(r) for r in real} & {tuple(r) for r in ij}
