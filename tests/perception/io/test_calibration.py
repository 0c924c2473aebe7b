"""Camera calibration YAML and named extrinsics: real monoforce files, and bad files named clearly."""

from __future__ import annotations

import numpy as np
import pytest
import yaml

from perception import CameraModel, InputError
from perception.io import (
    FrameGraph,
    camera_from_calibration,
    camera_from_info,
    read_camera_info,
    read_transforms,
    transform_points,
)

INFO = {
    "image_width": 640,
    "image_height": 480,
    "camera_name": "cam",
    "camera_matrix": {"rows": 3, "cols": 3, "data": [500.0, 0, 320, 0, 501.0, 240, 0, 0, 1]},
    "distortion_model": "plumb_bob",
    "distortion_coefficients": {"rows": 1, "cols": 5, "data": [-0.2, 0.05, 0.001, -0.001, 0.0]},
    "rectification_matrix": {"rows": 3, "cols": 3, "data": [1, 0, 0, 0, 1, 0, 0, 0, 1]},
    "projection_matrix": {"rows": 3, "cols": 4, "data": [500, 0, 320, 0, 0, 501, 240, 0, 0, 0, 1, 0]},
}


def _write(tmp_path, doc, name="c.yaml"):
    p = tmp_path / name
    p.write_text(yaml.safe_dump(doc))
    return p


def test_camera_info_yaml(tmp_path):
    cam = read_camera_info(_write(tmp_path, INFO))
    assert (cam.width, cam.height, cam.name) == (640, 480, "cam")
    np.testing.assert_array_equal(cam.K, [[500, 0, 320], [0, 501, 240], [0, 0, 1]])
    np.testing.assert_array_equal(cam.dist[:5], [-0.2, 0.05, 0.001, -0.001, 0.0])
    rational = {**INFO, "distortion_model": "rational_polynomial"}
    rational["distortion_coefficients"] = {"rows": 1, "cols": 8, "data": [0.1, 0, 0, 0, 0, 0.2, 0, 0]}
    assert read_camera_info(_write(tmp_path, rational)).dist[5] == 0.2


@pytest.mark.parametrize(
    ("change", "pattern"),
    [
        (
            {"camera_matrix": {"rows": 3, "cols": 3, "data": [1, 0, 0, 0, 1, 0, 0, 0]}},
            "rows x cols = 3 x 3 but data has 8",
        ),
        (
            {"camera_matrix": {"rows": 2, "cols": 4, "data": [500, 0, 320, 0, 0, 500, 240, 0]}},
            "camera_matrix: must be 3 x 3",
        ),
        ({"camera_matrix": [500, 0, 320, 0, 500, 240]}, "camera_matrix: must be 3 x 3 .9 values., got 6"),
        (
            {"projection_matrix": {"rows": 3, "cols": 3, "data": [1, 0, 0, 0, 1, 0, 0, 0, 1]}},
            "projection_matrix: must be 3 x 4",
        ),
        ({"rectification_matrix": {"data": [1, 0, 0]}}, "rectification_matrix: must be 3 x 3"),
        (
            {"distortion_coefficients": {"rows": 1, "cols": 3, "data": [0.1, 0.2, 0.3]}},
            "needs 0 or 4 or 5 or 8 coefficients, got 3",
        ),
        ({"distortion_model": "equidistant"}, "distortion_model 'equidistant' is not supported"),
        ({"camera_matrix": {"data": ["a", 0, 0, 0, 1, 0, 0, 0, 1]}}, "not a number"),
        ({"image_width": 0}, "size must be positive"),
    ],
)
def test_camera_info_bad(tmp_path, change, pattern):
    p = _write(tmp_path, {**INFO, **change})
    with pytest.raises(InputError, match=pattern) as exc:
        read_camera_info(p)
    assert str(p) in str(exc.value)


def test_camera_info_missing_key_and_file(tmp_path):
    p = _write(tmp_path, {k: v for k, v in INFO.items() if k != "camera_matrix"})
    with pytest.raises(InputError, match="missing key 'camera_matrix'"):
        read_camera_info(p)
    with pytest.raises(InputError, match="does not exist"):
        read_camera_info(tmp_path / "none.yaml")
    (tmp_path / "bad.yaml").write_text("a: [1, 2\n")
    with pytest.raises(InputError, match="not valid YAML"):
        read_camera_info(tmp_path / "bad.yaml")


def test_camera_from_info_matches_camera_model():
    cam = camera_from_info(640, 480, np.eye(3) * [400, 400, 1], (), "", name="x")
    assert isinstance(cam, CameraModel) and not cam.has_distortion


def _T(R, t):
    T = np.eye(4)
    T[:3, :3], T[:3, 3] = R, t
    return T


def _tf_doc(**mats):
    return {k: {"rows": 4, "cols": 4, "data": [f"{v:.3f}" for v in np.ravel(T)]} for k, T in mats.items()}


