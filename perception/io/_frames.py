"""Frames: one scan in the world frame with its stamp, pose and camera images; from files.

A :class:`Frame` is what the analysis consumes (:func:`perception.fuse_frames`), whether it came
from cloud files with a pose CSV (:func:`iter_file_frames`), from a ROS bag
(:func:`perception.io.iter_bag_frames`) or from the simulator (``scenarios.iter_frames``, which adds
the true class of every point and pixel). Points are in
the world frame (z up, against gravity, when the poses are gravity-aligned), so that slopes are
measured against gravity and not against the sensor's tilt; each image's camera maps that world
frame into its optical frame.
"""

from __future__ import annotations

from collections.abc import Iterator, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from types import MappingProxyType

import numpy as np

from .._camera import CameraModel
from .._errors import InputError
from ._clouds import read_cloud_fields
from ._images import check_image, to_8bit
from ._points import _one_line, require_file
from ._poses import PoseTrack, read_pose_csv, stamp_from_path
from ._tf import as_rigid, invert_rigid, transform_points

__all__ = ["CameraImage", "Frame", "fit_camera_to_image", "iter_file_frames", "read_image"]


@dataclass(frozen=True)
class CameraImage:
    """One camera image of a frame.

    Attributes
    ----------
    image : (H, W, 3) uint8 ndarray
        RGB.
    camera : CameraModel
        Intrinsics for this image size; ``T_cam_from_ref`` maps the frame's world frame (its
        ``frame_id``) into the optical frame, at the image's stamp where the poses allow.
    stamp_ns : int
        Image time, ns since the epoch (the frame's stamp for files without their own).
    source : str
        File, ``bag:topic`` or ``sim:<camera>``.
    mask : (H, W) int16 ndarray or None
        The true RUGD class of every pixel (-1 unknown), where a simulator knows it; None otherwise.
    """

    image: np.ndarray
    camera: CameraModel
    stamp_ns: int
    source: str = ""
    mask: np.ndarray | None = None


@dataclass(frozen=True)
class Frame:
    """One scan, ready for the analysis.

    Attributes
    ----------
    index : int
        Position of the scan in its input (file order or message order of the cloud topic).
    stamp_ns : int
        Scan time, ns since the epoch (0 when unknown; a simulator's scenario time otherwise).
    points : (N, 3) float ndarray, m, ``frame_id``
        The scan's points in the world frame (float64 from the readers, float32 from the
        simulator); NaN rows are no returns (kept so that per-point fields stay aligned; the
        analysis drops and counts them).
    frame_id : str
        The world frame (``odom``, ``map``, ``world``), or the sensor frame when no poses were given.
    sensor_frame : str
        The frame the scan was recorded in.
    T_world_from_sensor : (4, 4) float64 ndarray
        Pose of the sensor at ``stamp_ns``: ``points = T_world_from_sensor @ sensor points``.
    fields : Mapping[str, ndarray]
        Other per-point fields (intensity, ring, t, ...), (N,) or (N, k), aligned with ``points``.
    images : tuple of CameraImage
        Camera images matched to the scan (possibly none).
    source : str
        File, ``bag:topic#index`` or ``sim:<scenario>#index``.
    T_world_from_base : (4, 4) float64 ndarray or None
        Pose of the scanning vehicle's ground-contact frame (``base_footprint``: z = 0 on the
        ground) at ``stamp_ns``, where the extrinsics know it; the analysis then drops the
        vehicle's own returns and fills the ground it stands on (``perception/_footprint.py``).
    class_ids : (N,) int16 ndarray or None
        The true RUGD class of every point (-1 unknown), where a simulator knows it; None from
        real sensors. Fused as a perfect segmentation when asked (``fuse_frames(classes="truth")``).
    pass_index : int
        The recording pass the scan belongs to (a simulated world that changes between passes);
        0 for real data.
    footprint_m : (2,) float or None
        Length and width of the scanning vehicle, m, when the recording knows them (a simulated
        rig); None: the analysed vehicle's own.
    origin_known : bool
        False when nothing placed the sensor (world-frame clouds without poses): its position is
        then unknown, and the analysis follows no ray back to it.
    """

    index: int
    stamp_ns: int
    points: np.ndarray
    frame_id: str
    sensor_frame: str
    T_world_from_sensor: np.ndarray
    fields: Mapping[str, np.ndarray] = field(default_factory=dict)
    images: tuple[CameraImage, ...] = ()
    source: str = ""
    T_world_from_base: np.ndarray | None = None
    class_ids: np.ndarray | None = None
    pass_index: int = 0
    footprint_m: tuple[float, float] | None = None
    origin_known: bool = True

    def __post_init__(self) -> None:
        object.__setattr__(self, "fields", MappingProxyType(dict(self.fields)))
        object.__setattr__(self, "images", tuple(self.images))
        if self.class_ids is not None and len(self.class_ids) != len(self.points):
            raise InputError(
                f"{self.source or 'frame'}: {len(self.class_ids)} class ids for {len(self.points)} points"
            )

    def __len__(self) -> int:
        return len(self.points)

    @property
    def stamp_s(self) -> float:
        """``stamp_ns`` in seconds (float; loses sub-microsecond precision)."""
        return self.stamp_ns / 1e9

    @property
    def origin(self) -> np.ndarray:
        """The sensor's position at ``stamp_ns``, (3,) float64, m, ``frame_id``: where its rays start."""
        return self.T_world_from_sensor[:3, 3]


