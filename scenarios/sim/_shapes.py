"""Solid primitives that objects are made of: each gives a triangle mesh (for the sensors) and its exact
vertical extent over any (x, y) (for the ground truth), so the truth never depends on a scan.

All primitives stand upright except :class:`HCylinder` (a horizontal cylinder: logs, branches, beams);
``yaw_rad`` turns them about the vertical. Lengths in metres.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import numpy as np

__all__ = ["Box", "Ellipsoid", "HCylinder", "Primitive", "VCylinder"]


def _rot_z(yaw: float) -> np.ndarray:
    c, s = np.cos(yaw), np.sin(yaw)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def _local(x: np.ndarray, y: np.ndarray, cx: float, cy: float, yaw: float) -> tuple[np.ndarray, np.ndarray]:
    c, s = np.cos(yaw), np.sin(yaw)
    dx, dy = x - cx, y - cy
    return c * dx + s * dy, -s * dx + c * dy


@lru_cache(maxsize=8)
def _unit_mesh(kind: str, resolution: int) -> tuple[np.ndarray, np.ndarray]:
    """Unit meshes from open3d: cube [-0.5, 0.5]^3, cylinder r=1 h=1 (z-axis), sphere r=1."""
    import open3d as o3d

    if kind == "box":
        m = o3d.geometry.TriangleMesh.create_box(1.0, 1.0, 1.0)
        m.translate((-0.5, -0.5, -0.5))
    elif kind == "cylinder":
        m = o3d.geometry.TriangleMesh.create_cylinder(radius=1.0, height=1.0, resolution=resolution, split=1)
    else:
        m = o3d.geometry.TriangleMesh.create_sphere(radius=1.0, resolution=resolution)
    v = np.asarray(m.vertices, dtype=np.float64)
    f = np.asarray(m.triangles, dtype=np.int64)
    v.setflags(write=False)
    f.setflags(write=False)
    return v, f


@dataclass(frozen=True)
class Primitive:
    """Base of the solids. ``label`` is the RUGD class id of every triangle."""

    label: int

    def mesh(self) -> tuple[np.ndarray, np.ndarray]:
        """Vertices (V, 3) float64 m (world frame) and triangles (F, 3) int64."""
        raise NotImplementedError

    def bounds_xy(self) -> tuple[float, float, float, float]:
        """(x_min, y_min, x_max, y_max) of the footprint, m."""
        v, _ = self.mesh()
        return (v[:, 0].min(), v[:, 1].min(), v[:, 0].max(), v[:, 1].max())

    def column(self, x: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """The solid above each point.

        Parameters
        ----------
        x, y : (N,) float64 ndarray, m

        Returns
        -------
        inside : (N,) bool
            The vertical line through the point crosses the solid.
        z_low, z_high : (N,) float64, m
            Bottom and top of the solid on that line (meaningless where not inside).
        top_slope_deg : (N,) float64
            Inclination of the top surface, degrees.
        """
        raise NotImplementedError


@dataclass(frozen=True)
class Box(Primitive):
    """An upright box: centre (m), size (length along yaw, width, height; m), yaw (rad)."""

    center: tuple[float, float, float] = (0.0, 0.0, 0.0)
    size: tuple[float, float, float] = (1.0, 1.0, 1.0)
    yaw_rad: float = 0.0

    def mesh(self) -> tuple[np.ndarray, np.ndarray]:
        v, f = _unit_mesh("box", 0)
        return (v * self.size) @ _rot_z(self.yaw_rad).T + self.center, f.copy()

    def column(self, x, y):
        u, v = _local(x, y, self.center[0], self.center[1], self.yaw_rad)
        inside = (np.abs(u) <= self.size[0] / 2) & (np.abs(v) <= self.size[1] / 2)
        zc, h = self.center[2], self.size[2] / 2
        return inside, np.full(x.shape, zc - h), np.full(x.shape, zc + h), np.zeros(x.shape)


@dataclass(frozen=True)
class VCylinder(Primitive):
    """An upright cylinder (trunk, post): base centre (x, y) at height ``z0``, radius, height (m)."""

    center_xy: tuple[float, float] = (0.0, 0.0)
    z0: float = 0.0
    radius: float = 0.1
    height: float = 1.0
    resolution: int = 16

    def mesh(self) -> tuple[np.ndarray, np.ndarray]:
        v, f = _unit_mesh("cylinder", self.resolution)
        scaled = v * (self.radius, self.radius, self.height)
        offset = np.array([self.center_xy[0], self.center_xy[1], self.z0 + self.height / 2])
        return scaled + offset, f.copy()

    def column(self, x, y):
        inside = np.hypot(x - self.center_xy[0], y - self.center_xy[1]) <= self.radius
        return inside, np.full(x.shape, self.z0), np.full(x.shape, self.z0 + self.height), np.zeros(x.shape)


@dataclass(frozen=True)
class HCylinder(Primitive):
    """A horizontal cylinder (log, branch, beam): centre of its axis (m), length, radius, axis yaw (rad)."""

    center: tuple[float, float, float] = (0.0, 0.0, 0.0)
    length: float = 1.0
    radius: float = 0.1
    yaw_rad: float = 0.0
    resolution: int = 16

    def mesh(self) -> tuple[np.ndarray, np.ndarray]:
        v, f = _unit_mesh("cylinder", self.resolution)
        scaled = v * (self.radius, self.radius, self.length)
        to_x = np.array([[0.0, 0.0, 1.0], [0.0, 1.0, 0.0], [-1.0, 0.0, 0.0]])  # z axis -> x axis
        return scaled @ (_rot_z(self.yaw_rad) @ to_x).T + self.center, f.copy()

    def column(self, x, y):
        u, v = _local(x, y, self.center[0], self.center[1], self.yaw_rad)
        inside = (np.abs(u) <= self.length / 2) & (np.abs(v) < self.radius)
        half = np.sqrt(np.clip(self.radius**2 - v * v, 0.0, None))
        with np.errstate(divide="ignore", invalid="ignore"):
            slope = np.degrees(np.arctan2(np.abs(v), half))
        return inside, self.center[2] - half, self.center[2] + half, slope


@dataclass(frozen=True)
class Ellipsoid(Primitive):
    """An ellipsoid (canopy, bush, rock): centre (m), semi-axes (along yaw, across, vertical; m)."""

    center: tuple[float, float, float] = (0.0, 0.0, 0.0)
    axes: tuple[float, float, float] = (1.0, 1.0, 1.0)
    yaw_rad: float = 0.0
    resolution: int = 12

    def mesh(self) -> tuple[np.ndarray, np.ndarray]:
        v, f = _unit_mesh("sphere", self.resolution)
        return (v * self.axes) @ _rot_z(self.yaw_rad).T + self.center, f.copy()

    def column(self, x, y):
        a, b, c = self.axes
        u, v = _local(x, y, self.center[0], self.center[1], self.yaw_rad)
        q = 1.0 - (u / a) ** 2 - (v / b) ** 2
        inside = q > 0
        root = np.sqrt(np.clip(q, 1e-12, None))
        half = c * root
        grad = np.hypot(c * u / (a * a * root), c * v / (b * b * root))
        return inside, self.center[2] - half, self.center[2] + half, np.degrees(np.arctan(grad))
