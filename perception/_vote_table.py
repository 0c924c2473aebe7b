"""The class votes of the voxel store, kept sparsely: one entry per (row, class) that got a vote.

A dense (rows, NUM_CLASSES) float32 array costs 100 B per voxel although most voxels get votes for
one class (a simulated scan: 1.0 classes per voxel on average) and some for none. The table holds
one int64 code, ``row * NUM_CLASSES + class``, and one float32 sum per entry, sorted by code, so a
row's entries are contiguous and in class order: 12 B per (row, class) pair. The sums are the
dense array's (the same float32 additions in the same order), so the most-voted class is the same.

The entries are kept in row blocks: block ``b`` holds, sorted, those of rows ``[b * B, (b + 1) * B)``
(B = ``block_rows``, 2**16 by default: under 1 MB of entries at one class per row). A scan's new
entries go in with one ``np.insert`` per block it touches and a reset leaves with one ``np.delete``
per block, so each is a memmove of at most a block, not of the whole table: the cost per scan does
not grow with the map. A scan touches few blocks, as the store appends its new voxels' rows in scan
order and a scan sees mostly the recent ones.
"""

from __future__ import annotations

from collections.abc import Iterator

import numpy as np

from ._classes import NUM_CLASSES
from ._errors import InputError
from ._sets import spans

__all__ = ["VoteTable"]

_EMPTY = np.zeros(0, dtype=np.int64)
# Up to this many blocks, rows are grouped by one pass per block instead of a sort (40 k rows over
# two blocks: 0.11 ms against 0.61 for the radix sort).
_FEW_BLOCKS = 8


def _runs(keys: np.ndarray) -> tuple[list[int], list[int]]:
    """Start and end of each run of equal values of a sorted (M,) int array, M > 0."""
    cut = np.flatnonzero(keys[1:] != keys[:-1]) + 1
    return [0, *cut.tolist()], [*cut.tolist(), len(keys)]


