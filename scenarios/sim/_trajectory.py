"""Sensor trajectories: poses along a path (one scan every ``spacing_m``) or an explicit list, set on the
terrain (position on the ground, roll and pitch from the ground under the vehicle's footprint).

Frames: ``base`` is the vehicle's ground-contact frame (x forward, y left, z up); sensors are mounted
on it by ``T_base_from_sensor``. Poses are ``world_from_base`` 4 x 4 matrices.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ._schema import param
from ._terrain import Heightfield

__all__ = ["MAX_SCANS", "TrajectorySpec", "mount_transform", "pose_count", "trajectory_poses"]

#: Most scans one trajectory may give (each is tens of thousands of points and a camera image).
MAX_SCANS = 10_000


@dataclass(frozen=True)
class TrajectorySpec:
    """Where the sensors go. Give ``waypoints_m`` (a path sampled every ``spacing_m``) or ``poses``."""

    waypoints_m: tuple[tuple[float, ...], ...] | None = param(None, min_length=2, inner=2)
    poses: tuple[tuple[float, ...], ...] | None = param(None, min_length=1, inner=3, doc="[x, y, yaw_deg]")
    spacing_m: float = param(2.0, gt=0, doc="distance between scans along the waypoints, m")
    speed_mps: float = param(1.0, gt=0, doc="speed for the stamps, m/s")
    start_s: float = param(0.0, ge=0, doc="stamp of the first pose, s")
    follow_terrain: bool = param(True, doc="roll and pitch with the ground under the footprint")
    footprint_m: tuple[float, ...] = param((1.0, 0.8), length=2, gt=0, doc="length, width for the tilt, m")

    def _check(self) -> list[tuple[str, str]]:
        if (self.waypoints_m is None) == (self.poses is None):
            return [("waypoints_m", "or 'poses' must be given (exactly one of them)")]
        if self.waypoints_m is not None:
            length = float(np.hypot(*np.diff(np.asarray(self.waypoints_m, dtype=np.float64), axis=0).T).sum())
            scans = length / self.spacing_m
            if scans > MAX_SCANS:
                why = f"gives {scans:.3g} scans along the {length:.3g} m path (at most {MAX_SCANS})"
                return [("spacing_m", why)]
        return []


def _rpy(roll: float, pitch: float, yaw: float) -> np.ndarray:
    cr, sr, cp, sp, cy, sy = (
        np.cos(roll),
        np.sin(roll),
        np.cos(pitch),
        np.sin(pitch),
        np.cos(yaw),
        np.sin(yaw),
    )
    rz = np.array([[cy, -sy, 0], [sy, cy, 0], [0, 0, 1.0]])
    ry = np.array([[cp, 0, sp], [0, 1.0, 0], [-sp, 0, cp]])
    rx = np.array([[1.0, 0, 0], [0, cr, -sr], [0, sr, cr]])
    return rz @ ry @ rx


def mount_transform(xyz_m: tuple[float, ...], rpy_deg: tuple[float, ...]) -> np.ndarray:
    """``T_base_from_sensor`` (4, 4) from a mount position (m) and roll, pitch, yaw (deg, ZYX;
    positive pitch tilts the sensor's x axis down)."""
    T = np.eye(4)
    T[:3, :3] = _rpy(*np.radians(rpy_deg))
    T[:3, 3] = xyz_m
    return T


def _samples(spec: TrajectorySpec) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(K, 2) positions, (K,) yaw (rad), (K,) distance travelled (m)."""
    if spec.poses is not None:
        p = np.asarray(spec.poses, dtype=np.float64)
        xy, yaw = p[:, :2], np.radians(p[:, 2])
        dist = np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(xy, axis=0).T))])
        return xy, yaw, dist
    w = np.asarray(spec.waypoints_m, dtype=np.float64)
    seg = np.hypot(*np.diff(w, axis=0).T)
    arc = np.concatenate([[0.0], np.cumsum(seg)])
    n = max(int(np.floor(arc[-1] / spec.spacing_m + 1e-9)) + 1, 1)
    s = np.arange(n) * spec.spacing_m
    xy = np.stack([np.interp(s, arc, w[:, 0]), np.interp(s, arc, w[:, 1])], axis=1)
    k = np.clip(np.searchsorted(arc, s, side="right") - 1, 0, len(seg) - 1)
    d = w[k + 1] - w[k]
    return xy, np.arctan2(d[:, 1], d[:, 0]), s


def pose_count(spec: TrajectorySpec) -> int:
    """Number of poses (scans) along a trajectory."""
    return len(_samples(spec)[0])


def trajectory_poses(spec: TrajectorySpec, hf: Heightfield) -> tuple[np.ndarray, np.ndarray]:
    """Poses of the vehicle base along a trajectory.

    Parameters
    ----------
    spec : TrajectorySpec
    hf : Heightfield
        The terrain the vehicle stands on.

    Returns
    -------
    stamps : (K,) float64 ndarray, s
    world_from_base : (K, 4, 4) float64 ndarray
    """
    xy, yaw, dist = _samples(spec)
    k = len(xy)
    poses = np.tile(np.eye(4), (k, 1, 1))
    z = hf.height_at(xy)
    if spec.follow_terrain:
        # plane fit to the ground under a 3 x 3 lattice over the footprint
        lu, lv = np.meshgrid(
            np.linspace(-0.5, 0.5, 3) * spec.footprint_m[0], np.linspace(-0.5, 0.5, 3) * spec.footprint_m[1]
        )
        lu, lv = lu.ravel(), lv.ravel()
        c, s = np.cos(yaw)[:, None], np.sin(yaw)[:, None]
        px = xy[:, :1] + c * lu - s * lv
        py = xy[:, 1:] + s * lu + c * lv
        pz = hf.height_at(np.stack([px.ravel(), py.ravel()], 1)).reshape(k, -1)
        # z = a*u + b*v + c in the vehicle's frame: one design matrix for every pose
        coef = np.linalg.pinv(np.stack([lu, lv, np.ones_like(lu)], axis=1)) @ pz.T  # (3, K)
        grad = coef[0][:, None] * np.concatenate([c, s], 1) + coef[1][:, None] * np.concatenate([-s, c], 1)
        normal = np.stack([-grad[:, 0], -grad[:, 1], np.ones(k)], axis=1)
        normal /= np.linalg.norm(normal, axis=1, keepdims=True)
        z = coef[2]
    else:
        normal = np.tile([0.0, 0.0, 1.0], (k, 1))
    heading = np.stack([np.cos(yaw), np.sin(yaw), np.zeros(k)], axis=1)
    x_axis = heading - np.sum(heading * normal, axis=1, keepdims=True) * normal
    x_axis /= np.linalg.norm(x_axis, axis=1, keepdims=True)
    y_axis = np.cross(normal, x_axis)
    poses[:, :3, 0], poses[:, :3, 1], poses[:, :3, 2] = x_axis, y_axis, normal
    poses[:, :3, 3] = np.concatenate([xy, z[:, None]], axis=1)
    return spec.start_s + dist / spec.speed_mps, poses
