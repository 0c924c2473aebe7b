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
- **What leaves.** A solid surface point that a scan's ray passes below, or a transparent one that
  a ray passes *through* (its own voxel, lower than the point), *without hitting it* has a miss (a
  solid face's voxel is crossed in front of the face by rays that miss it, so that is no evidence
  for a solid point); after ``clear_misses`` scans in a row with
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

__all__ = ["MAX_WINDOW_PX", "RayCeiling", "ray_ceiling"]

#: Largest half-width of the traced window, columns: returns farther from the sensor (horizontally)
#: are not traced (1024 columns: 102 m at 0.1 m voxels), so a tiny voxel cannot ask for a huge image.
MAX_WINDOW_PX = 1024


@dataclass(frozen=True)
class RayCeiling:
    """Where the rays of one scan passed, over the columns of a window.

    Attributes
    ----------
    i0, j0 : int
        World column index of pixel (0, 0).
    ceiling : (A, B) float32 ndarray, m
        Lowest height at which a ray of the scan passed over the column on its way to a return in
        another column; +inf where none did.
    sample_pix : (S,) int64 ndarray
        Flat pixel of every ray sample (one per column a ray crossed, one voxel edge apart).
    sample_z : (S,) float32 ndarray, m
        The ray's height there.
    voxel_m : float
    """

    i0: int
    j0: int
    ceiling: np.ndarray
    sample_pix: np.ndarray
    sample_z: np.ndarray
    voxel_m: float = 0.1

    @classmethod
    def none(cls) -> RayCeiling:
        """No evidence (no origin, no traceable return)."""
        return cls(
            0, 0, np.full((0, 0), np.inf, dtype=np.float32), np.zeros(0, np.int64), np.zeros(0, np.float32)
        )

    def _pix(self, i: np.ndarray, j: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        a, b = self.ceiling.shape
        ii, jj = np.asarray(i) - self.i0, np.asarray(j) - self.j0
        inside = (ii >= 0) & (ii < a) & (jj >= 0) & (jj < b)
        return np.where(inside, ii * b + jj, 0), inside

    def at(self, i: np.ndarray, j: np.ndarray) -> np.ndarray:
        """Ceiling of world columns (i, j); +inf outside the window. (N,) int -> (N,) float32."""
        flat, inside = self._pix(i, j)
        return np.where(inside, self.ceiling.ravel()[flat], np.inf).astype(np.float32)

    def below_in_voxel(self, i: np.ndarray, j: np.ndarray, z: np.ndarray, margin_m: float) -> np.ndarray:
        """Whether a ray passed through the voxel of each point (i, j, z) at least ``margin_m`` below
        the point; (N,) -> (N,) bool.

        The points' voxels are laid out in a slot table (per column one slot per layer between its
        lowest and highest point) and every ray sample in one of them lowers that slot's minimum:
        memory grows with the points asked about, not with the window.
        """
        n = len(z)
        out = np.zeros(n, dtype=bool)
        if n == 0 or len(self.sample_z) == 0:
            return out
        v = self.voxel_m
        flat, inside = self._pix(i, j)
        k = np.floor(np.asarray(z) / v).astype(np.int64)
        q = np.flatnonzero(inside)
        if len(q) == 0:
            return out
        a, b = self.ceiling.shape
        col_id = np.full(a * b, -1, dtype=np.int64)
        ucols, cinv = np.unique(flat[q], return_inverse=True)
        col_id[ucols] = np.arange(len(ucols))
        kmin = np.full(len(ucols), np.iinfo(np.int64).max)
        kmax = np.full(len(ucols), np.iinfo(np.int64).min)
        np.minimum.at(kmin, cinv, k[q])
        np.maximum.at(kmax, cinv, k[q])
        span = kmax - kmin + 1
        base = np.concatenate([[0], np.cumsum(span)[:-1]])
        low = np.full(int(span.sum()), np.inf, dtype=np.float32)
        sc = col_id[self.sample_pix]
        has = sc >= 0
        sc, sz = sc[has], self.sample_z[has]
        sk = np.floor(sz / np.float32(v)).astype(np.int64)
        ok = (sk >= kmin[sc]) & (sk <= kmax[sc])
        np.minimum.at(low, base[sc[ok]] + sk[ok] - kmin[sc[ok]], sz[ok])
        slot = base[cinv] + k[q] - kmin[cinv]
        out[q] = low[slot] < np.asarray(z)[q] - margin_m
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
    take = (dh >= 2 * voxel_m) & (dh <= min(range_m, MAX_WINDOW_PX * voxel_m))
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
    return RayCeiling(i0, j0, ceiling.reshape(a, b), flat, z, voxel_m)
