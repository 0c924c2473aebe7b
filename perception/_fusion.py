"""Voxelisation of a scan and its fusion with the persistent database (the paper's Section 3.2).

Voxels are world-aligned: voxel ``(i, j, k)`` covers ``[i*v, (i+1)*v) x [j*v, (j+1)*v) x [k*v, (k+1)*v)``.
Each voxel has one int64 key, ``(i + 2^20) << 42 | (j + 2^20) << 21 | (k + 2^20)``, so that sorting
keys sorts voxels by column (i, j) and bottom-up within a column; ``key >> 21`` is the column key.

Fusion sorts every scan voxel into one of the paper's four cases: *new* (not in the database),
*old* (in the database, not in this scan), *same* (in both, mean points within
``change_threshold_m``: the stored point and its analysis are kept) and *changed* (in both, farther
apart: the new mean point replaces the stored one and is re-analysed).

Before fusion, :func:`noise_voxels` finds the scan voxels that are no new surface but range noise of
a known one: absent from the database, with a measured, level surface voxel straight above or below
whose stored point lies within ``AnalysisParams.noise_tolerance_m`` of their mean point's height (a surface near
a horizontal voxel boundary puts part of its noisy returns across it). The analyser leaves their
returns out (:meth:`VoxelScan.subset`), as it would a dropout.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ._errors import InputError

__all__ = [
    "KEY_BITS",
    "KEY_OFFSET",
    "FusionResult",
    "VoxelScan",
    "column_keys",
    "fuse",
    "noise_voxels",
    "pack_keys",
    "unpack_keys",
    "voxelise",
]

KEY_BITS = 21
KEY_OFFSET = 1 << (KEY_BITS - 1)
_MASK = (1 << KEY_BITS) - 1
# The steepest known surface whose range noise :func:`noise_voxels` recognises, degrees: a face (a
# wall, a ditch's side, an obstacle) has voxels above and below that are the face itself, not its
# noise, so a new one there stays new.
_LEVEL_DEG = 30.0


def pack_keys(ijk: np.ndarray) -> np.ndarray:
    """Voxel keys of integer voxel indices; (N, 3) int64 -> (N,) int64."""
    ijk = np.asarray(ijk, dtype=np.int64) + KEY_OFFSET
    return (ijk[:, 0] << (2 * KEY_BITS)) | (ijk[:, 1] << KEY_BITS) | ijk[:, 2]


def unpack_keys(keys: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Voxel indices ``(i, j, k)`` of keys; three (N,) int64 arrays."""
    keys = np.asarray(keys, dtype=np.int64)
    i = (keys >> (2 * KEY_BITS)) - KEY_OFFSET
    j = ((keys >> KEY_BITS) & _MASK) - KEY_OFFSET
    k = (keys & _MASK) - KEY_OFFSET
    return i, j, k


def column_keys(keys: np.ndarray) -> np.ndarray:
    """Column key (the voxel key without its height bits) of each voxel key."""
    return np.asarray(keys, dtype=np.int64) >> KEY_BITS


@dataclass(frozen=True)
class VoxelScan:
    """One scan after voxelisation.

    Attributes
    ----------
    keys : (M,) int64 ndarray
        Voxel keys, sorted and unique.
    means : (M, 3) float64 ndarray
        Mean point of the scan's points in each voxel, m.
    counts : (M,) int64 ndarray
        Number of points in each voxel.
    inverse : (N,) int64 ndarray
        Voxel (row of ``keys``) of each input point (empty when not asked for).
    """

    keys: np.ndarray
    means: np.ndarray
    counts: np.ndarray
    inverse: np.ndarray

    def __len__(self) -> int:
        return len(self.keys)

    def subset(self, keep: np.ndarray) -> tuple[VoxelScan, np.ndarray | None]:
        """The scan without the voxels where ``keep`` ((M,) bool) is False, and the (N,) bool mask of
        the points kept (None when ``inverse`` is empty)."""
        if len(self.inverse) == 0:
            return VoxelScan(self.keys[keep], self.means[keep], self.counts[keep], self.inverse), None
        points = keep[self.inverse]
        new_index = np.cumsum(keep) - 1
        inverse = new_index[self.inverse[points]]
        return VoxelScan(self.keys[keep], self.means[keep], self.counts[keep], inverse), points


