"""The persistent database of the analysis: one row per voxel, append-only, with a sorted key index.

Rows never move: a new voxel is appended, a changed one is rewritten in place, so other components
can keep per-point state by index. Arrays grow by doubling (amortised O(1) per appended voxel). The
keys sorted with the row of each (:class:`perception._key_index.KeyIndex`) find the rows of a scan's
voxels, of a set of columns or of a rectangle of columns by ``searchsorted``.
"""

from __future__ import annotations

from collections.abc import Iterator, Mapping
from contextlib import contextmanager

import numpy as np

from ._classes import NUM_CLASSES
from ._cloud import FIELDS
from ._errors import InputError
from ._fusion import KEY_BITS, KEY_OFFSET
from ._key_index import MAX_ROWS, KeyIndex
from ._sets import union_sorted
from ._vote_table import VoteTable

__all__ = ["VoxelStore"]

_MASK = (1 << KEY_BITS) - 1
# Initial values of a new row, per field (NaN = not assessed).
_INIT = {
    "traversability": np.nan,
    "slope_deg": np.nan,
    "roughness": np.nan,
    "slope_radius_m": np.nan,
    "step_m": np.nan,
    "vegetation_m": np.nan,
    "ground_m": np.nan,
    "layer": 1,
    "surface": True,
    "gap_m": np.nan,
    "class_id": -1,
    "updated": False,
    "last_seen": -1,
}
# Internal per-row state of the robustness stage (``_support.py``): whether some scan confirmed the
# voxel (set on append), and the most points one scan has put into it.
_FLAGS = {"confirmed": (np.bool_, False), "max_points": (np.int32, 0)}
# Internal per-row state of the drop rule (``_drops.py``): the largest fall proven beyond the voxel
# towards unseen ground (NaN: none; T is 0 where set), and the column key of that unseen column.
_DROPS = {"drop_m": (np.float32, np.nan), "drop_col": (np.int64, -1)}
# Internal per-row state of the ray evidence (``_rays.py``): a ray of some scan passed below the
# voxel's point in its column while a scan hit the voxel (permeable: vegetation, not a solid body);
# how many scans in a row passed below it without hitting it; and whether that cleared it (gone:
# left out of the analysis until a scan hits it again).
_RAYS = {"transparent": (np.bool_, False), "misses": (np.int8, 0), "cleared": (np.bool_, False)}
# Internal per-row state of the footprint fill (``_footprint.py``): ground the scanning vehicle stood
# on or could not see around it, not measured (real returns in its column replace it).
_FILL = {"synthetic": (np.bool_, False)}
# Internal per-row result of the last analysis (``_region.py``): whether the point is solid, i.e. may be
# its column's support (the next analysis compares to tell which columns changed).
_ANALYSIS = {"solid": (np.bool_, False)}
# Every internal per-row array with its dtype and initial value.
_STATE = {**_FLAGS, **_DROPS, **_RAYS, **_FILL, **_ANALYSIS}
_CAPACITY = 1 << 17
# The class votes in a saved store: this sparse table, or one dense array ``votes`` (stores saved
# before the table).
_SPARSE = ("vote_codes", "vote_weights")


def _check_array(arr: np.ndarray, like: np.ndarray, n: int, name: str, where: str) -> None:
    """Raise InputError unless ``arr`` has the dtype of ``like`` and its shape with ``n`` rows."""
    if arr.dtype != like.dtype or arr.shape != (n, *like.shape[1:]):
        raise InputError(
            f"{where}: array '{name}' is {arr.dtype} {arr.shape}, expected {like.dtype} {(n, *like.shape[1:])}"
        )


