"""The voxel store's key index: every voxel key with its row, sorted, in two runs.

Rows and keys never change once appended, so the index only grows. Kept as one sorted array, each
scan's new keys go in by ``np.insert``, which copies the whole index: 0.4 ms a scan for 1,500 new
keys at 50 k voxels, 4.1 ms at 1 M, 7.4 ms at 2 M, a cost that grows with the size of the map however
far away the map lies. So once the main run holds ``split_at`` keys (2**18), new keys go into a
second sorted run instead, merged into the main run when it outgrows a 16th of it. A scan copies
that run, on average a 32nd of the index (0.3 ms at 2 M voxels), and the merges, one pass over the
index every ``len / 16`` new keys, add a constant per new key on average. The copy still grows with
the map, 16 times more slowly; a flat cost needs an index split by tiles of columns (not done).

Look-ups search both runs (a key is in one of them). A range query merges the two runs' hits back
into key order, so every answer is the one a single sorted array gives. Those merges cost 0.5 ms
for 100 k rows, about 0.6 ms a scan on a drive (``switchback``'s, with two runs from its first scan),
as much as the copy of a 135 k index: so maps below ``split_at`` keep one run.
"""

from __future__ import annotations

import numpy as np

from ._sets import spans

__all__ = ["MAX_ROWS", "KeyIndex"]

# Rows are held as int32 (4 B per voxel less than int64); the rows handed out are int64.
_ROW_DTYPE = np.int32
#: The most rows the index can hold.
MAX_ROWS = int(np.iinfo(_ROW_DTYPE).max)
# From this many keys in the main run on, new keys go into the second run (module docstring).
_SPLIT_AT = 1 << 18


def _find(keys: np.ndarray, rows: np.ndarray, query: np.ndarray) -> np.ndarray:
    """Row of each query key in one sorted run, -1 where absent."""
    if len(keys) == 0:
        return np.full(len(query), -1, dtype=np.int64)
    pos = np.minimum(np.searchsorted(keys, query), len(keys) - 1)
    return np.where(keys[pos] == query, rows[pos].astype(np.int64), -1)


class KeyIndex:
    """Sorted int64 voxel keys, each with its database row.

    Parameters
    ----------
    keys : (N,) int64 ndarray, optional
        Distinct keys of rows ``0 .. N-1`` in row order (the store's ``keys``); the index of an
        empty store when left out.
    split_at : int
        Keys of the main run from which new keys go into a second run, merged into the main run
        once it holds more than a 16th of it (small values exercise the two runs in tests).
    """

    def __init__(self, keys: np.ndarray | None = None, *, split_at: int = _SPLIT_AT) -> None:
        if split_at < 0:
            raise ValueError(f"split_at must be >= 0, got {split_at}")
        self._split_at = int(split_at)
        if keys is None or len(keys) == 0:
            self._keys = np.zeros(0, dtype=np.int64)
            self._rows = np.zeros(0, dtype=_ROW_DTYPE)
        else:
            order = np.argsort(keys, kind="stable")
            self._keys = np.asarray(keys, dtype=np.int64)[order]
            self._rows = order.astype(_ROW_DTYPE)
        self._new_keys = np.zeros(0, dtype=np.int64)
        self._new_rows = np.zeros(0, dtype=_ROW_DTYPE)

    def __len__(self) -> int:
        return len(self._keys) + len(self._new_keys)

    @property
    def nbytes(self) -> int:
        """Bytes of the index's arrays (12 per key)."""
        return sum(a.nbytes for a in (self._keys, self._rows, self._new_keys, self._new_rows))

    def has_duplicates(self) -> bool:
        """Whether some key appears twice (a corrupt store; only the constructor can make one)."""
        k = self._keys
        return len(k) > 1 and bool(np.any(k[1:] == k[:-1]))

    def sorted(self) -> tuple[np.ndarray, np.ndarray]:
        """The whole index as one run: (N,) int64 keys ascending and their (N,) int32 rows."""
        if len(self._new_keys) == 0:
            return self._keys, self._rows
        pos = np.searchsorted(self._keys, self._new_keys)
        return np.insert(self._keys, pos, self._new_keys), np.insert(self._rows, pos, self._new_rows)

    def insert(self, keys: np.ndarray, rows: np.ndarray) -> None:
        """Add keys (sorted, distinct, none already in the index) with their rows."""
        if len(keys) == 0:
            return
        rows = np.asarray(rows, dtype=_ROW_DTYPE)
        if len(self._keys) < self._split_at:  # one run (the second is empty)
            pos = np.searchsorted(self._keys, keys)
            self._keys = np.insert(self._keys, pos, keys)
            self._rows = np.insert(self._rows, pos, rows)
            return
        pos = np.searchsorted(self._new_keys, keys)
        self._new_keys = np.insert(self._new_keys, pos, keys)
        self._new_rows = np.insert(self._new_rows, pos, rows)
        if len(self._new_keys) > len(self._keys) >> 4:
            self._keys, self._rows = self.sorted()
            self._new_keys = self._new_keys[:0]
            self._new_rows = self._new_rows[:0]

    def lookup(self, keys: np.ndarray) -> np.ndarray:
        """Row of each key, -1 where absent; (M,) int64 -> (M,) int64."""
        rows = _find(self._keys, self._rows, keys)
        if len(self._new_keys):
            np.maximum(rows, _find(self._new_keys, self._new_rows, keys), out=rows)  # -1 in one run
        return rows

    def ranges(self, lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
        """Rows of the keys in the union of the disjoint, ascending closed ranges ``[lo, hi]``, in
        key order; (R,) int64 each -> (K,) int64."""
        a = np.searchsorted(self._keys, lo, side="left")
        b = np.searchsorted(self._keys, hi, side="right")
        rows = self._rows[spans(a, b)].astype(np.int64)
        if len(self._new_keys) == 0:
            return rows
        c = np.searchsorted(self._new_keys, lo, side="left")
        d = np.searchsorted(self._new_keys, hi, side="right")
        hits = spans(c, d)
        if len(hits) == 0:
            return rows
        if len(rows) == 0:
            return self._new_rows[hits].astype(np.int64)
        # Each hit of the second run goes before the main run's first greater key, counted within
        # its range's hits of the main run, whose outputs start at ``first``.
        which = np.repeat(np.arange(len(lo)), d - c)
        first = np.cumsum(b - a) - (b - a)
        at = first[which] + np.searchsorted(self._keys, self._new_keys[hits]) - a[which]
        return np.insert(rows, at, self._new_rows[hits].astype(np.int64))
