"""ROS 1 ``.bag`` and ROS 2 bags (sqlite3 ``.db3``, ``.mcap``, or their folder) through ``rosbags``.

:func:`iter_bag_frames` is the one call the analysis needs: it yields each PointCloud2 of a topic
as a :class:`Frame` in the world frame, with the camera image nearest in time. Poses come from
tf/tf_static (the chain world -> cloud frame composed and interpolated at the scan stamp) or from
a pose topic (nav_msgs/Odometry, geometry_msgs PoseStamped, PoseWithCovarianceStamped or
TransformStamped) joined to the cloud frame by tf_static; a cloud frame those poses do not reach
is an error, never scans fused unmoved (:meth:`_Context.default_world`). Tf and pose messages are
read in a first pass (they are small); clouds and images stream in a second one, holding only the
images within the matching tolerance of a pending scan.
"""

from __future__ import annotations

import sqlite3
from collections import deque
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from .._camera import CameraModel
from .._errors import InputError
from ._frames import CameraImage, Frame, fit_camera_to_image
from ._points import _one_line
from ._poses import PoseCoverageError, PoseTrack
from ._rosmsg import (
    camera_info_to_camera,
    compressed_image_to_rgb,
    image_to_rgb,
    pointcloud2_to_fields,
    pose_to_matrix,
    stamp_ns,
)
from ._tf import FrameGraph, invert_rigid, transform_points

__all__ = ["bag_topics", "iter_bag_frames", "read_bag_tf"]

_CLOUD = ("sensor_msgs/msg/PointCloud2",)
_IMAGE = ("sensor_msgs/msg/Image", "sensor_msgs/msg/CompressedImage")
_INFO = ("sensor_msgs/msg/CameraInfo",)
_POSE = (
    "nav_msgs/msg/Odometry",
    "geometry_msgs/msg/PoseStamped",
    "geometry_msgs/msg/PoseWithCovarianceStamped",
    "geometry_msgs/msg/TransformStamped",
)
_TF = ("tf2_msgs/msg/TFMessage", "tf/msg/tfMessage")
_PENDING_MAX = 10  # scans held back waiting for a later image before giving up on one


@contextmanager
def _open(path: str | Path) -> Iterator[Any]:
    """An open ``AnyReader``; errors of opening become InputError naming the bag."""
    from rosbags.highlevel import AnyReader, AnyReaderError
    from rosbags.typesys import Stores, get_typestore

    p = Path(path)
    if not p.exists():
        raise InputError(f"bag {p} does not exist")
    if p.is_file() and p.suffix not in (".bag", ".db3", ".mcap"):
        raise InputError(f"bag {p}: not a ROS bag (.bag, .db3, .mcap or a ROS 2 bag folder)")
    if p.is_dir() and not (p / "metadata.yaml").is_file():
        raise InputError(f"bag {p}: a folder without metadata.yaml is not a ROS 2 bag folder")
    try:
        reader = AnyReader([p], default_typestore=get_typestore(Stores.LATEST))
        reader.open()
    except (AnyReaderError, OSError, ValueError, KeyError, sqlite3.Error) as exc:
        raise InputError(f"bag {p}: cannot open ({type(exc).__name__}: {_one_line(exc)})") from None
    import apsw  # rosbags' sqlite3 driver
    from rosbags.rosbag1 import ReaderError as Reader1Error
    from rosbags.rosbag2 import ReaderError as Reader2Error

    try:
        yield reader
    except (AnyReaderError, Reader1Error, Reader2Error, sqlite3.Error, apsw.Error) as exc:  # corrupt data
        raise InputError(f"bag {p}: cannot read ({type(exc).__name__}: {_one_line(exc)})") from None
    finally:
        reader.close()


def _topics_text(reader: Any) -> str:
    return ", ".join(f"{t} [{i.msgtype}]" for t, i in sorted(reader.topics.items())) or "none"


def _connections(reader: Any, path: Path, topic: str, types: tuple[str, ...], role: str) -> list[Any]:
    topics = reader.topics
    if topic not in topics:
        raise InputError(f"bag {path} has no {role} topic {topic!r} (topics: {_topics_text(reader)})")
    conns = [c for c in reader.connections if c.topic == topic]
    bad = sorted({c.msgtype for c in conns if c.msgtype not in types})
    if bad:
        raise InputError(
            f"bag {path}: {role} topic {topic!r} carries {', '.join(bad)}, expected {' or '.join(types)}"
        )
    return conns


