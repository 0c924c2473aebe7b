"""Vegetation: grass, leaf litter, low plants and undergrowth as permeable volumes over the ground.

A vegetation layer covers a region of the terrain (``[[world.terrain]] type = "vegetation"``) with a
top ``height_m`` above the ground that varies smoothly by ``variation`` over clumps ``grain_m``
across, on a share ``cover`` of the region. Objects of a vegetation class (``bush`` objects, walls
labelled ``bush``: hedges) are permeable volumes too. Nothing in them is solid: a ray that enters a
volume of density ``density_per_m`` (returns per metre of path) returns inside it after a path drawn
from the exponential law, else passes on to what lies behind (the ground, a trunk); see
:meth:`World.cast`. The return carries the vegetation's class. This is the simulator side of the
perception's permeable semantics (``docs/method.md``): a vehicle pushes through vegetation up to its
``vegetation_max_m``, and the truth measures slopes and steps on the ground beneath
(``docs/simulation.md``).
"""

from __future__ import annotations

from dataclasses import dataclass
from types import MappingProxyType
from typing import TYPE_CHECKING, Any, ClassVar

import numpy as np

from perception import class_id

from ._regions import ragged_cells, region_check, smooth_noise
from ._schema import param

if TYPE_CHECKING:
    from ._terrain import Heightfield

__all__ = [
    "DEFAULT_DENSITY",
    "VEGETATION_CLASSES",
    "Vegetation",
    "node_heights",
    "vegetation_ids",
    "vegetation_mesh",
]

#: RUGD classes the simulator makes permeable (the perception's permeable classes).
VEGETATION_CLASSES = ("grass", "bush")
#: Returns per metre of ray path of vegetation objects without their own ``density_per_m``, 1/m.
DEFAULT_DENSITY = MappingProxyType({"grass": 20.0, "bush": 6.0})


def vegetation_ids() -> np.ndarray:
    """Class ids of :data:`VEGETATION_CLASSES`, (K,) int16."""
    return np.array([class_id(n) for n in VEGETATION_CLASSES], dtype=np.int16)


def node_heights(cell_h: np.ndarray) -> np.ndarray:
    """Node heights of a per-cell height field: the lowest of the (up to four) cells around each node.

    So the layer's top comes down to the ground at the border of every vegetated region (the volume
    is closed), and a region narrower than two cells has no volume.

    Parameters
    ----------
    cell_h : (Ny, Nx) float ndarray, m

    Returns
    -------
    (Ny + 1, Nx + 1) float64 ndarray, m
    """
    p = np.pad(np.asarray(cell_h, dtype=np.float64), 1, mode="edge")
    return np.minimum(np.minimum(p[:-1, :-1], p[:-1, 1:]), np.minimum(p[1:, :-1], p[1:, 1:]))


@dataclass(frozen=True)
class Vegetation:
    """A layer of grass, leaf litter, low plants or undergrowth over a region (none: the whole world).

    Later pieces replace the vegetation of the cells they cover; ``height_m = 0`` clears a region
    (a mown track through a meadow).
    """

    TYPE: ClassVar[str] = "vegetation"
    height_m: float = param(ge=0, le=5, doc="typical top of the layer above the ground, m (0 clears)")
    label: str = param("grass", choices=VEGETATION_CLASSES, doc="grass (grass, litter) or bush (undergrowth)")
    variation: float = param(0.3, ge=0, le=1, doc="relative amplitude of the smooth height variation")
    grain_m: float = param(0.3, gt=0, doc="size of the clumps and of the height variation, m")
    cover: float = param(1.0, gt=0, le=1, doc="share of the region covered, in clumps")
    density_per_m: float = param(20.0, gt=0, le=1000, doc="returns per metre of ray path, 1/m")
    center_m: tuple[float, ...] | None = param(None, length=2)
    size_m: tuple[float, ...] | None = param(None, length=2, gt=0)
    radius_m: float | None = param(None, gt=0)
    polygon_m: tuple[tuple[float, ...], ...] | None = param(None, min_length=3, inner=2)
    yaw_deg: float = param(0.0)
    irregular_m: float = param(0.0, ge=0, doc="amplitude of a ragged boundary, m")
    id: str = param("")

    def _check(self) -> list[tuple[str, str]]:
        return region_check(self)

    def apply(self, hf: Any, rng: np.random.Generator) -> None:
        """Set the vegetation of the covered cells of the terrain builder ``hf``."""
        inside = ragged_cells(hf, self, rng)
        grain = max(self.grain_m / hf.res, 1.0)
        h = self.height_m * np.clip(1.0 + self.variation * smooth_noise(inside.shape, grain, rng), 0.0, None)
        if self.cover < 1.0 and inside.any():
            # clumps where a second noise field is above its (1 - cover) quantile, domed: their
            # height rises from the ground at the rim over a quarter of the noise's range
            clumps = smooth_noise(inside.shape, grain, rng)
            rim = np.quantile(clumps[inside], 1.0 - self.cover)
            inside &= clumps >= rim
            h = h * np.sqrt(np.clip((clumps - rim) / 0.25, 0.0, 1.0))
        grows = self.height_m > 0
        hf.veg_h[inside] = h[inside] if grows else 0.0
        hf.veg_label[inside] = class_id(self.label) if grows else -1
        hf.veg_density[inside] = self.density_per_m if grows else 0.0


def vegetation_mesh(hf: Heightfield) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """The top of a heightfield's vegetation layer as a mesh over the cells that carry vegetation.

    Parameters
    ----------
    hf : Heightfield

    Returns
    -------
    vertices : (V, 3) float64 ndarray, m
        Ground plus vegetation height at the nodes used.
    triangles : (F, 3) int64 ndarray
        On the ground's diagonals, counter-clockwise seen from above (normals up: out of the
        volume); triangles whose three nodes have no height are left out.
    labels : (F,) int16 ndarray
    density : (F,) float32 ndarray, 1/m
    """
    verts, tris, _ = hf.triangles()
    verts[:, 2] += hf.vegetation_m.ravel()
    cell_lab = np.repeat(hf.vegetation_label.ravel(), 2)
    raised = (hf.vegetation_m.ravel() > 0)[tris].any(axis=1)
    keep = np.flatnonzero((cell_lab >= 0) & raised)
    used, inverse = np.unique(tris[keep], return_inverse=True)
    return (
        verts[used],
        inverse.reshape(-1, 3),
        cell_lab[keep].astype(np.int16),
        np.repeat(hf.vegetation_density.ravel(), 2)[keep].astype(np.float32),
    )
