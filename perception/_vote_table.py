"""The class votes of the voxel store, kept sparsely: one entry per (row, class) that got a vote.

A dense (rows, NUM_CLASSES) float32 array costs 100 B per voxel although most voxels get votes for
one class (a simulated scan: 1.0 classes per voxel on average) and some for none. The table holds
one int64 code, ``row * NUM_CLASSES + class``, and one float32 sum per entry, sorted by code, so a
row's entries are contiguous and in class order: 12 B per (row, class) pair. The sums are the
dense array's (the same float32 additions in the same order), so the most-voted class is the same.
A new scan's entries go in with one ``np.insert`` (a memmove, like the store's key index).
"""

from __future__ import annotations

import numpy as np

from ._classes import NUM_CLASSES
from ._errors import InputError
from ._sets import spans

__all__ = ["VoteTable"]

_EMPTY = np.zeros(0, dtype=np.int64)


class VoteTable:
    """Sparse per-row class votes; the dense view is ``votes[row, class]`` (0 where no entry).

    Parameters
    ----------
    codes : (E,) int64 ndarray, optional
        ``row * NUM_CLASSES + class`` of each entry, strictly increasing.
    weights : (E,) float32 ndarray, optional
        The summed vote weight of each entry (>= 0).
    """

    def __init__(self, codes: np.ndarray | None = None, weights: np.ndarray | None = None) -> None:
        self.codes = _EMPTY.copy() if codes is None else codes
        self.weights = np.zeros(0, dtype=np.float32) if weights is None else weights

    def __len__(self) -> int:
        return len(self.codes)

    @property
    def nbytes(self) -> int:
        """Bytes of the two arrays."""
        return self.codes.nbytes + self.weights.nbytes

    def _row_spans(self, rows: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """First entry and one past the last entry of each row; (M,) -> two (M,) int64."""
        lo = np.asarray(rows, dtype=np.int64) * NUM_CLASSES
        return np.searchsorted(self.codes, lo), np.searchsorted(self.codes, lo + NUM_CLASSES)

    def add(self, rows: np.ndarray, class_ids: np.ndarray, weights: np.ndarray | None = None) -> np.ndarray:
        """``votes[row, class] += weight`` for every pair (repeats add up), in place.

        Parameters
        ----------
        rows : (M,) int ndarray, database rows
        class_ids : (M,) int ndarray, RUGD ids in [0, NUM_CLASSES)
        weights : (M,) float ndarray, optional (default 1 per vote; >= 0)

        Returns
        -------
        (K,) int64 ndarray: the sorted distinct rows that got votes.
        """
        if len(rows) == 0:
            return _EMPTY
        codes = np.asarray(rows, dtype=np.int64) * NUM_CLASSES + np.asarray(class_ids, dtype=np.int64)
        ucodes, inv = np.unique(codes, return_inverse=True)
        # float64 sums per (row, class) in input order, then one float32 addition: the dense arithmetic
        add = np.bincount(inv, weights=weights, minlength=len(ucodes)).astype(np.float32)
        pos = np.searchsorted(self.codes, ucodes)
        hit = pos < len(self.codes)
        hit[hit] = self.codes[pos[hit]] == ucodes[hit]
        self.weights[pos[hit]] += add[hit]
        miss = ~hit
        if miss.any():
            self.codes = np.insert(self.codes, pos[miss], ucodes[miss])
            self.weights = np.insert(self.weights, pos[miss], add[miss])
        urows = ucodes // NUM_CLASSES
        first = np.ones(len(urows), dtype=bool)
        np.not_equal(urows[1:], urows[:-1], out=first[1:])
        return urows[first]

    def clear(self, rows: np.ndarray) -> None:
        """Drop every vote of ``rows`` (sorted, unique): ``votes[rows] = 0``."""
        if len(rows) == 0 or len(self.codes) == 0:
            return
        drop = spans(*self._row_spans(rows))
        if len(drop):
            self.codes = np.delete(self.codes, drop)
            self.weights = np.delete(self.weights, drop)

    def top(self, rows: np.ndarray) -> np.ndarray:
        """The most-voted class of each row (ties to the lower id; -1 without a vote > 0).

        Parameters
        ----------
        rows : (M,) int ndarray, database rows (any order)

        Returns
        -------
        (M,) int16 ndarray
        """
        out = np.full(len(rows), -1, dtype=np.int16)
        a, b = self._row_spans(rows)
        lengths = b - a
        has = np.flatnonzero(lengths > 0)
        if len(has) == 0:
            return out
        idx = spans(a[has], b[has])  # each row's entries, in class order
        w = self.weights[idx]
        starts = np.cumsum(lengths[has]) - lengths[has]
        best = np.maximum.reduceat(w, starts)
        seg = np.repeat(np.arange(len(has)), lengths[has])
        at_max = np.flatnonzero(w == best[seg])
        _, first = np.unique(seg[at_max], return_index=True)  # the lowest class reaching the max
        cls = (self.codes[idx[at_max[first]]] % NUM_CLASSES).astype(np.int16)
        voted = best > 0  # the weights are >= 0: a positive sum has a positive maximum
        out[has[voted]] = cls[voted]
        return out

    def dense(self, rows: np.ndarray) -> np.ndarray:
        """The votes of ``rows`` as a dense array; (M,) -> (M, NUM_CLASSES) float32."""
        out = np.zeros((len(rows), NUM_CLASSES), dtype=np.float32)
        a, b = self._row_spans(rows)
        idx = spans(a, b)
        if len(idx):
            which = np.repeat(np.arange(len(rows)), b - a)
            out[which, self.codes[idx] % NUM_CLASSES] = self.weights[idx]
        return out

    @classmethod
    def from_dense(cls, votes: np.ndarray) -> VoteTable:
        """The table of a dense (N, NUM_CLASSES) float32 array (the layout before the sparse table:
        zero entries are left out, which no result can tell from a zero vote)."""
        r, c = np.nonzero(votes)  # row-major: sorted by code
        return cls(r.astype(np.int64) * NUM_CLASSES + c, votes[r, c].astype(np.float32))

    @classmethod
    def checked(cls, codes: np.ndarray, weights: np.ndarray, n: int, *, where: str) -> VoteTable:
        """A table read from a file, for a store of ``n`` rows.

        Raises
        ------
        InputError
            Naming (after ``where``) a wrong dtype or shape, codes that are not strictly increasing
            or beyond the rows, or weights that are not finite and >= 0.
        """
        codes, weights = np.asarray(codes), np.asarray(weights)
        if codes.dtype != np.int64 or codes.ndim != 1:
            raise InputError(
                f"{where}: array 'vote_codes' is {codes.dtype} {codes.shape}, expected int64 (E,)"
            )
        if weights.dtype != np.float32 or weights.shape != codes.shape:
            raise InputError(
                f"{where}: array 'vote_weights' is {weights.dtype} {weights.shape}, expected float32 "
                f"{codes.shape} like 'vote_codes'"
            )
        if len(codes) and (codes[0] < 0 or codes[-1] >= n * NUM_CLASSES or np.any(np.diff(codes) <= 0)):
            raise InputError(
                f"{where}: 'vote_codes' must be strictly increasing row * {NUM_CLASSES} + class codes "
                f"of the {n} rows"
            )
        if not np.all(np.isfinite(weights)) or np.any(weights < 0):
            raise InputError(f"{where}: 'vote_weights' must be finite and >= 0")
        return cls(codes.copy(), weights.copy())