def voxelise(points: np.ndarray, voxel_m: float, *, inverse: bool = True) -> VoxelScan:
    """Mean point per world-aligned voxel.

    Parameters
    ----------
    points : (N, 3) float64 ndarray, m
        Finite points.
    voxel_m : float
        Voxel edge, m.
    inverse : bool
        Also compute the voxel of each point (else ``VoxelScan.inverse`` is empty).

    Returns
    -------
    VoxelScan

    Raises
    ------
    InputError
        When a point lies beyond the key range (about +-2^20 voxels from the origin).
    """
    n = len(points)
    if n == 0:
        empty = np.zeros(0, dtype=np.int64)
        return VoxelScan(empty, np.zeros((0, 3)), empty.copy(), empty.copy())
    inv_v = 1.0 / voxel_m
    # per-axis 1-D arrays: reductions over one axis are several times faster than over the rows of
    # an (N, 3) array. Coordinates too large for int64 cast to its minimum (checked just below).
    with np.errstate(invalid="ignore", over="ignore"):
        ijk = [np.floor(points[:, c] * inv_v).astype(np.int64) for c in range(3)]
    lo = [int(a.min()) for a in ijk]
    hi = [int(a.max()) for a in ijk]
    if min(lo) < -KEY_OFFSET or max(hi) >= KEY_OFFSET:
        reach = float(np.abs(points).max())
        raise InputError(
            f"points reach {reach:.6g} m from the origin, beyond the voxel grid's range of "
            f"+-{KEY_OFFSET * voxel_m:.6g} m at voxel_m = {voxel_m}; move the frame origin closer"
        )
    order, sorted_local = _sort_points(ijk, lo, [b - a + 1 for a, b in zip(lo, hi, strict=True)])
    first = np.empty(n, dtype=bool)
    first[0] = True
    np.not_equal(sorted_local[1:], sorted_local[:-1], out=first[1:])
    starts = np.flatnonzero(first)
    m = len(starts)
    counts = np.diff(np.append(starts, n))
    inv = np.empty(n, dtype=np.int64)
    inv[order] = np.cumsum(first) - 1
    # sums by voxel id straight from the unsorted columns (cheaper than gathering and reduceat)
    means = np.empty((m, 3))
    for c in range(3):
        means[:, c] = np.bincount(inv, weights=points[:, c], minlength=m) / counts
    rep = order[starts]
    i, j, k = (np.take(a, rep) + KEY_OFFSET for a in ijk)  # pack_keys without an (M, 3) stack
    keys = (i << (2 * KEY_BITS)) | (j << KEY_BITS) | k
    return VoxelScan(keys, means, counts, inv if inverse else np.zeros(0, dtype=np.int64))


def _sort_points(ijk: list[np.ndarray], lo: list[int], span: list[int]) -> tuple[np.ndarray, np.ndarray]:
    """The order that sorts points by voxel key, and their local voxel codes in that order.

    Local codes (voxel index within the scan's bounding box, in key order) need fewer bits than
    keys, so the point index fits beside them in one int64 and a plain sort (about twice as fast as
    an argsort) yields both.
    """
    n = len(ijk[0])
    idx_bits = max(1, int(n - 1).bit_length())
    if float(span[0]) * float(span[1]) * float(span[2]) < 2.0 ** (62 - idx_bits):
        local = ((ijk[0] - lo[0]) * span[1] + (ijk[1] - lo[1])) * span[2] + (ijk[2] - lo[2])
        packed = np.sort((local << idx_bits) | np.arange(n, dtype=np.int64))
        return packed & ((1 << idx_bits) - 1), packed >> idx_bits
    keys = pack_keys(np.stack(ijk, axis=1))  # a huge scan: sort the keys themselves
    order = np.argsort(keys)
    return order, keys[order]