def read_image(path: str | Path) -> np.ndarray:
    """Read an image file (PNG, JPEG, ...) as (H, W, 3) uint8 RGB (16-bit files: :func:`to_8bit`)."""
    import cv2

    path = Path(path)
    require_file(path, "image")
    check_image(path, where=f"image {path}")
    try:
        img = cv2.imread(str(path), cv2.IMREAD_UNCHANGED)
    except cv2.error as exc:
        raise InputError(f"image {path}: OpenCV cannot decode it ({_one_line(exc)})") from None
    if img is None:
        raise InputError(f"image {path}: OpenCV cannot decode it")
    if (
        img.dtype not in (np.uint8, np.uint16)
        or img.ndim not in (2, 3)
        or (img.ndim == 3 and img.shape[2] not in (1, 3, 4))
    ):
        raise InputError(
            f"image {path}: {img.dtype} pixels with shape {img.shape}; expected 8 or 16 bit grey or colour"
        )
    if img.ndim == 3 and img.shape[2] == 1:
        img = img[:, :, 0]
    img = to_8bit(img)
    if img.ndim == 2:
        return cv2.cvtColor(img, cv2.COLOR_GRAY2RGB)
    return cv2.cvtColor(img, cv2.COLOR_BGRA2RGB if img.shape[2] == 4 else cv2.COLOR_BGR2RGB)


def fit_camera_to_image(camera: CameraModel, image: np.ndarray, *, where: str = "image") -> CameraModel:
    """The camera for ``image``'s size: itself, or scaled when the image is a uniformly resized one.

    Raises
    ------
    InputError
        The image size is not the camera's size times one common factor.
    """
    h, w = image.shape[:2]
    if (w, h) == (camera.width, camera.height):
        return camera
    sx, sy = w / camera.width, h / camera.height
    if abs(sx - sy) > 0.01 * max(sx, sy):
        raise InputError(
            f"{where}: image is {w} x {h} but camera {camera.name!r} is calibrated for "
            f"{camera.width} x {camera.height}"
        )
    return camera.scaled(w, h)


