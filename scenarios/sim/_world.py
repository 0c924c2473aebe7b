"""A simulated world: terrain heightfield plus objects, as one triangle mesh with a RUGD class per
triangle, and a ray-casting scene (open3d) built once for the sensors.

``World.column(x, y)`` gives the exact solids above any ground point (from the terrain and the
objects' primitives, never from a scan): what the ground truth is computed from.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from functools import cached_property
from typing import Any

import numpy as np

from perception import CLASS_NAMES

from ._objects import OBJECT_TYPES
from ._schema import param
from ._shapes import Primitive
from ._terrain import TERRAIN_TYPES, Heightfield, build_heightfield

__all__ = ["RayHits", "World", "WorldSpec", "build_world"]


@dataclass(frozen=True)
class WorldSpec:
    """What a world is made of (the ``[world]`` table of a scenario).

    Pieces and objects carry a stable integer key each (their seed stream), see :func:`build_world`.
    """

    size_m: tuple[float, ...] = param(length=2, gt=0, doc="extent along x and y, m")
    origin_m: tuple[float, ...] = param((0.0, 0.0), length=2, doc="lower-left corner, m")
    resolution_m: float = param(0.05, gt=0.005, le=0.5, doc="terrain node spacing, m")
    base_height_m: float = param(0.0)
    label: str = param("grass", choices=lambda: CLASS_NAMES, doc="ground class before any patch")
    terrain: tuple[Any, ...] = param((), registry=TERRAIN_TYPES)
    objects: tuple[Any, ...] = param((), registry=OBJECT_TYPES)

    def _check(self) -> list[tuple[str, str]]:
        cells = (self.size_m[0] / self.resolution_m) * (self.size_m[1] / self.resolution_m)
        if cells > 4e6:
            return [("resolution_m", f"gives {cells:.3g} terrain cells (at most 4e6: coarser or smaller)")]
        return []


@dataclass(frozen=True)
class RayHits:
    """First hits of rays on the world.

    Attributes
    ----------
    t : (N,) float64 ndarray
        Distance along the (unit) ray, m; inf where nothing is hit.
    labels : (N,) int16 ndarray
        RUGD class of the hit triangle; -1 where nothing is hit.
    normals : (N, 3) float64 ndarray
        Unit normal of the hit triangle (world frame).
    parts : (N,) int32 ndarray
        0 for the terrain, k >= 1 for the k-th object primitive; -1 where nothing is hit.
    """

    t: np.ndarray
    labels: np.ndarray
    normals: np.ndarray
    parts: np.ndarray

    @property
    def hit(self) -> np.ndarray:
        """(N,) bool: the ray hit something."""
        return np.isfinite(self.t)


@dataclass(frozen=True)
class World:
    """The built world.

    Attributes
    ----------
    heightfield : Heightfield
    primitives : tuple of Primitive
        Object solids, in mesh order (part k + 1 is ``primitives[k]``).
    vertices : (V, 3) float32 ndarray, m
    triangles : (F, 3) uint32 ndarray
    triangle_labels : (F,) int16 ndarray
        RUGD class id of each triangle.
    triangle_parts : (F,) int32 ndarray
        0 terrain, k >= 1 object primitive k - 1.
    seed : int
    """

    heightfield: Heightfield
    primitives: tuple[Primitive, ...]
    vertices: np.ndarray
    triangles: np.ndarray
    triangle_labels: np.ndarray
    triangle_parts: np.ndarray
    seed: int = 0
    _cache: dict[str, Any] = field(default_factory=dict, repr=False, compare=False)

    @property
    def bounds_xy(self) -> tuple[float, float, float, float]:
        """(x_min, y_min, x_max, y_max) of the terrain, m."""
        hf = self.heightfield
        ny, nx = hf.labels.shape
        x0, y0 = hf.origin_xy_m
        return (x0, y0, x0 + nx * hf.resolution_m, y0 + ny * hf.resolution_m)

    @cached_property
    def scene(self) -> Any:
        """The open3d ``RaycastingScene`` (its BVH is built on the first cast)."""
        import open3d as o3d

        scene = o3d.t.geometry.RaycastingScene()
        scene.add_triangles(o3d.core.Tensor(self.vertices), o3d.core.Tensor(self.triangles))
        return scene

    def cast(
        self,
        origins: np.ndarray,
        directions: np.ndarray,
        *,
        max_range_m: float = np.inf,
        normals: bool = True,
    ) -> RayHits:
        """Cast rays and return their first hits.

        Parameters
        ----------
        origins : (N, 3) or (3,) float ndarray, m, world frame
        directions : (N, 3) float ndarray
            Unit directions, world frame.
        max_range_m : float
            Hits farther than this count as no hit.
        normals : bool
            Return the hit triangles' normals (else an empty (0, 3) array).
        """
        import open3d as o3d

        d = np.asarray(directions, dtype=np.float32).reshape(-1, 3)
        rays = np.empty((len(d), 6), dtype=np.float32)
        rays[:, :3] = np.asarray(origins, dtype=np.float32).reshape(-1, 3)
        rays[:, 3:] = d
        res = self.scene.cast_rays(o3d.core.Tensor(rays))
        t = res["t_hit"].numpy().astype(np.float64)
        hit = np.isfinite(t) & (t <= max_range_m)
        t[~hit] = np.inf
        prim = np.where(hit, res["primitive_ids"].numpy(), 0)
        labels = np.where(hit, self.triangle_labels[prim], -1).astype(np.int16)
        parts = np.where(hit, self.triangle_parts[prim], -1).astype(np.int32)
        nrm = res["primitive_normals"].numpy().astype(np.float64) if normals else np.zeros((0, 3))
        return RayHits(t, labels, nrm, parts)

    def column(
        self, x: np.ndarray, y: np.ndarray
    ) -> list[tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, int]]:
        """The object solids over ground points (exact, from the primitives).

        Parameters
        ----------
        x, y : (N,) float64 ndarray, m

        Returns
        -------
        list of (index, z_low, z_high, top_slope_deg, label)
            One entry per primitive over any of the points: ``index`` (M,) the points under it, and
            its bottom, top (m) and top inclination (deg) there (see :meth:`Primitive.column`).
        """
        x = np.asarray(x, dtype=np.float64).ravel()
        y = np.asarray(y, dtype=np.float64).ravel()
        out = []
        boxes = self._cache.setdefault("bounds", [p.bounds_xy() for p in self.primitives])
        for prim, (x0, y0, x1, y1) in zip(self.primitives, boxes, strict=True):
            idx = np.flatnonzero((x >= x0) & (x <= x1) & (y >= y0) & (y <= y1))
            if len(idx) == 0:
                continue
            inside, lo, hi, slope = prim.column(x[idx], y[idx])
            if np.any(inside):
                out.append((idx[inside], lo[inside], hi[inside], slope[inside], prim.label))
        return out

    def legacy_mesh(self) -> Any:
        """The world as an ``open3d.geometry.TriangleMesh`` coloured by RUGD class (for viewing)."""
        import open3d as o3d

        from perception import ids_to_colors

        m = o3d.geometry.TriangleMesh(
            o3d.utility.Vector3dVector(self.vertices.astype(np.float64)),
            o3d.utility.Vector3iVector(self.triangles.astype(np.int32)),
        )
        vcol = np.zeros((len(self.vertices), 3))
        vcol[self.triangles.ravel()] = np.repeat(ids_to_colors(self.triangle_labels) / 255.0, 3, axis=0)
        m.vertex_colors = o3d.utility.Vector3dVector(vcol)
        m.compute_triangle_normals()
        return m


def build_world(
    spec: WorldSpec,
    *,
    seed: int,
    terrain: list[tuple[int, Any]] | None = None,
    objects: list[tuple[int, Any]] | None = None,
) -> World:
    """Build the mesh of a world.

    Parameters
    ----------
    spec : WorldSpec
    seed : int
        Same seed, same world, bit for bit.
    terrain, objects : list of (key, spec), optional
        The pieces and objects with their seed keys; default: those of ``spec`` keyed 0, 1, 2, ...
        (a scenario's later passes add and remove some and keep the keys of the rest).
    """
    terrain = list(enumerate(spec.terrain)) if terrain is None else terrain
    objects = list(enumerate(spec.objects)) if objects is None else objects
    hf = build_heightfield(
        tuple(spec.origin_m),
        tuple(spec.size_m),
        spec.resolution_m,
        terrain,
        seed=seed,
        base_height_m=spec.base_height_m,
        label=spec.label,
    )
    verts, tris, labels = hf.triangles()
    v_list, t_list, l_list, p_list = [verts], [tris], [labels], [np.zeros(len(tris), dtype=np.int32)]
    prims: list[Primitive] = []
    n_v = len(verts)
    for key, obj in objects:
        for prim in obj.parts(hf, np.random.default_rng([seed, 202, key])):
            v, f = prim.mesh()
            prims.append(prim)
            v_list.append(v)
            t_list.append(f + n_v)
            l_list.append(np.full(len(f), prim.label, dtype=np.int16))
            p_list.append(np.full(len(f), len(prims), dtype=np.int32))
            n_v += len(v)
    arrays = (
        np.concatenate(v_list).astype(np.float32),
        np.concatenate(t_list).astype(np.uint32),
        np.concatenate(l_list).astype(np.int16),
        np.concatenate(p_list),
    )
    for a in arrays:
        a.setflags(write=False)
    return World(hf, tuple(prims), *arrays, seed=seed)
