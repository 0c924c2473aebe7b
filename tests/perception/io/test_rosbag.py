"""ROS 1 and ROS 2 (sqlite3, mcap) bags written with rosbags' writer, read back as world-frame frames.

The scene: fixed world points; a robot moving at constant velocity and yaw rate (so linear +
SLERP interpolation of its poses is exact); a lidar and a camera on it (tf_static). Each
scan holds the world points expressed in the lidar frame at the scan's stamp, so every correct
pose chain gives back the world points.
"""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from perception import InputError
from perception.io import FrameGraph, bag_topics, iter_bag_frames, read_bag_tf, transform_points

S = 1_000_000_000
T0 = 1_700_000_000 * S
WORLD = np.random.default_rng(1).uniform([-10, -10, -1], [10, 10, 3], size=(40, 3))
LAYOUT = np.dtype(
    {
        "names": ["x", "y", "z", "intensity", "ring"],
        "formats": ["<f4", "<f4", "<f4", "<f4", "<u2"],
        "offsets": [0, 4, 8, 16, 20],
        "itemsize": 32,
    }
)
K = np.array([[300.0, 0, 160], [0, 300.0, 120], [0, 0, 1]])


def _T(R, t):
    T = np.eye(4)
    T[:3, :3], T[:3, 3] = R, t
    return T


T_BASE_LIDAR = _T(Rotation.from_euler("xz", [5, 90], degrees=True).as_matrix(), [0.2, 0.0, 0.6])
T_BASE_CAM = _T(np.array([[0.0, 0, 1], [-1, 0, 0], [0, -1, 0]]), [0.3, 0.05, 0.4])


def base_pose(t_ns):
    """odom -> base_link at time t: constant velocity (1, 0.3) m/s and yaw rate 0.2 rad/s from T0."""
    s = (t_ns - T0) / S
    return _T(Rotation.from_euler("z", 0.2 * s).as_matrix(), [1.0 * s, 0.3 * s, 0.1])


