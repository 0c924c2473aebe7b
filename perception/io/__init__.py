"""Readers for what real robots record: point clouds, camera calibration, poses and ROS bags.

- Clouds: :func:`read_cloud` / :func:`read_cloud_fields` (PLY, PCD, LAS/LAZ, KITTI .bin, NPY/NPZ,
  text), with headers checked against the data and the size limits (:func:`read_npy`,
  :func:`read_npz`, :func:`check_las_header`, :func:`check_image`) before anything is allocated.
- Calibration: :func:`read_camera_info` (ROS camera_info YAML), :func:`read_transforms`
  (``T_<parent>__<child>`` extrinsics) into a :class:`FrameGraph`, :func:`camera_from_calibration`.
- Poses: :func:`read_pose_csv` into a :class:`PoseTrack` (linear + SLERP at scan stamps).
- Frames for the analysis: :func:`iter_file_frames` (cloud files + pose CSV + images) and
  :func:`iter_bag_frames` (ROS 1/2 bags through rosbags), each yielding :class:`Frame`.
"""

from __future__ import annotations

from .._lazy import lazy_exports

# The names below load on first use (PEP 562): importing the package imports none of its modules.
__getattr__, __dir__ = lazy_exports(
    __name__,
    {
        "._calibration": (
            "DISTORTION_MODELS",
            "camera_from_calibration",
            "camera_from_info",
            "read_camera_info",
            "read_transforms",
        ),
        "._clouds": ("CLOUD_SUFFIXES", "read_cloud", "read_cloud_fields"),
        "._frames": ("CameraImage", "Frame", "fit_camera_to_image", "iter_file_frames", "read_image"),
        "._images": ("check_image",),
        "._las_header": ("LasHeader", "check_las_header"),
        "._npy": ("read_npy", "read_npz"),
        "._poses": ("PoseCoverageError", "PoseTrack", "parse_stamp", "read_pose_csv", "stamp_from_path"),
        "._rosbag": ("bag_topics", "iter_bag_frames", "read_bag_tf"),
        "._rosmsg": (
            "IMAGE_ENCODINGS",
            "camera_info_to_camera",
            "compressed_image_to_rgb",
            "image_to_rgb",
            "pointcloud2_to_fields",
            "pose_to_matrix",
            "stamp_ns",
        ),
        "._tf": ("FrameGraph", "as_rigid", "invert_rigid", "transform_points"),
    },
)

__all__ = [
    "CLOUD_SUFFIXES",
    "DISTORTION_MODELS",
    "IMAGE_ENCODINGS",
    "CameraImage",
    "Frame",
    "FrameGraph",
    "LasHeader",
    "PoseCoverageError",
    "PoseTrack",
    "as_rigid",
    "bag_topics",
    "camera_from_calibration",
    "camera_from_info",
    "camera_info_to_camera",
    "check_image",
    "check_las_header",
    "compressed_image_to_rgb",
    "fit_camera_to_image",
    "image_to_rgb",
    "invert_rigid",
    "iter_bag_frames",
    "iter_file_frames",
    "parse_stamp",
    "pointcloud2_to_fields",
    "pose_to_matrix",
    "read_bag_tf",
    "read_camera_info",
    "read_cloud",
    "read_cloud_fields",
    "read_image",
    "read_npy",
    "read_npz",
    "read_pose_csv",
    "read_transforms",
    "stamp_from_path",
    "stamp_ns",
    "transform_points",
]
