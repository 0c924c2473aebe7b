"""Scan-to-map registration: a pose error is found and undone; untrustworthy matches keep the pose."""

from __future__ import annotations

import numpy as np
import pytest

from perception import (
    CameraModel,
    ConfigError,
    RegistrationParams,
    TraversabilityAnalyser,
    fuse_frames,
    register_scan,
)
from perception._pipeline import corrected_frame
from perception.io import CameraImage, Frame


def _rigid(yaw_deg: float, t) -> np.ndarray:
    a = np.radians(yaw_deg)
    T = np.eye(4)
    T[:2, :2] = [[np.cos(a), -np.sin(a)], [np.sin(a), np.cos(a)]]
    T[:3, 3] = t
    return T


def _move(T: np.ndarray, p: np.ndarray) -> np.ndarray:
    return p @ T[:3, :3].T + T[:3, 3]


def _scene(rng, n: int = 60_000, *, walls: bool = True) -> np.ndarray:
    """Samples of a 20 x 20 m yard: gently rolling ground and, with ``walls``, three box-shaped
    buildings whose faces constrain x, y and yaw."""
    g = rng.uniform([-10, -10], [10, 10], (n, 2))
    ground = np.c_[g, 0.15 * np.sin(g[:, 0] / 3.0) * np.cos(g[:, 1] / 4.0)]
    if not walls:
        return ground
    parts = [ground]
    for x0, y0, w, d, h in (
        (3.0, 2.0, 2.0, 4.0, 2.0),
        (-6.0, -4.0, 5.0, 1.5, 1.5),
        (-2.0, 6.0, 1.0, 1.0, 3.0),
    ):
        m = n // 20
        for axis in (0, 1):  # the four faces
            for side in (0.0, 1.0):
                u, z = rng.uniform(0, 1, m), rng.uniform(0, h, m)
                x = x0 + (side * w if axis == 0 else u * w)
                y = y0 + (u * d if axis == 0 else side * d)
                parts.append(np.c_[np.broadcast_to(x, m), np.broadcast_to(y, m), z])
    return np.concatenate(parts)


ERROR = _rigid(0.8, [0.15, -0.08, 0.04])  # the scan's pose is off by this (world -> world)


def test_a_pose_error_is_found_and_undone():
    rng = np.random.default_rng(0)
    map_pts, scan_true = _scene(rng), _scene(rng)  # two samplings of the same yard
    scan = _move(ERROR, scan_true)
    reg = register_scan(map_pts, scan, np.zeros(3))
    assert reg.accepted, reg.reason
    fixed = _move(reg.correction, scan)
    assert np.percentile(np.linalg.norm(fixed - scan_true, axis=1), 95) < 0.03
    np.testing.assert_allclose(reg.correction @ ERROR, np.eye(4), atol=0.01)
    assert 0.15 < reg.translation_m < 0.3 and reg.fitness > 0.9 and reg.constraint > 0.02
    # already aligned: (almost) nothing to correct
    again = register_scan(map_pts, scan_true, np.zeros(3))
    assert again.accepted and again.translation_m < 0.01 and again.rotation_deg < 0.1


def test_far_from_the_world_origin_the_correction_is_sized_at_the_sensor():
    """A yard 2 km from the world's origin (a map in a UTM-sized frame): the same small error about
    the sensor is found, and its size is how far it moves the sensor, not the world's origin."""
    rng = np.random.default_rng(5)
    far = np.array([2000.0, -1500.0, 30.0])
    map_pts, scan_true = _scene(rng) + far, _scene(rng) + far
    to, back = _rigid(0.0, far), _rigid(0.0, -far)
    error = to @ ERROR @ back  # ERROR about the sensor at ``far``
    reg = register_scan(map_pts, _move(error, scan_true), far)
    assert reg.accepted, reg.reason
    assert 0.15 < reg.translation_m < 0.3  # about ERROR's 0.18 m, not its rotation's 35 m at the origin
    fixed = _move(reg.correction, _move(error, scan_true))
    assert np.percentile(np.linalg.norm(fixed - scan_true, axis=1), 95) < 0.03


def test_a_bare_plane_constrains_no_slide_so_the_pose_stands():
    rng = np.random.default_rng(1)
    flat = _scene(rng, walls=False)
    flat[:, 2] = 0.0
    reg = register_scan(flat, _move(ERROR, flat[::2]), np.zeros(3))
    assert not reg.accepted and "unconstrained" in reg.reason
    np.testing.assert_array_equal(reg.correction, np.eye(4))


