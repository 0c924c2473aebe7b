"""Polylines in cell units shared by the grid bound and the post-processing of :func:`planner.plan`."""

from __future__ import annotations

import numpy as np

__all__: list[str] = []


def _dedupe(uv: np.ndarray) -> np.ndarray:
    """The polyline without repeated consecutive points (a zero-length segment has no heading)."""
    keep = np.ones(len(uv), bool)
    keep[1:] = np.any(np.diff(uv, axis=0) != 0.0, axis=1)
    return uv[keep]


def _headings(xy: np.ndarray) -> np.ndarray:
    """(K,) rad: at each vertex of ``xy`` (K, 2) the heading of the segment leaving it, at the last
    one that of the segment entering it."""
    d = np.diff(xy, axis=0)
    h = np.arctan2(d[:, 1], d[:, 0])
    return np.append(h, h[-1])
