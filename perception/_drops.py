"""Drops towards unseen ground (beyond the paper): rims the scan's own rays prove steep on their far side.

A drop whose foot the sensor cannot see (the near edge of a ditch, a causeway's far edge, the lip of
a bank seen from above) makes no edge in the max-height image: the image has the rim and, beyond
it, nothing. The rays of the scan still say something about the unseen ground: a ray travels
through free space to its return, so wherever it passes over a voxel column without a return, the
ground there is *below the ray*. Walking back from each return towards the sensor, the first column
with a return is a **rim**, and the columns between are unseen. If the ray passes over an unseen
column ``d`` metres (horizontally) beyond the rim at ``z`` while the rim's surface is at ``z_rim``,
the ground falls by more than ``z_rim - z`` within ``d``, so somewhere between them its gradient
exceeds ``(z_rim - z) / d``. When that bound exceeds ``tan(drop_slope_deg)`` (or the vehicle's
``tan(theta_max)``, if less) and the fall ``drop_min_m`` (a noise margin), the rim is **proven
steep** on its far side, a **drop**: a slope the vehicle might drive or a step it could not, the
sensor cannot tell which, and the vehicle must not roll over an edge whose foot it has not seen.
T there is 0 (``_assess.py``).

The proof is sound for any terrain: on a gentle down-slope, gaps between the beam rings are seen
through rays that pass *above* the ground, and a fall proven over ``d`` can never be steeper than
the ground really is. It can only be made where the rays themselves are steeper than the limit,
near the sensor; a far rim is left to later scans from closer (the analysed cloud keeps the
evidence until the unseen column is measured, ``_analyser.py``).

Only confirmed voxels (``_support.py``) are used, as returns and as rims, and of each column only the
lowest (its ray is the lowest over the ground before it); a ray must pass over the rim's lowest
voxel (not under it, as under a canopy), and the rim is that lowest voxel. A rim must stand on
something: a voxel the same or an earlier scan's rays passed below (transparent, ``_rays.py``: a
grass tip in a column whose ground no ray reached) is no rim, and the ray proves nothing. A rim
whose camera class is permeable (grass, bush), or that has no class (no camera labelled it), but
that no ray passed below may be a plant's tip whose ground lies lower, by as much as it stands
above the lowest return within 0.2 m, at most ``drop_permeable_m``: its fall is counted from there
(a permeable class that arrives after a proof made with a ground or rigid class takes the whole
allowance off the proven fall, :func:`refuted_by_class`: the scan's returns are gone).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import cv2
import numpy as np

from ._fusion import KEY_BITS, KEY_OFFSET, column_keys
from ._ground import class_solidity
from ._params import AnalysisParams
from ._sets import union_sorted
from ._store import VoxelStore

__all__ = [
    "DropEvidence",
    "clear_refuted",
    "drop_stage",
    "permeable_hidden_m",
    "record_drops",
    "refuted_by_class",
    "scan_drops",
]


@dataclass(frozen=True)
class DropEvidence:
    """Rims of one scan proven steep on their unseen far side.

    Attributes
    ----------
    voxels : (M,) int64 ndarray
        Index of each rim voxel in the scan's voxels (the lowest voxel of its column), unique.
    drop_m : (M,) float32 ndarray
        The largest proven fall beyond the rim, m (a lower bound on the true one).
    dip_columns : (M,) int64 ndarray
        Column key (voxel key without height bits) of the unseen column beside the rim; the
        evidence lasts until that column is measured.
    """

    voxels: np.ndarray
    drop_m: np.ndarray
    dip_columns: np.ndarray

    @classmethod
    def none(cls) -> DropEvidence:
        e = np.zeros(0, dtype=np.int64)
        return cls(e, np.zeros(0, dtype=np.float32), e.copy())


def permeable_hidden_m(class_id: np.ndarray, params: AnalysisParams) -> np.ndarray:
    """Ground a rim of each class may hide, m: ``drop_permeable_m`` for a permeable class (grass,
    bush) and for a rim no class is known of (-1: no camera labelled it, and outdoors it may as well
    be a plant's tip), 0 for the other classes; (N,) int -> (N,) float64."""
    cid = np.asarray(class_id)
    return np.where((class_solidity(cid) < 0) | (cid < 0), params.drop_permeable_m, 0.0)


def refuted_by_class(
    store: VoxelStore, rows: np.ndarray, hidden_before: np.ndarray, params: AnalysisParams
) -> np.ndarray:
    """Clear the evidence of the ``rows`` whose new class says they may hide more ground than their
    class did when their fall was proven (``hidden_before``, :func:`permeable_hidden_m` of the class
    then: a rigid or ground class that became grass): such a rim keeps its drop only if the fall,
    less the extra it may hide, is still at least ``drop_min_m`` (its distance is not kept, so the
    gradient is not tested again); returns the rows cleared (sorted). A rim whose new class hides
    less (no class, then rock) keeps the smaller fall it was proven with: the scan's returns are
    gone, the next scan's rays prove it anew."""
    s = store
    rows = np.asarray(rows, dtype=np.int64)
    extra = permeable_hidden_m(s.class_id[rows], params) - np.asarray(hidden_before, dtype=np.float64)
    more = extra > 0
    rows, extra = rows[more], extra[more]
    d = s.drop_m[rows]
    gone = rows[np.isfinite(d) & (d - extra < params.drop_min_m)]
    s.clear_drops(gone)
    return np.sort(gone)


def _column_keys(i: np.ndarray, j: np.ndarray) -> np.ndarray:
    return ((i + KEY_OFFSET) << KEY_BITS) | (j + KEY_OFFSET)


def scan_drops(
    keys: np.ndarray,
    means: np.ndarray,
    usable: np.ndarray,
    origin: np.ndarray,
    *,
    solid: np.ndarray | None = None,
    hidden_m: np.ndarray | None = None,
    voxel_m: float,
    max_gradient: float,
    min_drop_m: float,
    window_m: float,
    reach_m: float,
    range_m: float,
) -> DropEvidence:
    """Rims of one voxelised scan proven steep on their unseen far side (see the module text).

    Parameters
    ----------
    keys : (N,) int64 ndarray
        The scan's voxel keys, sorted (a column's voxels are contiguous, lowest first).
    means : (N, 3) float64 ndarray
        The scan's voxel mean points, m, world frame (z up).
    usable : (N,) bool ndarray
        Voxels that may serve as returns and rims (the confirmed ones).
    origin : (3,) float64 ndarray
        The sensor's position during the scan, m.
    solid : (N,) bool ndarray, optional
        Voxels that may be a rim (default all): a rim's height is the ground's only if it stands on
        something, so a voxel the rays showed permeable (a grass tip, ``_rays.py``) is none; a ray
        whose first column back holds one proves nothing.
    hidden_m : (N,) float ndarray, optional
        Ground each voxel may hide as a rim, m (default 0): a rim of a permeable class is a plant's
        tip, its ground up to this much lower (and no lower than the lowest return within 0.2 m),
        so the fall it proves is that much less.
    voxel_m : float
        Voxel edge, m; rays are sampled every voxel edge.
    max_gradient : float
        Steepest fall into unseen ground that is not a drop, m/m; a proof must exceed it.
    min_drop_m : float
        Smallest proven fall, m (the noise margin).
    window_m : float
        How far beyond the rim (horizontally) a proof may look, m.
    reach_m : float
        How far back from its return a ray is followed, m (the widest unseen stretch found).
    range_m : float
        Returns farther than this from the sensor (horizontally) are not used, m.

    Returns
    -------
    DropEvidence
    """
    v = float(voxel_m)
    k_max = math.floor(reach_m / v + 1e-9)
    rim_ok = np.ones(len(keys), dtype=bool) if solid is None else np.asarray(solid, dtype=bool)
    hidden = np.zeros(len(keys)) if hidden_m is None else np.asarray(hidden_m, dtype=np.float64)
    sel = np.flatnonzero(usable)
    if len(sel) == 0 or range_m <= 0 or k_max < 2:
        return DropEvidence.none()
    cols = keys[sel] >> KEY_BITS
    sel = sel[np.r_[True, cols[1:] != cols[:-1]]]  # keys sorted: a column's first voxel is its lowest
    cols = keys[sel] >> KEY_BITS
    ii, jj = (cols >> KEY_BITS) - KEY_OFFSET, (cols & ((1 << KEY_BITS) - 1)) - KEY_OFFSET

    # a dense raster of the scan's lowest usable voxel per column, around the sensor
    oi, oj = math.floor(origin[0] / v), math.floor(origin[1] / v)
    half = math.ceil(range_m / v) + 2
    side = 2 * half + 1
    li, lj = ii - oi + half, jj - oj + half
    inside = (li >= 0) & (li < side) & (lj >= 0) & (lj < side)
    low = np.full(side * side, -1, dtype=np.int64)
    low[li[inside] * side + lj[inside]] = sel[inside]
    # the lowest return within a plant's reach of each column (0.2 m): a plant's tip stands no higher
    # over its ground than over the lowest return beside it
    z_low = np.full((side, side), np.inf, dtype=np.float32)
    z_low.ravel()[li[inside] * side + lj[inside]] = means[sel[inside], 2]
    reach = max(1, math.ceil(0.2 / v - 1e-9))
    z_low = cv2.erode(z_low, np.ones((2 * reach + 1, 2 * reach + 1), np.uint8), borderValue=np.inf).ravel()

    # descending rays within range, to the lowest return of each column: the lowest ray over the
    # ground before it (a ray to a higher return of the column passes higher over it); a ray much
    # shallower than the limit proves little (a proof's gradient is at most the ray's, plus the
    # one-voxel tolerance at the rim)
    p = np.take(means, sel, axis=0)
    dxy = p[:, :2] - origin[:2]
    dh = np.hypot(dxy[:, 0], dxy[:, 1])
    rise = origin[2] - p[:, 2]
    r = np.flatnonzero(inside & (dh > 3 * v) & (dh <= range_m) & (rise > 0.75 * max_gradient * dh))
    if len(r) == 0:
        return DropEvidence.none()

    def cells(pts_xy: np.ndarray) -> np.ndarray:
        ci = np.floor(pts_xy[..., 0] / v).astype(np.int64) - oi + half
        cj = np.floor(pts_xy[..., 1] / v).astype(np.int64) - oj + half
        return ci * side + cj

    def trace(r: np.ndarray, k: int) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Samples 1..k back from the returns ``r``: (R, k, 2) positions, cells, seen and unseen."""
        back = -dxy[r] / dh[r, None]  # unit vector towards the sensor
        xy = p[r, None, :2] + back[:, None, :] * (v * np.arange(1, k + 1))[None, :, None]
        c = cells(xy)
        valid = (v * np.arange(1, k + 1))[None, :] < (dh[r, None] - 2 * v)  # clear of the sensor
        occupied = low[c] >= 0
        own = (li[r] * side + lj[r])[:, None]
        return xy, c, occupied & (c != own) & valid, ~occupied & valid

    def prove(r: np.ndarray, k: int) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Trace the returns ``r`` k samples back; the proofs: (rim voxels, falls, dip cells) and the
        returns with no seen column within k samples (their rim lies farther back)."""
        xy, c, seen, empty = trace(r, k)
        has = seen.any(axis=1)
        j = np.argmax(seen, axis=1)  # first seen column back from the return: the rim
        # an unseen sample before the rim (the cheap test first: one within the first two)
        near_gap = empty[:, :2].any(axis=1)
        far = r[~has & near_gap] if k < k_max else r[:0]
        rows = np.flatnonzero(has & (j >= 1) & near_gap)
        j, xy, c, empty = j[rows], xy[rows], c[rows], empty[rows]
        rr = r[rows]
        steps = v * np.arange(1, k + 1)
        z = p[rr, 2, None] + steps[None, :] * (rise[rr] / dh[rr])[:, None]  # ray height over each sample, m
        ar = np.arange(len(rr))
        rim = low[c[ar, j]]  # index into the scan's voxels
        z_rim = means[rim, 2]
        over_rim = z[ar, j] >= z_rim - v  # the ray passed over the rim's lowest voxel, not under it
        # samples beyond the rim (before it, back from the return), unseen, within the window
        beyond = empty & (np.arange(k)[None, :] < j[:, None]) & over_rim[:, None]
        dist = np.hypot(xy[..., 0] - means[rim, 0, None], xy[..., 1] - means[rim, 1, None])
        beyond &= dist <= window_m
        # from the lowest the rim's ground may be: a plant's tip hides at most its rise over the
        # lowest return beside it, and at most its class's allowance
        below = np.clip(z_rim - z_low[c[ar, j]], 0.0, hidden[rim])
        fall = (z_rim - below)[:, None] - z
        proof = beyond & (fall >= min_drop_m) & (fall > max_gradient * np.maximum(dist, 1e-6))
        ok = np.flatnonzero(proof.any(axis=1) & rim_ok[rim])
        drop = np.where(proof[ok], fall[ok], -np.inf).max(axis=1).astype(np.float32)
        # the unseen column right beyond the rim: the last unseen sample before it
        nearest = np.where(beyond[ok], np.arange(k)[None, :], -1).max(axis=1)
        return rim[ok], drop, c[ok, nearest], far

    # a short trace first (most rims are near), the full reach for the rest
    k1 = min(k_max, 2 + math.ceil(window_m / v))
    rim, drop, dip, far = prove(r, k1)
    if len(far):
        rim2, drop2, dip2, _ = prove(far, k_max)
        rim, drop, dip = np.r_[rim, rim2], np.r_[drop, drop2], np.r_[dip, dip2]
    if len(rim) == 0:
        return DropEvidence.none()
    di, dj = dip // side - half + oi, dip % side - half + oj
    dip_cols = _column_keys(di, dj)
    # one record per rim voxel: its largest proven fall
    order = np.lexsort((-drop, rim))
    rim, drop, dip_cols = rim[order], drop[order], dip_cols[order]
    first = np.r_[True, rim[1:] != rim[:-1]]
    return DropEvidence(rim[first].astype(np.int64), drop[first], dip_cols[first].astype(np.int64))


# -- the evidence in the database (per row: ``drop_m``, the largest fall proven; ``drop_col``, the
# unseen column beside the rim) ---------------------------------------------------------------


def _refuted(
    store: VoxelStore, rims: np.ndarray, cols: np.ndarray, *, min_drop_m: float, gradient: float
) -> np.ndarray:
    """Whether the measured column beside each rim refutes its drop: the column's lowest
    measurement (:func:`_measurements`) lies less than ``max(min_drop_m, d * gradient)`` below the
    rim, ``d`` apart; a column with none refutes nothing."""
    s = store
    uniq, inv = np.unique(cols, return_inverse=True)
    rows = s.rows_in_columns(uniq)  # key order: by column, lowest first
    rows = rows[_measurements(s, rows)]
    out = np.zeros(len(rims), dtype=bool)
    if len(rows) == 0:
        return out
    rc = column_keys(s.keys[rows])
    first = np.r_[True, rc[1:] != rc[:-1]]
    at = np.searchsorted(rc[first], uniq[inv])
    has = rc[first][np.minimum(at, len(rc[first]) - 1)] == uniq[inv]
    low = rows[first][np.minimum(at, len(rc[first]) - 1)][has]
    d = np.hypot(*(s.xyz[low, :2] - s.xyz[rims[has], :2]).T)
    fall = s.xyz[rims[has], 2] - s.xyz[low, 2]
    out[has] = fall < np.maximum(min_drop_m, gradient * d)
    return out


def _measurements(store: VoxelStore, rows: np.ndarray) -> np.ndarray:
    """Which ``rows`` measure their column for the drop rule: confirmed, and not cleared (a voxel
    the rays showed gone measures nothing); (M,) -> (M,) bool."""
    return store.confirmed[rows] & ~store.cleared[rows]


def clear_refuted(
    store: VoxelStore, changed: np.ndarray, dirty: np.ndarray, *, min_drop_m: float, gradient: float
) -> np.ndarray:
    """Clear the evidence a scan refutes; returns the rows cleared (sorted).

    Evidence goes when its rim voxel changed (a new measurement, proven again or not by the scan's
    own rays), or when its unseen column was measured (a ``dirty`` row is in it) and that column's
    lowest measurement (confirmed, not cleared) lies too high for the proven fall (:func:`_refuted`). A measured column
    that is still low (the face of the drop, the foot of a wall) confirms the drop, and it stays.
    """
    s = store
    held = s.drop_rows()
    if len(held) == 0 or (len(dirty) == 0 and len(changed) == 0):
        return np.zeros(0, dtype=np.int64)
    gone = np.isin(held, changed)
    measured = np.isin(s.drop_col[held], column_keys(s.keys[dirty])) & ~gone
    if measured.any():
        rims = held[measured]
        gone[np.flatnonzero(measured)] = _refuted(
            s, rims, s.drop_col[rims], min_drop_m=min_drop_m, gradient=gradient
        )
    cleared = held[gone]
    s.clear_drops(cleared)
    return cleared


def record_drops(
    store: VoxelStore, rows: np.ndarray, ev: DropEvidence, *, min_drop_m: float, gradient: float
) -> np.ndarray:
    """Store a scan's evidence (``rows``: the database row of each ``ev.voxels``); returns the rows
    that had none before (sorted). Evidence whose unseen column another scan measured is kept only
    if that measurement does not refute it."""
    s = store
    drop, dip = ev.drop_m, ev.dip_columns
    if len(rows) == 0:
        return np.zeros(0, dtype=np.int64)
    rows_in = s.rows_in_columns(np.unique(dip))
    measured = np.isin(dip, column_keys(s.keys[rows_in[_measurements(s, rows_in)]]))
    if measured.any():
        keep = ~measured
        keep[measured] = ~_refuted(s, rows[measured], dip[measured], min_drop_m=min_drop_m, gradient=gradient)
        rows, drop, dip = rows[keep], drop[keep], dip[keep]
    new = ~np.isfinite(s.drop_m[rows])
    s.drop_m[rows] = np.fmax(s.drop_m[rows], drop)
    s.drop_col[rows[new]] = dip[new]
    s.note_drops(rows[new])
    return np.sort(rows[new])


def drop_stage(
    store: VoxelStore,
    fu,
    vox,
    origin: np.ndarray | None,
    dirty: np.ndarray,
    lapsed: np.ndarray,
    params: AnalysisParams,
    *,
    theta_max_deg: float,
    traced_from: np.ndarray | None,
) -> tuple[np.ndarray, np.ndarray | None]:
    """The drop rule on the store: clear the evidence this scan refutes (and that of the
    ``lapsed`` rims: shown permeable by its rays, no rim, or measured again), add the rims this
    scan proves steep on their unseen side (only with a sensor ``origin``); returns the sorted
    rows whose evidence changed (their T must be assessed again) and the origin of the last
    scan traced (``traced_from``: a scan that repeats it from the same place traces nothing)."""
    s, p = store, params
    gradient = float(np.tan(np.radians(min(p.drop_slope_deg, theta_max_deg))))
    gone = union_sorted(fu.changed, lapsed) if len(lapsed) else fu.changed
    cleared = clear_refuted(s, gone, dirty, min_drop_m=p.drop_min_m, gradient=gradient)
    if origin is None or p.drop_range_m <= 0 or len(vox) == 0:
        return cleared, traced_from
    # a scan that repeats the last traced one (no new or changed voxel, the same place within
    # the change threshold) brings no new ray: nothing to trace
    last = traced_from
    if (
        len(dirty) == 0
        and len(fu.new) == 0
        and len(fu.changed) == 0
        and last is not None
        and float(np.linalg.norm(origin - last)) <= p.change_threshold_m
    ):
        return cleared, traced_from
    ev = scan_drops(
        vox.keys,
        vox.means,
        s.confirmed[fu.index],
        origin,
        solid=~s.transparent[fu.index],  # a point the rays showed permeable is no rim
        hidden_m=permeable_hidden_m(s.class_id[fu.index], p),
        voxel_m=p.voxel_m,
        max_gradient=gradient,
        min_drop_m=p.drop_min_m,
        window_m=p.drop_window_m,
        reach_m=p.drop_reach_m,
        range_m=p.drop_range_m,
    )
    added = record_drops(s, fu.index[ev.voxels], ev, min_drop_m=p.drop_min_m, gradient=gradient)
    return union_sorted(cleared, added), origin.copy()
