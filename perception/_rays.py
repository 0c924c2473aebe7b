"""Ray evidence of one scan: what its rays passed below, and what has left (beyond the paper).

The scan's **ceiling** over each voxel column (``_ray_ceiling.py``: the lowest height at which a ray
passed over the column on its way to a return in another column) says that nothing solid stands in
the column below it. Two uses (``docs/method.md``, Section 3b):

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
  them, and vegetation (transparent) only by rays passing through it. A point over a free gap in
  its column (:func:`free_below`: a table top) and a transparent one beside a solid point that has
  gone (the edge of a body) go only with the missed points they are joined to (:func:`attached`,
  :func:`beside`; ``docs/method.md``, Section 3b).
"""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp
from scipy.sparse.csgraph import connected_components
from scipy.spatial import cKDTree

from ._fusion import column_keys, unpack_keys
from ._params import AnalysisParams
from ._ray_ceiling import RayCeiling, ray_ceiling
from ._sets import union_sorted
from ._store import VoxelStore

_EMPTY = np.zeros(0, dtype=np.int64)

__all__ = ["attached", "beside", "free_below", "ray_stage", "remeasure_feet", "scan_misses"]

# How far apart (horizontally) the points of one object may lie for the ray evidence to join them: a
# hanging point goes with the missed points it is joined to (the beam rings on a box's top lie
# 0.3 m apart 3.5 m from a sensor 0.5 m above the top).
_HOLD_REACH_M = 0.5


def free_below(keys: np.ndarray, z: np.ndarray, gap_min_m: float) -> np.ndarray:
    """Whether each voxel hangs: somewhere below it in its column a free gap of ``gap_min_m`` or
    more lies between two voxels (Eq. 1's gap; a body standing on the ground has none under it).

    Parameters
    ----------
    keys : (M,) int64 ndarray
        Voxel keys in key order (a column's voxels contiguous, lowest first).
    z : (M,) float ndarray, m
        Their heights.
    gap_min_m : float, m
        The smallest free gap (Eq. 1's ``gap_min_m``).

    Returns
    -------
    (M,) bool ndarray
        False for a column's lowest voxel (nothing seen below it).
    """
    n = len(keys)
    if n < 2:
        return np.zeros(n, dtype=bool)
    col = column_keys(keys)
    z = np.asarray(z)
    start = np.r_[True, col[1:] != col[:-1]]
    gap = np.r_[False, ~start[1:] & (z[1:] - z[:-1] >= gap_min_m)]
    count = np.cumsum(gap)
    return count > count[np.flatnonzero(start)][np.cumsum(start) - 1]


def attached(candidates: np.ndarray, seeds: np.ndarray, *, reach_m: float, rise_m: float) -> np.ndarray:
    """Whether each candidate point is joined to a seed point through candidates, each link at most
    ``reach_m`` apart horizontally and ``rise_m`` vertically (an ellipsoid: the beam rings on a
    box's top lie apart, its points at one height).

    Parameters
    ----------
    candidates, seeds : (C, 3), (S, 3) float ndarray, m
    reach_m, rise_m : float, m

    Returns
    -------
    (C,) bool ndarray
    """
    nc = len(candidates)
    out = np.zeros(nc, dtype=bool)
    if nc == 0 or len(seeds) == 0:
        return out
    scale = np.array([1.0, 1.0, reach_m / rise_m])
    cand = np.asarray(candidates, dtype=np.float64) * scale
    seeds = np.asarray(seeds, dtype=np.float64) * scale
    # a seed joins nothing unless a candidate lies within reach of it (links between seeds are dropped)
    d, _ = cKDTree(cand).query(seeds, distance_upper_bound=reach_m * (1 + 1e-9))
    seeds = seeds[np.isfinite(d)]
    if len(seeds) == 0:
        return out
    pts = np.concatenate([cand, seeds])
    pairs = cKDTree(pts).query_pairs(reach_m, output_type="ndarray")
    pairs = pairs[(pairs[:, 0] < nc) | (pairs[:, 1] < nc)]  # a link between two seeds joins nothing
    n = len(pts)
    graph = sp.coo_matrix((np.ones(len(pairs), dtype=np.int8), (pairs[:, 0], pairs[:, 1])), shape=(n, n))
    _, label = connected_components(graph, directed=False)
    seeded = np.zeros(label.max() + 1, dtype=bool)
    seeded[label[nc:]] = True
    return seeded[label[:nc]]


