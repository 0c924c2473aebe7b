"""Checks of one scan's inputs for :meth:`TraversabilityAnalyser.update`: each raises
:class:`InputError` naming the argument and what is wrong with it, before any state changes."""

from __future__ import annotations

import numpy as np

from ._classes import NUM_CLASSES
from ._errors import InputError
from ._vehicle import Vehicle

__all__ = ["check_classes", "check_footprint", "check_origin", "check_points", "finite_rows"]


def finite_rows(pts: np.ndarray) -> np.ndarray:
    """Rows without NaN or inf; (N, 3) -> (N,) bool.

    A row sum is NaN when a coordinate is NaN (or +inf and -inf meet), and +-inf when a coordinate
    is infinite or finite ones overflow; only those rare infinite sums are checked coordinate-wise.
    """
    with np.errstate(over="ignore", invalid="ignore"):
        total = pts[:, 0] + pts[:, 1] + pts[:, 2]
    ok = np.isfinite(total)
    suspect = np.flatnonzero(np.isinf(total))
    if len(suspect):
        ok[suspect] = np.isfinite(pts[suspect]).all(axis=1)
    return ok


def check_points(points: np.ndarray) -> np.ndarray:
    """The scan as (N, 3) float64, m; any empty array is the empty scan (0, 3)."""
    arr = np.asarray(points)
    if arr.size == 0 and arr.ndim <= 2 and (arr.ndim < 2 or arr.shape[1] in (0, 3)):
        return np.zeros((0, 3))  # an empty scan, however it is spelt
    if arr.ndim != 2 or arr.shape[1] != 3:
        raise InputError(f"points must be an (N, 3) array of x, y, z, got shape {arr.shape}")
    if not (np.issubdtype(arr.dtype, np.floating) or np.issubdtype(arr.dtype, np.integer)):
        raise InputError(f"points must be numeric, got dtype {arr.dtype}")
    return arr.astype(np.float64, copy=False)


def check_origin(origin: np.ndarray | None) -> np.ndarray:
    """The sensor position as (3,) float64, m (None: the world's origin)."""
    if origin is None:
        return np.zeros(3)
    o = np.asarray(origin)
    if o.shape != (3,) or not (np.issubdtype(o.dtype, np.floating) or np.issubdtype(o.dtype, np.integer)):
        raise InputError(f"origin must be the sensor position, a (3,) array of x, y, z, got shape {o.shape}")
    o = o.astype(np.float64)
    if not np.isfinite(o).all():
        raise InputError(f"origin must be finite, got {o.tolist()}")
    return o


def check_classes(class_ids: np.ndarray, n: int, name: str = "class_ids") -> np.ndarray:
    """(n,) RUGD class ids (-1: unknown) as int64; ``name`` is the argument the error names."""
    ids = np.asarray(class_ids)
    if ids.shape != (n,):
        raise InputError(f"{name} must have shape ({n},) like the points, got {ids.shape}")
    if not np.issubdtype(ids.dtype, np.integer):
        raise InputError(f"{name} must be integers (RUGD ids, -1 unknown), got dtype {ids.dtype}")
    if n and (ids.min() < -1 or ids.max() >= NUM_CLASSES):
        bad = ids[(ids < -1) | (ids >= NUM_CLASSES)][0]
        raise InputError(f"{name} must be in [-1, {NUM_CLASSES - 1}], got {int(bad)}")
    return ids.astype(np.int64)


def check_footprint(footprint_m: object, vehicle: Vehicle) -> tuple[float, float]:
    """(length, width) of the scanning vehicle's body, m (None: ``vehicle``'s own)."""
    if footprint_m is None:
        return float(vehicle.length), float(vehicle.width)
    f = np.asarray(footprint_m, dtype=np.float64) if np.ndim(footprint_m) == 1 else None
    if f is None or f.shape != (2,) or not np.all(np.isfinite(f)) or np.any(f <= 0):
        raise InputError(
            f"footprint_m must be the vehicle's length and width (two numbers > 0), got {footprint_m!r}"
        )
    return float(f[0]), float(f[1])
