"""Ray evidence of one scan: how low its rays passed over each voxel column (beyond the paper).

A ray travels through free space from the sensor to its return. Followed back from a return towards
the sensor, one voxel edge at a time, it passes over the columns before the return at known heights.
The lowest such height over a column is the scan's **ceiling** there: nothing solid stands in that
column between the ground and the ceiling, or the ray would have ended on it. Two uses
(``docs/method.md``, Section 3b):

- **Permeable points.** A measured surface point higher than the ceiling of its column (by
  ``margin_m``) had a ray pass below it: it does not stand on a solid body reaching down to the
  ground. When a scan both hits such a voxel and passes below it, the voxel is *transparent*
  (grass, leaves, a twig, the foliage of a low plant): it does not support the vehicle, and the
  supporting ground of the column lies below it (``_ground.py``). A rock, a kerb, a trunk or a
  wall is never passed below: the ray would have hit it.
- **What leaves.** A surface point that a scan's ray passes *through* (its voxel, lower than the
  point: a ray grazing above a surface passes its voxel too), or below anywhere while the point is
  not transparent, *without hitting it* has a miss; after ``clear_misses`` scans in a row with
  a miss and no hit it is cleared: an object that stood on the ground there is gone (a box carried
  off, a person who walked past; its lower voxels go first, then the upper ones, now floating).
  Overhead points (the underside of a canopy, branches) are never cleared by rays passing below
  them, and vegetation (transparent) only by rays passing through it.

Only the part of each ray within ``reach_m`` (horizontally) of its return is followed, and only
returns within ``range_m`` of the sensor: low rays near their returns are the ones that pass under
things standing on the ground. The return's own column is skipped (a ray entering the column of a
face it hits passes "below" the face's upper points inside that column without saying anything).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ._fusion import unpack_keys

__all__ = ["LAYERS", "RayCeiling", "ray_ceiling"]

#: Voxel layers around the sensor's height whose lowest ray is kept per column.
LAYERS = 64


@dataclass(frozen=True)
class RayCeiling:
    """The lowest ray height of one scan over each column of a window.

    Attributes
    ----------
    i0, j0 : int
        World column index of pixel (0, 0).
    ceiling : (A, B) float32 ndarray, m
        Lowest height at which a ray of the scan passed over the column on its way to a return in
        another column; +inf where none did.
    k0 : int
        Voxel layer of the first of ``layer_low``'s layers.
    layer_low : (A, B, LAYERS) uint8 ndarray
        The lowest ray in each voxel of the column, as ``255 * (z - bottom) / voxel_m`` of its
        layer (255: no ray), for the ``LAYERS`` layers from ``k0`` (the sensor's height -3.2 m to
        +3.2 m at 0.1 m voxels).
    voxel_m : float
    """

    i0: int
    j0: int
    ceiling: np.ndarray
    k0: int = 0
    layer_low: np.ndarray | None = None
    voxel_m: float = 0.1

    @classmethod
    def none(cls) -> RayCeiling:
        """No evidence (no origin, no traceable return)."""
        return cls(
            0, 0, np.full((0, 0), np.inf, dtype=np.float32), 0, np.zeros((0, 0, LAYERS), dtype=np.uint8)
        )

    def below_in_voxel(self, i: np.ndarray, j: np.ndarray, z: np.ndarray, margin_m: float) -> np.ndarray:
        """Whether a ray passed through the voxel of point (i, j, z) at least ``margin_m`` below z;
        (N,) -> (N,) bool."""
        a, b = self.ceiling.shape
        v = self.voxel_m
        k = np.floor(np.asarray(z) / v).astype(np.int64)
        ii, jj, kk = np.asarray(i) - self.i0, np.asarray(j) - self.j0, k - self.k0
        inside = (ii >= 0) & (ii < a) & (jj >= 0) & (jj < b) & (kk >= 0) & (kk < LAYERS)
        out = np.zeros(len(ii), dtype=bool)
        low = self.layer_low[ii[inside], jj[inside], kk[inside]]
        limit = np.floor(255.0 * ((z[inside] - margin_m) / v - k[inside]))
        out[inside] = (low < 255) & (low < limit)
        return out

    def at(self, i: np.ndarray, j: np.ndarray) -> np.ndarray:
        """Ceiling of world columns (i, j); +inf outside the window. (N,) int -> (N,) float32."""
        a, b = self.ceiling.shape
        ii, jj = np.asarray(i) - self.i0, np.asarray(j) - self.j0
        inside = (ii >= 0) & (ii < a) & (jj >= 0) & (jj < b)
        out = np.full(len(ii), np.inf, dtype=np.float32)
        out[inside] = self.ceiling[ii[inside], jj[inside]]
        return out


def ray_ceiling(
    keys: np.ndarray,
    means: np.ndarray,
    origin: np.ndarray,
    *,
    voxel_m: float,
    reach_m: float,
    range_m: float,
) -> RayCeiling:
    """The ceiling of a scan's rays over the columns before their returns.

    Parameters
    ----------
    keys : (M,) int64 ndarray
        Voxel keys of the returns (the scan's voxels, those trusted to be real).
    means : (M, 3) float64 ndarray, m, world frame
        Their mean points (each a return's end).
    origin : (3,) float ndarray, m
        The sensor position during the scan.
    voxel_m : float
        Voxel edge, m; the step along each ray.
    reach_m : float
        How far back from its return (horizontally) each ray is followed, m.
    range_m : float
        Returns farther than this (horizontally) from the origin are not traced, m.

    Returns
    -------
    RayCeiling
    """
    if len(keys) == 0 or reach_m < voxel_m:
        return RayCeiling.none()
    d = means - origin
    dh = np.hypot(d[:, 0], d[:, 1])
    take = (dh >= 2 * voxel_m) & (dh <= range_m)
    if not take.any():
        return RayCeiling.none()
    d, dh, keys, p = d[take], dh[take], keys[take], means[take]
    ui, uj, _ = unpack_keys(keys)
    k_max = int(np.floor(reach_m / voxel_m + 1e-9))
    # steps back from the return, at most to one voxel short of the sensor
    steps = np.arange(1, k_max + 1, dtype=np.float32) * np.float32(voxel_m)  # (K,)
    back = steps[None, :] / dh.astype(np.float32)[:, None]  # fraction of the ray, (M, K)
    valid = back < 1.0 - voxel_m / np.maximum(dh, voxel_m)[:, None]
    x = (p[:, 0, None] - back * d[:, 0, None]).astype(np.float32)
    y = (p[:, 1, None] - back * d[:, 1, None]).astype(np.float32)
    z = (p[:, 2, None] - back * d[:, 2, None]).astype(np.float32)
    ci = np.floor(x / np.float32(voxel_m)).astype(np.int64)
    cj = np.floor(y / np.float32(voxel_m)).astype(np.int64)
    valid &= (ci != ui[:, None]) | (cj != uj[:, None])  # not the return's own column
    ci, cj, z = ci[valid], cj[valid], z[valid]
    if len(z) == 0:
        return RayCeiling.none()
    i0, j0 = int(ci.min()), int(cj.min())
    a, b = int(ci.max()) - i0 + 1, int(cj.max()) - j0 + 1
    flat = (ci - i0) * b + (cj - j0)
    ceiling = np.full(a * b, np.inf, dtype=np.float32)
    np.minimum.at(ceiling, flat, z)
    k0 = int(np.floor(origin[2] / voxel_m)) - LAYERS // 2
    zv = z / np.float32(voxel_m)
    k = np.floor(zv).astype(np.int64)
    layer = k - k0
    keep = (layer >= 0) & (layer < LAYERS)
    frac = np.minimum(np.floor(255.0 * (zv - k)), 254).astype(np.uint8)
    low = np.full(a * b * LAYERS, 255, dtype=np.uint8)
    np.minimum.at(low, flat[keep] * LAYERS + layer[keep], frac[keep])
    return RayCeiling(i0, j0, ceiling.reshape(a, b), k0, low.reshape(a, b, LAYERS), voxel_m)
