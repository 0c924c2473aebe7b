"""The terrain: a heightfield (height per node, RUGD class per cell) shaped by placeable pieces.

Nodes sit on a square lattice of spacing ``resolution_m`` from the world's origin; cell (i, j) (row i
along y, column j along x) spans nodes (i..i+1, j..j+1) and is split into two triangles along its
diagonal from node (i, j) to node (i+1, j+1). :meth:`Heightfield.height_at` interpolates on exactly
those triangles, so heights read here equal the mesh the sensors see.

Pieces are applied in file order, each with its own seeded random generator, and each may set the
class of the cells it covers (``label``, a RUGD class name). Sizes are metres, angles degrees.
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass
from typing import ClassVar

import numpy as np
from scipy import ndimage

from perception import CLASS_NAMES, class_id

from ._schema import param

__all__ = [
    "TERRAIN_TYPES",
    "Ditch",
    "Heightfield",
    "Hills",
    "Mound",
    "Patch",
    "Pothole",
    "Ramp",
    "Road",
    "Rubble",
    "Step",
    "Water",
    "build_heightfield",
]


def _label(default: str | None = None) -> object:
    return param(default, choices=lambda: CLASS_NAMES, doc="RUGD class of the covered cells")


def _region_check(piece: object) -> list[tuple[str, str]]:
    """Exactly one of size_m / radius_m / polygon_m (or none: the whole world) for region pieces."""
    given = [k for k in ("size_m", "radius_m", "polygon_m") if getattr(piece, k) is not None]
    if len(given) > 1:
        return [(given[1], f"cannot be given together with '{given[0]}'")]
    if given and given[0] != "polygon_m" and piece.center_m is None:  # type: ignore[attr-defined]
        return [("center_m", f"is required with '{given[0]}'")]
    return []


def _local(x: np.ndarray, y: np.ndarray, center: tuple[float, ...], yaw_deg: float):
    """Coordinates in a frame at ``center`` turned by ``yaw_deg``: u along the yaw, v to its left."""
    c, s = np.cos(np.radians(yaw_deg)), np.sin(np.radians(yaw_deg))
    dx, dy = x - center[0], y - center[1]
    return c * dx + s * dy, -s * dx + c * dy


def region_mask(x: np.ndarray, y: np.ndarray, piece: object) -> np.ndarray:
    """Points (x, y) inside a piece's region (box, disc, polygon; everything when none is given)."""
    size, radius, poly = piece.size_m, piece.radius_m, piece.polygon_m  # type: ignore[attr-defined]
    if poly is not None:
        from matplotlib.path import Path

        pts = np.stack([x.ravel(), y.ravel()], axis=1)
        return Path(np.asarray(poly)).contains_points(pts).reshape(x.shape)
    if radius is not None:
        cx, cy = piece.center_m  # type: ignore[attr-defined]
        return np.hypot(x - cx, y - cy) <= radius
    if size is not None:
        u, v = _local(x, y, piece.center_m, piece.yaw_deg)  # type: ignore[attr-defined]
        return (np.abs(u) <= size[0] / 2) & (np.abs(v) <= size[1] / 2)
    return np.ones(x.shape, dtype=bool)


