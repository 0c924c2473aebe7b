"""Where one scan's rays passed: the ceiling over each voxel column (beyond the paper).

A ray travels through free space from the sensor to its return. Followed back from a return towards
the sensor, one voxel edge at a time, it passes over the columns before the return at known heights.
The lowest such height over a column is the scan's **ceiling** there: nothing solid stands in that
column between the ground and the ceiling, or the ray would have ended on it. :func:`ray_ceiling`
traces a scan's rays into a :class:`RayCeiling`; what the evidence means for the database's points
(permeable points, what has left) is ``_rays.py``'s (``docs/method.md``, Section 3b).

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
_RETURNS = 2048  # returns per pass of ray_ceiling
_SAMPLES = 1 << 16  # ray samples per pass of below_in_voxel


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
    sample_pix : (S,) int32 ndarray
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
            0, 0, np.full((0, 0), np.inf, dtype=np.float32), np.zeros(0, np.int32), np.zeros(0, np.float32)
        )

    def _pix(self, i: np.ndarray, j: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        a, b = self.ceiling.shape
        ii, jj = np.asarray(i) - self.i0, np.asarray(j) - self.j0
        inside = (ii >= 0) & (ii < a) & (jj >= 0) & (jj < b)
        return np.where(inside, ii * b + jj, 0), inside

    def at(self, i: np.ndarray, j: np.ndarray) -> np.ndarray:
        """Ceiling of world columns (i, j); +inf outside the window. (N,) int -> (N,) float32."""
        flat, inside = self._pix(i, j)
        if self.ceiling.size == 0:  # no window (no evidence): every column is outside it
            return np.full(np.shape(flat), np.inf, dtype=np.float32)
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
        col_id = np.full(a * b, -1, dtype=np.int32)
        ucols, cinv = np.unique(flat[q], return_inverse=True)
        col_id[ucols] = np.arange(len(ucols), dtype=np.int32)
        kmin = np.full(len(ucols), np.iinfo(np.int64).max)
        kmax = np.full(len(ucols), np.iinfo(np.int64).min)
        np.minimum.at(kmin, cinv, k[q])
        np.maximum.at(kmax, cinv, k[q])
        span = kmax - kmin + 1
        base = np.concatenate([[0], np.cumsum(span)[:-1]])
        low = np.full(int(span.sum()), np.inf, dtype=np.float32)
        # samples in chunks: the temporaries stay in the cache
        for s in range(0, len(self.sample_z), _SAMPLES):
            sc = np.take(col_id, self.sample_pix[s : s + _SAMPLES])
            has = np.flatnonzero(sc >= 0)
            sc, sz = sc[has], self.sample_z[s : s + _SAMPLES][has]
            sk = np.floor(sz / np.float32(v)).astype(np.int64)
            lo_k = kmin[sc]
            ok = np.flatnonzero((sk >= lo_k) & (sk <= kmax[sc]))
            np.minimum.at(low, base[sc[ok]] + sk[ok] - lo_k[ok], sz[ok])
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
    take = np.flatnonzero((dh >= 2 * voxel_m) & (dh <= min(range_m, MAX_WINDOW_PX * voxel_m)))
    if len(take) == 0:
        return RayCeiling.none()
    d, dh, p = np.take(d, take, axis=0), np.take(dh, take), np.take(means, take, axis=0)
    ui, uj, _ = unpack_keys(np.take(keys, take))
    k_max = int(np.floor(reach_m / voxel_m + 1e-9))
    # The window: every sample lies within reach_m (k_max edges) of its return horizontally, so within
    # k_max + 1 columns of the return's own column. Known before tracing, it lets each chunk write its
    # samples' flat pixels while they are in the cache (int32: the window is at most ~2,100 columns wide).
    i0, j0 = int(ui.min()) - k_max - 1, int(uj.min()) - k_max - 1
    a, b = int(ui.max()) + k_max + 2 - i0, int(uj.max()) + k_max + 2 - j0
    # steps back from the return, at most to one voxel short of the sensor
    steps = np.arange(1, k_max + 1, dtype=np.float32) * np.float32(voxel_m)  # (K,)
    v32 = np.float32(voxel_m)
    parts_pix, parts_z = [], []
    # returns in chunks: the (returns, K) temporaries stay in the cache
    for s in range(0, len(dh), _RETURNS):
        e = slice(s, s + _RETURNS)
        dc, dhc, pc = d[e], dh[e], p[e]
        back = steps[None, :] / dhc.astype(np.float32)[:, None]  # fraction of the ray, (M, K)
        valid = back < 1.0 - voxel_m / np.maximum(dhc, voxel_m)[:, None]
        x = (pc[:, 0, None] - back * dc[:, 0, None]).astype(np.float32)
        ci = np.floor(x / v32).astype(np.int32)
        y = (pc[:, 1, None] - back * dc[:, 1, None]).astype(np.float32)
        cj = np.floor(y / v32).astype(np.int32)
        # not the return's own column: only the first step back can stay in it (a column's diagonal is
        # 1.41 voxel edges, the second step lies 2 edges from the return)
        valid[:, 0] &= (ci[:, 0] != ui[e]) | (cj[:, 0] != uj[e])
        ci -= np.int32(i0)
        ci *= np.int32(b)
        cj -= np.int32(j0)
        ci += cj  # the flat pixel
        z = (pc[:, 2, None] - back * dc[:, 2, None]).astype(np.float32)
        parts_pix.append(ci[valid])
        parts_z.append(z[valid])
    flat, z = np.concatenate(parts_pix), np.concatenate(parts_z)
    if len(z) == 0:
        return RayCeiling.none()
    ceiling = np.full(a * b, np.inf, dtype=np.float32)
    np.minimum.at(ceiling, flat, z)
    return RayCeiling(i0, j0, ceiling.reshape(a, b), flat, z, voxel_m)
