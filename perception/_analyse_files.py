"""Frames for ``trav analyse`` from real recordings: cloud files or a ROS bag, with camera images and
poses, fused by :func:`perception.analyse_frames` into one analysed cloud.

- :func:`analyse_files` makes the frames from cloud files, optional images with camera_info YAMLs,
  extrinsics (``T_<parent>__<child>`` YAML) and a pose CSV.
- :func:`analyse_bag` makes them from a ROS 1 / ROS 2 bag (:func:`perception.io.iter_bag_frames`).
"""

from __future__ import annotations

import zipfile
from collections.abc import Callable, Iterable, Iterator, Sequence
from dataclasses import replace
from pathlib import Path

import numpy as np

from . import io as pio
from ._analyse_frames import AnalyseOptions, analyse_frames, check_suffixes, segmenter_for
from ._atomic import check_outputs
from ._camera import CameraModel
from ._cloud import AnalysedCloud
from ._errors import InputError
from ._mapfile import is_map_file
from ._params import AnalysisParams
from ._pipeline import ScanReport
from ._vehicle import Vehicle, load_vehicle

__all__ = ["analyse_bag", "analyse_files"]

_NS = 1_000_000_000


def _file(vehicle: Vehicle | str | Path) -> Path | None:
    """The vehicle's TOML file, when it is one."""
    return Path(vehicle) if isinstance(vehicle, str | Path) and Path(vehicle).is_file() else None


def _refuse_analysed(path: Path) -> None:
    """Refuse an analysed cloud or a map given as a scan: its points are voxel means with results,
    and fusing them as one raw scan would lose the state it was made with."""
    kind = None
    if path.suffix.lower() == ".npz":
        if is_map_file(path):
            kind = "a map (trav analyse --map)"
        else:
            try:
                with np.load(path, allow_pickle=False) as z:
                    names = set(z.files)
            except (OSError, ValueError, EOFError, zipfile.BadZipFile):
                return  # the cloud reader names the problem
            if {"xyz", "traversability", "layer", "surface"} <= names:
                kind = "an analysed cloud (trav analyse output)"
    elif path.suffix.lower() == ".ply":
        with path.open("rb") as fh:
            head = fh.read(4096).split(b"end_header")[0]
        if b"comment trav-stack " in head or b" traversability\n" in head:
            kind = "an analysed cloud (trav analyse output)"
    if kind is not None:
        raise InputError(
            f"cloud {path}: is {kind}, not a scan; to fuse more scans into what was analysed "
            "before, keep the state in a map: trav analyse --map MAP.npz SCANS..."
        )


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
        raise InputError(
            f"camera {path}: no extrinsic (not in a calibration/cameras/ folder beside "
            "transformations.yaml); give the extrinsics file"
        )
    names = [frame] if frame else list(dict.fromkeys([cam.name, path.stem]))
    for name in names:
        if name in graph.frames:
            try:
                return cam.with_extrinsic(graph.lookup(name, lidar))
            except InputError as exc:
                raise InputError(f"camera {path}: {exc}") from None
    raise InputError(
        f"camera {path}: frame {' or '.join(map(repr, names))} is not in the extrinsics "
        f"(frames: {', '.join(graph.frames)}); name the camera's optical frame"
    )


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
            raise InputError(
                f"{len(images)} image(s) for {len(clouds)} cloud(s): without stamps in every "
                "file name, images are matched to clouds in order, one per cloud"
            )
        return [[k] for k in range(len(images))]
    matched: list[list[int]] = [[] for _ in clouds]
    scans = np.asarray(stamps, dtype=np.int64)
    for k, s in enumerate(image_stamps):
        dt = np.abs(scans - s)
        i = int(np.argmin(dt))
        if dt[i] > round(tolerance_s * _NS):
            raise InputError(
                f"image {images[k]}: {dt[i] / _NS:.3f} s from the nearest scan ({clouds[i].name}); "
                f"images are matched to scans by the stamps in their names within {tolerance_s:g} s"
            )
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


