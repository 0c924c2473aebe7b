"""Camera class votes on the voxel store (``_store.VoxelStore.votes``, a sparse
``_vote_table.VoteTable``): one formula for adding votes, the class they make, and T re-assessed
where only the class changed.

A point's class is its most-voted RUGD class (ties to the lower id; -1 without votes). A scan's
labelled returns vote with weight 1 per return; ``TraversabilityAnalyser.add_class_votes`` adds
weighted votes (e.g. the segmentation's confidence) to points already in the database. A voxel that
moved (fusion: *changed*) is a new measurement, so its old votes are reset first.
"""

from __future__ import annotations

import numpy as np

from ._assess import assess
from ._ground import class_solidity
from ._sets import union_sorted
from ._store import VoxelStore
from ._vehicle import Vehicle
from ._vote_table import VoteTable

__all__ = ["fuse_scan_votes", "reassess", "relabel", "scatter_votes"]

_EMPTY = np.zeros(0, dtype=np.int64)


def scatter_votes(
    votes: VoteTable, rows: np.ndarray, class_ids: np.ndarray, weights: np.ndarray | None = None
) -> np.ndarray:
    """``votes[row, class] += weight`` for every pair (repeats add up), in place.

    Parameters
    ----------
    votes : VoteTable, the store's votes
    rows : (M,) int ndarray, database rows
    class_ids : (M,) int ndarray, RUGD ids in [0, NUM_CLASSES)
    weights : (M,) float ndarray, optional (default 1 per vote)

    Returns
    -------
    (K,) int64 ndarray: the sorted distinct rows that got votes.
    """
    return votes.add(rows, class_ids, weights)


def relabel(store: VoxelStore, rows: np.ndarray) -> np.ndarray:
    """Set ``class_id`` = most-voted class (-1 without votes) for ``rows``; the rows whose class
    changed (sorted)."""
    new = store.ensure_votes().top(rows)
    diff = new != store.class_id[rows]
    store.class_id[rows] = new
    return np.sort(rows[diff])


def fuse_scan_votes(
    store: VoxelStore, fu, vox, ids: np.ndarray | None, *, reset: np.ndarray | None = None
) -> tuple[np.ndarray, np.ndarray]:
    """A scan's votes: reset the votes of its changed voxels (and of ``reset``), add one vote per
    labelled return.

    Parameters
    ----------
    store : VoxelStore
    fu : fusion result of the scan (``_fusion.fuse``): ``index``, ``changed``, ``same``
    vox : the scan's voxels (``_fusion.voxelise`` with ``inverse``)
    ids : (P,) int ndarray of the scan's returns' classes (-1 unlabelled), or None
    reset : (R,) int ndarray, optional
        Further sorted rows whose votes are stale although fusion kept them: the feet of a cleared
        object (``_rays.remeasure_feet``: their old votes were the object's) and cleared voxels
        this scan hits again (what stood there left).

    Returns
    -------
    relabelled : (K,) int64 ndarray
        Sorted rows of *same* voxels and of ``reset`` whose class changed (their T must be
        re-assessed; new and changed voxels are analysed anyway).
    resolid : (L,) int64 ndarray
        Sorted confirmed, uncleared rows whose class changed their solidity (``_ground.py``: their
        column's support must be found again).
    """
    touched = fu.changed if reset is None or len(reset) == 0 else union_sorted(fu.changed, reset)
    if store.votes is None and ids is None:
        return _EMPTY, _EMPTY
    votes = store.ensure_votes()
    votes.clear(touched)
    if ids is not None:
        labelled = ids >= 0
        urows = scatter_votes(votes, fu.index[vox.inverse[labelled]], ids[labelled])
        if len(urows):
            touched = union_sorted(touched, urows)
    if len(touched) == 0:
        return _EMPTY, _EMPTY
    before = class_solidity(store.class_id[touched])
    changed_class = relabel(store, touched)
    resolid = touched[class_solidity(store.class_id[touched]) != before]
    resolid = resolid[store.confirmed[resolid] & ~store.cleared[resolid]]
    kept = fu.same if reset is None or len(reset) == 0 else union_sorted(fu.same, reset)
    return np.intersect1d(changed_class, kept), np.sort(resolid)


def reassess(store: VoxelStore, rows: np.ndarray, vehicle: Vehicle, g_table: np.ndarray) -> None:
    """T (Eq. 2, ``_assess.assess``) from the stored slope, step, drop and vegetation and the current
    class, for the surface points among ``rows``; ``g_table`` maps class id + 1 to g."""
    rows = rows[store.surface[rows]]
    if len(rows):
        g = g_table[store.class_id[rows].astype(np.int64) + 1]
        store.traversability[rows] = assess(
            store.slope_deg[rows],
            store.step_m[rows],
            g,
            vehicle,
            drop_m=store.drop_m[rows],
            vegetation_m=store.vegetation_m[rows],
        )