def _row_spans(codes: np.ndarray, rows: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """First entry and one past the last entry in ``codes`` (sorted) of each row; (M,) -> two (M,)."""
    lo = np.asarray(rows, dtype=np.int64) * NUM_CLASSES
    return np.searchsorted(codes, lo), np.searchsorted(codes, lo + NUM_CLASSES)


def _top(codes: np.ndarray, weights: np.ndarray, rows: np.ndarray) -> np.ndarray:
    """The most-voted class of each row among the entries ``codes``, ``weights`` (ties to the lower id;
    -1 without a vote > 0); (M,) -> (M,) int16."""
    out = np.full(len(rows), -1, dtype=np.int16)
    a, b = _row_spans(codes, rows)
    lengths = b - a
    has = np.flatnonzero(lengths > 0)
    if len(has) == 0:
        return out
    idx = spans(a[has], b[has])  # each row's entries, in class order
    w = weights[idx]
    starts = np.cumsum(lengths[has]) - lengths[has]
    best = np.maximum.reduceat(w, starts)
    seg = np.repeat(np.arange(len(has)), lengths[has])
    at_max = np.flatnonzero(w == best[seg])
    _, first = np.unique(seg[at_max], return_index=True)  # the lowest class reaching the max
    cls = (codes[idx[at_max[first]]] % NUM_CLASSES).astype(np.int16)
    voted = best > 0  # the weights are >= 0: a positive sum has a positive maximum
    out[has[voted]] = cls[voted]
    return out


def _entries(
    codes: np.ndarray, weights: np.ndarray, rows: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The entries of ``rows`` among ``codes``, ``weights``: for each, the index into ``rows``, the
    class and the weight; (M,) -> three (K,) arrays (int64, int64, float32)."""
    a, b = _row_spans(codes, rows)
    idx = spans(a, b)
    return np.repeat(np.arange(len(rows)), b - a), codes[idx] % NUM_CLASSES, weights[idx]


class VoteTable:
    """Sparse per-row class votes; the dense view is ``votes[row, class]`` (0 where no entry).

    Parameters
    ----------
    codes : (E,) int64 ndarray, optional
        ``row * NUM_CLASSES + class`` of each entry, strictly increasing (copied into the blocks).
    weights : (E,) float32 ndarray, optional, with ``codes``
        The summed vote weight of each entry (>= 0).
    block_rows : int, keyword-only
        Rows per block, a power of two (module docstring).
    """

    def __init__(
        self,
        codes: np.ndarray | None = None,
        weights: np.ndarray | None = None,
        *,
        block_rows: int = 1 << 16,
    ) -> None:
        if block_rows < 1 or block_rows & (block_rows - 1):
            raise ValueError(f"VoteTable: block_rows must be a power of two, got {block_rows}")
        if (codes is None) != (weights is None):
            raise ValueError("VoteTable: codes and weights come together")
        self._shift = block_rows.bit_length() - 1  # row >> shift: the row's block
        self._span = block_rows * NUM_CLASSES  # code // span: the code's block
        self._codes: list[np.ndarray] = []  # per block, sorted
        self._weights: list[np.ndarray] = []
        if codes is not None and len(codes):
            codes = np.asarray(codes, dtype=np.int64)
            weights = np.asarray(weights, dtype=np.float32)
            nb = int(codes[-1]) // self._span + 1
            cuts = np.searchsorted(codes, np.arange(1, nb, dtype=np.int64) * self._span)
            self._codes = [c.copy() for c in np.split(codes, cuts)]
            self._weights = [w.copy() for w in np.split(weights, cuts)]

    def __len__(self) -> int:
        return sum(len(c) for c in self._codes)

    @property
    def codes(self) -> np.ndarray:
        """(E,) int64 ndarray: every entry's code, sorted (a new array, all blocks concatenated)."""
        return np.concatenate(self._codes) if self._codes else _EMPTY.copy()

    @property
    def weights(self) -> np.ndarray:
        """(E,) float32 ndarray: every entry's weight, in the order of ``codes`` (a new array)."""
        return np.concatenate(self._weights) if self._weights else np.zeros(0, dtype=np.float32)

    @property
    def nbytes(self) -> int:
        """Bytes of the blocks' arrays."""
        return sum(c.nbytes + w.nbytes for c, w in zip(self._codes, self._weights, strict=True))

    def _grow(self, n_blocks: int) -> None:
        """Empty blocks up to ``n_blocks``."""
        new = range(len(self._codes), n_blocks)
        self._codes.extend(np.zeros(0, dtype=np.int64) for _ in new)
        self._weights.extend(np.zeros(0, dtype=np.float32) for _ in new)

    def _add_block(self, b: int, ucodes: np.ndarray, add: np.ndarray) -> None:
        """``weights[code] += add`` in block ``b`` for the sorted distinct ``ucodes`` of that block."""
        codes, weights = self._codes[b], self._weights[b]
        pos = np.searchsorted(codes, ucodes)
        hit = pos < len(codes)
        hit[hit] = codes[pos[hit]] == ucodes[hit]
        weights[pos[hit]] += add[hit]
        miss = ~hit
        if miss.any():
            self._codes[b] = np.insert(codes, pos[miss], ucodes[miss])
            self._weights[b] = np.insert(weights, pos[miss], add[miss])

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
        if ucodes[0] < 0:  # a negative block would index the list of blocks from its end
            raise InputError("VoteTable.add: rows and class ids must be >= 0")
        # float64 sums per (row, class) in input order, then one float32 addition: the dense arithmetic
        add = np.bincount(inv, weights=weights, minlength=len(ucodes)).astype(np.float32)
        blocks = ucodes // self._span  # sorted: each block's codes are one segment
        self._grow(int(blocks[-1]) + 1)
        if blocks[0] == blocks[-1]:
            self._add_block(int(blocks[0]), ucodes, add)
        else:
            for s, e in zip(*_runs(blocks), strict=True):
                self._add_block(int(blocks[s]), ucodes[s:e], add[s:e])
        urows = ucodes // NUM_CLASSES
        first = np.ones(len(urows), dtype=bool)
        np.not_equal(urows[1:], urows[:-1], out=first[1:])
        return urows[first]

    def clear(self, rows: np.ndarray) -> None:
        """Drop every vote of ``rows`` (sorted, unique): ``votes[rows] = 0``."""
        if len(rows) == 0 or not self._codes:
            return
        rows = np.asarray(rows, dtype=np.int64)
        blocks = rows >> self._shift
        for s, e in zip(*_runs(blocks), strict=True):
            b = int(blocks[s])
            if b >= len(self._codes):
                break  # sorted: the rest are past the last block too
            if b < 0 or len(self._codes[b]) == 0:
                continue
            drop = spans(*_row_spans(self._codes[b], rows[s:e]))
            if len(drop):
                self._codes[b] = np.delete(self._codes[b], drop)
                self._weights[b] = np.delete(self._weights[b], drop)

    def _groups(self, rows: np.ndarray) -> Iterator[tuple[np.ndarray | slice, int]]:
        """``rows`` (int64, any order) grouped by block: the positions in ``rows`` (a slice where they
        are contiguous) and the block, for each block with entries that holds some of them."""
        n_blocks = len(self._codes)
        if len(rows) == 0 or n_blocks == 0:
            return
        blocks = rows >> self._shift
        lo, hi = int(blocks.min()), int(blocks.max())
        if lo == hi:  # the common case: one block, nothing to sort
            if 0 <= lo < n_blocks and len(self._codes[lo]):
                yield slice(0, len(rows)), lo
            return
        np.clip(blocks, 0, n_blocks, out=blocks)  # n_blocks: past the last block (a negative row: none)
        lo, hi = max(lo, 0), min(hi, n_blocks - 1)
        if hi - lo < _FEW_BLOCKS:  # a few blocks (a scan's rows): one pass each, 5x faster than a sort
            for b in range(lo, hi + 1):
                if len(self._codes[b]):
                    where = np.flatnonzero(blocks == b)
                    if len(where):
                        yield where, b
            return
        if np.all(blocks[1:] >= blocks[:-1]):  # sorted rows: each block's are one slice already
            order, sorted_blocks = None, blocks
        else:
            small = np.uint8 if n_blocks < 1 << 8 else np.uint16 if n_blocks < 1 << 16 else np.int64
            order = np.argsort(blocks.astype(small), kind="stable")  # a radix sort on 8 and 16 bits
            sorted_blocks = blocks[order]
        for s, e in zip(*_runs(sorted_blocks), strict=True):
            b = int(sorted_blocks[s])
            if b < n_blocks and len(self._codes[b]):
                yield (slice(s, e) if order is None else order[s:e]), b

    def top(self, rows: np.ndarray) -> np.ndarray:
        """The most-voted class of each row (ties to the lower id; -1 without a vote > 0).

        Parameters
        ----------
        rows : (M,) int ndarray, database rows (any order)

        Returns
        -------
        (M,) int16 ndarray
        """
        rows = np.asarray(rows, dtype=np.int64)
        out = np.full(len(rows), -1, dtype=np.int16)
        for where, b in self._groups(rows):
            out[where] = _top(self._codes[b], self._weights[b], rows[where])
        return out

    def dense(self, rows: np.ndarray) -> np.ndarray:
        """The votes of ``rows`` (any order) as a dense array; (M,) -> (M, NUM_CLASSES) float32."""
        rows = np.asarray(rows, dtype=np.int64)
        out = np.zeros((len(rows), NUM_CLASSES), dtype=np.float32)
        for where, b in self._groups(rows):
            which, cls, w = _entries(self._codes[b], self._weights[b], rows[where])
            out[which + where.start if isinstance(where, slice) else where[which], cls] = w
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
        return cls(codes, weights)  # the blocks are copies