def iter_file_frames(
    clouds: Sequence[str | Path],
    *,
    stamps_ns: Sequence[int] | None = None,
    poses: PoseTrack | str | Path | None = None,
    T_world_from_sensor: np.ndarray | None = None,
    world_frame: str = "world",
    sensor_frame: str = "lidar",
    images: Sequence[str | Path | None] | None = None,
    camera: CameraModel | None = None,
    tolerance_s: float = 0.1,
    max_gap_s: float = 5.0,
) -> Iterator[Frame]:
    """Frames from cloud files, placed in the world frame by a pose track.

    Parameters
    ----------
    clouds : sequence of path
        Cloud files (any of :data:`CLOUD_SUFFIXES`), in the order to fuse them.
    stamps_ns : sequence of int, optional
        Scan stamps, ns; default read from the file names (``<sec>_<nsec>.npz``). Needed only
        with ``poses``; without poses a name without a stamp gives stamp 0.
    poses : PoseTrack or path, optional
        Poses of the sensor in the world frame, or a pose CSV (:func:`read_pose_csv`).
    T_world_from_sensor : (4, 4) ndarray, optional
        A fixed pose for every scan when there is no pose track (e.g. the sensor-to-base
        extrinsic, to level a scan taken from a level robot). Identity when neither is given.
    world_frame, sensor_frame : str
        Frame names recorded on the frames (a CSV's track takes these names).
    images : sequence of path or None, optional
        One image file (or None) per cloud, taken at the scan's stamp.
    camera : CameraModel, optional
        Calibration of those images; its ``T_cam_from_ref`` maps the *sensor* frame into the
        optical frame (:func:`camera_from_calibration` with ``ref_frame`` = the cloud's frame).
    tolerance_s, max_gap_s : float, s
        Pose matching, see :meth:`PoseTrack.at`.

    Yields
    ------
    Frame
        One per cloud, read lazily.

    Raises
    ------
    InputError
        A cloud or image that cannot be read, images without a camera or of another size, a
        stamp the poses do not cover (naming the stamp and the range), mismatched lengths.
    """
    clouds = [Path(c) for c in clouds]
    if stamps_ns is not None and len(stamps_ns) != len(clouds):
        raise InputError(f"stamps_ns has {len(stamps_ns)} entries for {len(clouds)} clouds")
    if images is not None and len(images) != len(clouds):
        raise InputError(f"images has {len(images)} entries for {len(clouds)} clouds")
    if images is not None and any(i is not None for i in images) and camera is None:
        raise InputError("images were given without a camera calibration (camera=)")
    if poses is not None and T_world_from_sensor is not None:
        raise InputError("give either poses or T_world_from_sensor, not both")
    track = None
    if poses is not None:
        track = (
            poses
            if isinstance(poses, PoseTrack)
            else read_pose_csv(poses, frame_id=world_frame, child_frame=sensor_frame)
        )
    fixed = np.eye(4) if T_world_from_sensor is None else as_rigid(T_world_from_sensor, "T_world_from_sensor")
    if stamps_ns is not None:
        stamps = [int(s) for s in stamps_ns]
    else:
        stamps = []
        for c in clouds:
            try:
                stamps.append(stamp_from_path(c))
            except InputError:
                if track is not None:
                    raise
                stamps.append(0)
    if track is not None:  # fail before reading any cloud when a stamp is not covered
        poses_at = track.at(np.asarray(stamps, dtype=np.int64), tolerance_s=tolerance_s, max_gap_s=max_gap_s)
    if track is not None:
        world, sensor = track.frame_id, track.child_frame
    else:
        world, sensor = (world_frame if T_world_from_sensor is not None else sensor_frame), sensor_frame
    for i, (path, stamp) in enumerate(zip(clouds, stamps, strict=True)):
        T = poses_at[i] if track is not None else fixed
        cloud = read_cloud_fields(path)
        xyz = cloud.pop("xyz")
        frame_images: tuple[CameraImage, ...] = ()
        if images is not None and images[i] is not None:
            assert camera is not None
            img = read_image(images[i])
            cam = fit_camera_to_image(camera, img, where=f"image {images[i]}")
            cam = cam.with_extrinsic(cam.T_cam_from_ref @ invert_rigid(T))
            frame_images = (CameraImage(img, cam, stamp, str(images[i])),)
        yield Frame(
            index=i,
            stamp_ns=stamp,
            points=transform_points(T, xyz),
            frame_id=world,
            sensor_frame=sensor,
            T_world_from_sensor=T,
            fields=cloud,
            images=frame_images,
            source=str(path),
        )