def bag_topics(path: str | Path) -> dict[str, tuple[str, int]]:
    """Topics of a bag: ``{topic: (message type, message count)}``."""
    with _open(path) as reader:
        return {t: (str(i.msgtype), int(i.msgcount)) for t, i in sorted(reader.topics.items())}


def _tracks(samples: dict[tuple[str, str], list[tuple[int, list[float], list[float]]]]) -> dict:
    tracks = {}
    for (parent, child), rows in samples.items():
        stamps = np.array([r[0] for r in rows], dtype=np.int64)
        # repeated stamps (re-published transforms): keep the last one, in stamp order
        _, keep = np.unique(stamps[::-1], return_index=True)
        keep = len(stamps) - 1 - keep
        tracks[(parent, child)] = PoseTrack(
            stamps[keep],
            np.array([rows[i][1] for i in keep]),
            np.array([rows[i][2] for i in keep]),
            frame_id=parent,
            child_frame=child,
        )
    return tracks


def _tf_graph(reader: Any, *, dynamic: bool) -> FrameGraph:
    conns = [c for c in reader.connections if c.msgtype in _TF]
    conns = [c for c in conns if dynamic or c.topic.rstrip("/").endswith("tf_static")]
    static: dict[tuple[str, str], np.ndarray] = {}
    samples: dict[tuple[str, str], list] = {}
    if not conns:  # (an empty selection would mean "all messages" to rosbags)
        return FrameGraph()
    for conn, _, raw in reader.messages(connections=conns):
        msg = reader.deserialize(raw, conn.msgtype)
        is_static = conn.topic.rstrip("/").endswith("tf_static")
        for tr in msg.transforms:
            edge = (tr.header.frame_id.lstrip("/"), tr.child_frame_id.lstrip("/"))
            if is_static:
                static[edge] = pose_to_matrix(tr.transform)
            else:
                q, t = tr.transform.rotation, tr.transform.translation
                samples.setdefault(edge, []).append((stamp_ns(tr), [q.x, q.y, q.z, q.w], [t.x, t.y, t.z]))
    return FrameGraph(static=static, tracks=_tracks(samples))


def read_bag_tf(path: str | Path, *, dynamic: bool = True) -> FrameGraph:
    """All transforms of a bag's tf_static (fixed) and, with ``dynamic``, tf (pose tracks) topics."""
    with _open(path) as reader:
        return _tf_graph(reader, dynamic=dynamic)


def _pose_graph(reader: Any, conns: list[Any], topic: str, default_child: str) -> FrameGraph:
    samples: dict[tuple[str, str], list] = {}
    for conn, _, raw in reader.messages(connections=conns):
        msg = reader.deserialize(raw, conn.msgtype)
        kind = conn.msgtype.rsplit("/", 1)[-1]
        child = msg.child_frame_id if kind in ("Odometry", "TransformStamped") else default_child
        pose = {
            "Odometry": lambda m: m.pose.pose,
            "PoseWithCovarianceStamped": lambda m: m.pose.pose,
            "PoseStamped": lambda m: m.pose,
            "TransformStamped": lambda m: m.transform,
        }[kind](msg)
        p = getattr(pose, "position", None) or pose.translation
        q = getattr(pose, "orientation", None) or pose.rotation
        edge = (msg.header.frame_id.lstrip("/"), child.lstrip("/") or default_child)
        samples.setdefault(edge, []).append((stamp_ns(msg), [q.x, q.y, q.z, q.w], [p.x, p.y, p.z]))
    if not samples:
        raise InputError(f"pose topic {topic!r} has no messages")
    if len(samples) > 1:
        raise InputError(f"pose topic {topic!r} mixes frames: {', '.join(f'{p} -> {c}' for p, c in samples)}")
    return FrameGraph(tracks=_tracks(samples))


