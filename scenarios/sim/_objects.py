"""Objects placed on the terrain: boxes, walls, fences, rocks, trees with branches, logs, gates, doors,
canopies, parked vehicles, bushes and poles. Each becomes a few primitives (:mod:`._shapes`) resting
on the terrain (the lowest ground under its footprint, plus ``z_m`` where it has one): solid, except
those of a vegetation class (``bush``, ``grass``: a bush, a wall labelled ``bush`` is a hedge), which
are permeable volumes (``_vegetation.py``).

Clearances (``clearance_m`` of gates, doors and canopies, ``height_m`` of branches) are measured from
the ground at the object's centre (at a tree's trunk for its branches) to the underside, m.
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass
from typing import ClassVar

import numpy as np

from perception import CLASS_NAMES, class_id

from ._schema import param
from ._shapes import Box, Ellipsoid, HCylinder, Primitive, VCylinder
from ._terrain import Heightfield

__all__ = [
    "OBJECT_TYPES",
    "BoxObject",
    "Branch",
    "Bush",
    "Canopy",
    "Door",
    "Fence",
    "Gate",
    "Log",
    "Pole",
    "Rock",
    "Tree",
    "Vehicle",
    "Wall",
]


def _label(default: str) -> object:
    return param(default, choices=lambda: CLASS_NAMES, doc="RUGD class of the object")


def _ground(hf: Heightfield, center: tuple[float, ...], half: tuple[float, float], yaw: float) -> float:
    """Lowest terrain height over a (yawed) rectangular footprint, sampled on a 5 x 5 lattice."""
    s = np.linspace(-1.0, 1.0, 5)
    u, v = np.meshgrid(s * half[0], s * half[1])
    c, sn = np.cos(yaw), np.sin(yaw)
    xy = np.stack([center[0] + c * u.ravel() - sn * v.ravel(), center[1] + sn * u.ravel() + c * v.ravel()], 1)
    return float(hf.height_at(xy).min())


def _at(hf: Heightfield, xy: tuple[float, ...]) -> float:
    return float(hf.height_at(np.asarray(xy, dtype=np.float64).reshape(1, 2))[0])


@dataclass(frozen=True)
class BoxObject:
    """A box (crate, container, block); ``z_m`` > 0 lifts it off the ground (an overhang)."""

    TYPE: ClassVar[str] = "box"
    center_m: tuple[float, ...] = param(length=2)
    size_m: tuple[float, ...] = param(length=3, gt=0, doc="length along yaw, width, height, m")
    yaw_deg: float = param(0.0)
    z_m: float = param(0.0, ge=0, doc="height of the underside above the ground, m")
    label: str = _label("container/generic-object")
    id: str = param("")

    def parts(self, hf: Heightfield, rng: np.random.Generator) -> list[Primitive]:
        yaw = np.radians(self.yaw_deg)
        length, w, h = self.size_m
        z0 = _ground(hf, self.center_m, (length / 2, w / 2), yaw) + self.z_m
        return [Box(class_id(self.label), (*self.center_m, z0 + h / 2), (length, w, h), yaw)]


@dataclass(frozen=True)
class Wall:
    """A wall along a polyline."""

    TYPE: ClassVar[str] = "wall"
    points_m: tuple[tuple[float, ...], ...] = param(min_length=2, inner=2)
    height_m: float = param(2.5, gt=0)
    thickness_m: float = param(0.25, gt=0)
    label: str = _label("building")
    id: str = param("")

    def parts(self, hf: Heightfield, rng: np.random.Generator) -> list[Primitive]:
        out: list[Primitive] = []
        pts = np.asarray(self.points_m)
        for a, b in itertools.pairwise(pts):
            d = b - a
            length = float(np.hypot(*d)) + self.thickness_m
            yaw = float(np.arctan2(d[1], d[0]))
            mid = tuple((a + b) / 2)
            z0 = _ground(hf, mid, (length / 2, self.thickness_m / 2), yaw)
            size = (length, self.thickness_m, self.height_m)
            out.append(Box(class_id(self.label), (*mid, z0 + self.height_m / 2), size, yaw))
        return out


@dataclass(frozen=True)
class Fence(Wall):
    """A fence along a polyline (a thin solid panel)."""

    TYPE: ClassVar[str] = "fence"
    height_m: float = param(1.2, gt=0)
    thickness_m: float = param(0.06, gt=0)
    label: str = _label("fence")


@dataclass(frozen=True)
class Rock:
    """A boulder: an ellipsoid ``height_m`` above the ground (a fifth of it buried)."""

    TYPE: ClassVar[str] = "rock"
    center_m: tuple[float, ...] = param(length=2)
    radius_m: float = param(gt=0)
    height_m: float = param(gt=0)
    yaw_deg: float = param(0.0)
    label: str = _label("rock")
    id: str = param("")

    def parts(self, hf: Heightfield, rng: np.random.Generator) -> list[Primitive]:
        yaw = np.radians(self.yaw_deg)
        c = self.height_m / 0.8
        b = self.radius_m * rng.uniform(0.7, 1.0)
        z0 = _ground(hf, self.center_m, (self.radius_m, b), yaw)
        return [
            Ellipsoid(
                class_id(self.label), (*self.center_m, z0 + self.height_m - c), (self.radius_m, b, c), yaw
            )
        ]


@dataclass(frozen=True)
class Branch:
    """A horizontal branch of a tree: underside ``height_m`` above the ground at the trunk."""

    height_m: float = param(gt=0)
    length_m: float = param(gt=0)
    yaw_deg: float = param(0.0, doc="direction from the trunk, degrees")
    radius_m: float = param(0.06, gt=0)


@dataclass(frozen=True)
class Tree:
    """A trunk with an ellipsoid canopy from ``canopy_base_m`` to ``height_m``, and branches."""

    TYPE: ClassVar[str] = "tree"
    center_m: tuple[float, ...] = param(length=2)
    height_m: float = param(8.0, gt=0)
    trunk_radius_m: float = param(0.15, gt=0)
    canopy_radius_m: float = param(2.5, ge=0)
    canopy_base_m: float = param(3.0, gt=0)
    branches: tuple[Branch, ...] = param(())
    label: str = _label("tree")
    id: str = param("")

    def _check(self) -> list[tuple[str, str]]:
        if self.canopy_radius_m > 0 and self.canopy_base_m >= self.height_m:
            return [("canopy_base_m", f"must be < height_m ({self.height_m})")]
        return []

    def parts(self, hf: Heightfield, rng: np.random.Generator) -> list[Primitive]:
        lab = class_id(self.label)
        r = self.trunk_radius_m
        base = _at(hf, self.center_m)
        z0 = _ground(hf, self.center_m, (r, r), 0.0) - 0.05
        out: list[Primitive] = [VCylinder(lab, tuple(self.center_m), z0, r, base + 0.95 * self.height_m - z0)]
        if self.canopy_radius_m > 0:
            half = (self.height_m - self.canopy_base_m) / 2
            zc = base + self.canopy_base_m + half
            out.append(
                Ellipsoid(lab, (*self.center_m, zc), (self.canopy_radius_m, self.canopy_radius_m, half))
            )
        for br in self.branches:
            yaw = np.radians(br.yaw_deg)
            d = np.array([np.cos(yaw), np.sin(yaw)])
            mid = np.asarray(self.center_m) + d * (r / 2 + br.length_m / 2)
            z = base + br.height_m + br.radius_m
            out.append(HCylinder(lab, (*mid, z), br.length_m + r / 2, br.radius_m, float(yaw)))
        return out


@dataclass(frozen=True)
class Log:
    """A fallen log lying on the ground."""

    TYPE: ClassVar[str] = "log"
    center_m: tuple[float, ...] = param(length=2)
    length_m: float = param(gt=0)
    radius_m: float = param(gt=0)
    yaw_deg: float = param(0.0)
    label: str = _label("log")
    id: str = param("")

    def parts(self, hf: Heightfield, rng: np.random.Generator) -> list[Primitive]:
        yaw = np.radians(self.yaw_deg)
        z0 = _ground(hf, self.center_m, (self.length_m / 2, self.radius_m), yaw)
        center = (*self.center_m, z0 + 0.9 * self.radius_m)
        return [HCylinder(class_id(self.label), center, self.length_m, self.radius_m, float(yaw))]


@dataclass(frozen=True)
class Gate:
    """An opening ``width_m`` wide under a beam at ``clearance_m``, between posts, with walls (wings)
    ``wing_m`` long on both sides along the gate's line (``yaw_deg``)."""

    TYPE: ClassVar[str] = "gate"
    center_m: tuple[float, ...] = param(length=2)
    width_m: float = param(gt=0)
    clearance_m: float = param(gt=0)
    yaw_deg: float = param(0.0, doc="direction of the gate's line (the beam), degrees")
    beam_m: float = param(0.2, gt=0, doc="beam depth, m")
    thickness_m: float = param(0.2, gt=0)
    wing_m: float = param(3.0, ge=0)
    wall_height_m: float | None = param(None, gt=0, doc="height of posts and wings (default: top of beam)")
    label: str = _label("fence")
    id: str = param("")

    def _check(self) -> list[tuple[str, str]]:
        if self.wall_height_m is not None and self.wall_height_m < self.clearance_m + self.beam_m:
            return [("wall_height_m", f"must be >= clearance_m + beam_m ({self.clearance_m + self.beam_m})")]
        return []

    def parts(self, hf: Heightfield, rng: np.random.Generator) -> list[Primitive]:
        lab = class_id(self.label)
        yaw = np.radians(self.yaw_deg)
        d = np.array([np.cos(yaw), np.sin(yaw)])
        c = np.asarray(self.center_m, dtype=np.float64)
        base = _at(hf, self.center_m)
        top = base + (self.wall_height_m or self.clearance_m + self.beam_m)
        t = self.thickness_m
        beam_z0 = base + self.clearance_m
        beam = Box(lab, (*c, beam_z0 + self.beam_m / 2), (self.width_m + 2 * t, t, self.beam_m), yaw)
        out: list[Primitive] = [beam]
        side = self.width_m / 2 + t + self.wing_m  # posts and wings as one solid per side
        for sgn in (-1.0, 1.0):
            mid = c + sgn * d * (self.width_m / 2 + (side - self.width_m / 2) / 2)
            length = side - self.width_m / 2
            z0 = _ground(hf, tuple(mid), (length / 2, t / 2), yaw) - 0.05
            out.append(Box(lab, (*mid, (z0 + top) / 2), (length, t, top - z0), yaw))
        return out


