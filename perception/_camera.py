"""Pinhole camera with OpenCV-style distortion, and its extrinsic.

Frames: the camera's optical frame has x right, y down, z forward (ROS ``*_optical_frame``).
``T_cam_from_ref`` maps homogeneous points of the reference frame (the cloud's frame: lidar or
world) into it. Distortion follows OpenCV: ``(k1, k2, p1, p2, k3)`` (plumb_bob) or the rational
``(k1, k2, p1, p2, k3, k4, k5, k6)``.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from functools import cached_property

import numpy as np

from ._errors import InputError

__all__ = ["CameraModel"]


def _as_matrix(value: object, shape: tuple[int, ...], name: str) -> np.ndarray:
    arr = np.asarray(value, dtype=np.float64)
    if arr.shape != shape:
        raise InputError(f"camera {name} must have shape {shape}, got {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise InputError(f"camera {name} contains NaN or inf")
    return arr


@dataclass(frozen=True)
class CameraModel:
    """A calibrated camera.

    Attributes
    ----------
    width, height : int
        Image size, pixels.
    K : (3, 3) float64 ndarray
        Intrinsic matrix ``[[fx, 0, cx], [0, fy, cy], [0, 0, 1]]``, pixels.
    dist : (5,) or (8,) float64 ndarray
        Distortion coefficients (OpenCV order); zeros for an ideal pinhole.
    T_cam_from_ref : (4, 4) float64 ndarray
        Rigid transform from the reference frame (lidar or world, m) to the optical frame (m).
    name : str
        Camera name, e.g. ``camera_front``.
    """

    width: int
    height: int
    K: np.ndarray
    dist: np.ndarray = field(default_factory=lambda: np.zeros(5))
    T_cam_from_ref: np.ndarray = field(default_factory=lambda: np.eye(4))
    name: str = "camera"

    def __post_init__(self) -> None:
        if int(self.width) <= 0 or int(self.height) <= 0:
            raise InputError(f"camera size must be positive, got {self.width} x {self.height}")
        object.__setattr__(self, "width", int(self.width))
        object.__setattr__(self, "height", int(self.height))
        K = _as_matrix(self.K, (3, 3), "K")
        if K[0, 0] <= 0 or K[1, 1] <= 0 or K[2, 2] != 1 or K[2, 0] != 0 or K[2, 1] != 0:
            raise InputError(
                f"camera K must be [[fx,0,cx],[0,fy,cy],[0,0,1]] with fx, fy > 0, got {K.tolist()}"
            )
        dist = np.asarray(self.dist, dtype=np.float64).ravel()
        if dist.size not in (4, 5, 8) or not np.all(np.isfinite(dist)):
            raise InputError(f"camera distortion must have 4, 5 or 8 finite coefficients, got {dist.size}")
        dist = np.pad(dist, (0, 8 - dist.size)) if dist.size < 8 else dist
        T = _as_matrix(self.T_cam_from_ref, (4, 4), "T_cam_from_ref")
        if not np.allclose(T[3], [0, 0, 0, 1]) or not np.allclose(
            T[:3, :3] @ T[:3, :3].T, np.eye(3), atol=1e-3
        ):
            raise InputError(
                "camera T_cam_from_ref must be a rigid 4x4 transform (orthonormal rotation, last row 0 0 0 1)"
            )
        for name, arr in (("K", K), ("dist", dist), ("T_cam_from_ref", T)):
            arr.setflags(write=False)
            object.__setattr__(self, name, arr)

    @property
    def has_distortion(self) -> bool:
        """True when any distortion coefficient is non-zero."""
        return bool(np.any(self.dist != 0))

    @property
    def position(self) -> np.ndarray:
        """Camera centre in the reference frame, (3,) m."""
        R, t = self.T_cam_from_ref[:3, :3], self.T_cam_from_ref[:3, 3]
        return -R.T @ t

    def reach_m(self, depth_m: float) -> float:
        """How far from the camera centre a point can lie that :meth:`project` may find inside the
        image at a depth of at most ``depth_m``, m: ``depth_m`` times the longest ray of the image's
        undistorted extent (with the 20 % margin :meth:`project` keeps), so a search for the points a
        camera can see within a depth may cut the cloud to this sphere first."""
        lx, ly = self._normalised_limits
        return float(depth_m * np.sqrt(1.0 + lx * lx + ly * ly))

    def with_extrinsic(self, T_cam_from_ref: np.ndarray) -> CameraModel:
        """The same camera with another extrinsic (e.g. after moving the vehicle)."""
        return replace(self, T_cam_from_ref=np.asarray(T_cam_from_ref, dtype=np.float64))

    def scaled(self, width: int, height: int) -> CameraModel:
        """The same camera for an image resized to ``width`` x ``height`` pixels."""
        sx, sy = width / self.width, height / self.height
        K = self.K.copy()
        K[0] *= sx
        K[1] *= sy
        # pixel centres: (u + 0.5) scales, so cx' = (cx + 0.5) * s - 0.5
        K[0, 2] = (self.K[0, 2] + 0.5) * sx - 0.5
        K[1, 2] = (self.K[1, 2] + 0.5) * sy - 0.5
        return replace(self, width=width, height=height, K=K)

    def to_camera_frame(self, points: np.ndarray) -> np.ndarray:
        """Points of the reference frame, (N, 3) m, expressed in the optical frame, (N, 3) m."""
        p = np.asarray(points, dtype=np.float64)
        if p.ndim != 2 or p.shape[1] != 3:
            raise InputError(f"points must be (N, 3), got shape {p.shape}")
        return p @ self.T_cam_from_ref[:3, :3].T + self.T_cam_from_ref[:3, 3]

    def project(
        self, points: np.ndarray, *, min_depth: float = 0.05
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Project points of the reference frame into the image.

        Parameters
        ----------
        points : (N, 3) float ndarray, m, reference frame
        min_depth : float, m
            Points closer than this in front of the camera (or behind it) are not visible.

        Returns
        -------
        uv : (N, 2) float64 ndarray
            Pixel coordinates (u right, v down; the centre of pixel (0, 0) is at (0, 0)); NaN where
            not in front of the camera.
        depth : (N,) float64 ndarray
            z in the optical frame, m.
        visible : (N,) bool ndarray
            In front of the camera and inside the image.
        """
        pc = self.to_camera_frame(points)
        depth = pc[:, 2]
        front = depth > min_depth
        uv = np.full((len(pc), 2), np.nan)
        if np.any(front):
            xn = np.compress(front, pc[:, :2], axis=0) / depth[front, None]
            xd = self._distort(xn)
            uv[front, 0] = self.K[0, 0] * xd[:, 0] + self.K[0, 1] * xd[:, 1] + self.K[0, 2]
            uv[front, 1] = self.K[1, 1] * xd[:, 1] + self.K[1, 2]
            if self.has_distortion:
                # Far outside the image the polynomial folds back; only trust points whose
                # undistorted ray lies within a margin of the image's field of view.
                front_idx = np.flatnonzero(front)
                lim = self._normalised_limits
                bad = (np.abs(xn[:, 0]) > lim[0]) | (np.abs(xn[:, 1]) > lim[1])
                uv[front_idx[bad]] = np.nan
        with np.errstate(invalid="ignore"):
            visible = (
                front
                & (uv[:, 0] >= -0.5)
                & (uv[:, 0] < self.width - 0.5)
                & (uv[:, 1] >= -0.5)
                & (uv[:, 1] < self.height - 0.5)
            )
        return uv, depth, visible

    def pixel_rays(self, *, stride: int = 1) -> tuple[np.ndarray, np.ndarray]:
        """Rays through pixel centres, in the reference frame.

        Parameters
        ----------
        stride : int
            Take every ``stride``-th pixel in both directions.

        Returns
        -------
        origin : (3,) float64 ndarray, m
        directions : (H', W', 3) float64 ndarray
            Unit directions, reference frame, row-major over the (sub-sampled) image.
        """
        us = np.arange(0, self.width, stride, dtype=np.float64)
        vs = np.arange(0, self.height, stride, dtype=np.float64)
        uu, vv = np.meshgrid(us, vs)
        pix = np.stack([uu.ravel(), vv.ravel()], axis=1)
        xn = self.undistort_pixels(pix)
        d_cam = np.concatenate([xn, np.ones((len(xn), 1))], axis=1)
        d_cam /= np.linalg.norm(d_cam, axis=1, keepdims=True)
        d_ref = d_cam @ self.T_cam_from_ref[:3, :3]  # R^T applied to row vectors
        return self.position, d_ref.reshape(len(vs), len(us), 3)

    def undistort_pixels(self, pix: np.ndarray) -> np.ndarray:
        """Pixels (N, 2) to normalised undistorted image coordinates (N, 2) (x/z, y/z)."""
        pix = np.asarray(pix, dtype=np.float64).reshape(-1, 2)
        if not self.has_distortion:
            y = (pix[:, 1] - self.K[1, 2]) / self.K[1, 1]
            x = (pix[:, 0] - self.K[0, 2] - self.K[0, 1] * y) / self.K[0, 0]
            return np.stack([x, y], axis=1)
        import cv2

        out = cv2.undistortPoints(
            pix.reshape(-1, 1, 2),
            self.K,
            self.dist,
            R=None,
            P=None,
            criteria=(cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 40, 1e-10),
        )
        return out.reshape(-1, 2)

    def _distort(self, xn: np.ndarray) -> np.ndarray:
        if not self.has_distortion:
            return xn
        k1, k2, p1, p2, k3, k4, k5, k6 = self.dist
        x, y = xn[:, 0], xn[:, 1]
        r2 = x * x + y * y
        radial = (1 + r2 * (k1 + r2 * (k2 + r2 * k3))) / (1 + r2 * (k4 + r2 * (k5 + r2 * k6)))
        xd = x * radial + 2 * p1 * x * y + p2 * (r2 + 2 * x * x)
        yd = y * radial + p1 * (r2 + 2 * y * y) + 2 * p2 * x * y
        return np.stack([xd, yd], axis=1)

    @cached_property
    def _normalised_limits(self) -> np.ndarray:
        """Half-extent of the image in normalised undistorted coordinates, with a 20 % margin."""
        corners = np.array(
            [[0, 0], [self.width - 1, 0], [0, self.height - 1], [self.width - 1, self.height - 1]],
            dtype=np.float64,
        )
        edges = np.array(
            [
                [self.K[0, 2], 0],
                [self.K[0, 2], self.height - 1],
                [0, self.K[1, 2]],
                [self.width - 1, self.K[1, 2]],
            ]
        )
        xn = self.undistort_pixels(np.concatenate([corners, edges]))
        return 1.2 * np.abs(xn).max(axis=0)