def iter_bag_frames(
    path: str | Path,
    *,
    cloud_topic: str,
    image_topic: str | None = None,
    camera_info_topic: str | None = None,
    pose_topic: str | None = None,
    use_tf: bool = False,
    world_frame: str | None = None,
    camera: CameraModel | None = None,
    extrinsics: FrameGraph | None = None,
    pose_child_frame: str | None = None,
    image_tolerance_s: float = 0.05,
    tolerance_s: float = 0.1,
    max_gap_s: float = 1.0,
    skip_unposed: bool = False,
) -> Iterator[Frame]:
    """Scans of a ROS bag as frames in the world frame, with their nearest camera image.

    Parameters
    ----------
    path : str or Path
        ROS 1 ``.bag``, ROS 2 bag folder, or a ROS 2 ``.db3``/``.mcap`` file.
    cloud_topic : str
        sensor_msgs/PointCloud2 topic; any field layout with x, y, z.
    image_topic : str, optional
        sensor_msgs/Image or CompressedImage topic; each scan takes the image nearest in time
        within ``image_tolerance_s`` (or none).
    camera_info_topic : str, optional
        sensor_msgs/CameraInfo for the images; the optical frame is its ``header.frame_id``
        and the extrinsic comes from the transforms. Or give ``camera`` instead.
    pose_topic : str, optional
        Odometry / PoseStamped / PoseWithCovarianceStamped / TransformStamped poses.
    use_tf : bool
        Take poses from the bag's tf (and tf_static) topics.
    world_frame : str, optional
        The frame the points are given in. Default: the pose topic's frame, or with ``use_tf``
        the root of the tf tree holding the cloud's frame (``map`` or ``odom``); without poses
        the cloud's own frame. With poses (``use_tf`` or ``pose_topic``) the default must be
        reached from the cloud's frame through a moving transform (a tf track, the pose topic):
        a cloud frame outside the transforms, or linked only to static ones, is refused rather
        than fused unmoved. One exception: ``use_tf`` on a bag whose tf is all static and that
        holds a single scan places it in the static tree's root (``base_link``). A given
        ``world_frame`` is taken as asked, e.g. ``base_link`` for a robot that stood still.
    camera : CameraModel, optional
        Intrinsics when there is no CameraInfo topic; its ``T_cam_from_ref`` maps the cloud's
        (sensor) frame into the optical frame.
    extrinsics : FrameGraph, optional
        Static transforms added to (and overriding) the bag's tf_static, e.g. from
        :func:`read_transforms`.
    pose_child_frame : str, optional
        The frame a PoseStamped/PoseWithCovarianceStamped topic gives the pose of (default the
        cloud's frame); Odometry and TransformStamped name it themselves.
    image_tolerance_s, tolerance_s, max_gap_s : float, s
        Image matching; pose matching as :meth:`PoseTrack.at` (``max_gap_s`` 1 s: bag streams
        are dense, a longer hole is lost data).
    skip_unposed : bool
        Skip scans the poses do not cover instead of raising.

    Yields
    ------
    Frame
        One per cloud message (``index`` counts all of them, skipped ones included).

    Raises
    ------
    InputError
        A missing bag or topic (listing the topics it has), a topic of the wrong type, a cloud
        without x/y/z, a scan the poses do not cover, frames the transforms do not connect, and
        with poses but no ``world_frame``, a cloud frame no moving transform places (naming the
        cloud frame, the frames the transforms hold and what to do).
    """
    if use_tf and pose_topic:
        raise InputError("give either pose_topic or use_tf, not both")
    if image_topic and not camera_info_topic and camera is None:
        raise InputError(f"image topic {image_topic!r} needs a camera_info_topic or a camera calibration")
    p = Path(path)
    with _open(p) as reader:
        cloud_conns = _connections(reader, p, cloud_topic, _CLOUD, "cloud")
        image_conns = _connections(reader, p, image_topic, _IMAGE, "image") if image_topic else []
        info_conns = (
            _connections(reader, p, camera_info_topic, _INFO, "camera info") if camera_info_topic else []
        )
        pose_conns = _connections(reader, p, pose_topic, _POSE, "pose") if pose_topic else []
        graph = _tf_graph(reader, dynamic=use_tf)
        if extrinsics is not None:
            graph = graph.merged(extrinsics)
        intrinsics = camera
        if info_conns:
            first = _first(reader, info_conns)
            if first is None:
                raise InputError(f"bag {p}: camera info topic {camera_info_topic!r} has no messages")
            intrinsics = camera_info_to_camera(first, where=f"bag {p}, topic {camera_info_topic}")
        if pose_conns:
            first = _first(reader, cloud_conns)
            sensor = first.header.frame_id.lstrip("/") if first is not None else ""
            poses = _pose_graph(reader, pose_conns, pose_topic or "", pose_child_frame or sensor or "sensor")
            graph = graph.merged(poses)
        ctx = _Context(
            path=p,
            graph=graph,
            world_frame=world_frame,
            posed=use_tf or bool(pose_topic),
            cloud_topic=cloud_topic,
            pose_topic=pose_topic,
            scans=sum(int(c.msgcount) for c in cloud_conns),
            intrinsics=intrinsics,
            from_info=bool(info_conns),
            skip_unposed=skip_unposed,
            lookup_kw={"tolerance_s": tolerance_s, "max_gap_s": max_gap_s},
        )
        yield from _stream(reader, ctx, cloud_conns, image_conns, info_conns, image_tolerance_s)


