"""What an update of the cost grid changed, and the small array helpers of the builder."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["CostmapUpdate"]


@dataclass(frozen=True)
class CostmapUpdate:
    """What one :meth:`CostmapBuilder.update` did.

    Attributes
    ----------
    window : (row0, row1, col0, col1)
        Half-open block of cells whose rules were re-run (the whole grid after a full rebuild).
    changed_in_window : (row1 - row0, col1 - col0) bool ndarray
        True where any layer changed (everywhere after a full rebuild); cells outside the window
        did not change.
    cells_touched : int
        Cells re-aggregated (holding re-analysed points now or before).
    points_changed : int
        Re-analysed or new points taken in.
    points_outside : int
        Of those, points not in the grid (non-finite, or outside a fixed extent).
    full : bool
        True when the whole grid was rebuilt: first update, growth, a shrunk cloud, or more than
        ``FULL_REBUILD_FRACTION`` of the points re-analysed (cheaper than the incremental way).
    grew : bool
        True when the grid grew; cell indices shift by the change of origin, and every cell
        counts as changed.
    """

    window: tuple[int, int, int, int]
    changed_in_window: np.ndarray
    cells_touched: int
    points_changed: int
    points_outside: int
    full: bool
    grew: bool

    @property
    def cells_changed(self) -> int:
        """Number of changed cells."""
        return int(np.count_nonzero(self.changed_in_window))

    @property
    def changed_cells(self) -> tuple[np.ndarray, np.ndarray]:
        """(rows, cols), (K,) int64 each: the changed cells in grid indices."""
        rr, cc = np.nonzero(self.changed_in_window)
        return rr + self.window[0], cc + self.window[2]

    def changed_mask(self, shape: tuple[int, int]) -> np.ndarray:
        """(H, W) bool: the changed cells on a grid of ``shape`` (the builder's shape)."""
        mask = np.zeros(shape, bool)
        r0, r1, c0, c1 = self.window
        mask[r0:r1, c0:c1] = self.changed_in_window
        return mask


def _cells_block(cells: np.ndarray, w: int) -> tuple[tuple[int, int, int, int], np.ndarray]:
    """The bounding window of flat cell ids and the mask of those cells in it."""
    rows, cols = np.divmod(cells, w)
    r0, c0 = int(rows.min()), int(cols.min())
    mask = np.zeros((int(rows.max()) + 1 - r0, int(cols.max()) + 1 - c0), bool)
    mask[rows - r0, cols - c0] = True
    return (r0, r0 + mask.shape[0], c0, c0 + mask.shape[1]), mask


def _merge_blocks(
    blocks: list[tuple[tuple[int, int, int, int], np.ndarray]],
) -> tuple[tuple[int, int, int, int], np.ndarray]:
    """One window and mask covering several (window, mask) pieces."""
    if not blocks:
        return (0, 0, 0, 0), np.zeros((0, 0), bool)
    if len(blocks) == 1:
        return blocks[0]
    r0 = min(b[0][0] for b in blocks)
    r1 = max(b[0][1] for b in blocks)
    c0 = min(b[0][2] for b in blocks)
    c1 = max(b[0][3] for b in blocks)
    mask = np.zeros((r1 - r0, c1 - c0), bool)
    for (a0, a1, b0, b1), m in blocks:
        mask[a0 - r0 : a1 - r0, b0 - c0 : b1 - c0] |= m
    return (r0, r1, c0, c1), mask


def _argsort_ints(key: np.ndarray) -> np.ndarray:
    """argsort of non-negative int64 keys: key and position packed into one int64 and sorted when
    they fit (``np.sort`` of int64 is ~2x faster than ``np.argsort`` here)."""
    n = len(key)
    if n == 0:
        return np.zeros(0, dtype=np.int64)
    idx_bits = max(int(n - 1).bit_length(), 1)
    if int(key.max()).bit_length() + idx_bits <= 63:
        return np.sort((key << idx_bits) | np.arange(n, dtype=np.int64)) & ((1 << idx_bits) - 1)
    return np.argsort(key, kind="stable")


def _sorted_unique(a: np.ndarray) -> np.ndarray:
    """Sorted distinct values of an int array (``np.unique`` hashes, which is ~10x slower here)."""
    s = np.sort(a)
    if s.size < 2:
        return s
    keep = np.empty(s.size, bool)
    keep[0] = True
    np.not_equal(s[1:], s[:-1], out=keep[1:])
    return s[keep]


def _differs(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Elementwise a != b, with NaN equal to NaN."""
    if a.dtype.kind == "f":
        return ~((a == b) | (np.isnan(a) & np.isnan(b)))
    return a != b
