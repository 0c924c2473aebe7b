"""Frames from files: clouds placed in the world by a pose CSV, with their images and cameras."""

from __future__ import annotations

import cv2
import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from perception import CameraModel, InputError
from perception.io import (
    camera_from_calibration,
    iter_file_frames,
    read_cloud,
    read_image,
    read_pose_csv,
    stamp_from_path,
    transform_points,
)

S = 1_000_000_000
WORLD = np.random.default_rng(5).uniform([-5, -5, 0], [5, 5, 2], size=(30, 3))


def _pose(k):
    T = np.eye(4)
    T[:3, :3] = Rotation.from_euler("zy", [10 * k, 3], degrees=True).as_matrix()
    T[:3, 3] = [k * 0.5, 0.1 * k, 0.4]
    return T


def _scene(tmp_path, n=3):
    """n scans named sec_nsec.npz (structured, as monoforce), a pose CSV covering them, one PNG each."""
    clouds, images, rows = [], [], []
    for k in range(n + 1):
        rows.append(",".join([f"{100 + k}.25", *(f"{v:.15g}" for v in _pose(k)[:3].ravel())]))
    (tmp_path / "poses.csv").write_text(
        "stamp,T00,T01,T02,T03,T10,T11,T12,T13,T20,T21,T22,T23\n" + "\n".join(rows)
    )
    for k in range(n):
        T_mid = read_pose_csv(tmp_path / "poses.csv").at([(100 + k) * S + S // 4 + S // 2])[0]
        p = transform_points(np.linalg.inv(T_mid), WORLD)
        rec = np.zeros(len(p) + 2, dtype=[("x", "<f4"), ("y", "<f4"), ("z", "<f4"), ("t", "<u4")])
        rec["x"][:-2], rec["y"][:-2], rec["z"][:-2] = p.T  # two all-zero rows: no returns
        rec["t"] = k
        path = tmp_path / f"{100 + k}_750000000.npz"
        np.savez(path, cloud=rec)
        clouds.append(path)
        img = np.full((60, 80, 3), [10 * k, 20, 30], np.uint8)
        cv2.imwrite(str(tmp_path / f"{k}.png"), cv2.cvtColor(img, cv2.COLOR_RGB2BGR))
        images.append(tmp_path / f"{k}.png")
    return clouds, images


def test_clouds_with_pose_csv_land_in_the_world(tmp_path):
    clouds, images = _scene(tmp_path)
    cam = CameraModel(160, 120, [[100, 0, 80], [0, 100, 60], [0, 0, 1]], T_cam_from_ref=_pose(7), name="c")
    frames = list(iter_file_frames(clouds, poses=tmp_path / "poses.csv", images=images, camera=cam))
    assert [f.index for f in frames] == [0, 1, 2]
    for k, f in enumerate(frames):
        assert (
            f.stamp_ns == (100 + k) * S + 3 * S // 4 and f.frame_id == "world" and f.sensor_frame == "lidar"
        )
        assert np.isnan(f.points[-2:]).all()
        np.testing.assert_allclose(f.points[:-2], WORLD, atol=1e-5)
        assert f.fields["t"].tolist() == [k] * (len(WORLD) + 2)
        (img,) = f.images
        assert img.image.shape == (60, 80, 3) and img.image[0, 0].tolist() == [10 * k, 20, 30]
        # the camera was calibrated at 160 x 120: scaled to the image, extrinsic now from the world
        assert (img.camera.width, img.camera.height) == (80, 60)
        np.testing.assert_allclose(img.camera.T_cam_from_ref, _pose(7) @ np.linalg.inv(f.T_world_from_sensor))
        sensor_pts = transform_points(np.linalg.inv(f.T_world_from_sensor), f.points[:-2])
        np.testing.assert_allclose(
            img.camera.project(f.points[:-2])[0], cam.scaled(80, 60).project(sensor_pts)[0]
        )


def test_without_poses(tmp_path):
    clouds, _ = _scene(tmp_path, 1)
    (f,) = iter_file_frames(clouds)
    assert f.frame_id == "lidar" and f.images == ()
    np.testing.assert_array_equal(f.points, read_cloud(clouds[0]))
    level = np.eye(4)
    level[2, 3] = 0.5
    (g,) = iter_file_frames(clouds, T_world_from_sensor=level, world_frame="base_link")
    assert g.frame_id == "base_link"
    np.testing.assert_allclose(g.points[:-2, 2], f.points[:-2, 2] + 0.5)
    (tmp_path / "scan.ply").write_text(
        "ply\nformat ascii 1.0\nelement vertex 1\nproperty float x\n"
        "property float y\nproperty float z\nend_header\n1 2 3\n"
    )
    (h,) = iter_file_frames([tmp_path / "scan.ply"])  # no stamp in the name: fine without poses
    assert h.stamp_ns == 0


@pytest.mark.parametrize("posed", [False, True])
def test_inf_rows_stay_non_finite_without_a_warning(tmp_path, posed):
    """A text cloud with inf (and NaN) rows: through the transform (inf * 0 in the matmul) they stay
    non-finite, and nothing warns (warnings are errors here); the finite rows are placed as usual."""
    path = tmp_path / "scan.xyz"
    path.write_text("1 2 3\ninf 0 0\n0 -inf 1\nnan 0 0\n4 5 6\n")
    T = _pose(2) if posed else None
    (f,) = iter_file_frames([path], T_world_from_sensor=T, world_frame="world")
    finite = np.isfinite(f.points).all(axis=1)
    assert finite.tolist() == [True, False, False, False, True]
    want = np.array([[1.0, 2, 3], [4, 5, 6]])
    np.testing.assert_allclose(f.points[finite], want if T is None else transform_points(T, want))
    out = transform_points(_pose(1), np.array([[np.inf, 0, 0], [1.7e308, 1.7e308, 0]]))  # overflows to inf
    assert not np.isfinite(out).all(axis=1).any()


def test_file_frame_errors(tmp_path):
    clouds, images = _scene(tmp_path)
    poses = tmp_path / "poses.csv"
    with pytest.raises(InputError, match="images were given without a camera"):
        list(iter_file_frames(clouds, images=images))
    with pytest.raises(InputError, match="images has 1 entries for 3 clouds"):
        list(iter_file_frames(clouds, images=images[:1]))
    with pytest.raises(InputError, match=r"stamp 99\.000000000 is outside the poses of lidar in world"):
        list(iter_file_frames(clouds, poses=poses, stamps_ns=[99 * S, 100 * S, 101 * S]))
    with pytest.raises(InputError, match=r"cannot read a stamp from the file name 'scan\.npz'"):
        clouds[0].rename(tmp_path / "scan.npz")
        list(iter_file_frames([tmp_path / "scan.npz"], poses=poses))
    cam = CameraModel(100, 100, [[100, 0, 50], [0, 100, 50], [0, 0, 1]])
    with pytest.raises(
        InputError, match=r"1\.png: image is 80 x 60 but camera 'camera' is calibrated for 100 x 100"
    ):
        list(iter_file_frames(clouds[1:2], images=images[1:2], camera=cam))
    (tmp_path / "bad.png").write_bytes(b"\x89PNG not really")
    with pytest.raises(InputError, match="cannot decode"):
        read_image(tmp_path / "bad.png")


def test_monoforce_tradr_2022_frame(shared_data):
    """The real scan with its pose, image and calibration: world points project where the sensor's do."""
    root = shared_data / "monoforce" / "tradr_2022"
    (cloud,) = (root / "clouds").glob("*.npz")
    (image,) = (root / "images").glob("*_camera_front.png")
    cam = camera_from_calibration(root / "calibration", "camera_front", ref_frame="os_sensor")
    (f,) = iter_file_frames(
        [cloud],
        poses=root / "poses" / "lidar_poses.csv",
        images=[image],
        camera=cam,
        sensor_frame="os_sensor",
    )
    assert f.stamp_ns == stamp_from_path(cloud) and f.images[0].image.shape == (1616, 1232, 3)
    ok = np.isfinite(f.points).all(1)
    assert ok.sum() == 61502
    raw = read_cloud(cloud)[ok]
    uv_world, _, vis_world = f.images[0].camera.project(f.points[ok])
    uv_sensor, _, vis_sensor = cam.project(raw)
    assert (vis_world == vis_sensor).all() and vis_world.sum() > 15_000
    np.testing.assert_allclose(uv_world[vis_world], uv_sensor[vis_sensor], atol=1e-6)
    # the sensor is about 0.5 m above the ground around it, in the (z-up) world frame
    c = f.T_world_from_sensor[:3, 3]
    near = f.points[ok][np.linalg.norm(f.points[ok][:, :2] - c[:2], axis=1) < 3.0]
    assert 0.3 < c[2] - np.median(near[:, 2]) < 0.8