def _first(reader: Any, conns: list[Any]) -> Any:
    """The first message of ``conns``, deserialised, or None; the message stream is closed again."""
    gen = reader.messages(connections=conns)
    try:
        conn, _, raw = next(gen)
    except StopIteration:
        return None
    finally:
        gen.close()
    return reader.deserialize(raw, conn.msgtype)


def _stream(
    reader: Any,
    ctx: _Context,
    cloud_conns: list,
    image_conns: list,
    info_conns: list,
    image_tolerance_s: float,
) -> Iterator[Frame]:
    """Clouds, images and camera infos in bag order; each scan waits for the images around it."""
    cloud_ids, info_ids = {id(c) for c in cloud_conns}, {id(c) for c in info_conns}
    pending: deque[tuple[int, int, Any]] = deque()  # (stamp, index, cloud message)
    images: deque[tuple[int, Any, str]] = deque()  # (stamp, image message, topic)
    tol_ns = round(image_tolerance_s * 1e9)
    index, last_cloud = 0, 0
    for conn, bag_t, raw in reader.messages(connections=cloud_conns + image_conns + info_conns):
        msg = reader.deserialize(raw, conn.msgtype)
        if id(conn) in cloud_ids:
            pending.append((stamp_ns(msg) or bag_t, index, msg))
            last_cloud, index = pending[-1][0], index + 1
        elif id(conn) in info_ids:
            ctx.intrinsics = camera_info_to_camera(msg, where=f"bag {ctx.path}, topic {conn.topic}")
            continue
        else:
            images.append((stamp_ns(msg) or bag_t, msg, conn.topic))
        # a scan is done when an image later than its window arrived (or too many wait)
        while pending and (
            not image_conns
            or (images and images[-1][0] >= pending[0][0] + tol_ns)
            or len(pending) > _PENDING_MAX
        ):
            if (frame := ctx.frame(pending.popleft(), images, tol_ns, cloud_conns[0].topic)) is not None:
                yield frame
        if images:  # drop images no waiting or later scan can match
            horizon = pending[0][0] if pending else max(last_cloud, images[-1][0] - 500_000_000)
            while len(images) > 1 and images[0][0] < horizon - tol_ns:
                images.popleft()
    while pending:
        if (frame := ctx.frame(pending.popleft(), images, tol_ns, cloud_conns[0].topic)) is not None:
            yield frame


