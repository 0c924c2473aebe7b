"""``trav analyse`` through ``scenarios.cli.main``: outputs, stats JSON, cameras, poses, bags and exit codes.

The rig of the camera and pose tests: a lidar ``os_sensor`` 0.5 m above a flat floor, a camera
``camera_front`` on it looking along the lidar's +x (80 x 60 px, f = 40 px, 90 deg wide), in a
monoforce-style calibration folder (``calib/cameras/camera_front.yaml`` + ``calib/transformations.yaml``).
"""

from __future__ import annotations

import importlib.util
import json
import re
from pathlib import Path

import cv2
import numpy as np
import pytest
import yaml
from analysis_synth import box, surface
from scipy.spatial.transform import Rotation

from perception import FIELDS, CameraModel, load_analysed, load_vehicle, visible_pixels
from perception.io import transform_points
from scenarios.cli import main

S = 1_000_000_000
R_OPT = np.array([[0.0, -1, 0], [0, 0, -1], [1, 0, 0]])  # lidar (x ahead, z up) -> optical (z ahead, y down)
T_LIDAR_CAM = np.eye(4)
T_LIDAR_CAM[:3, :3] = R_OPT.T
T_BASE_LIDAR = np.eye(4)
T_BASE_LIDAR[2, 3] = 0.5
FLOOR = surface(-3, 3, -3, 3, 0.0, spacing=0.05)  # world / base_link frame, z up


def _T(R, t):
    T = np.eye(4)
    T[:3, :3], T[:3, 3] = R, t
    return T


def _matrix(T):
    return {"rows": 4, "cols": 4, "data": [float(v) for v in T.ravel()]}


@pytest.fixture(scope="module")
def every_pixel_model(tmp_path_factory):
    """The shipped model without its confidence threshold: the tests that use it check which points
    the camera labels, not how sure the model is of flat synthetic images (it abstains on them)."""
    onnx = pytest.importorskip("onnx")
    from dataclasses import replace

    from perception import Segmenter, shipped_model_path

    info = replace(Segmenter(threads=1).info, min_confidence=0.0)
    proto = onnx.load(str(shipped_model_path()))
    del proto.metadata_props[:]
    onnx.helper.set_model_props(proto, info.to_metadata())
    out = tmp_path_factory.mktemp("model") / "every_pixel.onnx"
    onnx.save(proto, str(out))
    return out


@pytest.fixture()
def scans(tmp_path):
    ground = surface(0, 3, 0, 3, 0.0)
    a = tmp_path / "a.npy"
    np.save(a, np.concatenate([ground, box(1, 1.5, 1, 1.5, 0, 0.5)]))
    b = tmp_path / "b.xyz"
    np.savetxt(b, np.concatenate([ground, [[np.nan, 0, 0]]]))
    return a, b


@pytest.fixture()
def rig(tmp_path):
    """Calibration folder, two level lidar scans named by stamp (100.25 s, 101.25 s), their images."""
    calib = tmp_path / "calib"
    (calib / "cameras").mkdir(parents=True)
    info = {
        "image_width": 80,
        "image_height": 60,
        "camera_name": "camera_front",
        "camera_matrix": {"rows": 3, "cols": 3, "data": [40.0, 0, 39.5, 0, 40.0, 29.5, 0, 0, 1]},
        "distortion_model": "plumb_bob",
        "distortion_coefficients": {"rows": 1, "cols": 5, "data": [0.0] * 5},
    }
    (calib / "cameras" / "camera_front.yaml").write_text(yaml.safe_dump(info))
    tf = {"T_base_link__os_sensor": _matrix(T_BASE_LIDAR), "T_os_sensor__camera_front": _matrix(T_LIDAR_CAM)}
    (calib / "transformations.yaml").write_text(yaml.safe_dump(tf))
    scene = np.concatenate([FLOOR, box(1.5, 2.0, -0.25, 0.25, 0.0, 0.5)])
    clouds, images = [], []
    rng = np.random.default_rng(0)
    for k in range(2):
        name = f"{100 + k}_250000000"
        np.save(tmp_path / f"{name}.npy", transform_points(np.linalg.inv(T_BASE_LIDAR), scene))
        img = rng.integers(0, 255, (60, 80, 3), dtype=np.uint8)
        img[30:] = (60, 120, 40)  # a green lower half, like grass
        cv2.imwrite(str(tmp_path / f"{name}_camera_front.png"), img)
        clouds.append(tmp_path / f"{name}.npy")
        images.append(tmp_path / f"{name}_camera_front.png")
    return {
        "dir": tmp_path,
        "calib": calib,
        "clouds": clouds,
        "images": images,
        "camera": calib / "cameras" / "camera_front.yaml",
        "tf": calib / "transformations.yaml",
    }


