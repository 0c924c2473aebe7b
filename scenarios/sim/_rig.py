"""The sensor rig of a scenario: one LiDAR (a preset plus overrides) and cameras, mounted on the base.

Camera mounts give the camera body (x forward, y left, z up) on the base; the optical frame (x right,
y down, z forward, as ROS ``*_optical_frame``) follows from it.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from perception import CameraModel

from ._calibration import CameraSpec
from ._lidar import LidarSpec
from ._schema import param
from ._trajectory import mount_transform

__all__ = ["BODY_FROM_OPTICAL", "RigSpec", "camera_in_world"]

#: Rotation taking optical-frame vectors to camera-body vectors (columns: optical x, y, z in the body).
BODY_FROM_OPTICAL = np.array([[0.0, 0.0, 1.0], [-1.0, 0.0, 0.0], [0.0, -1.0, 0.0]])


@dataclass(frozen=True)
class RigSpec:
    """``[sensors]``: the LiDAR and its mount, and the cameras."""

    lidar: LidarSpec = field(default=LidarSpec())
    lidar_mount_xyz_m: tuple[float, ...] = param((0.0, 0.0, 1.2), length=3, doc="LiDAR on the base, m")
    lidar_mount_rpy_deg: tuple[float, ...] = param((0.0, 0.0, 0.0), length=3)
    cameras: tuple[CameraSpec, ...] = param(())

    def _check(self) -> list[tuple[str, str]]:
        names = [c.name for c in self.cameras]
        dup = sorted({n for n in names if names.count(n) > 1})
        return [("cameras", f"has the camera name {dup[0]!r} twice")] if dup else []

    @property
    def T_base_lidar(self) -> np.ndarray:
        """(4, 4) pose of the LiDAR on the base."""
        return mount_transform(self.lidar_mount_xyz_m, self.lidar_mount_rpy_deg)

    def T_base_camera(self, spec: CameraSpec) -> np.ndarray:
        """(4, 4) pose of a camera's optical frame on the base."""
        T = mount_transform(spec.mount_xyz_m, spec.mount_rpy_deg)
        T[:3, :3] = T[:3, :3] @ BODY_FROM_OPTICAL
        return T

    def camera_models(self, base_dir: Path | None = None) -> list[CameraModel]:
        """The cameras' intrinsics (identity extrinsic), in rig order."""
        return [c.intrinsics(base_dir) for c in self.cameras]


def camera_in_world(camera: CameraModel, world_from_optical: np.ndarray) -> CameraModel:
    """The camera placed at ``world_from_optical`` (4, 4): its ``T_cam_from_ref`` maps world points."""
    T = np.asarray(world_from_optical, dtype=np.float64)
    inv = np.eye(4)
    inv[:3, :3] = T[:3, :3].T
    inv[:3, 3] = -T[:3, :3].T @ T[:3, 3]
    return camera.with_extrinsic(inv)