def recorded_sensor_pose(path: str | Path) -> np.ndarray | None:
    """The sensor pose a world-frame scan file records, as ``trav simulate`` writes its scans.

    An NPZ with a ``pose`` (4, 4) world_from_lidar member and an ``origin`` (3,) member equal to its
    translation holds its points in the world frame and says where the sensor stood.

    Returns
    -------
    (4, 4) float64 ndarray or None
        The pose; None for any other file (or when the two members disagree).

    Raises
    ------
    InputError
        A recorded pose that is not rigid, naming the file.
    """
    path = Path(path)
    if path.suffix.lower() != ".npz":
        return None
    _, arrays = pio.read_npz(path, what="cloud", members=["pose", "origin"])  # those present
    if "pose" not in arrays or "origin" not in arrays:
        return None
    pose, origin = arrays["pose"], arrays["origin"]
    if (
        pose.shape != (4, 4)
        or origin.shape != (3,)
        or pose.dtype.kind not in "iuf"
        or origin.dtype.kind not in "iuf"
    ):
        return None  # another file's members of those names
    pose, origin = pose.astype(np.float64), origin.astype(np.float64)
    if not np.allclose(pose[:3, 3], origin, atol=1e-6):
        return None
    return pio.as_rigid(pose, f"cloud {path}: its recorded pose")


def _placed(frames: Iterable, recorded: Sequence[np.ndarray | None], placed: bool) -> Iterator:
    """The frames, each with its sensor's position: recorded in its file (:func:`recorded_sensor_pose`;
    the points stay as they are, already in the world frame), known (``placed``: poses, a fixed
    placement, the clouds' own sensor frame) or unknown (``origin_known`` False)."""
    for frame, pose in zip(frames, recorded, strict=True):
        if pose is not None:
            yield replace(frame, T_world_from_sensor=pose, frame_id="world")
        else:
            yield frame if placed else replace(frame, origin_known=False)