def _pose_csv(path, T_world_lidar, stamps_s=(99.0, 102.0)):
    rows = [",".join([f"{s:.9f}", *(f"{v:.12g}" for v in T_world_lidar[:3].ravel())]) for s in stamps_s]
    path.write_text("stamp,T00,T01,T02,T03,T10,T11,T12,T13,T20,T21,T22,T23\n" + "\n".join(rows) + "\n")
    return path


@pytest.mark.parametrize("suffix", [".npz", ".ply"])
def test_analyse_writes_the_cloud_and_stats(tmp_path, scans, capsys, suffix):
    out, stats = tmp_path / f"out{suffix}", tmp_path / "stats.json"
    rc = main(
        ["analyse", str(scans[0]), str(scans[1]), "--vehicle", "tall", "-o", str(out), "--stats", str(stats)]
    )
    assert rc == 0
    line = capsys.readouterr().err
    assert str(out) in line and "2 scan(s)" in line and "lethal" in line and "ms" in line
    cloud = load_analysed(out)
    assert len(cloud) > 900 and cloud.vehicle == "tall" and set(cloud.arrays()) == set(FIELDS)
    assert cloud.frame_id == "world"  # no poses, no extrinsics: the clouds are world-frame scans
    flat = np.float32(1 - load_vehicle("tall").ground_factor(-1))  # unlabelled flat ground
    assert np.any(cloud.traversability == 0) and np.any(cloud.traversability == flat)
    entries = json.loads(stats.read_text())
    assert [e["scan_index"] for e in entries] == [0, 1]
    assert entries[1]["points_dropped"] == 1 and entries[1]["source"].endswith("b.xyz")
    for key in ("points_in", "voxels", "new", "old", "same", "changed", "analysed", "timings_ms", "total_ms"):
        assert key in entries[0]
    assert entries[0]["new"] == entries[0]["voxels"] and entries[1]["old"] > 0
    assert entries[0]["images"] == [] and entries[0]["labels"]["total_ms"] == 0 and entries[0]["read_ms"] > 0


def test_voxel_option(tmp_path, scans):
    out = tmp_path / "o.npz"
    assert main(["analyse", str(scans[1]), "--vehicle", "rover", "-o", str(out), "--voxel", "0.3"]) == 0
    assert load_analysed(out).voxel_m == 0.3 and len(load_analysed(out)) == 100


def _analyse(rig, *extra, out="o.npz", stats=None):
    args = ["analyse", *map(str, extra), "--vehicle", "rover", "-o", str(rig["dir"] / out)]
    if stats:
        args += ["--stats", str(rig["dir"] / stats)]
    assert main(args) == 0
    return load_analysed(rig["dir"] / out)


