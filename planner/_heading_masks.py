"""The heading masks of :class:`planner._footprint.FootprintMasks`, built by dilation: per sub-cell
position and heading bin, the obstacle cells dilated by the kernel of the cell offsets a pose there
may reach (the kernels: :func:`planner._rectangle._box_meets_rectangle`, the model and its error
bounds: :mod:`planner._footprint`), one OpenCV dilation per row-run length shared by every kernel.
"""

from __future__ import annotations

import math

import cv2
import numpy as np

from ._rectangle import _box_meets_rectangle

__all__ = ["dilated_masks", "kernel_runs"]


def dilated_masks(
    obs: np.ndarray, k: int, sub: int, half_length: float, half_width: float, *, outside_free: bool
) -> tuple[np.ndarray, np.ndarray]:
    """The masks by sub-cell position (:attr:`FootprintMasks.planes`, (S, S, H, W) uint64) and the cells
    with a sub-cell where some bin is free ((H, W) bool).

    ``obs`` (H, W) bool obstacle cells, ``k`` bins over 180 degrees, ``sub`` sub-cells per cell side,
    the grown rectangle's half-sizes in cells; beyond the grid obstacles everywhere unless
    ``outside_free``. Bin ``b`` of a sub-cell position is the obstacles dilated by that position's
    kernel for the bin (``d[i, j]``: an obstacle at ``(i + a, j + c)`` for some kernel offset ``(a, c)``).
    A kernel is a union of row runs, so the dilation is the union of the obstacles' horizontal run
    maxima (one OpenCV dilation per run length, shared by every kernel) shifted to each run: OR-ed,
    under that mask, into the bin's bit of a byte (bit ``b mod 8`` of byte ``b div 8``; runs shared by
    bins of one byte in one operation), the bytes then merged into one little-endian uint64 per cell.
    """
    h, w = obs.shape
    planes = np.zeros((sub, sub, h, w), "<u8")  # little-endian: the bytes below are merged into it
    if not obs.any() and outside_free:
        return planes, np.ones((h, w), bool)
    full = np.uint64((1 << k) - 1)
    bin_rad = math.pi / k
    r = math.ceil(math.hypot(half_length, half_width)) + 2
    off = np.arange(-r, r + 1, dtype=np.float64)
    dy, dx = np.meshgrid(off, off, indexing="ij")
    box = 0.5 + 0.5 / sub  # half an obstacle cell plus half a sub-cell of positions
    cos_sin = [(math.cos(b * bin_rad), math.sin(b * bin_rad)) for b in range(k)]
    cos, sin = (np.array(v)[:, None, None] for v in zip(*cos_sin, strict=True))
    # the obstacles padded by the kernels' reach (the space beyond the edge an obstacle unless free) and
    # their maxima over runs of each length: runs[L][y, x] = any obstacle in padded[y, x : x + L]
    pad = r + 1
    padded = np.pad(obs.astype(np.uint8), pad, constant_values=0 if outside_free else 1)
    runs: dict[int, np.ndarray] = {}
    n_bytes = (k + 7) // 8
    byte = [np.empty((h, w), np.uint8) for _ in range(n_bytes)]
    zeros = [np.zeros((h, w), np.uint8)] * (8 - n_bytes)
    free = np.empty((h, w), bool)
    some_free = np.zeros((h, w), bool)
    for sy in range(sub):
        for sx in range(sub):
            # obstacle cell (a, c) minus positions in sub-cell (sx, sy): a box round this centre, against
            # the rectangle at every bin's centre heading: (K, 2r + 1, 2r + 1) kernels
            cx, cy = dx + 0.5 - (sx + 0.5) / sub, dy + 0.5 - (sy + 0.5) / sub
            kernels = _box_meets_rectangle(cx, cy, box, cos, sin, half_length, half_width)
            for y in byte:
                y[:] = 0
            for (ky, kx, length, j), bits in kernel_runs(kernels).items():
                run = runs.get(length)
                if run is None:
                    run = runs[length] = cv2.dilate(
                        padded, np.ones((1, length), np.uint8), anchor=(0, 0), borderType=cv2.BORDER_CONSTANT
                    )
                y0, x0 = pad + ky - r, pad + kx - r
                cv2.bitwise_or(byte[j], (bits, 0, 0, 0), dst=byte[j], mask=run[y0 : y0 + h, x0 : x0 + w])
            cv2.merge(byte + zeros, dst=planes[sy, sx].view(np.uint8).reshape(h, w, 8))
            np.not_equal(planes[sy, sx], full, out=free)
            some_free |= free
    return planes, some_free


def kernel_runs(kernels: np.ndarray) -> dict[tuple[int, int, int, int], int]:
    """The row runs of (K, R, R) bool kernels, kernel ``b`` the bin ``b``: (row, first column, length,
    byte ``b div 8``) -> the bits ``1 << (b mod 8)`` of the bins of that byte that have the run."""
    edges = np.diff(np.pad(kernels, ((0, 0), (0, 0), (1, 1))).astype(np.int8), axis=2)
    bins, rows, starts = np.nonzero(edges == 1)  # in the same order as the ends: by bin, row, column
    ends = np.nonzero(edges == -1)[2]
    out: dict[tuple[int, int, int, int], int] = {}
    for b, ky, x0, x1 in zip(bins.tolist(), rows.tolist(), starts.tolist(), ends.tolist(), strict=True):
        key = (ky, x0, x1 - x0, b // 8)
        out[key] = out.get(key, 0) | (1 << (b % 8))
    return out