@dataclass(frozen=True)
class Door(Gate):
    """A doorway in a building wall: the wall continues above the opening up to ``wall_height_m``."""

    TYPE: ClassVar[str] = "door"
    beam_m: float = param(1.0, gt=0)
    thickness_m: float = param(0.3, gt=0)
    wing_m: float = param(4.0, ge=0)
    label: str = _label("building")


@dataclass(frozen=True)
class Canopy:
    """A roof (carport, loading canopy) with its underside at ``clearance_m``, on four corner posts."""

    TYPE: ClassVar[str] = "canopy"
    center_m: tuple[float, ...] = param(length=2)
    size_m: tuple[float, ...] = param(length=2, gt=0)
    clearance_m: float = param(gt=0)
    yaw_deg: float = param(0.0)
    thickness_m: float = param(0.3, gt=0)
    post_m: float = param(0.25, gt=0, doc="post width, m")
    label: str = _label("building")
    id: str = param("")

    def parts(self, hf: Heightfield, rng: np.random.Generator) -> list[Primitive]:
        lab = class_id(self.label)
        yaw = np.radians(self.yaw_deg)
        ln, w = self.size_m
        z_roof = _at(hf, self.center_m) + self.clearance_m
        out: list[Primitive] = [
            Box(lab, (*self.center_m, z_roof + self.thickness_m / 2), (ln, w, self.thickness_m), yaw)
        ]
        c, s = np.cos(yaw), np.sin(yaw)
        p = self.post_m
        for su in (-1, 1):
            for sv in (-1, 1):
                u, v = su * (ln / 2 - p / 2), sv * (w / 2 - p / 2)
                xy = (self.center_m[0] + c * u - s * v, self.center_m[1] + s * u + c * v)
                z0 = _ground(hf, xy, (p / 2, p / 2), yaw) - 0.05
                out.append(Box(lab, (*xy, (z0 + z_roof) / 2), (p, p, z_roof - z0), yaw))
        return out