def test_camera_labels_only_what_the_camera_sees(rig, every_pixel_model):
    """The camera labels the points in front of it, inside its 90 deg view; none behind it."""
    cloud = _analyse(
        rig,
        rig["clouds"][0],
        "--image",
        rig["images"][0],
        "--camera",
        rig["camera"],
        "--model",
        every_pixel_model,
        "--world-frame",
        "base_link",
        stats="s.json",
    )
    assert cloud.frame_id == "base_link"
    labelled = cloud.class_id >= 0
    x, y = cloud.xyz[:, 0], cloud.xyz[:, 1]
    assert labelled.sum() > 300
    assert np.all(x[labelled] > 0) and np.all(np.abs(y[labelled]) <= x[labelled] + 0.1)
    assert not labelled[(x < -0.2) | (np.abs(y) > x + 0.3)].any()
    # only points the camera sees (depth buffer) at its pose in base_link, nearly all of them (a point
    # on a pixel of class sky gets no vote: measured 798 of 821)
    K = [[40.0, 0, 39.5], [0, 40.0, 29.5], [0, 0, 1]]
    cam = CameraModel(80, 60, K, T_cam_from_ref=np.linalg.inv(T_BASE_LIDAR @ T_LIDAR_CAM))
    seen = visible_pixels(cloud.xyz, cam)[0]
    assert np.isin(np.flatnonzero(labelled), seen).all() and labelled.sum() >= 0.95 * len(seen)
    (entry,) = json.loads((rig["dir"] / "s.json").read_text())
    assert entry["images"] == [str(rig["images"][0])] and entry["labels"]["relabelled"] == labelled.sum()
    assert 0 < entry["labels"]["segment_ms"] <= entry["labels"]["total_ms"]
    # the same through an explicit extrinsics file, the camera YAML elsewhere, frames named
    other = rig["dir"] / "elsewhere.yaml"
    other.write_text(rig["camera"].read_text().replace("camera_front", "narrow_stereo"))
    again = _analyse(
        rig,
        rig["clouds"][0],
        "--image",
        rig["images"][0],
        "--camera",
        other,
        "--extrinsics",
        rig["tf"],
        "--camera-frame",
        "camera_front",
        "--lidar-frame",
        "os_sensor",
        "--world-frame",
        "base_link",
        "--model",
        every_pixel_model,
        out="o2.npz",
    )
    np.testing.assert_array_equal(again.class_id, cloud.class_id)


def test_poses_measure_slopes_against_gravity(rig):
    """A lidar pitched 10 deg: its own frame shows a 10 deg floor; the pose CSV levels it."""
    T_wl = _T(Rotation.from_euler("y", 10, degrees=True).as_matrix(), [0, 0, 0.5])
    scan = rig["dir"] / "100_250000000.npy"
    np.save(scan, transform_points(np.linalg.inv(T_wl), FLOOR))
    poses = _pose_csv(rig["dir"] / "poses.csv", T_wl)
    inner = lambda c: c.surface & (np.linalg.norm(c.xyz[:, :2] - c.xyz[:, :2].mean(0), axis=1) < 1.5)  # noqa: E731
    tilted = _analyse(rig, scan, out="tilted.npz")
    assert tilted.frame_id == "world" and abs(np.nanmedian(tilted.slope_deg[inner(tilted)]) - 10) < 1
    level = _analyse(rig, scan, "--poses", poses, out="level.npz")
    assert level.frame_id == "world" and np.nanmedian(level.slope_deg[inner(level)]) < 1
    assert abs(np.median(level.xyz[level.surface, 2])) < 0.05  # the floor at z = 0 of the world
    stamped = _analyse(
        rig, scan, "--poses", poses, "--stamp", "101.0", "--world-frame", "map", out="named.npz"
    )
    assert stamped.frame_id == "map"


def test_images_matched_by_stamp_or_in_order(rig, tmp_path):
    """By stamp: the one image goes to the second scan. Without stamps in the names: in order."""
    _analyse(
        rig,
        *rig["clouds"],
        "--image",
        rig["images"][1],
        "--camera",
        rig["camera"],
        "--extrinsics",
        rig["tf"],
        stats="s.json",
    )
    first, second = json.loads((tmp_path / "s.json").read_text())
    assert first["images"] == [] and second["images"] == [str(rig["images"][1])]
    plain = [tmp_path / "a.npy", tmp_path / "b.npy"]
    for src, dst in zip(rig["clouds"], plain, strict=True):
        dst.write_bytes(src.read_bytes())
    _analyse(
        rig,
        *plain,
        "--image",
        rig["images"][1],
        "--image",
        rig["images"][0],
        "--camera",
        rig["camera"],
        stats="s2.json",
    )
    first, second = json.loads((tmp_path / "s2.json").read_text())
    assert first["images"] == [str(rig["images"][1])] and second["images"] == [str(rig["images"][0])]


def _ros(version):
    """The bag builders of the reader tests (rosbags' own writers)."""
    spec = importlib.util.spec_from_file_location(
        "_ros_builders", Path(__file__).parent / "io" / "conftest.py"
    )
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod.Ros(version)


