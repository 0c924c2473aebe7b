"""Regions and noise shared by the terrain pieces and the vegetation: where a piece applies (a box, a
disc, a polygon, or the whole world), distances to polylines, and smooth random fields.

Sizes in metres, angles in degrees; arrays are node or cell lattices of the heightfield.
"""

from __future__ import annotations

import itertools

import numpy as np
from scipy import ndimage

__all__ = ["local_frame", "polyline_distance", "ragged_cells", "region_check", "region_mask", "smooth_noise"]


def region_check(piece: object) -> list[tuple[str, str]]:
    """Exactly one of size_m / radius_m / polygon_m (or none: the whole world) for region pieces."""
    given = [k for k in ("size_m", "radius_m", "polygon_m") if getattr(piece, k) is not None]
    if len(given) > 1:
        return [(given[1], f"cannot be given together with '{given[0]}'")]
    if given and given[0] != "polygon_m" and piece.center_m is None:  # type: ignore[attr-defined]
        return [("center_m", f"is required with '{given[0]}'")]
    return []


def local_frame(x: np.ndarray, y: np.ndarray, center: tuple[float, ...], yaw_deg: float):
    """Coordinates in a frame at ``center`` turned by ``yaw_deg``: u along the yaw, v to its left."""
    c, s = np.cos(np.radians(yaw_deg)), np.sin(np.radians(yaw_deg))
    dx, dy = x - center[0], y - center[1]
    return c * dx + s * dy, -s * dx + c * dy


def region_mask(x: np.ndarray, y: np.ndarray, piece: object) -> np.ndarray:
    """Points (x, y) inside a piece's region (box, disc, polygon; everything when none is given)."""
    size, radius, poly = piece.size_m, piece.radius_m, piece.polygon_m  # type: ignore[attr-defined]
    if poly is not None:
        from matplotlib.path import Path

        pts = np.stack([x.ravel(), y.ravel()], axis=1)
        return Path(np.asarray(poly)).contains_points(pts).reshape(x.shape)
    if radius is not None:
        cx, cy = piece.center_m  # type: ignore[attr-defined]
        return np.hypot(x - cx, y - cy) <= radius
    if size is not None:
        u, v = local_frame(x, y, piece.center_m, piece.yaw_deg)  # type: ignore[attr-defined]
        return (np.abs(u) <= size[0] / 2) & (np.abs(v) <= size[1] / 2)
    return np.ones(x.shape, dtype=bool)


def polyline_distance(x: np.ndarray, y: np.ndarray, pts: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Distance of points to a polyline, and the arc length (m) of the nearest point on it."""
    best = np.full(x.shape, np.inf)
    arc = np.zeros(x.shape)
    s0 = 0.0
    for a, b in itertools.pairwise(pts):
        d = b - a
        seg = float(np.hypot(*d))
        t = np.clip(((x - a[0]) * d[0] + (y - a[1]) * d[1]) / max(seg * seg, 1e-12), 0.0, 1.0)
        dist = np.hypot(x - a[0] - t * d[0], y - a[1] - t * d[1])
        closer = dist < best
        best = np.where(closer, dist, best)
        arc = np.where(closer, s0 + t * seg, arc)
        s0 += seg
    return best, arc


def smooth_noise(shape: tuple[int, int], spacing_nodes: float, rng: np.random.Generator) -> np.ndarray:
    """Uniform [-1, 1] values on a coarse lattice (``spacing_nodes`` apart), cubic-interpolated."""
    ny, nx = shape
    cy, cx = int(np.ceil(ny / spacing_nodes)) + 4, int(np.ceil(nx / spacing_nodes)) + 4
    coarse = rng.uniform(-1.0, 1.0, size=(cy, cx))
    iy, ix = np.meshgrid(
        np.arange(ny) / spacing_nodes + 1.5, np.arange(nx) / spacing_nodes + 1.5, indexing="ij"
    )
    return ndimage.map_coordinates(coarse, [iy, ix], order=3, mode="nearest")


def ragged_cells(hf: object, piece: object, rng: np.random.Generator) -> np.ndarray:
    """(Ny, Nx) bool: the heightfield cells whose centres lie in a piece's region, its boundary made
    ragged by the piece's ``irregular_m`` (smooth noise of that amplitude, m; 0: exact)."""
    x, y = hf.xc, hf.yc  # type: ignore[attr-defined]
    amp = piece.irregular_m  # type: ignore[attr-defined]
    if amp > 0:
        spacing = max(2 * amp / hf.res, 1.0)  # type: ignore[attr-defined]
        x = x + amp * smooth_noise(x.shape, spacing, rng)
        y = y + amp * smooth_noise(y.shape, spacing, rng)
    return region_mask(x, y, piece)
