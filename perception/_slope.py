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

Before a normal counts, the neighbourhood must be a plane (the paper's "two eigenvalues
significantly higher than the third"): enough points, not a line, a horizontal footprint that is
not a strip, and thin. Sparse LiDAR rings fail that at a small radius (one ring, or a ring and a few
points of grass, fit a plane at any tilt about the ring), so :func:`adaptive_pca` tries a grown disc
for them, summed over world-aligned blocks of columns so that it costs about what the first disc
costs; what no disc makes a plane has slope NaN (unknown) and, as its roughness, the RMS spread of
its heights. ``docs/method.md`` (Section 4) gives the rules, their thresholds and the measurements.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass
from itertools import pairwise

import cv2
import numpy as np
import scipy.sparse as sp

__all__ = [
    "Candidates",
    "SlopeResult",
    "adaptive_pca",
    "adaptive_pca_from",
    "disc_offsets",
    "level_reach_px",
    "local_pca",
]

#: ``candidates(todo, reach_px) -> (e_ij, e_iz, e_xyz)``: the neighbour candidates (as
#: :func:`adaptive_pca` takes them, sorted by column then layer) in at least every column within
#: ``reach_px`` columns along each axis of the queries ``todo`` ((T,) indices into the queries).
Candidates = Callable[[np.ndarray, int], tuple[np.ndarray, np.ndarray, np.ndarray]]


@dataclass(frozen=True)
class SlopeResult:
    """Per-query result of :func:`local_pca`; (Q,) arrays.

    Attributes
    ----------
    slope_deg : float32, degrees
        Angle between the surface normal and the vertical; NaN where the neighbourhood is too small
        or line-like (see ``min_spread_m``).
    roughness : float32, m
        RMS distance to the plane (square root of the smallest eigenvalue); where the slope is NaN
        (no plane) the RMS spread of the neighbours' heights instead (a step of height h between
        two equal halves gives h / 2). NaN with too few neighbours.
    count : int64
        Number of neighbours.
    level : int8
        Index of the disc (in ``offsets``) that decided the slope; -1 where none did (slope NaN).
    """

    slope_deg: np.ndarray
    roughness: np.ndarray
    count: np.ndarray
    level: np.ndarray


@dataclass(frozen=True)
class PlaneTest:
    """When a neighbourhood's PCA gives a slope: the paper's "two eigenvalues significantly higher
    than the third" as four tests (``docs/method.md``, Section 4).

    Attributes
    ----------
    min_neighbours : int
        Fewer neighbours: no slope (NaN).
    min_spread_m : float, m
        Line-like neighbourhoods (middle eigenvalue below ``min_spread_m**2``) have no slope, except
        lines steeper than 45 degrees (poles, trunks), whose slope is the line's inclination.
    max_plane_ratio : float
        Largest ``lam_min / lam_mid`` of a plane: a thicker neighbourhood (clutter, a ring plus a
        few points above it) has no well-defined normal, so no slope. ``inf``: no test.
    min_plane_aspect : float
        Smallest ratio of the two eigenvalues of the neighbours' horizontal (x, y) covariance: the
        ground is a height field, its neighbourhood covers two horizontal directions. A strip (one
        ring and a few points of the next, or of grass beside or above it) is ill-conditioned: a
        plane through the ring fits at any tilt. 0: no test.
    """

    min_neighbours: int
    min_spread_m: float
    max_plane_ratio: float = np.inf
    min_plane_aspect: float = 0.0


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
    plane: PlaneTest,
) -> SlopeResult:
    """PCA slope of each query from the neighbour candidates ``e`` over one disc of columns.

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
    plane : PlaneTest
        When the neighbourhood gives a slope.

    Returns
    -------
    SlopeResult
        ``level`` 0 where a slope was found, -1 where not.
    """
    nq = len(q_pix)
    if nq == 0 or len(e_pix) == 0:
        return _undecided(nq)
    ref = e_xyz[len(e_xyz) // 2]  # any nearby point keeps the moments small (no cancellation)
    table = _MomentTable(e_pix, e_iz, _moments(e_xyz - ref), q_iz, n_pix=n_pix, kz=kz)
    res, _ = _pca_from_moments(
        table.sum(q_pix, q_iz, np.asarray(offsets)),
        plane=plane,
    )
    return res


def adaptive_pca(
    e_ij: np.ndarray,
    e_iz: np.ndarray,
    e_xyz: np.ndarray,
    q_ij: np.ndarray,
    q_iz: np.ndarray,
    *,
    radii_px: Sequence[float],
    kz: int,
    plane: PlaneTest,
    grow: np.ndarray | None = None,
) -> SlopeResult:
    """PCA slope over a disc that grows where it holds no plane.

    The first disc (``radii_px[0]`` columns) is exact, as :func:`local_pca`. Queries it leaves
    undecided (too few neighbours, a line, a neighbourhood thicker than a plane) try the next radius,
    and so on; the first that decides wins. A grown disc of radius ``r`` is summed over
    world-aligned blocks of ``f x f`` columns, ``f = round(r / radii_px[0])``: the blocks whose
    centres lie within ``radii_px[0]`` blocks of the query's block. So every level costs about the
    same as the first, and the neighbourhood of radius r is approximate by up to one block.

    Parameters
    ----------
    e_ij : (E, 2) int64 ndarray
        World column indices (i, j) of the neighbour candidates; sorted with ``e_iz`` by (i, j, iz).
    e_iz : (E,) int64 ndarray
        Voxel layer of each candidate.
    e_xyz : (E, 3) float64 ndarray, m
        Mean points of the candidates.
    q_ij : (Q, 2) int64 ndarray; q_iz : (Q,) int64 ndarray
        World column and layer of each query voxel.
    radii_px : sequence of float
        Disc radii in columns, increasing; a grown radius should be an integer multiple of the first
        (the multiple is the block size).
    kz : int
        Layers above and below the query's, the same at every radius.
    plane : PlaneTest
        When the neighbourhood gives a slope, at every radius.
    grow : (Q,) bool ndarray, optional
        Queries that may try the larger discs (default all); the others stop after the first.

    Returns
    -------
    SlopeResult
        Slope, roughness, count and level from the first radius that decides each query; queries
        none decides get slope NaN, level -1, and the first radius's roughness (NaN with too few
        neighbours) and count.
    """
    return adaptive_pca_from(
        lambda todo, reach_px: (e_ij, e_iz, e_xyz),
        q_ij,
        q_iz,
        radii_px=radii_px,
        kz=kz,
        plane=plane,
        grow=grow,
    )


def level_reach_px(radii_px: Sequence[float]) -> tuple[int, ...]:
    """Per disc of :func:`adaptive_pca`: columns (along either axis) from a query to the farthest
    column that disc reads, at least 1 (a grown disc reads whole blocks of ``f`` columns)."""
    radii = [float(r) for r in radii_px]
    out = [max(1, int(np.floor(radii[0] + 1e-9)))]
    for r in radii[1:]:
        f = max(1, round(r / radii[0]))
        out.append(max(out[-1], int(np.floor(r / f + 1e-9)) * f + f - 1))
    return tuple(out)


def adaptive_pca_from(
    candidates: Candidates,
    q_ij: np.ndarray,
    q_iz: np.ndarray,
    *,
    radii_px: Sequence[float],
    kz: int,
    plane: PlaneTest,
    grow: np.ndarray | None = None,
) -> SlopeResult:
    """:func:`adaptive_pca` with the candidates asked for per disc: only those within the disc's
    reach (:func:`level_reach_px`) of the queries still undecided, so that the few queries a grown
    disc serves do not make every query's neighbourhood that wide. A candidate no disc reads
    changes no sum, so the result is :func:`adaptive_pca`'s over all candidates (up to the
    rounding of the moments, taken about a point of the first disc's candidates).
    """
    radii = [float(r) for r in radii_px]
    if not radii or any(b < a for a, b in pairwise(radii)) or radii[0] <= 0:
        raise ValueError(f"adaptive_pca: radii_px must be positive and increasing, got {radii}")
    nq = len(q_iz)
    if nq == 0:
        return _undecided(nq)
    reach = level_reach_px(radii)
    slope = np.full(nq, np.nan, dtype=np.float32)
    rough = np.full(nq, np.nan, dtype=np.float32)
    count = np.zeros(nq, dtype=np.int64)
    level = np.full(nq, -1, dtype=np.int8)
    todo = np.arange(nq)
    ref = None  # any nearby point keeps the moments small (no cancellation); one for every disc
    for lv, r in enumerate(radii):
        f = 1 if lv == 0 else max(1, round(r / radii[0]))
        e_ij, e_iz, e_xyz = candidates(todo, reach[lv])
        if len(e_iz) == 0:
            s = np.zeros((len(todo), 10))
        else:
            if ref is None:
                ref = e_xyz[len(e_xyz) // 2]
            mom = _moments(e_xyz - ref)
            s = _block_sums(
                e_ij, e_iz, mom, np.take(q_ij, todo, axis=0), q_iz[todo], f=f, radius=r / f, kz=kz
            )
        res, decided = _pca_from_moments(
            s,
            plane=plane,
        )
        keep = decided if lv else np.ones(len(todo), dtype=bool)  # the first radius sets every default
        slope[todo[keep]] = res.slope_deg[keep]
        rough[todo[keep]], count[todo[keep]] = res.roughness[keep], res.count[keep]
        level[todo[decided]] = lv
        todo = todo[~decided]
        if lv == 0 and grow is not None:
            todo = todo[grow[todo]]
        if len(todo) == 0:
            break
    return SlopeResult(slope, rough, count, level)


def _undecided(nq: int) -> SlopeResult:
    nan = np.full(nq, np.nan, dtype=np.float32)
    return SlopeResult(nan, nan.copy(), np.zeros(nq, dtype=np.int64), np.full(nq, -1, dtype=np.int8))


def _block_sums(e_ij, e_iz, mom, q_ij, q_iz, *, f: int, radius: float, kz: int) -> np.ndarray:
    """(Q, 10) moments of the candidates in the blocks (f x f columns) within ``radius`` blocks.

    Voxels no query's disc and layers reach are left out; a block's voxels of one layer are summed.
    """
    # block indices per axis (1-D: numpy reduces and gathers the rows of an (N, 2) array several
    # times slower than a column)
    ei, ej = np.floor_divide(e_ij[:, 0], f), np.floor_divide(e_ij[:, 1], f)
    qi, qj = np.floor_divide(q_ij[:, 0], f), np.floor_divide(q_ij[:, 1], f)
    pad = int(np.floor(radius + 1e-9)) + 1
    lo = (min(int(ei.min()), int(qi.min())) - pad, min(int(ej.min()), int(qj.min())) - pad)
    width = int(max(ej.max(), qj.max()) - lo[1] + 1 + pad)
    height = int(max(ei.max(), qi.max()) - lo[0] + 1 + pad)
    e_pix = (ei - lo[0]) * width + (ej - lo[1])
    q_pix = (qi - lo[0]) * width + (qj - lo[1])
    d = disc_offsets(radius)
    offsets = d[:, 0] * width + d[:, 1]
    if f > 1:
        # only the voxels some query's disc and layers reach (the grown disc serves the ground, not
        # the trees above it): per block the lowest and highest query layer whose disc covers it ...
        kernel = np.zeros((2 * pad - 1, 2 * pad - 1), np.uint8)
        kernel[d[:, 0] + pad - 1, d[:, 1] + pad - 1] = 1
        z_lo = np.full(height * width, np.inf, dtype=np.float32)
        z_hi = np.full(height * width, -np.inf, dtype=np.float32)
        np.minimum.at(z_lo, q_pix, q_iz.astype(np.float32))
        np.maximum.at(z_hi, q_pix, q_iz.astype(np.float32))
        z_lo = cv2.erode(
            z_lo.reshape(height, width), kernel, borderType=cv2.BORDER_CONSTANT, borderValue=np.inf
        )
        z_hi = cv2.dilate(
            z_hi.reshape(height, width), kernel, borderType=cv2.BORDER_CONSTANT, borderValue=-np.inf
        )
        sel = np.flatnonzero((e_iz >= z_lo.ravel()[e_pix] - kz) & (e_iz <= z_hi.ravel()[e_pix] + kz))
        if len(sel) == 0:
            return np.zeros((len(q_iz), 10))
        e_pix, e_iz, mom = e_pix[sel], e_iz[sel], np.take(mom, sel, axis=0)
        # ... and the voxels of a block's layer summed, sorted by block then layer
        key = e_pix * (int(e_iz.max() - e_iz.min()) + 1) + (e_iz - e_iz.min())
        order = np.argsort(key, kind="stable")
        key = key[order]
        first = np.flatnonzero(np.r_[True, key[1:] != key[:-1]])
        mom = np.add.reduceat(np.take(mom, order, axis=0), first, axis=0)
        e_pix, e_iz = e_pix[order][first], e_iz[order][first]
    return _MomentTable(e_pix, e_iz, mom, q_iz, n_pix=height * width, kz=kz).sum(q_pix, q_iz, offsets)


class _MomentTable:
    """Per-slot moments of the candidates, each summed over the ``kz`` layers either side.

    Column c gets one slot per layer from ``zmin[c] - kz`` to ``zmax[c] + kz`` (kz empty layers
    padding each end), after ``kz + 1`` leading zero slots (slot 0: "no column"). Candidates are
    unique per (pixel, layer), sorted by pixel then layer.
    """

    def __init__(self, e_pix, e_iz, mom, q_iz, *, n_pix: int, kz: int) -> None:
        ne = len(e_pix)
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
        padded = np.zeros((n_slots + 2 * kz, 10))
        padded[kz + base[e_col] + kz + (e_iz - zmin[e_col])] = mom
        window = padded[:n_slots].copy()
        for j in range(1, 2 * kz + 1):
            window += padded[j : j + n_slots]
        self.table, self.window, self.z_ref, self.n_slots = table, window, z_ref, n_slots

    def sum(self, q_pix: np.ndarray, q_iz: np.ndarray, offsets: np.ndarray) -> np.ndarray:
        """(Q, 10) moments over the disc ``offsets`` (flat) and ``kz`` layers of each query."""
        nq, k = len(q_pix), len(offsets)
        # for every (query, disc column): the window sum at the query's layer, if in the column's range
        nb = (q_pix.astype(np.int32)[:, None] + offsets.astype(np.int32)[None, :]).ravel()
        cell = np.take(self.table, nb, axis=0)  # one row gather (much faster than three 1-D ones)
        idx = cell[:, 0] + np.repeat((q_iz - self.z_ref).astype(np.int32), k)
        # first <= idx <= last as one unsigned comparison: idx - first wraps round when below first
        inside = (idx - cell[:, 1]).view(np.uint32) <= (cell[:, 2] - cell[:, 1]).view(np.uint32)
        idx = np.where(inside, idx, 0)
        indptr = np.arange(0, nq * k + 1, k, dtype=np.int32)
        return sp.csr_matrix((np.ones(nq * k), idx, indptr), shape=(nq, self.n_slots)) @ self.window


def _pca_from_moments(
    s: np.ndarray,
    *,
    plane: PlaneTest,
) -> tuple[SlopeResult, np.ndarray]:
    """Slope and roughness from summed moments (Q, 10), and which queries they decide ((Q,) bool).

    Decided (``plane``): enough neighbours and either a plane (middle eigenvalue >=
    ``min_spread_m**2``, a horizontal footprint whose narrow axis is at least ``min_plane_aspect`` of
    its wide one (in variance), ``lam_min <= max_plane_ratio * lam_mid``) or a line steeper than 45
    degrees.
    """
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
    enough = n >= plane.min_neighbours
    line = lam_mid < plane.min_spread_m**2  # a line (one ring, a pole) has no plane ...
    is_plane = enough & ~line
    if plane.min_plane_aspect > 0:  # ... nor a strip (a ring and a few points off it: the fit tilts about it)
        half_tr, det = 0.5 * (cxx + cyy), cxx * cyy - cxy * cxy  # the horizontal (x, y) covariance
        root = np.sqrt(np.maximum(half_tr * half_tr - det, 0.0))
        is_plane &= half_tr - root >= plane.min_plane_aspect * (half_tr + root)
    if np.isfinite(plane.max_plane_ratio):  # ... nor a thick blob
        is_plane &= lam_min <= plane.max_plane_ratio * lam_mid
    slope[~is_plane] = np.nan
    steep = np.flatnonzero(line & enough & (lam_max >= plane.min_spread_m**2))
    if len(steep):  # ... but a steep line (pole, trunk, thin wall) is a vertical surface
        c = [v[steep] for v in (cxx, cxy, cxz, cyy, cyz, czz)]
        line_z = _eigenvector_z(*c, lam_max[steep])
        incline = np.degrees(np.arcsin(np.clip(np.abs(line_z), 0.0, 1.0)))
        slope[steep] = np.where(incline > 45.0, incline, np.nan)
    decided = np.isfinite(slope)
    # RMS distance to the plane; without one, the RMS height spread (a step h between two halves: h / 2)
    rough = np.sqrt(np.maximum(np.where(decided, lam_min, czz), 0.0))
    rough = np.where(enough, rough, np.nan)
    level = np.where(decided, 0, -1).astype(np.int8)
    result = SlopeResult(slope.astype(np.float32), rough.astype(np.float32), n, level)
    return result, decided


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
