from __future__ import annotations

import numpy as np
import pytest

from perception import CameraModel, InputError


def _cam(dist=(0, 0, 0, 0, 0)):
    K = np.array([[500.0, 0, 320], [0, 500.0, 240], [0, 0, 1]])
    # reference frame: x forward, y left, z up (ROS body); optical: x right, y down, z forward
    R = np.array([[0, -1, 0], [0, 0, -1], [1, 0, 0]], dtype=float)
    T = np.eye(4)
    T[:3, :3] = R
    return CameraModel(640, 480, K, np.array(dist, float), T)


def test_project_exact_pixels():
    cam = _cam()
    pts = np.array([[10.0, 0, 0], [10.0, -1.0, 0.5], [-5.0, 0, 0]])
    uv, depth, vis = cam.project(pts)
    np.testing.assert_allclose(uv[0], [320, 240])
    np.testing.assert_allclose(uv[1], [320 + 50, 240 - 25])
    np.testing.assert_allclose(depth[:2], [10, 10])
    assert vis.tolist() == [True, True, False]


def test_rays_reproject_to_their_pixels():
    for dist in [(0, 0, 0, 0, 0), (0.1, -0.02, 0.001, -0.001, 0.003)]:
        cam = _cam(dist)
        origin, rays = cam.pixel_rays(stride=40)
        pts = origin + 7.0 * rays.reshape(-1, 3)
        uv, _, vis = cam.project(pts)
        us, vs = np.meshgrid(np.arange(0, 640, 40), np.arange(0, 480, 40))
        assert vis.all()
        np.testing.assert_allclose(uv, np.stack([us.ravel(), vs.ravel()], 1), atol=1e-3)


def test_scaled_keeps_projection():
    cam = _cam()
    small = cam.scaled(320, 240)
    pt = np.array([[10.0, -1.0, 0.5]])
    uv, _, _ = cam.project(pt)
    uv2, _, _ = small.project(pt)
    np.testing.assert_allclose((uv2 + 0.5) * 2 - 0.5, uv)


def test_bad_calibration():
    with pytest.raises(InputError, match="K must have shape"):
        CameraModel(640, 480, np.eye(2))
    with pytest.raises(InputError, match="rigid"):
        CameraModel(640, 480, np.array([[1.0, 0, 1], [0, 1, 1], [0, 0, 1]]), T_cam_from_ref=np.ones((4, 4)))
    with pytest.raises(InputError, match="distortion"):
        CameraModel(640, 480, np.array([[1.0, 0, 1], [0, 1, 1], [0, 0, 1]]), dist=np.zeros(3))