def _with_base(frames: Iterable, T_sensor_from_base: np.ndarray | None) -> Iterator:
    """The frames with the pose of the vehicle's ground-contact frame (when the extrinsics know it)."""
    for frame in frames:
        if T_sensor_from_base is not None:
            frame = replace(frame, T_world_from_base=frame.T_world_from_sensor @ T_sensor_from_base)
        yield frame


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
    base_frame: str | None = "base_footprint",
    poses: str | Path | None = None,
    stamps_ns: Sequence[int] | None = None,
    model: str | Path | None = None,
    params: AnalysisParams | None = None,
    voxel_m: float | None = None,
    map_path: str | Path | None = None,
    stats_path: str | Path | None = None,
    options: AnalyseOptions | None = None,
    on_scan: Callable[[ScanReport], None] | None = None,
    origin: str | Sequence[float] | None = "auto",
) -> AnalysedCloud:
    """Fuse cloud files (with their camera images and poses) into one analysed cloud and write it.

    Parameters
    ----------
    clouds : sequence of path
        Scans in fusion order (any :func:`perception.io.read_cloud` format), in the frame ``lidar_frame``;
        an analysed cloud or a map is refused (fuse into a map with ``map_path`` instead).
    vehicle, out, model, params, voxel_m, map_path, stats_path, options, on_scan, origin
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
    base_frame : str, optional
        The scanning vehicle's ground-contact frame in the extrinsics (z = 0 on the ground under
        it). Where the extrinsics have it, its pose goes with every scan: the vehicle's own returns
        are dropped and the ground it stands on is filled (``docs/method.md``, Section 1a). None:
        neither.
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
    check_suffixes(out, stats_path, map_path)
    check_outputs(
        [out, stats_path, map_path], [*paths, *images, *cameras, extrinsics, poses, model, _file(vehicle)]
    )
    veh, opts = load_vehicle(vehicle), (options if options is not None else AnalyseOptions()).validate()
    for p in (*paths, *map(Path, images)):
        if not p.is_file():
            raise InputError(f"{'cloud' if p in paths else 'image'} {p} does not exist")
    for p in paths:
        _refuse_analysed(p)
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
    recorded = [recorded_sensor_pose(p) for p in paths]
    if (poses is not None or world_frame is not None) and any(r is not None for r in recorded):
        first = paths[next(k for k, r in enumerate(recorded) if r is not None)]
        given = "--poses" if poses is not None else "--world-frame"
        raise InputError(
            f"cloud {first}: records its sensor's pose (world-frame points, as trav simulate writes its "
            f"scans), so {given} would place it twice; give no {given} for such scans"
        )
    fixed = None
    if poses is None and world_frame is not None:  # a fixed placement, e.g. the lidar in base_link
        if graph is None:
            raise InputError(f"world frame {world_frame!r} without poses needs extrinsics to place the scans")
        fixed = graph.lookup(world_frame, sensor)
    gap = opts.pose_max_gap_s if opts.pose_max_gap_s is not None else 5.0
    base = pio.iter_file_frames(
        paths,
        stamps_ns=stamps_ns,
        poses=poses,
        T_world_from_sensor=fixed,
        world_frame=world_frame or "world",
        sensor_frame=sensor,
        tolerance_s=opts.pose_tolerance_s,
        max_gap_s=gap,
    )
    segmenter = segmenter_for(bool(images), model, opts.threads)
    base_from = graph.lookup(sensor, base_frame) if graph is not None and base_frame in graph.frames else None
    # world-frame clouds with nothing to place their sensor: its position is unknown
    placed = poses is not None or fixed is not None or sensor != "world"
    framed = _with_base(_with_images(_placed(base, recorded, placed), matched, imgs, cams), base_from)
    return analyse_frames(
        framed,
        veh,
        out,
        params=params,
        voxel_m=voxel_m,
        map_path=map_path,
        stats_path=stats_path,
        segmenter=segmenter,
        options=opts,
        on_scan=on_scan,
        origin=origin,
    )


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
    params: AnalysisParams | None = None,
    voxel_m: float | None = None,
    map_path: str | Path | None = None,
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
    vehicle, out, model, params, voxel_m, map_path, stats_path, options, on_scan, origin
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
    check_suffixes(out, stats_path, map_path)
    check_outputs([out, stats_path, map_path], [bag, camera, extrinsics, model, _file(vehicle)])
    veh, opts = load_vehicle(vehicle), (options if options is not None else AnalyseOptions()).validate()
    if not cloud_topic:
        raise InputError(f"bag {bag}: name the cloud topic")  # (None from the CLI)
    if bool(image_topic) != bool(camera_info_topic or camera) or (camera_info_topic and camera):
        raise InputError("an image topic needs one camera calibration: a camera info topic or a file")
    graph = pio.read_transforms(extrinsics) if extrinsics is not None else None
    cam = _load_camera(camera, graph, lidar_frame, camera_frame) if camera else None
    segmenter = segmenter_for(bool(image_topic), model, opts.threads)
    gap = opts.pose_max_gap_s if opts.pose_max_gap_s is not None else 1.0
    source = pio.iter_bag_frames(
        bag,
        cloud_topic=cloud_topic,
        image_topic=image_topic,
        camera_info_topic=camera_info_topic,
        pose_topic=pose_topic,
        use_tf=use_tf,
        world_frame=world_frame,
        camera=cam,
        extrinsics=graph,
        image_tolerance_s=opts.image_tolerance_s,
        tolerance_s=opts.pose_tolerance_s,
        max_gap_s=gap,
    )
    return analyse_frames(
        source,
        veh,
        out,
        params=params,
        voxel_m=voxel_m,
        map_path=map_path,
        stats_path=stats_path,
        segmenter=segmenter,
        options=opts,
        on_scan=on_scan,
        origin=origin,
    )
