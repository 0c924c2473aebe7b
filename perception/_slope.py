"""Slope and roughness by PCA of a voxel neighbourhood, from summed per-voxel moments.

The neighbourhood of a query voxel is a discrete cylinder: the voxel columns whose centres lie
within the radius of the query's column, and in each the voxels at most ``kz`` layers
above or below the query's voxel. The covariance of the neighbours' mean points is exact: every
voxel contributes its moments (1, x, y, z, xx, xy, xz, yy, yz, zz) to a per-column table of
layers; for every layer the moments of the voxels within ``kz`` layers of it are a sum of
``2 kz + 1`` shifted slices of that table, and a sparse matrix with one entry per (query, disc
column) sums those in C (``scipy.sparse``). The cost is O(queries x columns in
the disc), independent of how many points the columns hold, and of the database size.

The smallest eigenvector of the covariance is the surface normal; the slope is its angle to the
vertical and the roughness the square root of the smallest eigenvalue (RMS distance to the plane).
Eigenpairs are in closed form (trigonometric solution of the characteristic cubic), vectorised.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp

__all__ = ["SlopeResult", "disc_offsets", "local_pca"]


@dataclass(frozen=True)
class SlopeResult:
    """Per-query result of :func:`local_pca`; (Q,) arrays.

    Attributes
    ----------
    slope_deg : float32, degrees
        Angle between the surface normal and the vertical; NaN where the neighbourhood is too small
        or line-like (see ``min_spread_m``).
    roughness : float32, m
        Square root of the smallest eigenvalue; NaN with too few neighbours.
    count : int64
        Number of neighbours.
    """

    slope_deg: np.ndarray
    roughness: np.ndarray
    count: np.ndarray


def disc_offsets(radius: float) -> np.ndarray:
    """Column offsets (d0, d1) with d0^2 + d1^2 <= radius^2 (radius in columns); (K, 2) int64."""
    r = int(np.floor(radius + 1e-9))
    d0, d1 = np.mgrid[-r : r + 1, -r : r + 1]
    inside = d0 * d0 + d1 * d1 <= radius * radius + 1e-9
    return np.stack([d0[inside], d1[inside]], axis=1).astype(np.int64)


def _moments(xyz: np.ndarray) -> np.ndarray:
    """(N, 3) -> (N, 10) moments 1, x, y, z, xx, xy, xz, yy, yz, zz."""
    x, y, z = xyz[:, 0], xyz[:, 1], xyz[:, 2]
    return np.stack([np.ones_like(x), x, y, z, x * x, x * y, x * z, y * y, y * z, z * z], axis=1)


def local_pca(
    e_pix: np.ndarray,
    e_iz: np.ndarray,
    e_xyz: np.ndarray,
    q_pix: np.ndarray,
    q_iz: np.ndarray,
    *,
    n_pix: int,
    offsets: np.ndarray,
    kz: int,
    min_neighbours: int,
    min_spread_m: float,
) -> SlopeResult:
    """PCA slope of each query from the neighbour candidates ``e``.

    Parameters
    ----------
    e_pix : (E,) int64 ndarray
        Flat pixel (column) index of each neighbour candidate, non-decreasing.
    e_iz : (E,) int64 ndarray
        Voxel layer of each candidate, ascending within a pixel.
    e_xyz : (E, 3) float64 ndarray, m
        Mean points of the candidates.
    q_pix, q_iz : (Q,) int64 ndarray
        Pixel and layer of each query voxel; ``q_pix + offsets`` must stay in ``[0, n_pix)``.
    n_pix : int
        Number of pixels of the flat image.
    offsets : (K,) int64 ndarray
        Flat pixel offsets of the neighbourhood disc.
    kz : int
        Layers above and below the query's.
    min_neighbours : int
        Fewer neighbours give NaN.
    min_spread_m : float, m
        Line-like neighbourhoods (middle eigenvalue below ``min_spread_m**2``) give NaN, or the
        line's inclination when it is steeper than 45 degrees.

    Returns
    -------
    SlopeResult
    """
    nq = len(q_pix)
    if nq == 0:
        empty = np.zeros(0, dtype=np.float32)
        return SlopeResult(empty, empty.copy(), np.zeros(0, dtype=np.int64))
    ne = len(e_pix)
    if ne == 0:
        nan = np.full(nq, np.nan, dtype=np.float32)
        return SlopeResult(nan, nan.copy(), np.zeros(nq, dtype=np.int64))
    # Columns of the candidates. Column c gets one slot per layer from zmin[c] - kz to zmax[c] + kz
    # (kz empty layers padding each end), after kz + 1 leading zero slots (slot 0: "no column").
    first = np.flatnonzero(np.r_[True, e_pix[1:] != e_pix[:-1]])
    last = np.r_[first[1:], ne] - 1
    zmin, zmax = e_iz[first], e_iz[last]
    length = zmax - zmin + 1 + 2 * kz
    base = kz + 1 + np.cumsum(length) - length
    n_slots = int(base[-1] + length[-1])
    z_ref = int(q_iz.min())  # query layers relative to it are >= 0
    if n_slots + int(zmax.max()) + abs(int(zmin.min()) - z_ref) + 2 * kz >= 2**31:
        raise ValueError("slope neighbourhood window too large")
    table = np.zeros((n_pix, 3), dtype=np.int32)  # per pixel: start, first slot, last slot
    table[e_pix[first]] = np.stack([base + kz - (zmin - z_ref), base, base + length - 1], axis=1)
    e_col = np.repeat(np.arange(len(first)), last - first + 1)
    # per slot, the moments summed over the layers within kz of it: 2 kz + 1 shifted slices (the
    # padding keeps every window inside its own column)
    ref = e_xyz[ne // 2]  # any nearby point keeps the moments small (no cancellation)
    padded = np.zeros((n_slots + 2 * kz, 10))
    padded[kz + base[e_col] + kz + (e_iz - zmin[e_col])] = _moments(e_xyz - ref)
    window = padded[:n_slots].copy()
    for j in range(1, 2 * kz + 1):
        window += padded[j : j + n_slots]
    # for every (query, disc column): the window sum at the query's layer, if in the column's range
    nb = (q_pix.astype(np.int32)[:, None] + offsets.astype(np.int32)[None, :]).ravel()
    cell = np.take(table, nb, axis=0)  # one row gather (much faster than three 1-D ones)
    idx = cell[:, 0] + np.repeat((q_iz - z_ref).astype(np.int32), len(offsets))
    # first <= idx <= last as one unsigned comparison: idx - first wraps round when below first
    inside = (idx - cell[:, 1]).view(np.uint32) <= (cell[:, 2] - cell[:, 1]).view(np.uint32)
    idx = np.where(inside, idx, 0)
    k = len(offsets)
    indptr = np.arange(0, nq * k + 1, k, dtype=np.int32)
    s = sp.csr_matrix((np.ones(nq * k), idx, indptr), shape=(nq, n_slots)) @ window
    return _pca_from_moments(s, min_neighbours=min_neighbours, min_spread_m=min_spread_m)


def _pca_from_moments(s: np.ndarray, *, min_neighbours: int, min_spread_m: float) -> SlopeResult:
    """Slope and roughness from summed moments (Q, 10)."""
    n = np.rint(s[:, 0]).astype(np.int64)
    inv = 1.0 / np.maximum(s[:, 0], 1.0)
    mx, my, mz = s[:, 1] * inv, s[:, 2] * inv, s[:, 3] * inv
    cxx = s[:, 4] * inv - mx * mx
    cxy = s[:, 5] * inv - mx * my
    cxz = s[:, 6] * inv - mx * mz
    cyy = s[:, 7] * inv - my * my
    cyz = s[:, 8] * inv - my * mz
    czz = s[:, 9] * inv - mz * mz
    lam_max, lam_mid, lam_min = _eigenvalues(cxx, cxy, cxz, cyy, cyz, czz)
    normal_z = _eigenvector_z(cxx, cxy, cxz, cyy, cyz, czz, lam_min)
    slope = np.degrees(np.arccos(np.clip(np.abs(normal_z), 0.0, 1.0)))
    enough = n >= min_neighbours
    line = lam_mid < min_spread_m**2  # a line (one ring, a pole) has no plane ...
    slope[line] = np.nan
    steep = np.flatnonzero(line & enough & (lam_max >= min_spread_m**2))
    if len(steep):  # ... but a steep one (pole, trunk, thin wall) is a vertical surface
        c = [v[steep] for v in (cxx, cxy, cxz, cyy, cyz, czz)]
        line_z = _eigenvector_z(*c, lam_max[steep])
        incline = np.degrees(np.arcsin(np.clip(np.abs(line_z), 0.0, 1.0)))
        slope[steep] = np.where(incline > 45.0, incline, np.nan)
    slope = np.where(enough, slope, np.nan)
    rough = np.where(enough, np.sqrt(np.maximum(lam_min, 0.0)), np.nan)
    return SlopeResult(slope.astype(np.float32), rough.astype(np.float32), n)


def _eigenvalues(a, d, e, b, f, c):
    """Eigenvalues (largest, middle, smallest) of the symmetric [[a, d, e], [d, b, f], [e, f, c]]."""
    q = (a + b + c) / 3.0
    p1 = d * d + e * e + f * f
    p2 = (a - q) ** 2 + (b - q) ** 2 + (c - q) ** 2 + 2.0 * p1
    p = np.sqrt(np.maximum(p2, 0.0) / 6.0)
    safe = p > 1e-30
    pinv = np.where(safe, 1.0 / np.where(safe, p, 1.0), 0.0)
    ba, bb, bc = (a - q) * pinv, (b - q) * pinv, (c - q) * pinv
    bd, be, bf = d * pinv, e * pinv, f * pinv
    det = ba * (bb * bc - bf * bf) - bd * (bd * bc - bf * be) + be * (bd * bf - bb * be)
    phi = np.arccos(np.clip(det / 2.0, -1.0, 1.0)) / 3.0
    lam_max = q + 2.0 * p * np.cos(phi)
    lam_min = q + 2.0 * p * np.cos(phi + 2.0 * np.pi / 3.0)
    lam_mid = 3.0 * q - lam_max - lam_min
    return lam_max, lam_mid, lam_min


def _eigenvector_z(a, d, e, b, f, c, lam):
    """z component of the unit eigenvector of eigenvalue ``lam``.

    The eigenvector is the cross product of two rows of ``A - lam I`` (rank 2 for a simple
    eigenvalue); of the three row pairs the one with the largest cross product is the best
    conditioned.
    """
    a, b, c = a - lam, b - lam, c - lam
    # r0 = (a, d, e), r1 = (d, b, f), r2 = (e, f, c)
    x01, y01, z01 = d * f - e * b, e * d - a * f, a * b - d * d
    x02, y02, z02 = d * c - e * f, e * e - a * c, a * f - d * e
    x12, y12, z12 = b * c - f * f, f * e - d * c, d * f - b * e
    n01 = x01 * x01 + y01 * y01 + z01 * z01
    n02 = x02 * x02 + y02 * y02 + z02 * z02
    n12 = x12 * x12 + y12 * y12 + z12 * z12
    vz = np.where(n01 >= n02, z01, z02)
    nv = np.maximum(n01, n02)
    vz = np.where(n12 > nv, z12, vz)
    nv = np.maximum(nv, n12)
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where(nv > 0, vz / np.sqrt(np.where(nv > 0, nv, 1.0)), 1.0)
