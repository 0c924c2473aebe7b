"""LiDAR and camera: geometry, noise model, and images that agree with the camera's projection."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from perception import CameraModel, InputError, class_id
from scenarios import LIDAR_PRESETS, WorldSpec, build_world, render_training_views, render_view, simulate_scan
from scenarios.sim._objects import BoxObject
from scenarios.sim._rig import BODY_FROM_OPTICAL, camera_in_world
from scenarios.sim._trajectory import mount_transform


@pytest.fixture(scope="module")
def flat_world():
    return build_world(
        WorldSpec(size_m=(40.0, 40.0), resolution_m=0.2, objects=(BoxObject((26.0, 20.0), (1.0, 4.0, 2.0)),)),
        seed=0,
    )


def _pose(x=20.0, y=20.0, z=1.5):
    T = np.eye(4)
    T[:3, 3] = (x, y, z)
    return T


@pytest.mark.parametrize("name", ["VLP-16", "OS1-64", "OS1-128"])
def test_presets_noise_free_points_lie_on_the_surfaces(flat_world, name):
    spec = replace(LIDAR_PRESETS[name], range_noise_m=0.0, dropout_rate=0.0)
    scan = simulate_scan(flat_world, spec, _pose(), np.random.default_rng(0))
    assert scan.points.dtype == np.float32 and scan.points.shape[1] == 3 and len(scan) <= spec.rays
    ground = scan.labels == class_id("grass")
    assert ground.sum() > 0.3 * len(scan)
    np.testing.assert_allclose(scan.points[ground, 2], 0.0, atol=1e-4)
    assert set(np.unique(scan.ring)) <= set(range(spec.beams))
    # the box's front face at x = 25.5 (it stands on the ground, 2 m tall)
    box = scan.labels == class_id("container/generic-object")
    assert box.any() and np.all(scan.points[box, 0] >= 25.5 - 1e-3)


def test_noise_dropout_and_outliers():
    w = build_world(WorldSpec(size_m=(40.0, 40.0), resolution_m=0.5), seed=0)
    base = replace(LIDAR_PRESETS["OS1-64"], range_noise_m=0.0, dropout_rate=0.0)
    clean = simulate_scan(w, base, _pose(), np.random.default_rng(3))
    noisy = simulate_scan(w, replace(base, range_noise_m=0.03), _pose(), np.random.default_rng(3))
    d = np.linalg.norm(noisy.points - noisy.origin, axis=1) - np.linalg.norm(
        clean.points - clean.origin, axis=1
    )
    assert 0.025 < d.std() < 0.035
    dropped = simulate_scan(w, replace(base, dropout_rate=0.2), _pose(), np.random.default_rng(3))
    assert 0.17 < 1 - len(dropped) / len(clean) < 0.23
    out = simulate_scan(w, replace(base, outlier_rate=0.05), _pose(), np.random.default_rng(3))
    spurious = out.labels == -1
    assert 0.03 < spurious.mean() < 0.07
    assert np.all(out.points[spurious, 2] > -1e-4)  # in front of the ground, never below it


def _camera(world, xyz=(20.0, 20.0, 1.5), rpy=(0.0, 10.0, 0.0)):
    K = np.array([[200.0, 0, 159.5], [0, 200.0, 99.5], [0, 0, 1]])
    cam = CameraModel(320, 200, K, np.array([-0.1, 0.01, 0, 0, 0]), name="front")
    T = mount_transform(xyz, rpy)
    T[:3, :3] = T[:3, :3] @ BODY_FROM_OPTICAL
    return camera_in_world(cam, T)


def test_render_agrees_with_projection(flat_world):
    cam = _camera(flat_world)
    rgb, mask = render_view(flat_world, cam)
    assert rgb.shape == (200, 320, 3) and rgb.dtype == np.uint8
    assert mask.shape == (200, 320) and mask.dtype == np.int16
    assert mask[0, 160] == class_id("sky") and mask[-1, 160] == class_id("grass")
    # points on the box's front face project onto box pixels, ground points onto grass pixels
    box_pts = np.array([[25.5, 20.0 + dy, z] for dy in (-1.0, 0.0, 1.0) for z in (0.5, 1.0, 1.5)])
    ground_pts = np.array([[x, 20.0 + dy, 0.0] for x in (22.0, 23.0, 24.0) for dy in (-1.0, 0.0, 1.0)])
    for pts, cls in ((box_pts, "container/generic-object"), (ground_pts, "grass")):
        uv, _, vis = cam.project(pts)
        assert vis.all()
        u, v = np.rint(uv).astype(int).T
        assert np.all(mask[v, u] == class_id(cls))


def test_render_is_deterministic(flat_world):
    cam = _camera(flat_world)
    a = render_view(flat_world, cam, rng=np.random.default_rng(5))
    b = render_view(flat_world, cam, rng=np.random.default_rng(5))
    assert a[0].tobytes() == b[0].tobytes() and a[1].tobytes() == b[1].tobytes()


def test_training_views():
    views = render_training_views(3, seed=7, width=96, height=64)
    assert len(views) == 3
    for rgb, mask in views:
        assert rgb.shape == (64, 96, 3) and rgb.dtype == np.uint8
        assert mask.shape == (64, 96) and mask.dtype == np.int16
        assert mask.min() >= 0 and mask.max() < 25
    again = render_training_views(3, seed=7, width=96, height=64)
    assert all(a[0].tobytes() == b[0].tobytes() for a, b in zip(views, again, strict=True))
    with pytest.raises(InputError, match="'width'"):
        render_training_views(1, seed=0, width=4, height=64)
