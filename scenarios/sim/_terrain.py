"""The terrain: a heightfield (height per node, RUGD class per cell) shaped by placeable pieces.

Nodes sit on a square lattice of spacing ``resolution_m`` from the world's origin; cell (i, j) (row i
along y, column j along x) spans nodes (i..i+1, j..j+1) and is split into two triangles along its
diagonal from node (i, j) to node (i+1, j+1). :meth:`Heightfield.height_at` interpolates on exactly
those triangles, so heights read here equal the mesh the sensors see.

Pieces are applied in file order, each with its own seeded random generator, and each may set the
class of the cells it covers (``label``, a RUGD class name). Sizes are metres, angles degrees.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property
from typing import ClassVar

import numpy as np

from perception import CLASS_NAMES, class_id

from ._regions import local_frame, polyline_distance, ragged_cells, region_check, region_mask, smooth_noise
from ._schema import param
from ._vegetation import Vegetation, node_heights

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


@dataclass(frozen=True)
class Hills:
    """Smooth random hills over the whole world: cubic noise of peak ``amplitude_m``."""

    TYPE: ClassVar[str] = "hills"
    amplitude_m: float = param(ge=0, doc="peak height of the noise, m")
    wavelength_m: float = param(gt=0, doc="distance between hill tops, m")
    id: str = param("", doc="name, to remove the piece in a later pass")

    def apply(self, hf: _Builder, rng: np.random.Generator) -> None:
        spacing = max(self.wavelength_m / 2 / hf.res, 1.0)
        hf.z += self.amplitude_m * smooth_noise(hf.z.shape, spacing, rng)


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
        u, v = local_frame(x, y, self.center_m, self.yaw_deg)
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
        u, v = local_frame(x, y, self.center_m, self.yaw_deg)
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
        d, _ = polyline_distance(hf.x, hf.y, pts)
        hf.z -= np.where(d <= self.width_m / 2, self.depth_m, 0.0)
        hf.set_label(polyline_distance(hf.xc, hf.yc, pts)[0] <= self.width_m / 2, self.label)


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
        return region_check(self)

    def apply(self, hf: _Builder, rng: np.random.Generator) -> None:
        lumps = 0.5 * self.amplitude_m * (1 + smooth_noise(hf.z.shape, max(self.grain_m / hf.res, 1.0), rng))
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
        d, arc = polyline_distance(hf.x, hf.y, pts)
        on = d <= self.width_m / 2
        hf.z = np.where(on, np.interp(arc, arc_v, zv), hf.z)
        hf.set_label(polyline_distance(hf.xc, hf.yc, pts)[0] <= self.width_m / 2, self.label)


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
        return region_check(self)

    def apply(self, hf: _Builder, rng: np.random.Generator) -> None:
        hf.set_label(ragged_cells(hf, self, rng), self.label)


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
        return region_check(self)

    def apply(self, hf: _Builder, rng: np.random.Generator) -> None:
        wet = region_mask(hf.x, hf.y, self) & (hf.z < self.level_m)
        hf.z = np.where(wet, self.level_m, hf.z)
        # a cell is water when all four of its nodes lie at the level
        flat = wet[:-1, :-1] & wet[1:, :-1] & wet[:-1, 1:] & wet[1:, 1:]
        hf.set_label(flat, self.label)


TERRAIN_TYPES: dict[str, type] = {
    c.TYPE: c for c in (Hills, Mound, Ramp, Step, Ditch, Pothole, Rubble, Road, Patch, Water, Vegetation)
}


@dataclass(frozen=True)
class Heightfield:
    """The terrain surface and the vegetation layer on it.

    Attributes
    ----------
    origin_xy_m : (2,) float64 ndarray
        x, y of node (0, 0), m.
    resolution_m : float
        Node spacing, m.
    z : (Ny + 1, Nx + 1) float64 ndarray
        Height of each node, m (row = y, column = x).
    labels : (Ny, Nx) int16 ndarray
        RUGD class id of each cell (the ground).
    vegetation_m : (Ny + 1, Nx + 1) float64 ndarray
        Height of the vegetation layer's top above the ground at each node, m (0: none); the layer's
        top is ``z + vegetation_m``, interpolated on the same triangles as the ground.
    vegetation_label : (Ny, Nx) int16 ndarray
        RUGD class of the vegetation growing in each cell (grass or bush), -1 where none.
    vegetation_density : (Ny, Nx) float32 ndarray
        Returns per metre of ray path inside the cell's vegetation, 1/m (0 where none).
    """

    origin_xy_m: np.ndarray
    resolution_m: float
    z: np.ndarray
    labels: np.ndarray
    vegetation_m: np.ndarray
    vegetation_label: np.ndarray
    vegetation_density: np.ndarray

    def _cell(self, xy: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        p = (np.asarray(xy, dtype=np.float64).reshape(-1, 2) - self.origin_xy_m) / self.resolution_m
        ny, nx = self.labels.shape
        j = np.clip(np.floor(p[:, 0]).astype(np.int64), 0, nx - 1)
        i = np.clip(np.floor(p[:, 1]).astype(np.int64), 0, ny - 1)
        return i, j, np.clip(p[:, 0] - j, 0, 1), np.clip(p[:, 1] - i, 0, 1)

    def cell_of(self, xy: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Row and column (N,) int64 of the cell under each point (N, 2) m (clamped to the world)."""
        i, j, _, _ = self._cell(xy)
        return i, j

    def _interpolate(self, nodes: np.ndarray, xy: np.ndarray) -> np.ndarray:
        """Node values interpolated on the mesh triangles at points (N, 2) m -> (N,)."""
        i, j, fx, fy = self._cell(xy)
        za, zb, zc, zd = nodes[i, j], nodes[i, j + 1], nodes[i + 1, j], nodes[i + 1, j + 1]
        lower = fx >= fy  # triangle (a, b, d), else (a, d, c)
        return np.where(lower, za + fx * (zb - za) + fy * (zd - zb), za + fy * (zc - za) + fx * (zd - zc))

    def height_at(self, xy: np.ndarray) -> np.ndarray:
        """Height of the mesh surface at points (N, 2) m -> (N,) m (clamped to the world's edge)."""
        return self._interpolate(self.z, xy)

    def height_and_cell_at(self, xy: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """:meth:`height_at` and the row and column (N,) int64 of each point's cell."""
        i, j, fx, fy = self._cell(xy)
        z = self.z
        za, zb, zc, zd = z[i, j], z[i, j + 1], z[i + 1, j], z[i + 1, j + 1]
        lower = fx >= fy
        h = np.where(lower, za + fx * (zb - za) + fy * (zd - zb), za + fy * (zc - za) + fx * (zd - zc))
        return h, i, j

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

    @cached_property
    def has_vegetation(self) -> bool:
        """Some cell carries vegetation."""
        return bool(np.any(self.vegetation_label >= 0))

    def vegetation_at(self, xy: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The vegetation layer at points (N, 2) m.

        Returns
        -------
        height : (N,) float64, m
            Top of the layer above the ground (0 where none), on the mesh triangles.
        label : (N,) int16
            Its RUGD class, -1 where none.
        density : (N,) float32, 1/m
        """
        return self.layer_at(xy)[1:]

    def layer_at(self, xy: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Ground height (N,) m and the vegetation layer's height (N,) m, class and density there."""
        i, j, fx, fy = self._cell(xy)
        lower = fx >= fy  # triangle (a, b, d), else (a, d, c)
        out = []
        for nodes in (self.z, self.vegetation_m):
            za, zb, zc, zd = nodes[i, j], nodes[i, j + 1], nodes[i + 1, j], nodes[i + 1, j + 1]
            out.append(
                np.where(lower, za + fx * (zb - za) + fy * (zd - zb), za + fy * (zc - za) + fx * (zd - zc))
            )
        return out[0], out[1], self.vegetation_label[i, j], self.vegetation_density[i, j]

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
        # vegetation per cell: height of its top above the ground (m), class (-1 none), density (1/m)
        self.veg_h = np.zeros((ny, nx), dtype=np.float64)
        self.veg_label = np.full((ny, nx), -1, dtype=np.int16)
        self.veg_density = np.zeros((ny, nx), dtype=np.float32)

    def set_label(self, cells: np.ndarray, label: str | None) -> None:
        if label is not None:
            self.labels[cells] = class_id(label)

    def snapshot(self) -> Heightfield:
        return Heightfield(
            self.origin,
            self.res,
            self.z.copy(),
            self.labels.copy(),
            node_heights(self.veg_h),
            self.veg_label.copy(),
            self.veg_density.copy(),
        )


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
    out = hf.snapshot()
    for a in (out.z, out.labels, out.vegetation_m, out.vegetation_label, out.vegetation_density):
        a.setflags(write=False)
    return Heightfield(
        origin,
        float(resolution_m),
        out.z,
        out.labels,
        out.vegetation_m,
        out.vegetation_label,
        out.vegetation_density,
    )