def noise_voxels(store, scan: VoxelScan, tolerance_m: float) -> np.ndarray:
    """Scan voxels that are range noise of a known surface, not a new one.

    A scan voxel is noise when it is not in ``store`` (a :class:`perception._store.VoxelStore`) and
    the voxel straight above or below it is a measured surface (confirmed by some scan, not cleared,
    not synthetic ground, a driving-surface point with a slope of at most 30 degrees) whose stored
    point's height is within ``tolerance_m`` of the scan voxel's mean point's. A new surface farther than that from every known one (an object put down, a wall
    beside the old one) stays new.

    Parameters
    ----------
    store : VoxelStore
    scan : VoxelScan
    tolerance_m : float
        The largest height difference, m (0: no voxel is noise).

    Returns
    -------
    (M,) bool ndarray, per scan voxel.
    """
    noise = np.zeros(len(scan), dtype=bool)
    if tolerance_m <= 0 or store.n == 0 or len(scan) == 0:
        return noise
    absent = np.flatnonzero(store.lookup(scan.keys) < 0)
    if len(absent) == 0:
        return noise
    z, keys = scan.means[absent, 2], scan.keys[absent]
    for dk in (-1, 1):  # the voxel below, then above (k is the key's lowest bits)
        k = (keys & _MASK) + dk
        rows = np.where((k >= 0) & (k <= _MASK), store.lookup(keys + dk), -1)  # not across the grid's end
        ok = rows >= 0
        r = rows[ok]
        known = store.confirmed[r] & ~store.cleared[r] & ~store.synthetic[r] & store.surface[r]
        with np.errstate(invalid="ignore"):
            known &= store.slope_deg[r] <= _LEVEL_DEG  # NaN (no slope found) is not level
        near = np.abs(store.xyz[r, 2] - z[ok]) <= tolerance_m
        noise[absent[np.flatnonzero(ok)[known & near]]] = True
    return noise


@dataclass(frozen=True)
class FusionResult:
    """Outcome of fusing one voxelised scan into the database.

    Attributes
    ----------
    index : (M,) int64 ndarray
        Database index of each scan voxel (after appending the new ones).
    new, changed : (K,) int64 ndarray
        Database indices of the scan voxels in each case, sorted.
    same : (K,) int64 ndarray
        Database indices of the *same* voxels, in the scan's key order (not sorted).
    old : int
        Number of database voxels this scan did not measure.
    moved : (M,) bool ndarray
        Per scan voxel: True for the *changed* ones.
    """

    index: np.ndarray
    new: np.ndarray
    same: np.ndarray
    changed: np.ndarray
    old: int
    moved: np.ndarray


def fuse(store, scan: VoxelScan, change_threshold_m: float) -> FusionResult:
    """Fuse a voxelised scan into ``store`` (a :class:`perception._store.VoxelStore`), in place.

    New voxels are appended with their mean point; changed voxels get the new mean point; same
    voxels keep the stored point (so their analysis stays valid and drift below the threshold
    cannot accumulate unseen). Everything else about the rows is left to the analyser.
    """
    n_before = store.n
    rows = store.lookup(scan.keys)
    absent = rows < 0
    new = store.append(scan.keys[absent], np.compress(absent, scan.means, axis=0))
    rows[absent] = new
    present = np.flatnonzero(~absent)
    prow = rows[present]
    d = np.take(store.xyz, prow, axis=0) - np.take(scan.means, present, axis=0)
    moved = np.einsum("ij,ij->i", d, d) > change_threshold_m**2
    changed = prow[moved]
    store.xyz[changed] = scan.means[present[moved]]
    same = prow[~moved]
    moved_mask = np.zeros(len(rows), dtype=bool)
    moved_mask[present[moved]] = True
    return FusionResult(
        index=rows,
        new=new,
        same=same,
        changed=np.sort(changed),
        old=n_before - len(present),
        moved=moved_mask,
    )