@dataclass
class _Context:
    """What turning a cloud message into a Frame needs; holds the latest camera intrinsics."""

    path: Path
    graph: FrameGraph
    world_frame: str | None
    posed: bool
    cloud_topic: str
    pose_topic: str | None
    scans: int  # cloud messages in the bag (its index)
    intrinsics: CameraModel | None
    from_info: bool
    skip_unposed: bool
    lookup_kw: dict[str, float]

    def frame(self, item: tuple[int, int, Any], images: deque, tol_ns: int, topic: str) -> Frame | None:
        stamp, index, msg = item
        source = f"bag:{topic}#{index}"
        sensor = msg.header.frame_id.lstrip("/") or "sensor"
        cloud = pointcloud2_to_fields(msg, where=f"bag {self.path}, {source}")
        world = sensor
        T = np.eye(4)
        if self.posed:
            world = self.world_frame or self.default_world(sensor)
            try:
                T = self.graph.lookup(world, sensor, stamp, **self.lookup_kw)
            except PoseCoverageError as exc:
                if self.skip_unposed:
                    return None
                raise InputError(f"bag {self.path}, {source}: {exc}") from None
            except InputError as exc:
                raise InputError(f"bag {self.path}, {source}: {exc}") from None
        elif self.world_frame and self.world_frame != sensor:
            T = self.graph.lookup(self.world_frame, sensor)
            world = self.world_frame
        xyz = cloud.pop("xyz")
        frame_images = ()
        best = min(images, key=lambda it: abs(it[0] - stamp), default=None)
        if best is not None and abs(best[0] - stamp) <= tol_ns and self.intrinsics is not None:
            frame_images = (self._image(best, world, sensor, T),)
        return Frame(index, stamp, transform_points(T, xyz), world, sensor, T, cloud, frame_images, source)

    def default_world(self, sensor: str) -> str:
        """The world frame of posed scans in frame ``sensor`` when none is given: the root of its tree.

        That root is taken only when the chain from it down to ``sensor`` crosses a moving
        transform (a tf track or the pose topic), or, with tf holding no moving transform at all,
        when the bag holds one scan (it is placed by the static transforms alone). Anything else
        would fuse every scan where it was taken, unmoved, although poses were asked for.

        Raises
        ------
        InputError
            Naming the cloud frame, the frames the transforms hold and what to do.
        """
        graph = self.graph
        root = graph.root_of(sensor)
        if sensor in graph.frames and any(
            (parent, child) in graph.tracks for parent, child, _ in graph.path(root, sensor)
        ):
            return root
        if self.pose_topic:
            raise InputError(f"bag {self.path}: {self._pose_topic_problem(sensor)}")
        if not graph.frames:
            raise InputError(
                f"bag {self.path}: --tf cannot place the clouds of {self.cloud_topic}: the bag has no tf or "
                f"tf_static transforms; record /tf, give --pose-topic, or drop --tf to keep each scan in "
                f"its frame {sensor!r}"
            )
        if sensor not in graph.frames:
            raise InputError(
                f"bag {self.path}: --tf cannot place the clouds of {self.cloud_topic}: their frame {sensor!r} "
                f"is not in the bag's tf (frames: {', '.join(graph.frames)}); fix the clouds' frame_id, or "
                f"link {sensor!r} into the tree (tf_static, or --extrinsics with T_<parent>__{sensor})"
            )
        if not graph.tracks:
            if self.scans <= 1:
                return root  # one scan: the static tree is the whole answer (as --world-frame root)
            raise InputError(
                f"bag {self.path}: --tf cannot place the {self.scans} clouds of {self.cloud_topic}: the bag's "
                f"tf holds only static transforms (frames: {', '.join(graph.frames)}), so every scan would "
                f"be fused unmoved in {root!r}; pass --world-frame {root} if the robot stood still, else "
                f"record the robot's motion on /tf or give --pose-topic"
            )
        moving = ", ".join(f"{p} -> {c}" for p, c in graph.tracks)
        raise InputError(
            f"bag {self.path}: --tf cannot place the clouds of {self.cloud_topic}: no moving transform "
            f"lies between their frame {sensor!r} and the root of its tree {root!r} (the moving ones, "
            f"{moving}, are not linked to it); add the missing link to tf_static or --extrinsics "
            f"(T_<parent>__{root}), or pass --world-frame {root} if the robot stood still"
        )

    def _pose_topic_problem(self, sensor: str) -> str:
        """Why the pose topic's track does not reach the cloud frame ``sensor``."""
        graph = self.graph
        parent, child = next(iter(graph.tracks))  # the topic's one track (tf's moving ones are not read)
        static = sorted({f for edge in graph.static for f in edge})
        return (
            f"--pose-topic {self.pose_topic} cannot place the clouds of {self.cloud_topic}: the poses are "
            f"of {child!r} in {parent!r} and no static transform links {child!r} to their frame {sensor!r} "
            f"(static frames: {', '.join(static) or 'none'}); add {child} -> {sensor} to tf_static or "
            f"--extrinsics (T_{child}__{sensor}), or fix the clouds' frame_id"
        )

    def _image(self, item: tuple[int, Any, str], world: str, sensor: str, T_ws: np.ndarray) -> CameraImage:
        stamp, msg, topic = item
        source = f"bag:{topic}"
        where = f"bag {self.path}, topic {topic}"
        compressed = not hasattr(msg, "encoding")
        rgb = compressed_image_to_rgb(msg, where=where) if compressed else image_to_rgb(msg, where=where)
        cam = fit_camera_to_image(self.intrinsics, rgb, where=where)
        if self.from_info:  # optical frame named by the message; extrinsic from the transforms
            optical = msg.header.frame_id.lstrip("/") or cam.name
            try:
                T_wc = self.graph.lookup(world, optical, stamp, **self.lookup_kw)
            except InputError as exc:
                raise InputError(f"{where}: no extrinsic for camera frame {optical!r}: {exc}") from None
            T_cw = invert_rigid(T_wc)
        else:  # the given camera's extrinsic maps the sensor frame
            T_cw = cam.T_cam_from_ref @ invert_rigid(T_ws)
        return CameraImage(rgb, cam.with_extrinsic(T_cw), stamp, source)