def _polyline_distance(x: np.ndarray, y: np.ndarray, pts: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Distance of points to a polyline, and the arc length (m) of the nearest point on it."""
    best = np.full(x.shape, np.inf)
    arc = np.zeros(x.shape)
    s0 = 0.0
    for a, b in itertools.pairwise(pts):
        d = b - a
        seg = float(np.hypot(*d))
        t = np.clip(((x - a[0]) * d[0] + (y - a[1]) * d[1]) / max(seg * seg, 1e-12), 0.0, 1.0)
        dist = np.hypot(x - a[0] - t * d[0], y - a[1] - t * d[1])
        closer = dist < best
        best = np.where(closer, dist, best)
        arc = np.where(closer, s0 + t * seg, arc)
        s0 += seg
    return best, arc


def _smooth_noise(shape: tuple[int, int], spacing_nodes: float, rng: np.random.Generator) -> np.ndarray:
    """Uniform [-1, 1] values on a coarse lattice (``spacing_nodes`` apart), cubic-interpolated."""
    ny, nx = shape
    cy, cx = int(np.ceil(ny / spacing_nodes)) + 4, int(np.ceil(nx / spacing_nodes)) + 4
    coarse = rng.uniform(-1.0, 1.0, size=(cy, cx))
    iy, ix = np.meshgrid(
        np.arange(ny) / spacing_nodes + 1.5, np.arange(nx) / spacing_nodes + 1.5, indexing="ij"
    )
    return ndimage.map_coordinates(coarse, [iy, ix], order=3, mode="nearest")


@dataclass(frozen=True)
class Hills:
    """Smooth random hills over the whole world: cubic noise of peak ``amplitude_m``."""

    TYPE: ClassVar[str] = "hills"
    amplitude_m: float = param(ge=0, doc="peak height of the noise, m")
    wavelength_m: float = param(gt=0, doc="distance between hill tops, m")
    id: str = param("", doc="name, to remove the piece in a later pass")

    def apply(self, hf: _Builder, rng: np.random.Generator) -> None:
        spacing = max(self.wavelength_m / 2 / hf.res, 1.0)
        hf.z += self.amplitude_m * _smooth_noise(hf.z.shape, spacing, rng)


@dataclass(frozen=True)
class Mound:
    """A round hill (or a basin when ``height_m`` < 0); ``cone`` has the constant slope atan(h/r)."""

    TYPE: ClassVar[str] = "mound"
    center_m: tuple[float, ...] = param(length=2)
    radius_m: float = param(gt=0)
    height_m: float = param(doc="top height above the terrain, m (negative: a basin)")
    profile: str = param("cosine", choices=("cone", "cosine", "gaussian"))
    label: str | None = _label()
    id: str = param("")

    def apply(self, hf: _Builder, rng: np.random.Generator) -> None:
        r = np.hypot(hf.x - self.center_m[0], hf.y - self.center_m[1]) / self.radius_m
        if self.profile == "cone":
            f = np.clip(1.0 - r, 0.0, None)
        elif self.profile == "cosine":
            f = np.where(r < 1, 0.5 * (1 + np.cos(np.pi * np.minimum(r, 1.0))), 0.0)
        else:
            f = np.exp(-0.5 * (2 * r) ** 2)
        hf.z += self.height_m * f
        rc = np.hypot(hf.xc - self.center_m[0], hf.yc - self.center_m[1])
        hf.set_label(rc < self.radius_m, self.label)


@dataclass(frozen=True)
class Ramp:
    """A plane rising at ``angle_deg`` along ``yaw_deg`` over ``length_m``, then a ``plateau_m`` top.

    The ramp is ``width_m`` wide; its sides and far end drop back to the terrain (steps).
    """

    TYPE: ClassVar[str] = "ramp"
    center_m: tuple[float, ...] = param(length=2, doc="centre of the sloped part, m")
    length_m: float = param(gt=0)
    width_m: float = param(gt=0)
    angle_deg: float = param(gt=-80, lt=80)
    yaw_deg: float = param(0.0)
    plateau_m: float = param(0.0, ge=0)
    label: str | None = _label()
    id: str = param("")

    def _rise(self, x: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        u, v = _local(x, y, self.center_m, self.yaw_deg)
        half = self.length_m / 2
        inside = (u >= -half) & (u <= half + self.plateau_m) & (np.abs(v) <= self.width_m / 2)
        rise = np.tan(np.radians(self.angle_deg)) * (np.clip(u, -half, half) + half)
        return inside, rise

    def apply(self, hf: _Builder, rng: np.random.Generator) -> None:
        inside, rise = self._rise(hf.x, hf.y)
        hf.z += np.where(inside, rise, 0.0)
        hf.set_label(self._rise(hf.xc, hf.yc)[0], self.label)


@dataclass(frozen=True)
class Step:
    """A rectangle raised by ``height_m`` (a plateau, a curb; negative: a sunken rectangle)."""

    TYPE: ClassVar[str] = "step"
    center_m: tuple[float, ...] = param(length=2)
    size_m: tuple[float, ...] = param(length=2, gt=0, doc="length along yaw, width, m")
    height_m: float = param()
    yaw_deg: float = param(0.0)
    label: str | None = _label()
    id: str = param("")

    def _check(self) -> list[tuple[str, str]]:
        return [("height_m", "must not be 0")] if self.height_m == 0 else []

    def _inside(self, x: np.ndarray, y: np.ndarray) -> np.ndarray:
        u, v = _local(x, y, self.center_m, self.yaw_deg)
        return (np.abs(u) <= self.size_m[0] / 2) & (np.abs(v) <= self.size_m[1] / 2)

    def apply(self, hf: _Builder, rng: np.random.Generator) -> None:
        hf.z += np.where(self._inside(hf.x, hf.y), self.height_m, 0.0)
        hf.set_label(self._inside(hf.xc, hf.yc), self.label)


@dataclass(frozen=True)
class Ditch:
    """A trench ``depth_m`` deep and ``width_m`` wide along a polyline, with vertical walls."""

    TYPE: ClassVar[str] = "ditch"
    points_m: tuple[tuple[float, ...], ...] = param(min_length=2, inner=2)
    width_m: float = param(gt=0)
    depth_m: float = param(gt=0)
    label: str | None = _label("dirt")
    id: str = param("")

    def apply(self, hf: _Builder, rng: np.random.Generator) -> None:
        pts = np.asarray(self.points_m)
        d, _ = _polyline_distance(hf.x, hf.y, pts)
        hf.z -= np.where(d <= self.width_m / 2, self.depth_m, 0.0)
        hf.set_label(_polyline_distance(hf.xc, hf.yc, pts)[0] <= self.width_m / 2, self.label)


@dataclass(frozen=True)
class Pothole:
    """A round hole ``depth_m`` deep with vertical walls."""

    TYPE: ClassVar[str] = "pothole"
    center_m: tuple[float, ...] = param(length=2)
    radius_m: float = param(gt=0)
    depth_m: float = param(gt=0)
    label: str | None = _label("dirt")
    id: str = param("")

    def apply(self, hf: _Builder, rng: np.random.Generator) -> None:
        cx, cy = self.center_m
        hf.z -= np.where(np.hypot(hf.x - cx, hf.y - cy) <= self.radius_m, self.depth_m, 0.0)
        hf.set_label(np.hypot(hf.xc - cx, hf.yc - cy) <= self.radius_m, self.label)


@dataclass(frozen=True)
class Rubble:
    """Rough ground: random lumps up to ``amplitude_m`` high, ``grain_m`` apart, in a region."""

    TYPE: ClassVar[str] = "rubble"
    amplitude_m: float = param(gt=0)
    grain_m: float = param(gt=0, doc="distance between lumps, m")
    center_m: tuple[float, ...] | None = param(None, length=2)
    size_m: tuple[float, ...] | None = param(None, length=2, gt=0)
    radius_m: float | None = param(None, gt=0)
    polygon_m: tuple[tuple[float, ...], ...] | None = param(None, min_length=3, inner=2)
    yaw_deg: float = param(0.0)
    label: str | None = _label("rock-bed")
    id: str = param("")

    def _check(self) -> list[tuple[str, str]]:
        return _region_check(self)

    def apply(self, hf: _Builder, rng: np.random.Generator) -> None:
        lumps = 0.5 * self.amplitude_m * (1 + _smooth_noise(hf.z.shape, max(self.grain_m / hf.res, 1.0), rng))
        hf.z += np.where(region_mask(hf.x, hf.y, self), np.clip(lumps, 0.0, None), 0.0)
        hf.set_label(region_mask(hf.xc, hf.yc, self), self.label)


@dataclass(frozen=True)
class Road:
    """A graded track along a polyline: flat across, linear along between the terrain heights at its
    vertices (or ``heights_m``). Cut into slopes it makes switchbacks; over a ditch, a crossing."""

    TYPE: ClassVar[str] = "road"
    points_m: tuple[tuple[float, ...], ...] = param(min_length=2, inner=2)
    width_m: float = param(gt=0)
    heights_m: tuple[float, ...] | None = param(None, doc="height at each vertex, m (default: terrain)")
    label: str | None = _label("gravel")
    id: str = param("")

    def _check(self) -> list[tuple[str, str]]:
        if self.heights_m is not None and len(self.heights_m) != len(self.points_m):
            return [("heights_m", f"must have one entry per point ({len(self.points_m)})")]
        return []

    def apply(self, hf: _Builder, rng: np.random.Generator) -> None:
        pts = np.asarray(self.points_m)
        if self.heights_m is None:
            zv = hf.snapshot().height_at(pts)
        else:
            zv = np.asarray(self.heights_m)
        arc_v = np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(pts, axis=0).T))])
        d, arc = _polyline_distance(hf.x, hf.y, pts)
        on = d <= self.width_m / 2
        hf.z = np.where(on, np.interp(arc, arc_v, zv), hf.z)
        hf.set_label(_polyline_distance(hf.xc, hf.yc, pts)[0] <= self.width_m / 2, self.label)


@dataclass(frozen=True)
class Patch:
    """A ground-type patch: sets the class of the cells in a region (box, disc or polygon)."""

    TYPE: ClassVar[str] = "patch"
    label: str = param(choices=lambda: CLASS_NAMES)
    center_m: tuple[float, ...] | None = param(None, length=2)
    size_m: tuple[float, ...] | None = param(None, length=2, gt=0)
    radius_m: float | None = param(None, gt=0)
    polygon_m: tuple[tuple[float, ...], ...] | None = param(None, min_length=3, inner=2)
    yaw_deg: float = param(0.0)
    irregular_m: float = param(0.0, ge=0, doc="amplitude of a ragged boundary, m")
    id: str = param("")

    def _check(self) -> list[tuple[str, str]]:
        return _region_check(self)

    def apply(self, hf: _Builder, rng: np.random.Generator) -> None:
        x, y = hf.xc, hf.yc
        if self.irregular_m > 0:
            spacing = max(2 * self.irregular_m / hf.res, 1.0)
            x = x + self.irregular_m * _smooth_noise(x.shape, spacing, rng)
            y = y + self.irregular_m * _smooth_noise(y.shape, spacing, rng)
        hf.set_label(region_mask(x, y, self), self.label)


@dataclass(frozen=True)
class Water:
    """Still water: the terrain below ``level_m`` (absolute height, m) becomes a flat water surface."""

    TYPE: ClassVar[str] = "water"
    level_m: float = param()
    center_m: tuple[float, ...] | None = param(None, length=2)
    size_m: tuple[float, ...] | None = param(None, length=2, gt=0)
    radius_m: float | None = param(None, gt=0)
    polygon_m: tuple[tuple[float, ...], ...] | None = param(None, min_length=3, inner=2)
    yaw_deg: float = param(0.0)
    label: str = param("water", choices=lambda: CLASS_NAMES)
    id: str = param("")

    def _check(self) -> list[tuple[str, str]]:
        return _region_check(self)

    def apply(self, hf: _Builder, rng: np.random.Generator) -> None:
        wet = region_mask(hf.x, hf.y, self) & (hf.z < self.level_m)
        hf.z = np.where(wet, self.level_m, hf.z)
        # a cell is water when all four of its nodes lie at the level
        flat = wet[:-1, :-1] & wet[1:, :-1] & wet[:-1, 1:] & wet[1:, 1:]
        hf.set_label(flat, self.label)


TERRAIN_TYPES: dict[str, type] = {
    c.TYPE: c for c in (Hills, Mound, Ramp, Step, Ditch, Pothole, Rubble, Road, Patch, Water)
}


@dataclass(frozen=True)
class Heightfield:
    """The terrain surface.

    Attributes
    ----------
    origin_xy_m : (2,) float64 ndarray
        x, y of node (0, 0), m.
    resolution_m : float
        Node spacing, m.
    z : (Ny + 1, Nx + 1) float64 ndarray
        Height of each node, m (row = y, column = x).
    labels : (Ny, Nx) int16 ndarray
        RUGD class id of each cell.
    """

    origin_xy_m: np.ndarray
    resolution_m: float
    z: np.ndarray
    labels: np.ndarray

    def _cell(self, xy: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        p = (np.asarray(xy, dtype=np.float64).reshape(-1, 2) - self.origin_xy_m) / self.resolution_m
        ny, nx = self.labels.shape
        j = np.clip(np.floor(p[:, 0]).astype(np.int64), 0, nx - 1)
        i = np.clip(np.floor(p[:, 1]).astype(np.int64), 0, ny - 1)
        return i, j, np.clip(p[:, 0] - j, 0, 1), np.clip(p[:, 1] - i, 0, 1)

    def height_at(self, xy: np.ndarray) -> np.ndarray:
        """Height of the mesh surface at points (N, 2) m -> (N,) m (clamped to the world's edge)."""
        i, j, fx, fy = self._cell(xy)
        z = self.z
        za, zb, zc, zd = z[i, j], z[i, j + 1], z[i + 1, j], z[i + 1, j + 1]
        lower = fx >= fy  # triangle (a, b, d), else (a, d, c)
        return np.where(lower, za + fx * (zb - za) + fy * (zd - zb), za + fy * (zc - za) + fx * (zd - zc))

    def gradient_at(self, xy: np.ndarray) -> np.ndarray:
        """Gradient (dz/dx, dz/dy) of the mesh triangle under each point, (N, 2)."""
        i, j, fx, fy = self._cell(xy)
        z, r = self.z, self.resolution_m
        za, zb, zc, zd = z[i, j], z[i, j + 1], z[i + 1, j], z[i + 1, j + 1]
        lower = fx >= fy
        gx = np.where(lower, zb - za, zd - zc) / r
        gy = np.where(lower, zd - zb, zc - za) / r
        return np.stack([gx, gy], axis=1)

    def label_at(self, xy: np.ndarray) -> np.ndarray:
        """RUGD class id of the cell under each point, (N,) int16."""
        i, j, _, _ = self._cell(xy)
        return self.labels[i, j]

    def triangles(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The mesh: vertices (V, 3) float64 m, triangles (2 Ny Nx, 3) int64, class per triangle.

        Triangles 2k and 2k+1 belong to cell k (row-major), counter-clockwise seen from above.
        """
        ny, nx = self.labels.shape
        xs = self.origin_xy_m[0] + self.resolution_m * np.arange(nx + 1)
        ys = self.origin_xy_m[1] + self.resolution_m * np.arange(ny + 1)
        gx, gy = np.meshgrid(xs, ys)
        verts = np.stack([gx.ravel(), gy.ravel(), self.z.ravel()], axis=1)
        idx = np.arange((ny + 1) * (nx + 1)).reshape(ny + 1, nx + 1)
        a, b = idx[:-1, :-1].ravel(), idx[:-1, 1:].ravel()
        c, d = idx[1:, :-1].ravel(), idx[1:, 1:].ravel()
        tris = np.stack([np.stack([a, b, d], 1), np.stack([a, d, c], 1)], axis=1).reshape(-1, 3)
        return verts, tris, np.repeat(self.labels.ravel(), 2)


class _Builder:
    """Mutable node/cell arrays while the pieces are applied (private to :func:`build_heightfield`)."""

    def __init__(self, origin: np.ndarray, res: float, shape: tuple[int, int], z0: float, label: int):
        self.origin, self.res = origin, res
        ny, nx = shape
        xs = origin[0] + res * np.arange(nx + 1)
        ys = origin[1] + res * np.arange(ny + 1)
        self.x, self.y = np.meshgrid(xs, ys)
        self.xc, self.yc = np.meshgrid(xs[:-1] + res / 2, ys[:-1] + res / 2)
        self.z = np.full((ny + 1, nx + 1), z0, dtype=np.float64)
        self.labels = np.full((ny, nx), label, dtype=np.int16)

    def set_label(self, cells: np.ndarray, label: str | None) -> None:
        if label is not None:
            self.labels[cells] = class_id(label)

    def snapshot(self) -> Heightfield:
        return Heightfield(self.origin, self.res, self.z.copy(), self.labels.copy())


def build_heightfield(
    origin_xy_m: tuple[float, float],
    size_m: tuple[float, float],
    resolution_m: float,
    pieces: list[tuple[int, object]],
    *,
    seed: int,
    base_height_m: float = 0.0,
    label: str = "grass",
) -> Heightfield:
    """Apply terrain pieces in order to a flat heightfield.

    Parameters
    ----------
    origin_xy_m : (x, y), m
        Lower-left corner of the world.
    size_m : (sx, sy), m
        Extent; rounded to whole cells.
    resolution_m : float, m
        Node spacing.
    pieces : list of (key, piece)
        ``key`` (an int) seeds the piece's own generator, so removing one piece leaves the others alone.
    seed : int
        The world's seed.
    base_height_m, label
        Height and RUGD class of the flat start.

    Returns
    -------
    Heightfield
    """
    origin = np.asarray(origin_xy_m, dtype=np.float64)
    shape = (max(round(size_m[1] / resolution_m), 1), max(round(size_m[0] / resolution_m), 1))
    hf = _Builder(origin, resolution_m, shape, base_height_m, class_id(label))
    for key, piece in pieces:
        piece.apply(hf, np.random.default_rng([seed, 101, key]))  # type: ignore[attr-defined]
    hf.z.setflags(write=False)
    hf.labels.setflags(write=False)
    return Heightfield(origin, float(resolution_m), hf.z, hf.labels)
