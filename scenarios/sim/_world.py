"""A simulated world: terrain heightfield plus objects, as one triangle mesh with a RUGD class per
triangle, and a ray-casting scene (open3d) built once for the sensors.

Vegetation (the heightfield's vegetation layer, objects of a vegetation class: ``_vegetation.py``)
is in the mesh too, as the closed hulls of permeable volumes: their triangles carry a density
(returns per metre of ray path) instead of being solid. :meth:`World.cast` with optical depths
follows each ray through them (see there).

``World.column(x, y)`` gives the exact solids above any ground point (from the terrain and the
objects' primitives, never from a scan): what the ground truth is computed from.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property
from typing import Any

import numpy as np

from perception import CLASS_NAMES, InputError

from ._objects import OBJECT_TYPES
from ._permeable import medium_at, near_objects, trace
from ._schema import param
from ._shapes import Primitive
from ._terrain import TERRAIN_TYPES, Heightfield, build_heightfield
from ._vegetation import DEFAULT_DENSITY, vegetation_ids, vegetation_mesh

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
        0 for the terrain (and its vegetation layer), k >= 1 for the k-th object primitive; -1 where
        nothing is hit.
    in_vegetation : (N,) bool ndarray
        The return lies inside a vegetation volume (its normal is that of the surface the ray entered
        it by).
    """

    t: np.ndarray
    labels: np.ndarray
    normals: np.ndarray
    parts: np.ndarray
    in_vegetation: np.ndarray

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
        0 terrain and its vegetation layer, k >= 1 object primitive k - 1.
    triangle_density : (F,) float32 ndarray, 1/m
        Density of the vegetation volume a triangle bounds; 0 for solid surfaces.
    primitive_density : (P,) float32 ndarray, 1/m
        Density of each primitive (0: solid; > 0: a vegetation volume).
    seed : int
    """

    heightfield: Heightfield
    primitives: tuple[Primitive, ...]
    vertices: np.ndarray
    triangles: np.ndarray
    triangle_labels: np.ndarray
    triangle_parts: np.ndarray
    triangle_density: np.ndarray
    primitive_density: np.ndarray
    seed: int = 0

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

    @cached_property
    def has_vegetation(self) -> bool:
        """The world holds vegetation volumes (a layer or permeable objects)."""
        return bool(np.any(self.triangle_density > 0))

    def first_hits(self, origins: np.ndarray, d: np.ndarray) -> tuple[np.ndarray, np.ndarray, Any]:
        """First hits on any triangle (vegetation hulls too) of rays from origins (N, 3) or (3,) along
        unit directions d (N, 3), m: t (N,) float64 (inf: none), triangle (N,) int64 (0: none) and the
        triangles' normals (an open3d tensor (N, 3); ``.numpy()`` for the array)."""
        import open3d as o3d

        rays = np.empty((len(d), 6), dtype=np.float32)
        rays[:, :3] = origins
        rays[:, 3:] = d
        res = self.scene.cast_rays(o3d.core.Tensor(rays))
        t = res["t_hit"].numpy().astype(np.float64)
        hit = np.isfinite(t)
        t[~hit] = np.inf
        return t, np.where(hit, res["primitive_ids"].numpy(), 0).astype(np.int64), res["primitive_normals"]

    @cached_property
    def primitive_bounds(self) -> np.ndarray:
        """(P, 4) footprints (x_min, y_min, x_max, y_max) of the primitives, m."""
        return np.array([p.bounds_xy() for p in self.primitives], dtype=np.float64).reshape(-1, 4)

    @cached_property
    def near_objects(self) -> tuple[np.ndarray, np.ndarray]:
        """(Ny, Nx) bool masks: heightfield cells near any primitive, and near a solid one, that
        comes down to the vegetation layer (``_permeable.py``)."""
        return near_objects(self)

    def medium_at(
        self, points: np.ndarray, *, exclude: np.ndarray | None = None
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The vegetation volume each point (N, 3) m lies in: density (N,) 1/m (0 outside), class
        (N,) int16 and part (N,) int32 (0 the terrain's layer, k >= 1 primitive k - 1; -1 outside);
        see :func:`._permeable.medium_at` (``exclude``: a volume per point to leave out)."""
        return medium_at(self, points, exclude=exclude)

    def cast(
        self,
        origins: np.ndarray,
        directions: np.ndarray,
        *,
        max_range_m: float = np.inf,
        normals: bool = True,
        depth: np.ndarray | None = None,
    ) -> RayHits:
        """Cast rays and return where they end.

        Without ``depth`` every surface stops a ray (vegetation hulls too): its first hit. With
        ``depth``, vegetation is permeable: a ray inside a vegetation volume of density lambda (1/m)
        spends ``lambda * path`` of its optical depth; it returns where the depth is used up (a point
        inside the volume, of the volume's class), else crosses the volume's hull and goes on to what
        lies behind. ``depth`` drawn from the unit exponential law gives returns whose probability
        per metre of path is lambda (Beer-Lambert). The medium of a ray is the volume whose hull it
        last entered (leaving one, whatever volume is around it). Vectorised over the rays: one
        cast of the rays still going per hull crossed, at most :data:`._permeable.MAX_CROSSINGS` (then the ray
        returns on the last hull).

        Parameters
        ----------
        origins : (N, 3) or (3,) float ndarray, m, world frame
        directions : (N, 3) float ndarray
            Unit directions, world frame.
        max_range_m : float
            Returns farther than this count as no hit.
        normals : bool
            Return the hit triangles' normals (else an empty (0, 3) array).
        depth : (N,) float ndarray, optional
            Optical depth of each ray (dimensionless, >= 0; inf: vegetation is transparent).

        Returns
        -------
        RayHits
        """
        d = np.asarray(directions, dtype=np.float32).reshape(-1, 3)
        n = len(d)
        o_in = np.asarray(origins, dtype=np.float64)
        if o_in.size != 3 and o_in.shape != (n, 3):
            raise InputError(
                f"World.cast: origins must be (3,) or ({n}, 3) like the directions, got {o_in.shape}"
            )
        if depth is not None:
            depth = np.asarray(depth, dtype=np.float64)
            if depth.shape != (n,) or np.isnan(depth).any() or (depth < 0).any():
                raise InputError(
                    f"World.cast: depth must be ({n},) optical depths >= 0, got shape {depth.shape}"
                )
        o = np.broadcast_to(o_in.astype(np.float32).reshape(-1, 3), (n, 3))
        t, tri, nrm_t = self.first_hits(o, d)
        nrm = nrm_t.numpy() if normals or depth is not None else None
        inside = m_lab = m_part = None
        if depth is not None and self.has_vegetation:
            t, tri, nrm, inside, m_lab, m_part = trace(self, o_in, o, d, t, tri, nrm, depth)
        hit = np.isfinite(t) & (t <= max_range_m)
        t = np.where(hit, t, np.inf)
        labels = np.where(hit, self.triangle_labels[tri], -1).astype(np.int16)
        parts = np.where(hit, self.triangle_parts[tri], -1).astype(np.int32)
        in_veg = np.zeros(n, dtype=bool)
        if inside is not None:
            in_veg = hit & inside
            labels[in_veg] = m_lab[in_veg]
            parts[in_veg] = m_part[in_veg]
        out_nrm = nrm.astype(np.float64) if normals else np.zeros((0, 3))
        return RayHits(t, labels, out_nrm, parts, in_veg)

    def column(
        self, x: np.ndarray, y: np.ndarray, *, vegetation: bool | None = None
    ) -> list[tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, int]]:
        """The object primitives over ground points (exact, from the primitives).

        Parameters
        ----------
        x, y : (N,) float64 ndarray, m
        vegetation : bool, optional
            False: the solid primitives only; True: the vegetation volumes only; None: all.

        Returns
        -------
        list of (index, z_low, z_high, top_slope_deg, label)
            One entry per primitive over any of the points: ``index`` (M,) the points under it, and
            its bottom, top (m) and top inclination (deg) there (see :meth:`Primitive.column`).
        """
        x = np.asarray(x, dtype=np.float64).ravel()
        y = np.asarray(y, dtype=np.float64).ravel()
        out = []
        boxes = self.primitive_bounds
        for prim, (x0, y0, x1, y1), dens in zip(self.primitives, boxes, self.primitive_density, strict=True):
            if vegetation is not None and (dens > 0) != vegetation:
                continue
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
    d_list = [np.zeros(len(tris), dtype=np.float32)]
    n_v = len(verts)
    if hf.has_vegetation:
        v, f, lab, dens = vegetation_mesh(hf)
        v_list.append(v)
        t_list.append(f + n_v)
        l_list.append(lab)
        p_list.append(np.zeros(len(f), dtype=np.int32))
        d_list.append(dens)
        n_v += len(v)
    prims: list[Primitive] = []
    prim_density: list[float] = []
    veg = vegetation_ids()
    for key, obj in objects:
        own = getattr(obj, "density_per_m", None)
        for prim in obj.parts(hf, np.random.default_rng([seed, 202, key])):
            v, f = prim.mesh()
            prims.append(prim)
            dens = 0.0
            if prim.label in veg:  # a vegetation class: a permeable volume
                dens = float(own) if own is not None else DEFAULT_DENSITY[CLASS_NAMES[prim.label]]
            prim_density.append(dens)
            v_list.append(v)
            t_list.append(f + n_v)
            l_list.append(np.full(len(f), prim.label, dtype=np.int16))
            p_list.append(np.full(len(f), len(prims), dtype=np.int32))
            d_list.append(np.full(len(f), dens, dtype=np.float32))
            n_v += len(v)
    arrays = (
        np.concatenate(v_list).astype(np.float32),
        np.concatenate(t_list).astype(np.uint32),
        np.concatenate(l_list).astype(np.int16),
        np.concatenate(p_list),
        np.concatenate(d_list),
        np.asarray(prim_density, dtype=np.float32).reshape(-1),
    )
    for a in arrays:
        a.setflags(write=False)
    return World(hf, tuple(prims), *arrays, seed=seed)