@dataclass(frozen=True)
class Vehicle:
    """A parked vehicle: a body box and a cabin box on top."""

    TYPE: ClassVar[str] = "vehicle"
    center_m: tuple[float, ...] = param(length=2)
    yaw_deg: float = param(0.0)
    size_m: tuple[float, ...] = param((4.5, 1.9, 1.6), length=3, gt=0)
    label: str = _label("vehicle")
    id: str = param("")

    def parts(self, hf: Heightfield, rng: np.random.Generator) -> list[Primitive]:
        lab = class_id(self.label)
        yaw = np.radians(self.yaw_deg)
        ln, w, h = self.size_m
        z0 = _ground(hf, self.center_m, (ln / 2, w / 2), yaw)
        back = np.array([np.cos(yaw), np.sin(yaw)]) * (-0.1 * ln)
        cabin_xy = (self.center_m[0] + back[0], self.center_m[1] + back[1])
        return [
            Box(lab, (*self.center_m, z0 + 0.275 * h), (ln, w, 0.55 * h), yaw),
            Box(lab, (*cabin_xy, z0 + 0.775 * h), (0.55 * ln, 0.9 * w, 0.45 * h), yaw),
        ]


@dataclass(frozen=True)
class Bush:
    """A bush: an ellipsoid ``height_m`` tall resting on the ground; permeable (a vegetation volume of
    ``density_per_m``) while its class is a vegetation class (``_vegetation.py``)."""

    TYPE: ClassVar[str] = "bush"
    center_m: tuple[float, ...] = param(length=2)
    radius_m: float = param(gt=0)
    height_m: float = param(gt=0)
    density_per_m: float = param(6.0, gt=0, le=1000, doc="returns per metre of ray path, 1/m")
    label: str = _label("bush")
    id: str = param("")

    def parts(self, hf: Heightfield, rng: np.random.Generator) -> list[Primitive]:
        b = self.radius_m * rng.uniform(0.8, 1.0)
        yaw = rng.uniform(0, np.pi)
        c = 0.55 * self.height_m
        z0 = _ground(hf, self.center_m, (self.radius_m, b), yaw)
        return [
            Ellipsoid(
                class_id(self.label), (*self.center_m, z0 + self.height_m - c), (self.radius_m, b, c), yaw
            )
        ]


@dataclass(frozen=True)
class Pole:
    """A pole or post."""

    TYPE: ClassVar[str] = "pole"
    center_m: tuple[float, ...] = param(length=2)
    radius_m: float = param(0.08, gt=0)
    height_m: float = param(3.0, gt=0)
    label: str = _label("pole")
    id: str = param("")

    def parts(self, hf: Heightfield, rng: np.random.Generator) -> list[Primitive]:
        z0 = _ground(hf, self.center_m, (self.radius_m, self.radius_m), 0.0) - 0.05
        top = _at(hf, self.center_m) + self.height_m
        return [VCylinder(class_id(self.label), tuple(self.center_m), z0, self.radius_m, top - z0)]


OBJECT_TYPES: dict[str, type] = {
    c.TYPE: c for c in (BoxObject, Wall, Fence, Rock, Tree, Log, Gate, Door, Canopy, Vehicle, Bush, Pole)
}