def scan_stamps():
    return [T0 + S // 2 + k * S // 10 for k in range(12)]  # 10 Hz from 0.5 s to 1.6 s


def _cloud_msg(ros, t, frame="os_sensor"):
    T_lidar_world = np.linalg.inv(base_pose(t) @ T_BASE_LIDAR)
    rec = np.zeros(len(WORLD), dtype=LAYOUT)
    p = transform_points(T_lidar_world, WORLD)
    rec["x"], rec["y"], rec["z"] = p.T
    rec["intensity"] = np.arange(len(WORLD))
    rec["ring"] = (t - T0) // (S // 10)  # the scan's number, to check the pairing
    return ros.cloud(t, frame, rec)


def _image(k):
    return np.full((240, 320, 3), [k, 2 * k, 3 * k], np.uint8)


def scene(
    ros,
    *,
    tf=True,
    odom=False,
    pose_stamped=False,
    images=True,
    compressed=False,
    tf_from=0.0,
    tf_static=True,
    cloud_frame="os_sensor",
    moving_child="base_link",
):
    """The bag's messages; ``cloud_frame`` and ``moving_child`` rename frames to break the chain."""
    msgs = []
    lat = S // 1000  # messages are recorded 1 ms after their stamp
    if tf_static:
        msgs.append(
            (
                "/tf_static",
                "tf2_msgs/msg/TFMessage",
                T0,
                ros.tf(
                    [
                        ros.transform(T0, "base_link", "os_sensor", T_BASE_LIDAR),
                        ros.transform(T0, "base_link", "camera_optical", T_BASE_CAM),
                    ]
                ),
            )
        )
    for k in range(41):  # poses at 20 Hz over 2 s
        t = T0 + k * S // 20
        if t < T0 + tf_from * S:
            continue
        if tf:
            msgs.append(
                (
                    "/tf",
                    "tf2_msgs/msg/TFMessage",
                    t + lat,
                    ros.tf([ros.transform(t, "odom", moving_child, base_pose(t))]),
                )
            )
        if odom:
            msgs.append(
                (
                    "/odom",
                    "nav_msgs/msg/Odometry",
                    t + lat,
                    ros.odometry(t, "odom", moving_child, base_pose(t)),
                )
            )
        if pose_stamped:
            msgs.append(
                (
                    "/lidar_pose",
                    "geometry_msgs/msg/PoseStamped",
                    t + lat,
                    ros.pose_stamped(t, "map", base_pose(t) @ T_BASE_LIDAR),
                )
            )
    for t in scan_stamps():
        msgs.append(("/points", "sensor_msgs/msg/PointCloud2", t + 30 * lat, _cloud_msg(ros, t, cloud_frame)))
    if images:
        for k in range(1, 25):  # 15 Hz, 0.01 s after a multiple of 1/15 s
            t = T0 + k * S // 15 + S // 100
            msg = (
                ros.compressed(t, "camera_optical", _image(k))
                if compressed
                else ros.image(t, "camera_optical", _image(k), "rgb8")
            )
            msgs.append(
                (
                    "/cam/image",
                    f"sensor_msgs/msg/{'CompressedImage' if compressed else 'Image'}",
                    t + lat,
                    msg,
                )
            )
            msgs.append(
                (
                    "/cam/info",
                    "sensor_msgs/msg/CameraInfo",
                    t + lat,
                    ros.camera_info(t, "camera_optical", K, [0, 0, 0, 0, 0], 320, 240),
                )
            )
    return msgs


STORAGES = ["ros1", "sqlite3", "mcap"]


def _ros(request, storage):
    return request.getfixturevalue("ros1" if storage == "ros1" else "ros2")


@pytest.mark.parametrize("storage", STORAGES)
def test_tf_chain_gives_world_points_and_nearest_images(request, tmp_path, storage):
    ros = _ros(request, storage)
    bag = ros.write_bag(tmp_path / "b", storage, scene(ros, compressed=storage == "mcap"))
    frames = list(
        iter_bag_frames(
            bag, cloud_topic="/points", image_topic="/cam/image", camera_info_topic="/cam/info", use_tf=True
        )
    )
    assert [f.stamp_ns for f in frames] == scan_stamps() and [f.index for f in frames] == list(range(12))
    image_stamps = np.array([T0 + k * S // 15 + S // 100 for k in range(1, 25)])
    for f in frames:
        assert f.frame_id == "odom" and f.sensor_frame == "os_sensor"
        np.testing.assert_allclose(f.points, WORLD, atol=1e-4)  # float32 points, exact poses
        np.testing.assert_allclose(f.T_world_from_sensor, base_pose(f.stamp_ns) @ T_BASE_LIDAR, atol=1e-9)
        assert f.fields["ring"].tolist() == [(f.stamp_ns - T0) // (S // 10)] * len(WORLD)
        assert f.fields["intensity"].tolist() == list(range(len(WORLD)))
        k = int(np.argmin(np.abs(image_stamps - f.stamp_ns)))
        if abs(image_stamps[k] - f.stamp_ns) <= 0.05 * S:
            (img,) = f.images
            assert (
                img.stamp_ns == image_stamps[k] and img.image[0, 0].tolist() == _image(k + 1)[0, 0].tolist()
            )
            # the camera maps world points as the true camera pose at the image's stamp does
            expected = np.linalg.inv(base_pose(img.stamp_ns) @ T_BASE_CAM)
            np.testing.assert_allclose(img.camera.T_cam_from_ref, expected, atol=1e-9)
            np.testing.assert_array_equal(img.camera.K, K)
        else:
            assert f.images == ()
    assert sum(bool(f.images) for f in frames) >= 6


@pytest.mark.parametrize("storage", STORAGES)
def test_odometry_and_pose_stamped_topics(request, tmp_path, storage):
    ros = _ros(request, storage)
    bag = ros.write_bag(
        tmp_path / "b", storage, scene(ros, tf=False, odom=True, pose_stamped=True, images=False)
    )
    odom = list(iter_bag_frames(bag, cloud_topic="/points", pose_topic="/odom"))
    assert len(odom) == 12 and odom[0].frame_id == "odom"
    for f in odom:
        np.testing.assert_allclose(f.points, WORLD, atol=1e-4)
    direct = list(iter_bag_frames(bag, cloud_topic="/points", pose_topic="/lidar_pose"))
    assert direct[0].frame_id == "map"
    for f in direct:
        np.testing.assert_allclose(f.points, WORLD, atol=1e-4)


@pytest.mark.parametrize("storage", STORAGES)
def test_without_poses_points_stay_in_the_sensor_frame(request, tmp_path, storage):
    ros = _ros(request, storage)
    bag = ros.write_bag(tmp_path / "b", storage, scene(ros, tf=False, images=False))
    frames = list(iter_bag_frames(bag, cloud_topic="/points"))
    f = frames[3]
    assert f.frame_id == "os_sensor"
    np.testing.assert_array_equal(f.T_world_from_sensor, np.eye(4))
    expected = transform_points(np.linalg.inv(base_pose(f.stamp_ns) @ T_BASE_LIDAR), WORLD)
    np.testing.assert_allclose(f.points, expected, atol=1e-5)
    # world_frame through tf_static only: the robot base
    based = next(iter(iter_bag_frames(bag, cloud_topic="/points", world_frame="base_link")))
    np.testing.assert_allclose(based.T_world_from_sensor, T_BASE_LIDAR, atol=1e-9)


# Poses asked for, no world frame given: the cloud frame must be reached through a moving
# transform, else every scan would be fused unmoved (a smeared map) without a word.

FRAMES = "base_link, camera_optical, odom, os_sensor"  # the scene's tf


def _one_scan(msgs):
    """The messages with the first scan only."""
    first = next(m for m in msgs if m[0] == "/points")
    return [m for m in msgs if m[0] != "/points" or m is first]


def _assert_world(frames, frame_id, n=12):
    assert len(frames) == n and {f.frame_id for f in frames} == {frame_id}
    for f in frames:
        np.testing.assert_allclose(f.points, WORLD, atol=1e-4)


@pytest.mark.parametrize("storage", STORAGES)
def test_tf_refuses_a_cloud_frame_outside_the_tree(request, tmp_path, storage):
    """tf holds odom -> base_link -> os_sensor but the clouds say 'lidar' (a renamed driver frame)."""
    ros = _ros(request, storage)
    msgs = scene(ros, cloud_frame="lidar", images=False)
    bag = ros.write_bag(tmp_path / "b", storage, msgs)
    with pytest.raises(
        InputError,
        match=rf"b(\.bag)?: --tf cannot place the clouds of /points: their frame 'lidar' is not in the "
        rf"bag's tf \(frames: {FRAMES}\); fix the clouds' frame_id, or link 'lidar' into the tree "
        r"\(tf_static, or --extrinsics with T_<parent>__lidar\)$",
    ):
        next(iter_bag_frames(bag, cloud_topic="/points", use_tf=True))
    one = ros.write_bag(tmp_path / "one", storage, _one_scan(msgs))
    with pytest.raises(InputError, match="their frame 'lidar' is not in the bag's tf"):
        next(iter_bag_frames(one, cloud_topic="/points", use_tf=True))  # one scan: still a typo
    # a world frame given: the lookup names the frames (as before)
    with pytest.raises(InputError, match=rf"#0: unknown source frame 'lidar' \(frames: {FRAMES}\)"):
        next(iter_bag_frames(bag, cloud_topic="/points", use_tf=True, world_frame="odom"))
    # the fix the message names: 'lidar' linked into the tree (here by the extrinsics)
    alias = FrameGraph(static={("os_sensor", "lidar"): np.eye(4)})
    _assert_world(list(iter_bag_frames(bag, cloud_topic="/points", use_tf=True, extrinsics=alias)), "odom")


@pytest.mark.parametrize("storage", STORAGES)
def test_pose_topic_refuses_a_cloud_frame_it_does_not_reach(request, tmp_path, storage):
    """Odometry of base_link in odom, but no tf_static from base_link to the clouds' frame."""
    ros = _ros(request, storage)
    bag = ros.write_bag(
        tmp_path / "b", storage, scene(ros, tf=False, odom=True, tf_static=False, images=False)
    )
    with pytest.raises(
        InputError,
        match=r": --pose-topic /odom cannot place the clouds of /points: the poses are of 'base_link' in "
        r"'odom' and no static transform links 'base_link' to their frame 'os_sensor' \(static frames: "
        r"none\); add base_link -> os_sensor to tf_static or --extrinsics \(T_base_link__os_sensor\), "
        r"or fix the clouds' frame_id$",
    ):
        next(iter_bag_frames(bag, cloud_topic="/points", pose_topic="/odom"))
    # the extrinsic given instead of tf_static: the right points
    ext = FrameGraph(static={("base_link", "os_sensor"): T_BASE_LIDAR})
    _assert_world(
        list(iter_bag_frames(bag, cloud_topic="/points", pose_topic="/odom", extrinsics=ext)), "odom"
    )
    # tf_static there, but the odometry's child is another frame
    renamed = scene(ros, tf=False, odom=True, moving_child="base_footprint", images=False)
    bag2 = ros.write_bag(tmp_path / "b2", storage, renamed)
    with pytest.raises(
        InputError,
        match=r"the poses are of 'base_footprint' in 'odom' and no static transform links 'base_footprint' "
        r"to their frame 'os_sensor' \(static frames: base_link, camera_optical, os_sensor\)",
    ):
        next(iter_bag_frames(bag2, cloud_topic="/points", pose_topic="/odom"))


def test_tf_refuses_a_bag_without_tf(ros1, tmp_path):
    bag = ros1.write_bag(tmp_path / "b", "ros1", scene(ros1, tf=False, tf_static=False, images=False))
    with pytest.raises(
        InputError,
        match=r"b\.bag: --tf cannot place the clouds of /points: the bag has no tf or tf_static "
        r"transforms; record /tf, give --pose-topic, or drop --tf to keep each scan in its frame 'os_sensor'$",
    ):
        next(iter_bag_frames(bag, cloud_topic="/points", use_tf=True))
    assert next(iter_bag_frames(bag, cloud_topic="/points")).frame_id == "os_sensor"  # without --tf


@pytest.mark.parametrize("storage", STORAGES)
def test_tf_with_only_tf_static(request, tmp_path, storage):
    """A static tree places one scan; many scans would be fused unmoved unless the user says so."""
    ros = _ros(request, storage)
    msgs = scene(ros, tf=False, images=False)
    bag = ros.write_bag(tmp_path / "b", storage, msgs)
    with pytest.raises(
        InputError,
        match=r": --tf cannot place the 12 clouds of /points: the bag's tf holds only static transforms "
        r"\(frames: base_link, camera_optical, os_sensor\), so every scan would be fused unmoved in "
        r"'base_link'; pass --world-frame base_link if the robot stood still, else record the robot's "
        r"motion on /tf or give --pose-topic$",
    ):
        next(iter_bag_frames(bag, cloud_topic="/points", use_tf=True))
    # the robot stood still, said so: every scan in base_link by the extrinsic
    still = list(iter_bag_frames(bag, cloud_topic="/points", use_tf=True, world_frame="base_link"))
    assert len(still) == 12 and {f.frame_id for f in still} == {"base_link"}
    np.testing.assert_allclose(still[5].T_world_from_sensor, T_BASE_LIDAR, atol=1e-9)
    # one scan: placed in the static tree's root, as world_frame="base_link" would
    one = ros.write_bag(tmp_path / "one", storage, _one_scan(msgs))
    (f,) = list(iter_bag_frames(one, cloud_topic="/points", use_tf=True))
    assert f.frame_id == "base_link" and f.sensor_frame == "os_sensor"
    np.testing.assert_allclose(f.T_world_from_sensor, T_BASE_LIDAR, atol=1e-9)


def test_tf_refuses_a_moving_tree_not_linked_to_the_cloud(ros2, tmp_path):
    """odom -> base_footprint moves, base_link -> os_sensor is static, nothing joins the two."""
    bag = ros2.write_bag(tmp_path / "b", "mcap", scene(ros2, moving_child="base_footprint", images=False))
    with pytest.raises(
        InputError,
        match=r": --tf cannot place the clouds of /points: no moving transform lies between their frame "
        r"'os_sensor' and the root of its tree 'base_link' \(the moving ones, odom -> base_footprint, are "
        r"not linked to it\); add the missing link to tf_static or --extrinsics \(T_<parent>__base_link\), "
        r"or pass --world-frame base_link if the robot stood still$",
    ):
        next(iter_bag_frames(bag, cloud_topic="/points", use_tf=True))
    link = FrameGraph(static={("base_footprint", "base_link"): np.eye(4)})
    _assert_world(list(iter_bag_frames(bag, cloud_topic="/points", use_tf=True, extrinsics=link)), "odom")


def test_cli_refuses_an_unreached_cloud_frame_in_one_line(ros1, tmp_path, capsys):
    from scenarios.cli import main

    bag = ros1.write_bag(tmp_path / "b", "ros1", scene(ros1, cloud_frame="lidar", images=False))
    out = tmp_path / "o.npz"
    args = [
        "analyse",
        "--bag",
        str(bag),
        "--cloud-topic",
        "/points",
        "--tf",
        "--vehicle",
        "rover",
        "-o",
        str(out),
    ]
    rc = main(args)
    err = capsys.readouterr().err.strip()
    assert rc == 2 and err.startswith("trav analyse: error: bag ") and "\n" not in err, err
    assert f"their frame 'lidar' is not in the bag's tf (frames: {FRAMES})" in err and not out.exists()


def test_topics_and_tf_graph(ros1, tmp_path):
    bag = ros1.write_bag(tmp_path / "b", "ros1", scene(ros1))
    topics = bag_topics(bag)
    assert topics["/points"] == ("sensor_msgs/msg/PointCloud2", 12)
    assert topics["/cam/image"][0] == "sensor_msgs/msg/Image"
    g = read_bag_tf(bag)
    assert g.roots() == ("odom",) and set(g.static) == {
        ("base_link", "os_sensor"),
        ("base_link", "camera_optical"),
    }
    assert len(g.tracks[("odom", "base_link")]) == 41
    assert read_bag_tf(bag, dynamic=False).tracks == {}


def test_bag_errors(ros2, tmp_path):
    bag = ros2.write_bag(tmp_path / "b", "sqlite3", scene(ros2, tf_from=1.0))
    with pytest.raises(
        InputError,
        match=r"has no cloud topic '/velodyne_points' \(topics: /cam/image "
        r"\[sensor_msgs/msg/Image\], /cam/info \[sensor_msgs/msg/CameraInfo\], .*/points",
    ):
        list(iter_bag_frames(bag, cloud_topic="/velodyne_points"))
    with pytest.raises(InputError, match="cloud topic '/cam/image' carries sensor_msgs/msg/Image, expected"):
        list(iter_bag_frames(bag, cloud_topic="/cam/image"))
    with pytest.raises(InputError, match="needs a camera_info_topic or a camera calibration"):
        list(iter_bag_frames(bag, cloud_topic="/points", image_topic="/cam/image"))
    with pytest.raises(InputError, match="either pose_topic or use_tf"):
        list(iter_bag_frames(bag, cloud_topic="/points", pose_topic="/tf", use_tf=True))
    # tf starts at 1.0 s: the first scans (0.5 .. 0.8 s) are not covered
    with pytest.raises(
        InputError, match=r"#0: stamp 1700000000\.500000000 is outside the poses of base_link"
    ):
        list(iter_bag_frames(bag, cloud_topic="/points", use_tf=True))
    kept = list(iter_bag_frames(bag, cloud_topic="/points", use_tf=True, skip_unposed=True))
    assert [f.index for f in kept] == [4, 5, 6, 7, 8, 9, 10, 11]  # 0.9 s is within tolerance_s of 1.0 s
    with pytest.raises(InputError, match=r"bag .* does not exist"):
        list(iter_bag_frames(tmp_path / "none.bag", cloud_topic="/points"))
    (tmp_path / "folder").mkdir()
    with pytest.raises(
        InputError, match=r"folder: a folder without metadata\.yaml is not a ROS 2 bag folder"
    ):
        list(iter_bag_frames(tmp_path / "folder", cloud_topic="/points"))
    (tmp_path / "junk.bag").write_bytes(b"#ROSBAG V1.0\nnot really")
    with pytest.raises(InputError, match=r"junk\.bag: cannot open"):
        list(iter_bag_frames(tmp_path / "junk.bag", cloud_topic="/points"))


def test_cloud_without_xyz_in_bag(ros1, tmp_path):
    rec = np.zeros(4, dtype=[("x", "<f4"), ("y", "<f4"), ("range", "<f4")])
    bag = ros1.write_bag(
        tmp_path / "b", "ros1", [("/p", "sensor_msgs/msg/PointCloud2", T0, ros1.cloud(T0, "l", rec))]
    )
    with pytest.raises(
        InputError, match=r"b\.bag, bag:/p#0: PointCloud2 has no z field \(fields: x, y, range\)"
    ):
        list(iter_bag_frames(bag, cloud_topic="/p"))


def test_given_camera_instead_of_camera_info(ros2, tmp_path):
    """A CameraModel whose extrinsic maps the lidar frame, for bags that have images but no CameraInfo."""
    from perception import CameraModel

    bag = ros2.write_bag(tmp_path / "b", "mcap", scene(ros2))
    cam = CameraModel(320, 240, K, T_cam_from_ref=np.linalg.inv(T_BASE_CAM) @ T_BASE_LIDAR, name="front")
    frames = [
        f
        for f in iter_bag_frames(
            bag, cloud_topic="/points", image_topic="/cam/image", camera=cam, use_tf=True
        )
        if f.images
    ]
    f = frames[0]
    expected = np.linalg.inv(f.T_world_from_sensor @ np.linalg.inv(cam.T_cam_from_ref))
    np.testing.assert_allclose(f.images[0].camera.T_cam_from_ref, expected, atol=1e-9)


@pytest.mark.parametrize("storage", STORAGES)
@pytest.mark.parametrize("damage", ["truncate", "zero"])
def test_damaged_bags(request, tmp_path, storage, damage):
    ros = _ros(request, storage)
    rec = np.zeros(5000, dtype=[("x", "<f4"), ("y", "<f4"), ("z", "<f4")])
    msgs = [
        ("/p", "sensor_msgs/msg/PointCloud2", T0 + k * S // 10, ros.cloud(T0 + k * S // 10, "l", rec))
        for k in range(5)
    ]
    bag = ros.write_bag(tmp_path / "b", storage, msgs)
    f = bag if bag.is_file() else next(p for p in bag.iterdir() if p.suffix in (".db3", ".mcap"))
    data = bytearray(f.read_bytes())
    if damage == "truncate":
        data = data[: len(data) // 2]
    else:
        data[len(data) // 2 : len(data) // 2 + 4000] = bytes(4000)
    f.write_bytes(bytes(data))
    if damage == "zero" and storage != "sqlite3":
        # zeroed point bytes inside a message are still a valid bag: points at 0 (unorganised)
        assert len(list(iter_bag_frames(bag, cloud_topic="/p"))) == 5
        return
    with pytest.raises(InputError, match=r"bag .*: cannot (open|read)"):
        list(iter_bag_frames(bag, cloud_topic="/p"))