def test_untrustworthy_matches_keep_the_given_pose():
    rng = np.random.default_rng(2)
    map_pts, scan_true = _scene(rng), _scene(rng)
    shifted = _move(_rigid(0.0, [0.9, 0.0, 0.0]), scan_true)
    far = register_scan(map_pts, shifted, np.zeros(3), RegistrationParams(max_translation_m=0.5))
    assert not far.accepted and ("beyond" in far.reason or "fitness" in far.reason)
    other = register_scan(map_pts, scan_true + np.array([0.0, 0.0, 5.0]), np.zeros(3))  # nothing within 0.5 m
    assert not other.accepted and "fitness" in other.reason
    few = register_scan(map_pts[:10], scan_true, np.zeros(3))
    assert not few.accepted and "too few" in few.reason
    assert far.to_dict()["accepted"] is False and set(far.to_dict()) >= {"reason", "fitness", "translation_m"}


def test_bad_parameters_name_the_field():
    bad = {"voxel_m": 0, "min_fitness": 2, "max_iterations": 0, "max_rotation_deg": float("nan")}
    for name, value in bad.items():
        with pytest.raises(ConfigError, match=f"RegistrationParams.{name}"):
            RegistrationParams(**{name: value}).validate()


def _frame(index: int, points: np.ndarray, pose: np.ndarray, images=()) -> Frame:
    return Frame(index, 0, points.astype(np.float32), "world", "lidar", pose, images=tuple(images))


def test_fuse_frames_corrects_the_second_scan_and_reports_it():
    rng = np.random.default_rng(3)
    sensor = _rigid(0.0, [0.0, 0.0, 1.5])
    first = _frame(0, _scene(rng), sensor)
    # the second scan as a drifting odometry gives it: points and pose both off by ERROR
    second = _frame(1, _move(ERROR, _scene(rng)), ERROR @ sensor)
    out = fuse_frames(
        TraversabilityAnalyser("rover"), [first, second], classes="none", register=RegistrationParams()
    )
    (_, r0), (f1, r1) = list(out)
    assert r0.registration is None  # nothing to match against yet
    assert r1.registration is not None and r1.registration.accepted
    np.testing.assert_allclose(f1.T_world_from_sensor, sensor, atol=0.01)
    assert r1.to_dict()["registration"]["accepted"] is True
    plain = list(fuse_frames(TraversabilityAnalyser("rover"), [first, second], classes="none"))
    assert plain[1][1].registration is None and np.allclose(plain[1][0].T_world_from_sensor, ERROR @ sensor)


def test_a_corrected_frame_keeps_its_cameras_on_its_points():
    rng = np.random.default_rng(4)
    pts = _scene(rng, 2000)
    T = np.eye(4)
    T[:3, :3] = [[0.0, -1.0, 0.0], [0.0, 0.0, -1.0], [1.0, 0.0, 0.0]]  # looking along +x from 1 m up
    T[:3, 3] = -T[:3, :3] @ np.array([-12.0, 0.0, 1.0])
    cam = CameraModel(200, 100, [[100.0, 0, 99.5], [0, 100.0, 49.5], [0, 0, 1]], T_cam_from_ref=T)
    frame = _frame(0, pts, np.eye(4), [CameraImage(np.zeros((100, 200, 3), np.uint8), cam, 0, "cam")])
    moved = corrected_frame(frame, ERROR)
    uv0, _, ok0 = cam.project(pts)
    uv1, _, ok1 = moved.images[0].camera.project(moved.points.astype(np.float64))
    np.testing.assert_array_equal(ok0, ok1)
    np.testing.assert_allclose(uv0[ok0], uv1[ok1], atol=1e-2)
    np.testing.assert_allclose(moved.points, _move(ERROR, pts), atol=1e-4)


def test_points_and_rows_near_are_the_snapshot_cut_to_the_sphere():
    rng = np.random.default_rng(6)
    ana = TraversabilityAnalyser("rover")
    ana.update(_scene(rng, 20_000))
    xyz = ana.cloud.xyz
    for centre, r in (([0.0, 0.0, 1.0], 5.0), ([9.0, -9.0, 0.0], 3.0), ([50.0, 0.0, 0.0], 2.0)):
        c = np.asarray(centre)
        want = xyz[np.linalg.norm(xyz - c, axis=1) <= r]
        np.testing.assert_array_equal(ana.points_near(c, r), want)
        rows, pts = ana.rows_near(c, r)  # the same points, with their rows of the cloud
        np.testing.assert_array_equal(rows, np.flatnonzero(np.linalg.norm(xyz - c, axis=1) <= r))
        np.testing.assert_array_equal(pts, xyz[rows])