def _bag(tmp_path, *, version="ros2", storage="mcap", images=True, tf_from_s=0.0):
    """3 scans at 10 Hz of a robot driving +x at 1 m/s (odom -> base_link on tf), images + camera info."""
    ros = _ros(version)
    t0 = 1_700_000_000 * S
    msgs = [
        (
            "/tf_static",
            "tf2_msgs/msg/TFMessage",
            t0,
            ros.tf(
                [
                    ros.transform(t0, "base_link", "os_sensor", T_BASE_LIDAR),
                    ros.transform(t0, "os_sensor", "camera_front", T_LIDAR_CAM),
                ]
            ),
        )
    ]
    for k in range(11):
        t = t0 + k * S // 20
        if t >= t0 + tf_from_s * S:
            msgs.append(
                (
                    "/tf",
                    "tf2_msgs/msg/TFMessage",
                    t,
                    ros.tf([ros.transform(t, "odom", "base_link", _T(np.eye(3), [t / S - t0 / S, 0, 0]))]),
                )
            )
    K = np.array([[40.0, 0, 39.5], [0, 40.0, 29.5], [0, 0, 1]])
    for k in range(3):
        t = t0 + S // 10 + k * S // 10
        T_wl = _T(np.eye(3), [t / S - t0 / S, 0, 0]) @ T_BASE_LIDAR
        pts = transform_points(np.linalg.inv(T_wl), FLOOR + np.array([2.0, 0, 0]))
        rec = np.zeros(len(pts), dtype=[("x", "<f4"), ("y", "<f4"), ("z", "<f4"), ("intensity", "<f4")])
        rec["x"], rec["y"], rec["z"] = pts.T
        msgs.append(("/points", "sensor_msgs/msg/PointCloud2", t + S // 1000, ros.cloud(t, "os_sensor", rec)))
        if images:
            img = np.full((60, 80, 3), (60, 120, 40), np.uint8)
            msgs.append(
                (
                    "/cam/image",
                    "sensor_msgs/msg/Image",
                    t + S // 500,
                    ros.image(t, "camera_front", img, "rgb8"),
                )
            )
            msgs.append(
                (
                    "/cam/info",
                    "sensor_msgs/msg/CameraInfo",
                    t + S // 500,
                    ros.camera_info(t, "camera_front", K, [0.0] * 5, 80, 60),
                )
            )
    return ros.write_bag(tmp_path / "run", storage, msgs)


def test_bag_with_tf_and_camera(tmp_path, every_pixel_model):
    bag = _bag(tmp_path)
    out, stats = tmp_path / "bag.npz", tmp_path / "bag.json"
    assert (
        main(
            [
                "analyse",
                "--bag",
                str(bag),
                "--cloud-topic",
                "/points",
                "--image-topic",
                "/cam/image",
                "--camera-info-topic",
                "/cam/info",
                "--tf",
                "--model",
                str(every_pixel_model),
                "--vehicle",
                "rover",
                "-o",
                str(out),
                "--stats",
                str(stats),
            ]
        )
        == 0
    )
    cloud = load_analysed(out)
    assert cloud.frame_id == "odom"
    # the robot moved 0.2 m between the first and last scan: the fused floor stays one flat floor at z = 0
    assert abs(np.median(cloud.xyz[cloud.surface, 2])) < 0.03
    entries = json.loads(stats.read_text())
    assert [e["source"] for e in entries] == ["bag:/points#0", "bag:/points#1", "bag:/points#2"]
    assert entries[1]["same"] > 0.9 * entries[1]["voxels"]  # the same floor again, seen from 0.1 m on
    assert all(e["images"] == ["bag:/cam/image"] for e in entries) and np.any(cloud.class_id >= 0)
    # geometry only, from a ROS 1 bag, the scans in the lidar's own frame
    bag1 = _bag(tmp_path, version="ros1", storage="ros1", images=False)
    assert (
        main(
            [
                "analyse",
                "--bag",
                str(bag1),
                "--cloud-topic",
                "/points",
                "--vehicle",
                "rover",
                "-o",
                str(tmp_path / "raw.npz"),
            ]
        )
        == 0
    )
    assert load_analysed(tmp_path / "raw.npz").frame_id == "os_sensor"


# ---- bad input: one line, exit 2, nothing written -----------------------------------------------


def _ply(path, n=100):
    head = f"ply\nformat binary_little_endian 1.0\nelement vertex {n}\nproperty float x\nproperty float y\nproperty float z\nend_header\n"
    path.write_bytes(head.encode() + np.random.default_rng(1).random((n, 3), np.float32).tobytes())
    return path


def _pcd_ascii(path, n=100):
    head = (
        f"# .PCD v0.7\nVERSION 0.7\nFIELDS x y z\nSIZE 4 4 4\nTYPE F F F\nCOUNT 1 1 1\nWIDTH {n}\n"
        f"HEIGHT 1\nVIEWPOINT 0 0 0 1 0 0 0\nPOINTS {n}\nDATA ascii\n"
    )
    path.write_text(head + "".join(f"{i * 0.01:.3f} 0.5 0.25\n" for i in range(n)))
    return path


def _bad_input(case, rig, tmp_path):
    """The arguments of one bad-input case (files made as needed)."""
    d, cloud, image, cam = tmp_path, rig["clouds"][0], rig["images"][0], rig["camera"]
    if case == "truncated PLY":
        p = _ply(d / "t.ply")
        p.write_bytes(p.read_bytes()[:-50])
        return [p]
    if case == "mislabelled PCD":
        p = _pcd_ascii(d / "m.pcd")
        p.write_bytes(p.read_bytes().replace(b"DATA ascii", b"DATA binary"))
        return [p]
    if case == "camera matrix size":
        bad = yaml.safe_load(cam.read_text())
        bad["camera_matrix"] = {"rows": 2, "cols": 3, "data": [40.0, 0, 39.5, 0, 40.0, 29.5]}
        (rig["calib"] / "cameras" / "bad.yaml").write_text(yaml.safe_dump(bad))
        return [cloud, "--image", image, "--camera", rig["calib"] / "cameras" / "bad.yaml"]
    if case == "poses do not cover":
        return [cloud, "--poses", _pose_csv(d / "late.csv", np.eye(4), (200.0, 201.0))]
    if case == "bag without topic":
        return ["--bag", _bag(d, images=False), "--cloud-topic", "/velodyne_points"]
    if case == "PointCloud2 without z":
        ros, rec = _ros("ros1"), np.zeros(4, dtype=[("x", "<f4"), ("y", "<f4"), ("range", "<f4")])
        bag = ros.write_bag(
            d / "noz", "ros1", [("/p", "sensor_msgs/msg/PointCloud2", S, ros.cloud(S, "l", rec))]
        )
        return ["--bag", bag, "--cloud-topic", "/p"]
    if case == "bag poses do not cover":
        return ["--bag", _bag(d, images=False, tf_from_s=0.4), "--cloud-topic", "/points", "--tf"]
    if case == "image far from every scan":
        far = d / "300_000000000_camera_front.png"
        far.write_bytes(image.read_bytes())
        return [cloud, "--image", far, "--camera", cam]
    if case == "camera without extrinsics":
        (d / "loose.yaml").write_text(cam.read_text())
        return [cloud, "--image", image, "--camera", d / "loose.yaml"]
    if case == "image without camera":
        return [cloud, "--image", image]
    if case == "broken model":
        (d / "m.onnx").write_bytes(b"not onnx")
        return [cloud, "--image", image, "--camera", cam, "--model", d / "m.onnx"]
    if case == "model without images":
        return [cloud, "--model", d / "m.onnx"]
    if case == "bag and clouds":
        return [cloud, "--bag", d / "x.bag", "--cloud-topic", "/p"]
    if case == "poses with a bag":
        return ["--bag", d / "x.bag", "--cloud-topic", "/p", "--poses", d / "p.csv"]
    raise AssertionError(case)


BAD = {
    "truncated PLY": r"t\.ply: truncated",
    "mislabelled PCD": r"m\.pcd: .*mislabelled",
    "camera matrix size": r"bad\.yaml: camera_matrix: must be 3 x 3",
    "poses do not cover": r"stamp 100\.250000000 is outside the poses .* \(200\.000000000 \.\. 201\.000000000",
    "bag without topic": r"has no cloud topic '/velodyne_points' \(topics: .*/points \[sensor_msgs/msg/PointCloud2\]",
    "PointCloud2 without z": r"PointCloud2 has no z field \(fields: x, y, range\)",
    "bag poses do not cover": r"bag:/points#0: stamp 1700000000\.100000000 is outside the poses",
    "image far from every scan": r"300_000000000_camera_front\.png: 199\.750 s from the nearest scan",
    "camera without extrinsics": r"loose\.yaml: no extrinsic .*give the extrinsics file",
    "image without camera": r"images need camera calibrations",
    "broken model": r"m\.onnx: not a loadable ONNX model",
    "model without images": r"model .*m\.onnx was given but no camera images",
    "bag and clouds": r"--bag does not go with|give CLOUD files or --bag",
    "poses with a bag": r"--poses does not go with --bag",
}


@pytest.mark.parametrize("case", list(BAD))
def test_bad_input_is_one_line_exit_2_and_writes_nothing(rig, tmp_path, capsys, case):
    args = _bad_input(case, rig, tmp_path)
    out, stats = tmp_path / "out.ply", tmp_path / "stats.json"
    out.write_bytes(b"the previous result")
    rc = main(["analyse", *map(str, args), "--vehicle", "rover", "-o", str(out), "--stats", str(stats)])
    err = capsys.readouterr().err.strip()
    assert rc == 2 and err.startswith("trav analyse: error:") and "\n" not in err, err
    assert re.search(BAD[case], err), err
    assert out.read_bytes() == b"the previous result" and not stats.exists()
    assert not list(tmp_path.glob(".out.*")) and not list(
        tmp_path.glob(".stats.*")
    )  # no temporary files left


@pytest.mark.parametrize(
    "case, match",
    [
        ("missing", "does not exist"),
        ("vehicle", "neither a preset"),
        ("shape", r"\(N, 3\)"),
        ("broken", "unreadable NPY"),
        ("suffix", "unsupported suffix"),
        ("voxel", "voxel_m"),
        ("tolerance", "AnalyseOptions.pose_tolerance_s"),
    ],
)
def test_user_errors_are_one_line_and_exit_2(tmp_path, scans, capsys, case, match):
    good, out = str(scans[0]), str(tmp_path / "o.npz")
    args = {
        "missing": [str(tmp_path / "none.ply"), "--vehicle", "tall", "-o", out],
        "vehicle": [good, "--vehicle", "no-such-vehicle", "-o", out],
        "shape": [str(tmp_path / "flat.npy"), "--vehicle", "tall", "-o", out],
        "broken": [str(tmp_path / "broken.npy"), "--vehicle", "tall", "-o", out],
        "suffix": [good, "--vehicle", "tall", "-o", str(tmp_path / "o.csv")],
        "voxel": [good, "--vehicle", "tall", "-o", out, "--voxel", "-1"],
        "tolerance": [good, "--vehicle", "tall", "-o", out, "--pose-tolerance", "-1"],
    }[case]
    np.save(tmp_path / "flat.npy", np.zeros((10, 2)))
    (tmp_path / "broken.npy").write_bytes(b"\x93NUMPY garbage")
    assert main(["analyse", *args]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("trav analyse: error:") and "\n" not in err
    assert re.search(match, err)
    assert not (tmp_path / "o.npz").exists()


def test_register_aligns_a_shifted_second_scan(tmp_path, capsys):
    """``--register``: the second world-frame cloud, 12 cm off, is moved onto the first before it is
    fused (one surface, not two); --stats records the correction."""
    rng = np.random.default_rng(0)
    g = rng.uniform([0, 0], [8, 8], (40_000, 2))
    ground = np.c_[g, 0.1 * np.sin(g[:, 0]) * np.cos(g[:, 1] / 2)]
    walls = [box(2, 2.5, 2, 5, 0, 1.0), box(5, 7, 5, 5.4, 0, 1.2)]
    scene = np.concatenate([ground, *walls])
    a, b = tmp_path / "a.npy", tmp_path / "b.npy"
    np.save(a, scene)
    np.save(b, scene[::2] + np.array([0.12, -0.05, 0.03]))
    out, stats = tmp_path / "out.npz", tmp_path / "stats.json"
    args = ["analyse", str(a), str(b), "--vehicle", "rover", "--stats", str(stats)]
    assert main([*args, "--register", "-o", str(out)]) == 0
    reg = json.loads(stats.read_text())[1]["registration"]
    assert reg["accepted"] and 0.1 < reg["translation_m"] < 0.2
    assert main([*args, "-o", str(tmp_path / "plain.npz")]) == 0
    assert "registration" not in json.loads(stats.read_text())[1]
    aligned, plain = load_analysed(out), load_analysed(tmp_path / "plain.npz")
    assert len(aligned) < len(plain)  # the shifted copy adds no second surface


def test_world_frame_scans_that_record_their_pose_are_placed(tmp_path):
    """Scans as ``trav simulate`` writes them (world-frame points, ``origin`` and ``pose``): their
    rays start where the file says, as if the frames had been placed by poses."""
    import perception.io as pio
    from perception import analyse_files, analyse_frames

    world = np.concatenate([surface(0, 6, 0, 4, 0.0), box(3.0, 3.6, 1.5, 2.1, 0.0, 0.5)])
    paths, frames = [], []
    for k, x in enumerate((0.5, 1.5)):
        pose = np.eye(4)
        pose[:3, 3] = (x, 2.0, 1.2)
        path = tmp_path / f"{k:06d}_000000000.npz"
        np.savez(path, xyz=world.astype(np.float32), origin=pose[:3, 3], pose=pose)
        paths.append(path)
        xyz = world.astype(np.float32).astype(np.float64)
        frames.append(
            pio.Frame(
                index=k, stamp_ns=k * 10**9, points=xyz, frame_id="world", sensor_frame="world",
                T_world_from_sensor=pose, source=str(path),
            )
        )  # fmt: skip
    placed = analyse_files(paths, "rover", tmp_path / "files.npz", origin="none")
    expected = analyse_frames(frames, "rover", tmp_path / "frames.npz", origin="none")
    for name in FIELDS:
        np.testing.assert_array_equal(getattr(placed, name), getattr(expected, name), err_msg=name)
    # the same scans without their pose: the origin is unknown, no ray is followed, another cloud
    from perception._analyse_files import recorded_sensor_pose

    bare = []
    for k in range(2):
        bare.append(tmp_path / "bare" / f"{k:06d}_000000000.npz")
        bare[-1].parent.mkdir(exist_ok=True)
        np.savez(bare[-1], xyz=world.astype(np.float32))
    assert recorded_sensor_pose(bare[0]) is None
    unplaced = analyse_files(bare, "rover", tmp_path / "bare.npz", origin="none")
    assert not np.array_equal(unplaced.traversability, placed.traversability, equal_nan=True)
    # a pose its origin contradicts is no recorded pose
    bad = np.eye(4)
    bad[:3, 3] = (1.0, 0.0, 0.0)
    np.savez(tmp_path / "mismatch.npz", xyz=world.astype(np.float32), origin=np.zeros(3), pose=bad)
    assert recorded_sensor_pose(tmp_path / "mismatch.npz") is None
    assert recorded_sensor_pose(tmp_path / "x.ply") is None


def test_scans_that_record_their_pose_refuse_a_second_placement(tmp_path):
    from perception import InputError, analyse_files

    pose = np.eye(4)
    pose[:3, 3] = (0.5, 2.0, 1.2)
    path = tmp_path / "000000_000000000.npz"
    np.savez(path, xyz=surface(0, 4, 0, 4, 0.0).astype(np.float32), origin=pose[:3, 3], pose=pose)
    poses = tmp_path / "poses.csv"
    poses.write_text(
        "0," + ",".join(map(str, pose[:3].ravel())) + "\n1," + ",".join(map(str, pose[:3].ravel())) + "\n"
    )
    with pytest.raises(InputError, match=r"records its sensor's pose .* --poses would place it twice"):
        analyse_files([path], "rover", tmp_path / "out.npz", poses=poses)
    assert not (tmp_path / "out.npz").exists()


def test_voxel_goes_over_the_params_file_before_its_check(tmp_path, scans, capsys):
    params = tmp_path / "p.toml"
    params.write_text("[analysis]\nhole_fill_m = 5\n")  # 50 voxels at 0.1 m, 25 at 0.2 m
    out = tmp_path / "c.npz"
    assert (
        main(["analyse", str(scans[0]), "--vehicle", "rover", "--params", str(params), "-o", str(out)]) == 2
    )
    assert "'hole_fill_m' must be in [0, 32 voxels]" in capsys.readouterr().err
    argv = ["analyse", str(scans[0]), "--vehicle", "rover", "--params", str(params), "--voxel", "0.2"]
    assert main([*argv, "-o", str(out)]) == 0
    assert load_analysed(out).voxel_m == 0.2