class VoxelStore:
    """Growable per-voxel arrays: the fields of :data:`perception.FIELDS`, keys, the state of the
    robustness stage (``confirmed``, ``max_points``), of the drop rule (``drop_m``, ``drop_col``) and
    of the ray evidence (``transparent``, ``misses``, ``cleared``); and the class votes, a sparse
    :class:`perception._vote_table.VoteTable` made on first use (``votes``, None before)."""

    def __init__(self, capacity: int = _CAPACITY) -> None:
        self.n = 0
        self._cap = capacity
        self.keys = np.zeros(capacity, dtype=np.int64)
        self.xyz = np.zeros((capacity, 3), dtype=np.float64)
        for name, (dtype, _) in FIELDS.items():
            if name != "xyz":
                setattr(self, name, np.full(capacity, _INIT[name], dtype=dtype))
        for name, (dtype, init) in _STATE.items():
            setattr(self, name, np.full(capacity, init, dtype=dtype))
        self.votes: VoteTable | None = None  # made on first use
        self._index = KeyIndex()
        # The rows whose ``drop_m`` is set, sorted (the drop rule's evidence, kept as it comes and
        # goes), and the all-False masks that :meth:`marked` lends out: no pass over every row per scan.
        self._drop_rows = np.zeros(0, dtype=np.int64)
        self._marks: list[np.ndarray] = []  # one per depth of nested ``marked`` blocks
        self._lent = 0

    # -- growth ---------------------------------------------------------------------------------

    def _grow(self, need: int) -> None:
        cap = self._cap
        while cap < need:
            cap *= 2
        if cap == self._cap:
            return
        if self._lent:  # a caller's bug: the lent masks would be the old size
            raise RuntimeError("VoxelStore grew while a mask from marked() was lent out")
        inits = {**_INIT, **{k: init for k, (_, init) in _STATE.items()}}
        for name in self.array_names():
            old = getattr(self, name)
            init = 0 if name in ("keys", "xyz") else inits[name]
            new = np.full((cap, *old.shape[1:]), init, dtype=old.dtype)
            new[: self.n] = old[: self.n]
            setattr(self, name, new)
        self._marks = []  # made again at the new size when next lent
        self._cap = cap

    @staticmethod
    def array_names() -> tuple[str, ...]:
        """Names of every per-row array but the class votes (the whole per-voxel state)."""
        return ("keys", "xyz", *[f for f in FIELDS if f != "xyz"], *_STATE)

    def rows(self) -> dict[str, np.ndarray]:
        """Copies of the first ``n`` rows of every per-row array (:meth:`array_names`) and, once
        made, of the class votes' table (``vote_codes``, ``vote_weights``): the whole per-voxel
        state, for :meth:`from_rows`."""
        out = {name: self.view(name).copy() for name in self.array_names()}
        if self.votes is not None:
            out["vote_codes"] = self.votes.codes  # new arrays: the blocks concatenated
            out["vote_weights"] = self.votes.weights
        return out

    @classmethod
    def from_rows(cls, rows: Mapping[str, np.ndarray], *, where: str = "store") -> VoxelStore:
        """The store that :meth:`rows` was taken from: same rows, same capacity, key index rebuilt.

        The class votes come as the sparse table (``vote_codes``, ``vote_weights``) or, as stores
        saved before it have them, as one dense (N, NUM_CLASSES) float32 array ``votes``.

        Raises
        ------
        InputError
            Naming (after ``where``) a missing or unknown array, a wrong dtype or shape, a bad vote
            table, or a key that appears twice.
        """
        names = cls.array_names()
        sparse = "vote_codes" in rows or "vote_weights" in rows
        unknown = sorted(set(rows) - set(names) - {"votes", *_SPARSE})
        unknown += ["votes"] if sparse and "votes" in rows else []  # one layout or the other
        missing = [k for k in (*names, *(_SPARSE if sparse else ())) if k not in rows]
        if unknown or missing:
            what = f"unknown array '{unknown[0]}'" if unknown else f"no array '{missing[0]}'"
            raise InputError(
                f"{where}: {what} (a store has {', '.join(names)} and vote_codes with vote_weights)"
            )
        n = len(rows["keys"])
        cap = _CAPACITY
        while cap < n:
            cap *= 2
        store = cls(cap)
        for name in names:
            arr, like = np.asarray(rows[name]), getattr(store, name)
            _check_array(arr, like, n, name, where)
            like[:n] = arr
        if sparse:
            store.votes = VoteTable.checked(rows["vote_codes"], rows["vote_weights"], n, where=where)
        elif "votes" in rows:
            dense = np.asarray(rows["votes"])
            _check_array(dense, np.zeros((0, NUM_CLASSES), dtype=np.float32), n, "votes", where)
            store.votes = VoteTable.from_dense(dense)
        store._index = KeyIndex(store.keys[:n])
        if store._index.has_duplicates():
            raise InputError(f"{where}: a voxel key appears twice")
        store._drop_rows = np.flatnonzero(np.isfinite(store.drop_m[:n])).astype(np.int64)
        store.n = n
        return store

    def ensure_votes(self) -> VoteTable:
        """The class votes (sparse, :class:`perception._vote_table.VoteTable`), made on first use."""
        if self.votes is None:
            self.votes = VoteTable()
        return self.votes

    def append(self, keys: np.ndarray, xyz: np.ndarray) -> np.ndarray:
        """Append voxels with new (sorted, unique, absent) keys; returns their rows."""
        m = len(keys)
        rows = np.arange(self.n, self.n + m, dtype=np.int64)
        if m == 0:
            return rows
        if self.n + m > MAX_ROWS:
            raise InputError(f"the database would exceed {MAX_ROWS} voxels")
        self._grow(self.n + m)
        self.keys[self.n : self.n + m] = keys
        self.xyz[self.n : self.n + m] = xyz
        self._index.insert(keys, rows)
        self.n += m
        return rows

    # -- look-ups -------------------------------------------------------------------------------

    def lookup(self, keys: np.ndarray) -> np.ndarray:
        """Row of each key, -1 where absent; (M,) int64 -> (M,) int64."""
        return self._index.lookup(keys)

    def rows_in_columns(self, cols: np.ndarray) -> np.ndarray:
        """Rows of every voxel in the given (sorted, unique) column keys, in key order."""
        cols = np.asarray(cols, dtype=np.int64)
        return self._index.ranges(cols << KEY_BITS, (cols << KEY_BITS) | _MASK)

    def rows_in_rect(self, i0: int, i1: int, j0: int, j1: int) -> np.ndarray:
        """Rows of every voxel with column index ``i0 <= i <= i1``, ``j0 <= j <= j1``, in key order."""
        lim = KEY_OFFSET - 1
        i0, i1, j0, j1 = (min(max(int(v), -KEY_OFFSET), lim) for v in (i0, i1, j0, j1))
        i = np.arange(i0, i1 + 1, dtype=np.int64) + KEY_OFFSET
        lo = (i << (2 * KEY_BITS)) | ((j0 + KEY_OFFSET) << KEY_BITS)
        hi = (i << (2 * KEY_BITS)) | ((j1 + KEY_OFFSET) << KEY_BITS) | _MASK
        return self._index.ranges(lo, hi)

    def view(self, name: str) -> np.ndarray:
        """The first ``n`` rows of a field (a view, not a copy)."""
        return getattr(self, name)[: self.n]

    @contextmanager
    def marked(self, rows: np.ndarray) -> Iterator[np.ndarray]:
        """A (n,) bool mask, True at ``rows``, for the ``with`` block (not to be kept; blocks may
        nest): a mask kept all False is lent out and reset on exit, so that a scan's membership
        test costs its rows, not a new array over every row."""
        if self._lent == len(self._marks):
            self._marks.append(np.zeros(self._cap, dtype=bool))
        mask = self._marks[self._lent][: self.n]
        mask[rows] = True
        self._lent += 1
        try:
            yield mask
        finally:
            self._lent -= 1
            mask[rows] = False

    # -- drop evidence (``_drops.py``) ------------------------------------------------------------

    def drop_rows(self) -> np.ndarray:
        """The rows holding drop evidence (``drop_m`` set), sorted (do not modify)."""
        return self._drop_rows

    def note_drops(self, rows: np.ndarray) -> None:
        """Take note of evidence written to ``rows`` (any order; those whose ``drop_m`` is set)."""
        rows = np.asarray(rows, dtype=np.int64)
        rows = rows[np.isfinite(self.drop_m[rows])]
        if len(rows):
            self._drop_rows = union_sorted(self._drop_rows, rows)

    def clear_drops(self, rows: np.ndarray) -> None:
        """Remove the drop evidence of ``rows``."""
        self.drop_m[rows] = np.nan
        self.drop_col[rows] = -1
        held = self._drop_rows
        if len(held):
            self._drop_rows = held[np.isfinite(self.drop_m[held])]

    def clear_rows(self, rows: np.ndarray) -> None:
        """Take rows out of the analysis (cleared: gone, or synthetic ground that real data replaced)."""
        s = self
        s.cleared[rows] = True
        s.clear_drops(rows)  # a rim that has gone proves nothing
        s.layer[rows] = 0  # UNCONFIRMED_LAYER (``_support.py``)
        s.surface[rows] = False
        for name in (
            "traversability",
            "slope_deg",
            "roughness",
            "step_m",
            "vegetation_m",
            "ground_m",
            "gap_m",
        ):
            getattr(s, name)[rows] = np.nan