def test_transforms_compose_any_two_frames(tmp_path):
    Rz = np.array([[0.0, -1, 0], [1, 0, 0], [0, 0, 1]])  # 90 deg about z
    optical = np.array([[0.0, 0, 1], [-1, 0, 0], [0, -1, 0]])  # optical axes in a body frame
    doc = _tf_doc(
        T_base_link__os_sensor=_T(Rz, [0.1, 0, 0.5]),
        T_base_link__camera_front=_T(optical, [0.3, 0, 0.2]),
        T_base_link__base_footprint=_T(np.eye(3), [0, 0, -0.1]),
    )
    g = read_transforms(_write(tmp_path, doc, "transformations.yaml"))
    assert g.frames == ("base_footprint", "base_link", "camera_front", "os_sensor") and g.roots() == (
        "base_link",
    )
    # a point 2 m ahead of the robot, seen by the lidar (rotated 90 deg): lidar coords (0, -1.9, -0.5)
    p_lidar = np.array([[0.0, -1.9, -0.5]])
    T_cam_lidar = g.lookup("camera_front", "os_sensor")
    np.testing.assert_allclose(transform_points(T_cam_lidar, p_lidar), [[0, 0.2, 1.7]], atol=1e-12)
    np.testing.assert_allclose(g.lookup("os_sensor", "camera_front") @ T_cam_lidar, np.eye(4), atol=1e-12)
    np.testing.assert_allclose(g.lookup("base_footprint", "os_sensor")[:3, 3], [0.1, 0, 0.6], atol=1e-12)


def test_transforms_bad(tmp_path):
    good = _tf_doc(T_a__b=np.eye(4))
    cases = {
        "T_a_b": (good["T_a__b"], "not of the form T_<parent>__<child>"),
        "T_a__c": ({"rows": 3, "cols": 3, "data": list(range(9))}, r"key T_a__c: must be 4 x 4"),
        "T_a__d": (
            {"rows": 4, "cols": 4, "data": [2, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1]},
            "key T_a__d: rotation",
        ),
        "T_a__e": (
            {"rows": 4, "cols": 4, "data": [-1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1]},
            "key T_a__e: rotation.*det",
        ),
        "T_a__f": (
            {"rows": 4, "cols": 4, "data": [1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1, 0, 0, 0, 1, 1]},
            "key T_a__f: last row",
        ),
    }
    for key, (node, pattern) in cases.items():
        p = _write(tmp_path, {**good, key: node}, f"{key}.yaml")
        with pytest.raises(InputError, match=pattern) as exc:
            read_transforms(p)
        assert str(p) in str(exc.value)
    g = read_transforms(_write(tmp_path, {**good, **_tf_doc(T_x__y=np.eye(4))}))
    with pytest.raises(InputError, match="no chain of transforms from frame 'b' to frame 'y'"):
        g.lookup("y", "b")
    with pytest.raises(InputError, match="unknown target frame 'zz'"):
        g.lookup("zz", "b")


def test_monoforce_calibrations(shared_data):
    root = shared_data / "monoforce"
    husky = read_transforms(root / "husky" / "calibration" / "transformations.yaml")
    # husky gives camera_front twice (from base_link and from os_sensor): the two chains agree
    direct = husky.lookup("base_link", "camera_front")
    via = husky.static[("base_link", "os_sensor")] @ husky.static[("os_sensor", "camera_front")]
    np.testing.assert_allclose(direct, via, atol=2e-3)
    # rows/cols optional (husky_oru omits rows once); 8 coefficients labelled plumb_bob (tradr_2022)
    assert "ids_camera" in read_transforms(root / "husky_oru" / "calibration" / "transformations.yaml").frames
    cam = camera_from_calibration(root / "tradr_2022" / "calibration", "camera_front", ref_frame="os_sensor")
    assert (cam.width, cam.height) == (1232, 1616) and cam.dist[5] == pytest.approx(0.4906281829)
    # a point 5 m straight ahead of the robot base lands near the image centre, in front of the camera
    T_base_lidar = read_transforms(root / "tradr_2022" / "calibration" / "transformations.yaml").lookup(
        "os_sensor", "base_link"
    )
    uv, depth, vis = cam.project(transform_points(T_base_lidar, np.array([[5.0, 0.0, 0.35]])))
    assert vis[0] and depth[0] == pytest.approx(4.87, abs=0.05)
    assert abs(uv[0, 0] - cam.K[0, 2]) < 30 and abs(uv[0, 1] - cam.K[1, 2]) < 30
    with pytest.raises(InputError, match=r"no intrinsics .*camera_front.*pass intrinsics=FILE"):
        camera_from_calibration(root / "marv" / "calibration", "camera_front")


def test_intrinsics_override(tmp_path, shared_data):
    p = _write(tmp_path, {**INFO, "image_width": 1920, "image_height": 1200})
    cam = camera_from_calibration(shared_data / "monoforce" / "marv" / "calibration", intrinsics=p)
    expected = FrameGraph(
        static=read_transforms(
            shared_data / "monoforce" / "marv" / "calibration" / "transformations.yaml"
        ).static
    ).lookup("camera_front", "os_sensor")
    np.testing.assert_allclose(cam.T_cam_from_ref, expected)
    assert cam.width == 1920 and cam.name == "camera_front"