def beside(points: np.ndarray, seeds: np.ndarray, *, reach_m: float, rise_m: float) -> np.ndarray:
    """Whether each point has a seed point within ``reach_m`` horizontally and ``rise_m`` vertically
    (the ellipsoid of :func:`attached`, one link: no chain).

    Parameters
    ----------
    points, seeds : (P, 3), (S, 3) float ndarray, m
    reach_m, rise_m : float, m

    Returns
    -------
    (P,) bool ndarray
    """
    if len(points) == 0 or len(seeds) == 0:
        return np.zeros(len(points), dtype=bool)
    scale = np.array([1.0, 1.0, reach_m / rise_m])
    d, _ = cKDTree(np.asarray(seeds, dtype=np.float64) * scale).query(
        np.asarray(points, dtype=np.float64) * scale, distance_upper_bound=reach_m * (1 + 1e-9)
    )
    return np.isfinite(d)


def scan_misses(
    store: VoxelStore,
    rows: np.ndarray,
    hit: np.ndarray,
    ceil: RayCeiling,
    *,
    margin_m: float,
    gap_min_m: float,
    voxel_m: float,
) -> tuple[np.ndarray, np.ndarray]:
    """What one scan's rays say about the database's surface points (``docs/method.md``, 3b).

    Hit and passed below: transparent (permeable). Not hit, and passed below it (a solid point
    standing on what is below it) or through its voxel below it (a transparent one): a miss. A
    solid point over a free gap (:func:`free_below`) has a miss only where it joins a point missed
    in the same scan (:func:`attached`); a transparent one that rays pass below, only beside a solid
    point missed (:func:`beside`); the lowest voxel of a face, a ray below its mean once the voxel
    above it is missed.

    Parameters
    ----------
    store : VoxelStore
        The database (read only).
    rows : (R,) int64 ndarray
        Rows to judge: surface, confirmed, not cleared, not synthetic, in the ceiling's window.
    hit : (store.n,) bool ndarray
        Rows the scan hit.
    ceil : RayCeiling
        The scan's rays.
    margin_m, gap_min_m, voxel_m : float, m
        ``ray_margin_m``, Eq. 1's ``gap_min_m`` and the voxel edge.

    Returns
    -------
    newly : (K,) int64 ndarray
        Rows hit and passed below that were not transparent yet.
    missed : (L,) int64 ndarray
        Rows with a miss in this scan.
    """
    s = store
    i, j, _ = unpack_keys(s.keys[rows])
    low = ceil.at(i, j)
    # a column no ray crossed (ceiling +inf) holds no sample either: nothing below says anything there
    crossed = np.flatnonzero(np.isfinite(low))
    if len(crossed) < len(rows):
        rows, i, j, low = rows[crossed], i[crossed], j[crossed], low[crossed]
    z = s.xyz[rows, 2]
    under = z > low + margin_m
    seen = rows[under & hit[rows]]
    newly = seen[~s.transparent[seen]]
    # a solid point is gone when a ray passes below it (nothing stands under it any more); a
    # permeable one (rays passed below it while it stood) only when a ray passes through its own
    # voxel below it (a face's voxel is crossed in front of the face by rays that miss it)
    transparent = s.transparent[rows]
    through = np.zeros(len(rows), dtype=bool)
    ask = np.flatnonzero(transparent & ~hit[rows])  # the only rows whose miss reads it
    through[ask] = ceil.below_in_voxel(i[ask], j[ask], z[ask], margin_m)
    hanging = np.zeros(len(rows), dtype=bool)
    below = ~hit[rows] & ~transparent & under
    if below.any():
        # hanging: a free gap down to the next voxel of its column (a cleared one counts: what
        # stood there held what is above it, and goes first)
        crows = s.rows_in_columns(np.unique(column_keys(s.keys[rows[below]])))
        crows = crows[s.confirmed[crows]]
        hung = crows[free_below(s.keys[crows], s.xyz[crows, 2], gap_min_m)]
        hanging[below] = np.isin(rows[below], hung)
    miss = ~hit[rows] & np.where(transparent, through, under & ~hanging)
    # the lowest voxel of a face, level with the ground beyond it, is crossed at its foot, less
    # than the margin below its mean: once the voxel above it is missed, a ray below its mean
    # (and no hit) counts; the object above it has left
    foot = ~hit[rows] & ~transparent & ~under & (z > low)
    if foot.any():
        up = s.lookup(s.keys[rows[foot]] + 1)
        with s.marked(rows[miss]) as gone:
            foot[np.flatnonzero(foot)] = (up >= 0) & gone[np.maximum(up, 0)]
        miss |= foot
    # a ray below a hanging point (a table top, a branch) is no evidence it has gone; it goes
    # with what it is joined to (the body under a person's torso, the legs of a table)
    swing = below & hanging
    if swing.any():
        miss[swing] = attached(
            s.xyz[rows[swing]], s.xyz[rows[miss]], reach_m=_HOLD_REACH_M, rise_m=1.5 * voxel_m
        )
    # a transparent point that rays pass below (as they did while it stood) goes with the solid
    # points missed beside it: the edge of a body whose column holds free space beside it (the
    # rays beside a person's legs pass below the body's points in that column)
    edge = ~hit[rows] & transparent & ~miss & under
    gone = miss & ~transparent
    if edge.any() and gone.any():
        miss[edge] = beside(s.xyz[rows[edge]], s.xyz[rows[gone]], reach_m=_HOLD_REACH_M, rise_m=1.5 * voxel_m)
    return newly, rows[miss]


