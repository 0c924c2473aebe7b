"""The functions behind ``trav analyse``: real scans in (cloud files or a ROS bag, with camera images
and poses), one analysed cloud out.

- :func:`analyse_frames` is the core. Each :class:`perception.io.Frame` (points in its world frame)
  is fused into a :class:`TraversabilityAnalyser`; its camera images are segmented and their classes
  voted onto the database (:func:`perception.apply_camera_labels`), which sets g and re-assesses T.
  The cloud and the stats JSON are written atomically after the last scan: a failure anywhere
  writes nothing (an existing output stays as it was).
- :func:`analyse_files` makes the frames from cloud files, optional images with camera_info YAMLs,
  extrinsics (``T_<parent>__<child>`` YAML) and a pose CSV.
- :func:`analyse_bag` makes them from a ROS 1 / ROS 2 bag (:func:`perception.io.iter_bag_frames`).
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Iterable, Iterator, Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path

import cv2
import numpy as np

from . import io as pio
from ._analyser import TraversabilityAnalyser
from ._atomic import atomic_paths, check_outputs, write_json_atomic
from ._camera import CameraModel
from ._cloud import AnalysedCloud, save_analysed
from ._errors import ConfigError, InputError
from ._labels import ProjectionParams, apply_camera_labels
from ._origin import parse_origin, resolve_origin, shift_frame
from ._params import AnalysisParams
from ._results import ScanStats
from ._vehicle import Vehicle, load_vehicle

__all__ = ["OUTPUT_SUFFIXES", "AnalyseOptions", "ScanReport", "analyse_bag", "analyse_files", "analyse_frames"]  # fmt: skip

#: Suffixes of the analysed-cloud files the functions write.
OUTPUT_SUFFIXES = (".npz", ".ply")
_NS = 1_000_000_000


@dataclass(frozen=True)
class AnalyseOptions:
    """Matching and labelling settings of :func:`analyse_files`, :func:`analyse_bag`, :func:`analyse_frames`.

    Attributes
    ----------
    pose_tolerance_s : float
        A scan stamp up to this far outside the poses takes the end pose, s.
    pose_max_gap_s : float or None
        Largest gap between the poses around a stamp, s; None: 5 s for a pose CSV, 1 s for a bag.
    image_tolerance_s : float
        Largest stamp difference between an image and its scan, s.
    label_width_px : int or None
        Images wider than this (px) are shrunk, their cameras scaled, before they are segmented and
        projected; None: full size (the same votes on monoforce, ~3x the time: docs/real-data.md).
    threads : int
        onnxruntime threads of the default segmenter.
    projection : ProjectionParams
        Depth buffer and vote weights of :func:`perception.project_labels`.
    allow_empty : bool
        Take scans without a finite point (else such a scan is an :class:`InputError`, "no finite
        points": an empty or all-NaN file is almost always a broken recording).
    """

    pose_tolerance_s: float = 0.1
    pose_max_gap_s: float | None = None
    image_tolerance_s: float = 0.05
    label_width_px: int | None = 640
    threads: int = 2
    projection: ProjectionParams = field(default_factory=ProjectionParams)
    allow_empty: bool = False

    def validate(self) -> AnalyseOptions:
        """Check every field and return ``self``; :class:`ConfigError` names a bad one."""
        for name, v in (("pose_tolerance_s", self.pose_tolerance_s), ("image_tolerance_s", self.image_tolerance_s),
                        ("pose_max_gap_s", 0.0 if self.pose_max_gap_s is None else self.pose_max_gap_s)):  # fmt: skip
            if not (isinstance(v, int | float) and math.isfinite(v) and v >= 0):
                raise ConfigError(f"AnalyseOptions.{name} must be a finite number >= 0, got {v!r}")
        for name, v, low in (("label_width_px", self.label_width_px or 2, 2), ("threads", self.threads, 1)):
            if not (isinstance(v, int) and v >= low):
                raise ConfigError(f"AnalyseOptions.{name} must be an integer >= {low}, got {v!r}")
        self.projection.validate()
        return self


@dataclass(frozen=True)
class ScanReport:
    """What :func:`analyse_frames` did with one scan; :meth:`to_dict` is its ``--stats`` entry.

    Attributes
    ----------
    source : str
        Cloud file, or ``bag:<topic>#<index>``.
    stamp_ns, frame_id : int, str
        Scan time, ns since the epoch (0: unknown); frame of the fused points.
    stats : ScanStats
        Counts and timings (ms) of the geometric update.
    images : tuple of str
        Sources of the images whose classes were voted onto the points in this scan.
    relabelled : int
        Database points whose class these images changed (T re-assessed).
    read_ms, segment_ms, label_ms : float
        Reading the frame; the UNet alone; segmentation, projection and votes together, ms.
    """

    source: str
    stamp_ns: int
    frame_id: str
    stats: ScanStats
    images: tuple[str, ...] = ()
    relabelled: int = 0
    read_ms: float = 0.0
    segment_ms: float = 0.0
    label_ms: float = 0.0

    def to_dict(self) -> dict[str, object]:
        """JSON-ready: source, stamp, frame, the :class:`ScanStats` fields, read time and labels."""
        labels = {"relabelled": self.relabelled, "segment_ms": round(self.segment_ms, 3),
                  "project_ms": round(self.label_ms - self.segment_ms, 3), "total_ms": round(self.label_ms, 3)}  # fmt: skip
        return {"source": self.source, "stamp_ns": self.stamp_ns, "frame_id": self.frame_id,
                **self.stats.to_dict(), "read_ms": round(self.read_ms, 3), "images": list(self.images),
                "labels": labels}  # fmt: skip


class _TimedSegmenter:
    """Wraps a segmenter and adds up the milliseconds of its ``predict`` calls."""

    def __init__(self, segmenter: object) -> None:
        self.segmenter, self.ms = segmenter, 0.0

    def predict(self, images: object, **kwargs: object) -> object:
        t = time.perf_counter()
        out = self.segmenter.predict(images, **kwargs)  # type: ignore[attr-defined]
        self.ms += (time.perf_counter() - t) * 1e3
        return out


def _check_outputs(out: str | Path, stats_path: str | Path | None) -> Path:
    out = Path(out)
    if out.suffix.lower() not in OUTPUT_SUFFIXES:
        raise InputError(f"output {out}: unsupported suffix {out.suffix!r}; use .npz or .ply")
    if stats_path is not None and Path(stats_path).suffix.lower() != ".json":
        raise InputError(f"stats file {stats_path}: use a .json suffix")
    return out


def _file(vehicle: Vehicle | str | Path) -> Path | None:
    """The vehicle's TOML file, when it is one."""
    return Path(vehicle) if isinstance(vehicle, str | Path) and Path(vehicle).is_file() else None


def _segmenter(wanted: bool, model: str | Path | None, threads: int) -> object | None:
    """The UNet (the shipped one unless ``model``) when images are to be labelled, loaded up front."""
    if not wanted and model is not None:
        raise InputError(f"model {model} was given but no camera images to segment")
    from ._segmentation import Segmenter  # onnxruntime is imported when one is made

    return Segmenter(model, threads=threads) if wanted else None


def _label_inputs(images: Sequence[pio.CameraImage], width_px: int | None) -> tuple[list, list]:
    """Images and their cameras for labelling; wider than ``width_px``: shrunk, camera scaled."""
    out_images, out_cameras = [], []
    for ci in images:
        img, cam = ci.image, ci.camera
        h, w = img.shape[:2]
        if width_px and w > width_px:
            nh = max(2, round(h * width_px / w))
            img = cv2.resize(img, (width_px, nh), interpolation=cv2.INTER_AREA)
            cam = cam.scaled(width_px, nh)
        out_images.append(img)
        out_cameras.append(cam)
    return out_images, out_cameras


def analyse_frames(
    frames: Iterable[pio.Frame],
    vehicle: Vehicle | str,
    out: str | Path,
    *,
    voxel_m: float = 0.1,
    stats_path: str | Path | None = None,
    segmenter: object | None = None,
    model: str | Path | None = None,
    options: AnalyseOptions | None = None,
    on_scan: Callable[[ScanReport], None] | None = None,
    origin: str | Sequence[float] | None = "auto",
) -> AnalysedCloud:
    """Fuse frames in order into one analysed cloud, label it from their images, and write it.

    Parameters
    ----------
    frames : iterable of perception.io.Frame
        Scans in one world frame (z up, against gravity, for slopes to be true), each with the
        camera images (possibly none) whose cameras map that frame.
    vehicle : Vehicle or str
        A vehicle, a preset name or a vehicle TOML path.
    out : path
        ``.npz`` or ``.ply`` (:func:`perception.save_analysed`); its ``frame_id`` is the frames'.
    voxel_m, stats_path : float, path
        Voxel edge, m; a JSON list of :meth:`ScanReport.to_dict`, one per scan (optional).
    segmenter, model : Segmenter, path, optional
        Segments the images; default one made at the first image from ``model`` (default: shipped).
    options : AnalyseOptions, optional
    on_scan : callable, optional
        Called with each :class:`ScanReport` (progress output).
    origin : "auto", "none" or (3,) float, m
        The local origin subtracted (float64) from every frame before the analysis and recorded as
        the cloud's ``local_origin_m`` (``perception._origin``): ``auto`` moves an axis whose median
        over the first scan lies beyond 1 km (a UTM tile) by that median rounded to 100 m.

    Returns
    -------
    AnalysedCloud
        The cloud that was written.

    Raises
    ------
    InputError, ConfigError, ModelError
        A bad output suffix, vehicle, option or model; no frames; frames in different world frames;
        whatever reading a frame raises (broken file, missing topic, uncovered stamp). Nothing is
        written then.
    """
    out = _check_outputs(out, stats_path)
    opts = (options if options is not None else AnalyseOptions()).validate()
    analyser = TraversabilityAnalyser(load_vehicle(vehicle), AnalysisParams(voxel_m=voxel_m))
    timed = None if segmenter is None else _TimedSegmenter(segmenter)
    reports: list[dict[str, object]] = []
    if origin is not None and not (isinstance(origin, str) and parse_origin(origin) == "auto"):
        origin = resolve_origin(origin, np.zeros((0, 3)))  # checked before the first scan is read
    frame_id: str | None = None
    local: np.ndarray | None = None
    source = iter(frames)
    while True:
        t0 = time.perf_counter()
        if (frame := next(source, None)) is None:
            break
        read_ms = (time.perf_counter() - t0) * 1e3
        if frame_id is not None and frame.frame_id != frame_id:
            raise InputError(f"{frame.source}: scan is in frame {frame.frame_id!r} but the first one is in "
                             f"{frame_id!r}; give poses for every scan or for none")  # fmt: skip
        frame_id = frame.frame_id
        if not opts.allow_empty and not np.isfinite(frame.points).all(axis=1).any():
            raise InputError(
                f"{frame.source}: no finite points (an empty scan; allow_empty / --allow-empty takes it)"
            )
        local = resolve_origin(origin, frame.points) if local is None else local
        frame = shift_frame(frame, local)
        result = analyser.update(frame.points, origin=frame.T_world_from_sensor[:3, 3])
        relabelled, seg_ms, label_ms = 0, 0.0, 0.0
        if frame.images:
            if timed is None:
                timed = _TimedSegmenter(_segmenter(True, model, opts.threads))
            before, t1 = timed.ms, time.perf_counter()
            imgs, cams = _label_inputs(frame.images, opts.label_width_px)
            changed = apply_camera_labels(analyser, imgs, cams, segmenter=timed, params=opts.projection)
            relabelled, seg_ms = len(changed), timed.ms - before
            label_ms = (time.perf_counter() - t1) * 1e3
        report = ScanReport(frame.source, frame.stamp_ns, frame.frame_id, result.stats,
                            tuple(ci.source for ci in frame.images), relabelled, read_ms, seg_ms, label_ms)  # fmt: skip
        reports.append(report.to_dict())
        if on_scan is not None:
            on_scan(report)
    if frame_id is None:
        raise InputError("no scans to analyse")
    cloud = replace(analyser.cloud, frame_id=frame_id, local_origin_m=local)
    # both files appear together or not at all (each is written to a temporary file first)
    with atomic_paths(out, *([stats_path] if stats_path else [])) as tmps:
        save_analysed(tmps[0], cloud)
        if stats_path:
            write_json_atomic(tmps[1], reports)
    return cloud


def _calibration_graph(camera_yaml: Path) -> pio.FrameGraph | None:
    """The transforms of a monoforce-style folder: ``<calib>/cameras/<cam>.yaml``, ``<calib>/transformations.yaml``."""
    tf = camera_yaml.parent.parent / "transformations.yaml"
    return pio.read_transforms(tf) if camera_yaml.parent.name == "cameras" and tf.is_file() else None


def _load_camera(
    path: str | Path, graph: pio.FrameGraph | None, lidar: str, frame: str | None
) -> CameraModel:
    """A camera_info YAML whose ``T_cam_from_ref`` maps the frame ``lidar`` into its optical frame.

    The extrinsic comes from ``graph`` (an explicit transform file), else from the calibration folder
    the YAML sits in. The optical frame is ``frame``, else the YAML's ``camera_name`` or file stem,
    whichever the transforms know.
    """
    path = Path(path)
    cam = pio.read_camera_info(path)
    graph = graph if graph is not None else _calibration_graph(path)
    if graph is None:
        raise InputError(f"camera {path}: no extrinsic (not in a calibration/cameras/ folder beside "
                         "transformations.yaml); give the extrinsics file")  # fmt: skip
    names = [frame] if frame else list(dict.fromkeys([cam.name, path.stem]))
    for name in names:
        if name in graph.frames:
            try:
                return cam.with_extrinsic(graph.lookup(name, lidar))
            except InputError as exc:
                raise InputError(f"camera {path}: {exc}") from None
    raise InputError(f"camera {path}: frame {' or '.join(map(repr, names))} is not in the extrinsics "
                     f"(frames: {', '.join(graph.frames)}); name the camera's optical frame")  # fmt: skip


def _pick(values: Sequence, count: int, what: str, per: str) -> list:
    """``values`` given once for all ``count`` items or once per item."""
    if len(values) not in (1, count):
        raise InputError(f"{len(values)} {what} for {count} {per}s: give one for all or one per {per}")
    return list(values) * count if len(values) == 1 else list(values)


def _try_stamp(path: Path) -> int | None:  # the stamp in a file name, or None
    try:
        return pio.stamp_from_path(path)
    except InputError:
        return None


def _match_images(
    clouds: list[Path], stamps: list, images: list[Path], tolerance_s: float
) -> list[list[int]]:
    """For each cloud the indices of its images: by stamp when every name has one, else in order."""
    image_stamps = [_try_stamp(p) for p in images]
    if any(s is None for s in (*stamps, *image_stamps)):
        if len(images) != len(clouds):
            raise InputError(f"{len(images)} image(s) for {len(clouds)} cloud(s): without stamps in every "
                             "file name, images are matched to clouds in order, one per cloud")  # fmt: skip
        return [[k] for k in range(len(images))]
    matched: list[list[int]] = [[] for _ in clouds]
    scans = np.asarray(stamps, dtype=np.int64)
    for k, s in enumerate(image_stamps):
        dt = np.abs(scans - s)
        i = int(np.argmin(dt))
        if dt[i] > round(tolerance_s * _NS):
            raise InputError(f"image {images[k]}: {dt[i] / _NS:.3f} s from the nearest scan ({clouds[i].name}); "
                             f"images are matched to scans by the stamps in their names within {tolerance_s:g} s")  # fmt: skip
        matched[i].append(k)
    return matched


def _with_images(base: Iterable, matched: list, images: list[Path], cameras: list[CameraModel]) -> Iterator:
    """The frames with their images; each camera's extrinsic now maps the frame's world frame."""
    for frame, idx in zip(base, matched, strict=True):
        T_sensor_from_world = pio.invert_rigid(frame.T_world_from_sensor)
        shots = []
        for k in idx:
            img = pio.read_image(images[k])
            cam = pio.fit_camera_to_image(cameras[k], img, where=f"image {images[k]}")
            cam = cam.with_extrinsic(cam.T_cam_from_ref @ T_sensor_from_world)
            shots.append(pio.CameraImage(img, cam, frame.stamp_ns, str(images[k])))
        yield replace(frame, images=tuple(shots)) if shots else frame


def analyse_files(
    clouds: Sequence[str | Path],
    vehicle: Vehicle | str,
    out: str | Path,
    *,
    images: Sequence[str | Path] = (),
    cameras: Sequence[str | Path] = (),
    camera_frames: Sequence[str] = (),
    extrinsics: str | Path | None = None,
    lidar_frame: str | None = None,
    world_frame: str | None = None,
    poses: str | Path | None = None,
    stamps_ns: Sequence[int] | None = None,
    model: str | Path | None = None,
    voxel_m: float = 0.1,
    stats_path: str | Path | None = None,
    options: AnalyseOptions | None = None,
    on_scan: Callable[[ScanReport], None] | None = None,
    origin: str | Sequence[float] | None = "auto",
) -> AnalysedCloud:
    """Fuse cloud files (with their camera images and poses) into one analysed cloud and write it.

    Parameters
    ----------
    clouds : sequence of path
        Scans in fusion order (any :func:`perception.io.read_cloud` format), in the frame ``lidar_frame``.
    vehicle, out, model, voxel_m, stats_path, options, on_scan, origin
        As :func:`analyse_frames` (``origin``: geo-referenced clouds, e.g. LAS tiles in UTM).
    images : sequence of path
        Camera images. Matched to the clouds **by stamp** when every cloud and image file name starts
        with one (``<sec>_<nsec>``, as monoforce's): each image goes to the scan nearest in time within
        ``options.image_tolerance_s``, several images (cameras) may go to one scan; otherwise **in
        order**, one image per cloud.
    cameras : sequence of path
        ROS camera_info YAMLs, one for all images or one per image.
    camera_frames : sequence of str
        Optical frame of the cameras in the extrinsics (one or one each); default ``camera_name``/stem.
    extrinsics : path, optional
        ``T_<parent>__<child>`` transforms (:func:`perception.io.read_transforms`); default the
        ``transformations.yaml`` of the calibration folder a camera YAML sits in (monoforce layout).
    lidar_frame : str, optional
        The clouds' frame (in the extrinsics; ``frame_id`` when nothing places the scans). Default
        ``os_sensor`` (monoforce's Ouster) with poses, cameras or extrinsics, else ``world``.
    world_frame : str, optional
        With ``poses``: the name of their fixed frame (default ``world``). Without: a frame of the
        extrinsics to place every scan in (e.g. ``base_link``: a scan of a level robot is level).
    poses : path, optional
        Pose CSV of the sensor in the world (:func:`perception.io.read_pose_csv`): scans fused in the
        world frame have slopes against gravity, not against the sensor's tilt.
    stamps_ns : sequence of int, optional
        Scan stamps, ns; default read from the file names (``<sec>_<nsec>.npz``).

    Returns
    -------
    AnalysedCloud
        The cloud that was written.

    Raises
    ------
    InputError
        As :func:`analyse_frames`; missing files, bad calibrations, unmatched images, stamps the poses
        do not cover: all found before the first scan is analysed (cloud and image contents aside).
    """
    paths = [Path(c) for c in clouds]
    if not paths:
        raise InputError("no cloud files given")
    _check_outputs(out, stats_path)
    check_outputs([out, stats_path], [*paths, *images, *cameras, extrinsics, poses, model, _file(vehicle)])
    veh, opts = load_vehicle(vehicle), (options if options is not None else AnalyseOptions()).validate()
    for p in (*paths, *map(Path, images)):
        if not p.is_file():
            raise InputError(f"{'cloud' if p in paths else 'image'} {p} does not exist")
    if stamps_ns is not None and len(stamps_ns) != len(paths):
        raise InputError(f"{len(stamps_ns)} stamps for {len(paths)} clouds")
    if bool(cameras) != bool(images):
        raise InputError("images need camera calibrations and calibrations need images: give both")
    graph = pio.read_transforms(extrinsics) if extrinsics is not None else None
    sensor = lidar_frame or ("os_sensor" if cameras or world_frame or extrinsics or poses else "world")
    yamls = _pick([Path(c) for c in cameras], len(images), "camera calibrations", "image") if images else []
    optical = _pick(list(camera_frames) or [None], len(yamls), "camera frames", "camera")
    cams = [_load_camera(y, graph, sensor, f) for y, f in zip(yamls, optical, strict=True)]
    graph = graph if graph is not None or not yamls else _calibration_graph(yamls[0])
    stamps = list(stamps_ns) if stamps_ns is not None else [_try_stamp(p) for p in paths]
    imgs = [Path(i) for i in images]
    matched = _match_images(paths, stamps, imgs, opts.image_tolerance_s) if imgs else [[]] * len(paths)
    fixed = None
    if poses is None and world_frame is not None:  # a fixed placement, e.g. the lidar in base_link
        if graph is None:
            raise InputError(f"world frame {world_frame!r} without poses needs extrinsics to place the scans")
        fixed = graph.lookup(world_frame, sensor)
    gap = opts.pose_max_gap_s if opts.pose_max_gap_s is not None else 5.0
    base = pio.iter_file_frames(paths, stamps_ns=stamps_ns, poses=poses, T_world_from_sensor=fixed,
                                world_frame=world_frame or "world", sensor_frame=sensor,
                                tolerance_s=opts.pose_tolerance_s, max_gap_s=gap)  # fmt: skip
    segmenter = _segmenter(bool(images), model, opts.threads)
    return analyse_frames(_with_images(base, matched, imgs, cams), veh, out, voxel_m=voxel_m, stats_path=stats_path, segmenter=segmenter,
                          options=opts, on_scan=on_scan, origin=origin)  # fmt: skip


def analyse_bag(
    bag: str | Path,
    vehicle: Vehicle | str,
    out: str | Path,
    *,
    cloud_topic: str,
    image_topic: str | None = None,
    camera_info_topic: str | None = None,
    camera: str | Path | None = None,
    camera_frame: str | None = None,
    pose_topic: str | None = None,
    use_tf: bool = False,
    world_frame: str | None = None,
    extrinsics: str | Path | None = None,
    lidar_frame: str = "os_sensor",
    model: str | Path | None = None,
    voxel_m: float = 0.1,
    stats_path: str | Path | None = None,
    options: AnalyseOptions | None = None,
    on_scan: Callable[[ScanReport], None] | None = None,
    origin: str | Sequence[float] | None = "auto",
) -> AnalysedCloud:
    """Fuse the scans of a ROS bag (with camera images and poses) into one analysed cloud and write it.

    Parameters
    ----------
    bag : path
        ROS 1 ``.bag``, ROS 2 bag folder, ``.db3`` or ``.mcap``.
    cloud_topic, image_topic, camera_info_topic, pose_topic, use_tf, world_frame
        As :func:`perception.io.iter_bag_frames`: PointCloud2 scans; Image or CompressedImage with
        CameraInfo (optical frame = its ``frame_id``, extrinsic from tf_static or ``extrinsics``);
        poses from an Odometry/Pose topic or from tf.
    camera, camera_frame : path, str, optional
        A camera_info YAML instead of ``camera_info_topic``; its extrinsic to ``lidar_frame`` (the
        cloud's frame) is found as in :func:`analyse_files`.
    extrinsics : path, optional
        ``T_<parent>__<child>`` transforms added to (and overriding) the bag's tf_static.
    vehicle, out, model, voxel_m, stats_path, options, on_scan, origin
        As :func:`analyse_frames`.

    Returns
    -------
    AnalysedCloud
        The cloud that was written.

    Raises
    ------
    InputError
        As :func:`analyse_frames` and :func:`perception.io.iter_bag_frames` (a missing topic lists
        the bag's topics, a cloud without x/y/z names its fields), and inconsistent options.
    """
    _check_outputs(out, stats_path)
    check_outputs([out, stats_path], [bag, camera, extrinsics, model, _file(vehicle)])
    veh, opts = load_vehicle(vehicle), (options if options is not None else AnalyseOptions()).validate()
    if not cloud_topic:
        raise InputError(f"bag {bag}: name the cloud topic")  # (None from the CLI)
    if bool(image_topic) != bool(camera_info_topic or camera) or (camera_info_topic and camera):
        raise InputError("an image topic needs one camera calibration: a camera info topic or a file")
    graph = pio.read_transforms(extrinsics) if extrinsics is not None else None
    cam = _load_camera(camera, graph, lidar_frame, camera_frame) if camera else None
    segmenter = _segmenter(bool(image_topic), model, opts.threads)
    gap = opts.pose_max_gap_s if opts.pose_max_gap_s is not None else 1.0
    source = pio.iter_bag_frames(bag, cloud_topic=cloud_topic, image_topic=image_topic,
                                 camera_info_topic=camera_info_topic, pose_topic=pose_topic, use_tf=use_tf,
                                 world_frame=world_frame, camera=cam, extrinsics=graph,
                                 image_tolerance_s=opts.image_tolerance_s, tolerance_s=opts.pose_tolerance_s,
                                 max_gap_s=gap)  # fmt: skip
    return analyse_frames(source, veh, out, voxel_m=voxel_m, stats_path=stats_path, segmenter=segmenter,
                          options=opts, on_scan=on_scan, origin=origin)  # fmt: skip
