"""Benchmark of the real-data readers (issue 7): cloud files, PointCloud2 decoding, bag frames.

Run: ``python bench/io.py [--repeats 7]``. Prints medians over repeats, in ms.

1. ``read_cloud`` of the 131,072-point monoforce marv scan (structured NPZ), and of the same points
   written as binary PLY, binary / binary_compressed / ASCII PCD, LAZ and KITTI .bin, and as a
   binary_compressed PCD with a colour word (decoded by ``perception/io/_lzf.py``, not Open3D).
2. ``pointcloud2_to_fields`` of an Ouster-like PointCloud2 (128 x 1024, 48-byte points with padding).
3. ``iter_bag_frames`` over a 10-scan mcap bag of those clouds with tf: ms per frame (deserialise,
   decode, pose lookup, transform).
"""

from __future__ import annotations

import argparse
import statistics
import sys
import tempfile
import time
from pathlib import Path

# Run as a script, this file's folder comes first on sys.path and its name would hide the package.
sys.path[:] = [p for p in sys.path if Path(p or ".").resolve() != Path(__file__).resolve().parent]

import numpy as np  # noqa: E402

from perception import TravStackError  # noqa: E402
from perception.io import iter_bag_frames, pointcloud2_to_fields, read_cloud, read_cloud_fields  # noqa: E402

DATA = Path(__file__).resolve().parents[2] / "shared" / "data" / "monoforce"
SCAN = DATA / "marv" / "clouds" / "1727353472_601360559.npz"


def _median_ms(fn, repeats: int) -> float:
    fn()  # warm-up (imports, caches)
    times = []
    for _ in range(repeats):
        t = time.perf_counter()
        fn()
        times.append((time.perf_counter() - t) * 1e3)
    return statistics.median(times)


def _files(tmp: Path, xyz: np.ndarray, intensity: np.ndarray) -> dict[str, Path]:
    import laspy
    import open3d as o3d

    ok = np.isfinite(xyz).all(1)
    pts, inten = xyz[ok].astype(np.float32), intensity[ok].astype(np.float32)
    pc = o3d.t.geometry.PointCloud(o3d.core.Tensor(pts))
    pc.point.intensity = o3d.core.Tensor(inten[:, None])
    out = {}
    for name, kw in {
        "ply_binary": {},
        "pcd_binary": {},
        "pcd_binary_compressed": {"compressed": True},
        "pcd_ascii": {"write_ascii": True},
    }.items():
        out[name] = tmp / f"{name}.{name[:3]}"
        o3d.t.io.write_point_cloud(str(out[name]), pc, **kw)
    # with a colour word, a layout Open3D's decoder gets wrong (alpha): read by our own LZF decoder
    pc.point.colors = o3d.core.Tensor(np.full((len(pts), 3), 0.5, np.float32))
    out["pcd_compressed_rgb_lzf"] = tmp / "rgb.pcd"
    o3d.t.io.write_point_cloud(str(out["pcd_compressed_rgb_lzf"]), pc, compressed=True)
    header = laspy.LasHeader(point_format=1, version="1.2")
    header.scales = np.array([0.001] * 3)
    las = laspy.LasData(header)
    las.x, las.y, las.z = pts.T.astype(np.float64)
    out["laz"] = tmp / "c.laz"
    las.write(str(out["laz"]))
    out["kitti_bin"] = tmp / "c.bin"
    np.hstack([pts, inten[:, None]]).astype("<f4").tofile(out["kitti_bin"])
    return out


def _ouster_msg(ros, stamp: int, xyz: np.ndarray):
    dt = np.dtype(
        {
            "names": ["x", "y", "z", "intensity", "t", "reflectivity", "ring", "ambient", "range"],
            "formats": ["<f4", "<f4", "<f4", "<f4", "<u4", "<u2", "<u2", "<u2", "<u4"],
            "offsets": [0, 4, 8, 16, 20, 24, 26, 28, 32],
            "itemsize": 48,
        }
    )
    rec = np.zeros(len(xyz), dtype=dt)
    rec["x"], rec["y"], rec["z"] = np.nan_to_num(xyz).T
    return ros.cloud(stamp, "os_sensor", rec, height=128)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=7)
    args = ap.parse_args()
    fields = read_cloud_fields(SCAN)
    xyz = fields["xyz"]
    print(f"scan: {SCAN.name}, {len(xyz)} points ({np.isfinite(xyz).all(1).sum()} returns)")
    print(
        f"read_cloud npz (monoforce structured): {_median_ms(lambda: read_cloud(SCAN), args.repeats):7.1f} ms"
    )
    with tempfile.TemporaryDirectory() as tmp:
        for name, path in _files(Path(tmp), xyz, fields["intensity"]).items():
            print(f"read_cloud {name:24s}: {_median_ms(lambda p=path: read_cloud(p), args.repeats):7.1f} ms")

        sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests" / "perception" / "io"))
        from conftest import Ros  # the tests' message builder (rosbags typestore + writer)

        ros = Ros("ros2")
        msg = _ouster_msg(ros, 10**18, xyz)
        ms = _median_ms(lambda: pointcloud2_to_fields(msg), args.repeats)
        print(f"pointcloud2_to_fields 128 x 1024 x 48 B : {ms:7.1f} ms")
        s = 10**9
        t0 = 1_700_000_000 * s
        msgs = [
            (
                "/tf_static",
                "tf2_msgs/msg/TFMessage",
                t0,
                ros.tf([ros.transform(t0, "base_link", "os_sensor", np.eye(4))]),
            )
        ]
        for k in range(21):
            T = np.eye(4)
            T[0, 3] = 0.1 * k
            t = t0 + k * s // 20
            msgs.append(
                ("/tf", "tf2_msgs/msg/TFMessage", t, ros.tf([ros.transform(t, "odom", "base_link", T)]))
            )
        for k in range(10):
            t = t0 + k * s // 10 + s // 50
            msgs.append(("/points", "sensor_msgs/msg/PointCloud2", t, _ouster_msg(ros, t, xyz)))
        bag = ros.write_bag(Path(tmp) / "bag", "mcap", msgs)
        ms = _median_ms(lambda: list(iter_bag_frames(bag, cloud_topic="/points", use_tf=True)), args.repeats)
        print(f"iter_bag_frames mcap, 10 scans, tf     : {ms / 10:7.1f} ms per frame")


if __name__ == "__main__":
    try:
        sys.exit(main())
    except TravStackError as e:  # a bad name, file or value: the message names it, no traceback
        sys.exit(f"{Path(__file__).name}: error: {e}")