def remeasure_feet(store: VoxelStore, fu, vox, cleared: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The voxels under the cleared ones (the *feet*: a ground voxel that held an object's lowest
    face points, within ``change_threshold_m`` of the ground's). The object has gone, so what the
    foot holds is the object's, not the ground's: where this scan hit it but fusion kept its stored
    point, it takes this scan's mean (a new measurement: its ray evidence starts again), in place;
    its class votes were the object's whether hit or not (the caller resets them).

    Parameters
    ----------
    store : VoxelStore
    fu : FusionResult
        The scan's fusion (``_fusion.fuse``).
    vox : VoxelScan
        The scan's voxels.
    cleared : (C,) int64 ndarray
        Rows the scan cleared.

    Returns
    -------
    remeasured : (F,) int64 ndarray
        The rows that took the scan's mean, sorted.
    feet : (G,) int64 ndarray
        Every foot of the cleared rows that is itself neither cleared nor synthetic, sorted
        (``remeasured`` is a part of it).
    """
    s = store
    feet = s.lookup(s.keys[cleared] - 1)
    feet = np.unique(feet[feet >= 0])
    feet = feet[~s.cleared[feet] & ~s.synthetic[feet]]
    if len(feet) == 0:
        return feet, feet
    # each foot's voxel in the scan, by key (the scan's keys are sorted), where fusion kept it
    fkeys = s.keys[feet]
    at = np.minimum(np.searchsorted(vox.keys, fkeys), len(vox) - 1)
    seen = (vox.keys[at] == fkeys) & ~fu.moved[at]
    took = np.flatnonzero(seen)
    took = took[np.any(s.xyz[feet[took]] != vox.means[at[took]], axis=1)]
    hit = feet[took]
    if len(hit):
        s.xyz[hit] = vox.means[at[took]]
        s.transparent[hit] = False
    # a foot this scan did not see holds only the object's point: it goes with it, and the next scan
    # that hits it measures it anew (a cleared voxel hit again takes that scan's mean)
    unseen = feet[~seen]
    if len(unseen):
        s.clear_rows(unseen)
    return hit, feet


def ray_stage(
    store: VoxelStore, fu, vox, origin: np.ndarray, params: AnalysisParams
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """The ray evidence of one scan on the store: the surface points its rays passed below.

    Hit and passed below: transparent (permeable); not hit: a miss, as :func:`scan_misses`
    judges. After ``clear_misses`` misses in a row the voxel is cleared (left out of the
    analysis, ``layer`` 0). Returns the sorted rows newly
    transparent (to be checked), the rows cleared (their columns changed; with the feet of cleared
    rows that the scan did not see), the voxels under them that took this scan's mean (:func:`remeasure_feet`; their columns changed) and all those
    feet (their class votes were the object's).
    """
    s, p = store, params
    if p.ray_reach_m <= 0 or len(vox) == 0:
        return _EMPTY, _EMPTY, _EMPTY, _EMPTY
    trusted = s.confirmed[fu.index]
    ceil = ray_ceiling(
        vox.keys[trusted],
        np.compress(trusted, vox.means, axis=0),
        origin,
        voxel_m=p.voxel_m,
        reach_m=p.ray_reach_m,
        range_m=p.ray_range_m,
    )
    a, b = ceil.ceiling.shape
    if a == 0:
        return _EMPTY, _EMPTY, _EMPTY, _EMPTY
    rows = s.rows_in_rect(ceil.i0, ceil.i0 + a - 1, ceil.j0, ceil.j0 + b - 1)
    rows = rows[s.surface[rows] & s.confirmed[rows] & ~s.cleared[rows] & ~s.synthetic[rows]]
    with s.marked(fu.index) as hit:
        newly, missed = scan_misses(
            s, rows, hit, ceil, margin_m=p.ray_margin_m, gap_min_m=p.gap_min_m, voxel_m=p.voxel_m
        )
    s.transparent[newly] = True
    cleared = remeasured = feet = _EMPTY
    if p.clear_misses > 0 and len(missed):
        s.misses[missed] = np.minimum(s.misses[missed].astype(np.int16) + 1, 127).astype(np.int8)
        cleared = missed[s.misses[missed] >= p.clear_misses]
        if len(cleared):
            s.clear_rows(cleared)
            remeasured, feet = remeasure_feet(s, fu, vox, cleared)
            cleared = union_sorted(cleared, feet[s.cleared[feet]])  # and the feet it did not see
    return newly, cleared, remeasured, feet
