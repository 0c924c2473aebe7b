"""ROS message and bag builders for the reader tests: rosbags' own typestores and writers, no ROS."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

_DATATYPE = {"i1": 1, "u1": 2, "i2": 3, "u2": 4, "i4": 5, "u4": 6, "f4": 7, "f8": 8}
_TFMESSAGE_ROS1 = "geometry_msgs/TransformStamped[] transforms\n"


class Ros:
    """Builds messages of one ROS version (``ros1`` or ``ros2``) and writes bags of it."""

    def __init__(self, version: str) -> None:
        from rosbags.typesys import Stores, get_types_from_msg, get_typestore

        self.version = version
        self.ts = get_typestore(Stores.ROS1_NOETIC if version == "ros1" else Stores.LATEST)
        if version == "ros1" and "tf2_msgs/msg/TFMessage" not in self.ts.types:
            self.ts.register(get_types_from_msg(_TFMESSAGE_ROS1, "tf2_msgs/msg/TFMessage"))
        self.t = self.ts.types

    def header(self, stamp_ns: int, frame: str):
        time = self.t["builtin_interfaces/msg/Time"](sec=stamp_ns // 10**9, nanosec=stamp_ns % 10**9)
        if self.version == "ros1":
            return self.t["std_msgs/msg/Header"](seq=0, stamp=time, frame_id=frame)
        return self.t["std_msgs/msg/Header"](stamp=time, frame_id=frame)

    def cloud(self, stamp_ns: int, frame: str, rec: np.ndarray, *, height: int = 1, row_pad: int = 0):
        """A PointCloud2 from a structured array whose dtype carries the layout (offsets, itemsize, order)."""
        names = rec.dtype.names
        fields = []
        for name in names:
            dt, off = rec.dtype.fields[name][:2]
            base, count = (dt.base, int(np.prod(dt.shape))) if dt.shape else (dt, 1)
            fields.append(
                self.t["sensor_msgs/msg/PointField"](
                    name=name, offset=off, datatype=_DATATYPE[base.str[1:]], count=count
                )
            )
        big = any(rec.dtype.fields[n][0].base.byteorder == ">" for n in names)
        width = len(rec) // height
        rows = rec.tobytes()
        step = width * rec.dtype.itemsize
        data = b"".join(rows[i * step : (i + 1) * step] + b"\xee" * row_pad for i in range(height))
        return self.t["sensor_msgs/msg/PointCloud2"](
            header=self.header(stamp_ns, frame),
            height=height,
            width=width,
            fields=fields,
            is_bigendian=big,
            point_step=rec.dtype.itemsize,
            row_step=step + row_pad,
            data=np.frombuffer(data, np.uint8).copy(),
            is_dense=False,
        )

    def image(self, stamp_ns: int, frame: str, pixels: np.ndarray, encoding: str, *, pad: int = 0):
        h, w = pixels.shape[:2]
        row = pixels.reshape(h, -1).view(np.uint8).reshape(h, -1)
        data = np.concatenate([row, np.full((h, pad), 7, np.uint8)], axis=1).ravel()
        return self.t["sensor_msgs/msg/Image"](
            header=self.header(stamp_ns, frame),
            height=h,
            width=w,
            encoding=encoding,
            is_bigendian=pixels.dtype.byteorder == ">",
            step=row.shape[1] + pad,
            data=data,
        )

    def compressed(self, stamp_ns: int, frame: str, rgb: np.ndarray, fmt: str = "png"):
        import cv2

        ok, buf = cv2.imencode("." + fmt, cv2.cvtColor(rgb, cv2.COLOR_RGB2BGR))
        assert ok
        return self.t["sensor_msgs/msg/CompressedImage"](
            header=self.header(stamp_ns, frame), format=fmt, data=buf.ravel()
        )

    def camera_info(self, stamp_ns: int, frame: str, K, D, w: int, h: int, model: str = "plumb_bob"):
        roi = self.t["sensor_msgs/msg/RegionOfInterest"](
            x_offset=0, y_offset=0, height=0, width=0, do_rectify=False
        )
        P = np.hstack([np.asarray(K, float).reshape(3, 3), np.zeros((3, 1))]).ravel()
        keys = ("D", "K", "R", "P") if self.version == "ros1" else ("d", "k", "r", "p")
        vals = (np.asarray(D, float), np.asarray(K, float).ravel(), np.eye(3).ravel(), P)
        return self.t["sensor_msgs/msg/CameraInfo"](
            header=self.header(stamp_ns, frame),
            height=h,
            width=w,
            distortion_model=model,
            binning_x=0,
            binning_y=0,
            roi=roi,
            **dict(zip(keys, vals, strict=True)),
        )

    def _vec(self, v, kind="Vector3"):
        return self.t[f"geometry_msgs/msg/{kind}"](x=float(v[0]), y=float(v[1]), z=float(v[2]))

    def _quat(self, R):
        q = Rotation.from_matrix(R).as_quat()
        return self.t["geometry_msgs/msg/Quaternion"](x=q[0], y=q[1], z=q[2], w=q[3])

    def transform(self, stamp_ns: int, parent: str, child: str, T: np.ndarray):
        tr = self.t["geometry_msgs/msg/Transform"](
            translation=self._vec(T[:3, 3]), rotation=self._quat(T[:3, :3])
        )
        return self.t["geometry_msgs/msg/TransformStamped"](
            header=self.header(stamp_ns, parent), child_frame_id=child, transform=tr
        )

    def tf(self, transforms):
        return self.t["tf2_msgs/msg/TFMessage"](transforms=list(transforms))

    def _pose(self, T):
        return self.t["geometry_msgs/msg/Pose"](
            position=self._vec(T[:3, 3], "Point"), orientation=self._quat(T[:3, :3])
        )

    def odometry(self, stamp_ns: int, parent: str, child: str, T: np.ndarray):
        cov = np.zeros(36)
        twist = self.t["geometry_msgs/msg/Twist"](linear=self._vec([0, 0, 0]), angular=self._vec([0, 0, 0]))
        return self.t["nav_msgs/msg/Odometry"](
            header=self.header(stamp_ns, parent),
            child_frame_id=child,
            pose=self.t["geometry_msgs/msg/PoseWithCovariance"](pose=self._pose(T), covariance=cov),
            twist=self.t["geometry_msgs/msg/TwistWithCovariance"](twist=twist, covariance=cov),
        )

    def pose_stamped(self, stamp_ns: int, parent: str, T: np.ndarray):
        return self.t["geometry_msgs/msg/PoseStamped"](
            header=self.header(stamp_ns, parent), pose=self._pose(T)
        )

    def write_bag(self, path: Path, storage: str, messages) -> Path:
        """Write ``(topic, msgtype, bag_time_ns, msg)`` tuples; ``storage``: ros1, sqlite3 or mcap."""
        messages = sorted(messages, key=lambda m: m[2])
        if storage == "ros1":
            from rosbags.rosbag1 import Writer

            path = path.with_suffix(".bag")
            with Writer(path) as w:
                conns = {}
                for topic, msgtype, t, msg in messages:
                    if topic not in conns:
                        conns[topic] = w.add_connection(topic, msgtype, typestore=self.ts)
                    w.write(conns[topic], t, self.ts.serialize_ros1(msg, msgtype))
            return path
        from rosbags.rosbag2 import StoragePlugin, Writer

        plugin = {"sqlite3": StoragePlugin.SQLITE3, "mcap": StoragePlugin.MCAP}[storage]
        with Writer(path, version=9, storage_plugin=plugin) as w:
            conns = {}
            for topic, msgtype, t, msg in messages:
                if topic not in conns:
                    conns[topic] = w.add_connection(topic, msgtype, typestore=self.ts)
                w.write(conns[topic], t, bytes(self.ts.serialize_cdr(msg, msgtype)))
        return path


@pytest.fixture(scope="session")
def ros1() -> Ros:
    return Ros("ros1")


@pytest.fixture(scope="session")
def ros2() -> Ros:
    return Ros("ros2")
