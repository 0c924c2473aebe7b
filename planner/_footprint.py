"""The vehicle's oriented footprint: a rectangle checked against a grid's obstacle cells.

**Model.** The vehicle is a ``length x width`` rectangle centred on the pose, its long side along the
yaw (the model of ``scenarios``' safety check). A pose is valid when the rectangle, grown by
``margin_m``, touches no obstacle cell (closed squares). Only the heading modulo 180 degrees matters
(the rectangle is symmetric).

**Heading masks.** Headings are cut into ``K`` bins of ``w = 180 / K`` degrees, bin ``k`` centred on
``k w``; positions into sub-cells, each cell split into ``S x S``. For every bin and sub-cell
position the obstacle grid is dilated (OpenCV) by a kernel of the cell offsets a pose there can
reach, and the results are packed into one ``uint64`` per sub-cell (bit ``k`` set: some pose in this
sub-cell with a heading in bin ``k`` may touch an obstacle). A kernel offset ``(a, b)`` (rows, cols)
is set when the box "obstacle cell ``(a, b)`` minus every position of the sub-cell" meets the
rectangle at the bin's centre heading with half-sizes grown by ``e``:

- the box holds the whole obstacle cell and every position of the pose in its (closed) sub-cell, so
  the check is conservative by at most one sub-cell (``res / S``) in x and y, never optimistic;
- rotating the rectangle by up to ``w / 2`` moves its points by at most ``e = 2 rho sin(w / 4)``
  (``rho`` its circumradius), so a rectangle grown by ``e`` covers every heading of the bin. ``K``
  is the smallest count with ``e <= max_sweep_error_m`` (at most :data:`MAX_HEADINGS`; the actual
  ``e`` is used and reported when the cap binds), ``S`` the smallest with ``res / S <=
  max_position_error_m`` (at most :data:`MAX_SUBCELLS`, and fewer on very large grids);
- ``extra_cells`` grows it further (the sagitta of curve chords for car-like vehicles).

So a segment whose sub-cells are all free in the bin of its heading, or a turn whose vertex sub-cell
is free in every bin the turn sweeps, cannot put the rectangle on an obstacle cell. Lookups take
cell units (``u = (x - origin_x) / res``), as :class:`planner.CellCosts`.
"""

from __future__ import annotations

import hashlib
import math
import time
from collections import OrderedDict
from dataclasses import dataclass

import cv2
import numpy as np

from costmap import CostGrid, LethalReason, world_to_units
from perception import InputError, Vehicle

from ._traverse import traverse

__all__ = [
    "MAX_HEADINGS",
    "MAX_SUBCELLS",
    "MAX_SUBCELL_COUNT",
    "Footprint",
    "FootprintMasks",
    "clear_memo",
    "footprint_masks",
    "obstacle_cells",
    "rectangle_cells",
]

#: Most heading bins (one bit of a uint64 per bin).
MAX_HEADINGS = 64

#: Most sub-cells per cell side.
MAX_SUBCELLS = 8

#: Most sub-cells in all (the masks take 8 bytes each): fewer sub-cells per side on larger grids.
MAX_SUBCELL_COUNT = 6_000_000

_TOL = 1e-9  # cell units: touching counts as overlapping (kernels); half-open cells (rectangle_cells)
_ZERO = np.zeros(1)
_ONE = np.ones(1)
_CACHE: OrderedDict[tuple, FootprintMasks] = OrderedDict()
_CACHE_SIZE = 4


@dataclass(frozen=True)
class Footprint:
    """A rectangular vehicle footprint.

    Attributes
    ----------
    length_m, width_m : float
        Size of the rectangle, m (long side along the yaw); the pose is its centre.
    margin_m : float
        Extra clearance all round, m (0: the rectangle itself).
    max_sweep_error_m : float
        Largest distance the rectangle's points may move within one heading bin, m; sets the
        number of bins (see the module text).
    max_position_error_m : float
        Largest sub-cell side, m; sets the sub-cells per cell (the check's positional margin).
    """

    length_m: float
    width_m: float
    margin_m: float = 0.0
    max_sweep_error_m: float = 0.05
    max_position_error_m: float = 0.05

    def validate(self) -> Footprint:
        """Raise InputError naming a bad field; returns self."""
        for name in ("length_m", "width_m", "max_sweep_error_m", "max_position_error_m"):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0):
                raise InputError(f"Footprint.{name} must be a finite number > 0, got {v!r}")
        if not (
            isinstance(self.margin_m, (int, float)) and math.isfinite(self.margin_m) and self.margin_m >= 0
        ):
            raise InputError(f"Footprint.margin_m must be a finite number >= 0, got {self.margin_m!r}")
        return self

    @classmethod
    def of(cls, vehicle: Vehicle, **kw: float) -> Footprint:
        """The rectangle of ``vehicle`` (``length`` x ``width``), with optional fields of this class."""
        return cls(float(vehicle.length), float(vehicle.width), **kw).validate()

    @property
    def circumradius_m(self) -> float:
        """Radius of the circle round the rectangle grown by the margin, m."""
        return math.hypot(0.5 * self.length_m + self.margin_m, 0.5 * self.width_m + self.margin_m)


def _box_meets_rectangle(
    dx: np.ndarray, dy: np.ndarray, box: float, c: np.ndarray, s: np.ndarray, hl: float, hw: float
) -> np.ndarray:
    """Separating-axis test: the axis-aligned box of half-size ``box`` centred at (dx, dy) against the
    rectangle centred at 0 with axes (c, s), (-s, c) and half-sizes (hl, hw); touching counts."""
    ac, as_ = np.abs(c), np.abs(s)
    return (
        (np.abs(dx) <= box + hl * ac + hw * as_ + _TOL)
        & (np.abs(dy) <= box + hl * as_ + hw * ac + _TOL)
        & (np.abs(dx * c + dy * s) <= hl + box * (ac + as_) + _TOL)
        & (np.abs(dy * c - dx * s) <= hw + box * (ac + as_) + _TOL)
    )


class FootprintMasks:
    """Per-sub-cell bit masks of the heading bins at which the footprint may touch an obstacle.

    Parameters
    ----------
    obstacles : (H, W) bool ndarray
        Cells the rectangle must not touch (rows along y, columns along x).
    footprint : Footprint
    resolution_m : float
        Cell size, m.
    extra_cells : float
        Further growth of the rectangle, cells (e.g. the sagitta of curve chords).

    Attributes
    ----------
    shape : (H, W)
    headings : int
        K, the number of bins over 180 degrees.
    subcells : int
        S, sub-cells per cell side.
    bin_rad : float
        Bin width, rad.
    sweep_error_m, position_error_m : float
        The bounds ``e`` and ``res / S`` actually used, m.
    flat : ((S H + 2) * (S W + 2),) uint64 ndarray
        The masks of the sub-cells, padded by one ring of zeros; positions outside the grid hold no
        obstacle for the body (the centre's validity is the cost's job).
    full : numpy.uint64
        The mask with every bin set.
    bits : (K,) uint64 ndarray
        The mask of each bin.
    build_time_s : float
    key : tuple
        What the masks are made of (the obstacles' content, the footprint, the cell size, the extra
        growth): equal keys, equal masks.
    """

    def __init__(
        self, obstacles: np.ndarray, footprint: Footprint, resolution_m: float, *, extra_cells: float = 0.0
    ) -> None:
        tick = time.perf_counter()
        footprint.validate()
        obs = np.asarray(obstacles, dtype=bool)
        if obs.ndim != 2:
            raise InputError(f"obstacles must be a 2-D array, got shape {obs.shape}")
        if not (math.isfinite(resolution_m) and resolution_m > 0):
            raise InputError(f"resolution_m must be a finite number > 0, got {resolution_m!r}")
        res = float(resolution_m)
        self.key = _masks_key(obs, footprint, res, float(extra_cells))
        h, w = obs.shape
        hl = (0.5 * footprint.length_m + footprint.margin_m) / res
        hw = (0.5 * footprint.width_m + footprint.margin_m) / res
        rho = math.hypot(hl, hw)
        e_max = footprint.max_sweep_error_m / res
        k = math.ceil(math.pi / (4.0 * math.asin(min(1.0, e_max / (2.0 * rho)))))
        k = int(min(max(k, 4), MAX_HEADINGS))
        sub = math.ceil(res / footprint.max_position_error_m - 1e-9)
        sub = int(max(1, min(sub, MAX_SUBCELLS, math.isqrt(MAX_SUBCELL_COUNT // max(h * w, 1)))))
        self.shape = obs.shape
        self.footprint = footprint
        self.resolution_m = res
        self.headings = k
        self.subcells = sub
        self.bin_rad = math.pi / k
        e = 2.0 * rho * math.sin(self.bin_rad / 4.0)
        self.sweep_error_m = e * res
        self.position_error_m = res / sub
        self.extra_cells = float(extra_cells)
        grow = e + self.extra_cells
        padded = np.zeros((sub * h + 2, sub * w + 2), np.uint64)
        src = obs.astype(np.uint8)
        r = math.ceil(math.hypot(hl + grow, hw + grow)) + 2
        off = np.arange(-r, r + 1, dtype=np.float64)
        dy, dx = np.meshgrid(off, off, indexing="ij")
        box = 0.5 + 0.5 / sub  # half an obstacle cell plus half a sub-cell of positions
        acc = np.zeros((h, w), np.uint64)  # the bits of one sub-cell position, all bins
        for sy in range(sub if src.any() else 0):
            for sx in range(sub):
                acc[:] = 0
                done: dict[bytes, np.ndarray] = {}  # nearby sub-cells often share a kernel: dilate once
                for b in range(k):
                    th = b * self.bin_rad
                    # obstacle cell (a, b) minus positions in sub-cell (sx, sy): a box round this centre
                    cx, cy = dx + 0.5 - (sx + 0.5) / sub, dy + 0.5 - (sy + 0.5) / sub
                    kern = _box_meets_rectangle(
                        cx, cy, box, math.cos(th), math.sin(th), hl + grow, hw + grow
                    ).astype(np.uint8)
                    key = kern.tobytes()
                    if key not in done:
                        done[key] = cv2.dilate(src, kern, borderType=cv2.BORDER_CONSTANT, borderValue=0)
                    # d[i, j] = any obstacle at (i + a, j + b) for the kernel's offsets (a, b)
                    np.bitwise_or(acc, np.uint64(1 << b), out=acc, where=done[key].view(bool))
                padded[1 + sy : 1 + sub * h : sub, 1 + sx : 1 + sub * w : sub] = acc
        self.flat = padded.ravel()
        self.stride = sub * w + 2
        self.full = np.uint64((1 << k) - 1)
        self.bits = np.array([1 << b for b in range(k)], dtype=np.uint64)
        # _range[k0, n]: the bins k0 .. k0 + n - 1 (mod K)
        table = np.zeros((k, k + 1), dtype=np.uint64)
        for k0 in range(k):
            for n in range(k + 1):
                m = ((1 << n) - 1) << k0
                table[k0, n] = (m & ((1 << k) - 1)) | (m >> k)
        self._range = table
        self.build_time_s = time.perf_counter() - tick

    # -- headings -----------------------------------------------------------------------------
    def bin_of(self, yaw: float) -> int:
        """The bin of one heading (rad)."""
        return math.floor(yaw / self.bin_rad + 0.5) % self.headings

    def bins(self, yaw: np.ndarray) -> np.ndarray:
        """(N,) int64: the bins of headings (rad)."""
        return (
            np.floor(np.asarray(yaw, dtype=np.float64) / self.bin_rad + 0.5).astype(np.int64) % self.headings
        )

    def sweep_masks(
        self, yaw0: np.ndarray, yaw1: np.ndarray, widen_rad: float | np.ndarray = 0.0
    ) -> np.ndarray:
        """(N,) uint64: the bins swept turning from ``yaw0`` to ``yaw1`` the shorter way (the turn in
        (-pi, pi]), the interval widened by ``widen_rad`` at both ends."""
        y0 = np.asarray(yaw0, dtype=np.float64).reshape(-1)
        turn = np.angle(np.exp(1j * (np.asarray(yaw1, dtype=np.float64).reshape(-1) - y0)))
        lo = np.minimum(y0, y0 + turn) - widen_rad
        hi = np.maximum(y0, y0 + turn) + widen_rad
        k_lo = np.floor(lo / self.bin_rad + 0.5).astype(np.int64)
        n = np.floor(hi / self.bin_rad + 0.5).astype(np.int64) - k_lo + 1
        return self._range[k_lo % self.headings, np.minimum(n, self.headings)]

    # -- positions (cell units) -----------------------------------------------------------------
    def _index(self, fu: np.ndarray, fv: np.ndarray) -> np.ndarray:
        """Flat indices of sub-cells (sub-cell units, clipped to the padding ring)."""
        h, w = self.shape
        sub = self.subcells
        return np.clip(fv + 1, 0, sub * h + 1) * self.stride + np.clip(fu + 1, 0, sub * w + 1)

    def segment_cells(self, p0: np.ndarray, p1: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The sub-cells segments cross: (segment index, flat index) of each piece; every point of a
        segment lies in the closed square of one of its pieces. ``p0, p1`` (N, 2) cell units."""
        sub = self.subcells
        tr = traverse(np.asarray(p0, dtype=np.float64) * sub, np.asarray(p1, dtype=np.float64) * sub)
        return tr.seg, self._index(tr.col, tr.row)

    def segment_blocked(self, u0: float, v0: float, u1: float, v1: float, mask: np.uint64) -> bool:
        """One segment (cell units, length > 0): a sub-cell it crosses is blocked in ``mask``. The
        rule of :meth:`segment_cells` with as few numpy calls as possible (OMPL's callbacks)."""
        sub = self.subcells
        a0, b0, du, dv = u0 * sub, v0 * sub, (u1 - u0) * sub, (v1 - v0) * sub
        parts = [_ZERO]
        if du != 0.0:
            lo, hi = (a0, a0 + du) if du > 0 else (a0 + du, a0)
            parts.append((np.arange(math.floor(lo) + 1.0, math.ceil(hi)) - a0) * (1.0 / du))
        if dv != 0.0:
            lo, hi = (b0, b0 + dv) if dv > 0 else (b0 + dv, b0)
            parts.append((np.arange(math.floor(lo) + 1.0, math.ceil(hi)) - b0) * (1.0 / dv))
        parts.append(_ONE)
        t = np.concatenate(parts)
        t.sort()
        dt = t[1:] - t[:-1]
        tm = (t[:-1] + 0.5 * dt)[dt > 1e-12]  # (as traverse: vertex crossings are not pieces)
        cell = np.floor(np.multiply.outer(tm, (du, dv)) + np.array((a0 + 1.0, b0 + 1.0))) @ (1.0, self.stride)
        return bool(np.any(self.flat[cell.astype(np.intp)] & mask))

    def covering_masks(self, uv: np.ndarray) -> np.ndarray:
        """(4, N) uint64: the masks of the sub-cells whose closed squares hold point ``uv[i]`` (cell
        units; repeated where fewer than 4 do). A point on a sub-cell border lies in the closed squares
        on both sides of it; on the grid's outer border only the inner side is a sub-cell (the
        padding holds no masks)."""
        p = np.asarray(uv, dtype=np.float64).reshape(-1, 2) * self.subcells
        n = np.array([self.subcells * self.shape[1], self.subcells * self.shape[0]], dtype=np.float64)
        r = np.round(p)
        on = np.abs(p - r) <= _TOL
        f = np.floor(p)
        lo, hi = np.where(on, r - 1, f), np.where(on, r, f)
        edge = on & ((r == 0) | (r == n))
        lo = np.where(edge, np.clip(lo, 0, n - 1), lo)
        hi = np.where(edge, np.clip(hi, 0, n - 1), hi)
        # (N, 2) sub-cell columns and rows of the sides, clipped to the padding ring once
        lo = np.clip(lo + 1, 0, n + 1).astype(np.int64)
        hi = np.clip(hi + 1, 0, n + 1).astype(np.int64)
        rows = np.stack([lo[:, 1], hi[:, 1]]) * self.stride  # (2, N)
        cols = np.stack([lo[:, 0], hi[:, 0]])
        return self.flat[(cols[:, None, :] + rows[None, :, :]).reshape(4, -1)]

    def points_free(self, uv: np.ndarray, masks: np.ndarray | np.uint64) -> np.ndarray:
        """(N,) bool: a sub-cell whose closed square holds point ``uv[i]`` (cell units) is free in
        every bin of ``masks[i]`` (the pose at that point, at any of those headings, is valid). Points
        on the grid's outer border count as inside (the sub-cell on the grid's side)."""
        cover = self.covering_masks(uv)
        m = np.broadcast_to(np.asarray(masks, dtype=np.uint64), (cover.shape[1],))
        return np.any((cover & m) == 0, axis=0)

    def _subcell_mask(self, u: float, v: float) -> np.uint64:
        """The mask of the sub-cell holding point (u, v), cell units (a point on the grid's top or
        right border: the sub-cell below or left of it)."""
        sub = self.subcells
        h, w = self.shape
        col, row = math.floor(u * sub), math.floor(v * sub)
        if col == sub * w and u <= w:
            col -= 1
        if row == sub * h and v <= h:
            row -= 1
        return self.flat[(row + 1) * self.stride + col + 1]

    def point_turn_free(self, u: float, v: float, *, every: bool) -> bool:
        """One point (cell units): its sub-cell is free at every heading (``every``), or at some (a
        point on the grid's top or right border: the sub-cell below or left of it)."""
        m = self._subcell_mask(u, v)
        return bool(m == 0) if every else bool(m != self.full)

    def turn_free(self, u: float, v: float, yaw0: float, yaw1: float, widen_rad: float = 0.0) -> bool:
        """One turn on the spot (OMPL's callbacks): the sub-cell of point (u, v), cell units, is free in
        every bin swept turning from ``yaw0`` to ``yaw1`` (rad) the shorter way, widened by
        ``widen_rad`` at both ends. The rule of :meth:`sweep_masks` and :meth:`points_free` without
        numpy; a point on a sub-cell border is looked up in the sub-cell above / right of it (the
        batch check accepts either side: this one is never more lenient)."""
        turn = (yaw1 - yaw0 + math.pi) % (2.0 * math.pi) - math.pi
        if turn == -math.pi:
            turn = math.pi  # the shorter way of a half turn is in (-pi, pi], as in sweep_masks
        lo, hi = min(yaw0, yaw0 + turn) - widen_rad, max(yaw0, yaw0 + turn) + widen_rad
        k_lo = math.floor(lo / self.bin_rad + 0.5)
        n = math.floor(hi / self.bin_rad + 0.5) - k_lo + 1
        m = self._subcell_mask(u, v)
        return not (m & self._range[k_lo % self.headings, min(n, self.headings)])

    def some_heading_free(self) -> np.ndarray:
        """(H, W) bool: cells with a sub-cell where some heading bin is free."""
        h, w = self.shape
        sub = self.subcells
        inner = self.flat.reshape(sub * h + 2, sub * w + 2)[1:-1, 1:-1] != self.full
        return inner.reshape(h, sub, w, sub).any(axis=(1, 3))

    def grid(self) -> np.ndarray:
        """(S H, S W) uint64: the sub-cell masks without the padding."""
        h, w = self.shape
        sub = self.subcells
        return self.flat.reshape(sub * h + 2, sub * w + 2)[1:-1, 1:-1]

    def describe(self) -> dict[str, float]:
        """Statistics for a plan: the footprint, K, S, the bounds and the build time."""
        fp = self.footprint
        return {
            "length_m": fp.length_m,
            "width_m": fp.width_m,
            "margin_m": fp.margin_m,
            "headings": self.headings,
            "bin_deg": math.degrees(self.bin_rad),
            "sweep_error_m": self.sweep_error_m,
            "subcells": self.subcells,
            "position_error_m": self.position_error_m,
            "build_time_s": self.build_time_s,
        }


def obstacle_cells(grid: CostGrid) -> np.ndarray:
    """(H, W) bool: the cells the body must not touch.

    Lethal (``+inf``) cells of the ``cost`` layer, except those lethal only by the cost grid's
    inflation (``lethal`` layer bit ``LethalReason.INFLATION`` alone): inflation is the centre line's
    margin, the body is checked against what it inflates. Without a ``lethal`` layer every lethal cell
    is an obstacle. Unknown (NaN) cells are not (as the cost grid does not inflate them).
    """
    lethal = np.isposinf(np.asarray(grid.cost))
    if "lethal" in grid.layers:
        why = np.asarray(grid.layers["lethal"]).astype(np.uint8)
        lethal &= (why & ~np.uint8(LethalReason.INFLATION)) != 0
    return lethal


def _masks_key(obs: np.ndarray, footprint: Footprint, resolution_m: float, extra_cells: float) -> tuple:
    """The memo key of masks: the obstacles' content (hashed), the footprint, the cell size, the growth."""
    digest = hashlib.blake2b(np.packbits(np.ascontiguousarray(obs, dtype=bool)).tobytes(), digest_size=16)
    return (obs.shape, digest.digest(), footprint, float(resolution_m), float(extra_cells))


def clear_memo() -> None:
    """Forget the memoised masks of :func:`footprint_masks`."""
    _CACHE.clear()


def footprint_masks(
    obstacles: np.ndarray, footprint: Footprint, resolution_m: float, *, extra_cells: float = 0.0
) -> FootprintMasks:
    """:class:`FootprintMasks`, memoised on the obstacle array's content (the last few are kept: a
    runner plans several times on one grid)."""
    obs = np.ascontiguousarray(obstacles, dtype=bool)
    key = _masks_key(obs, footprint, resolution_m, extra_cells)
    hit = _CACHE.get(key)
    if hit is not None:
        _CACHE.move_to_end(key)
        return hit
    out = FootprintMasks(obs, footprint, resolution_m, extra_cells=extra_cells)
    _CACHE[key] = out
    while len(_CACHE) > _CACHE_SIZE:
        _CACHE.popitem(last=False)
    return out


def rectangle_cells(
    poses: np.ndarray,
    *,
    length_m: float,
    width_m: float,
    origin_xy_m: np.ndarray,
    resolution_m: float,
    shape: tuple[int, int],
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The cells a rectangle covers at each pose, exactly (separating axes per cell).

    Cells are half-open, ``[x0, x0 + res) x [y0, y0 + res)`` (the grid contract), the rectangle is
    closed: a cell counts when it holds a point of the rectangle.

    Parameters
    ----------
    poses : (N, 3) float ndarray, m, m, rad
        Centre and long-axis yaw of each rectangle.
    length_m, width_m : float, m
    origin_xy_m : (2,) float, m
        Lower-left corner of the grid.
    resolution_m : float, m
    shape : (H, W)

    Returns
    -------
    pose : (M,) int64 ndarray
        Pose index of each covered cell.
    flat : (M,) int64 ndarray
        ``row * W + col`` of the cell; -1 for cells outside the grid.
    count : (N,) int64 ndarray
        Covered cells per pose, outside ones included.
    """
    p = np.asarray(poses, dtype=np.float64).reshape(-1, 3)
    res = float(resolution_m)
    h, w = shape
    hl, hw = 0.5 * length_m / res, 0.5 * width_m / res
    r = math.ceil(math.hypot(hl, hw)) + 1
    off = np.arange(-r, r + 1)
    oi, oj = (a.ravel() for a in np.meshgrid(off, off, indexing="ij"))
    poses_out, flats = [], []
    chunk = max(1, 400_000 // len(oi))
    # the box [j - tol, j + 1 - tol] once the test's tolerance is added: a half-open cell
    half = 0.5 - _TOL
    for lo in range(0, len(p), chunk):
        q = p[lo : lo + chunk]
        u = world_to_units(q[:, 0], origin_xy_m[0], res)
        v = world_to_units(q[:, 1], origin_xy_m[1], res)
        col = np.floor(u).astype(np.int64)[:, None] + oj[None]
        row = np.floor(v).astype(np.int64)[:, None] + oi[None]
        c, s = np.cos(q[:, 2])[:, None], np.sin(q[:, 2])[:, None]
        hit = _box_meets_rectangle(col + half - u[:, None], row + half - v[:, None], half, c, s, hl, hw)
        k, m = np.nonzero(hit)
        rr, cc = row[k, m], col[k, m]
        inside = (rr >= 0) & (rr < h) & (cc >= 0) & (cc < w)
        poses_out.append(k + lo)
        flats.append(np.where(inside, rr * w + cc, -1))
    pose = np.concatenate(poses_out) if poses_out else np.zeros(0, np.int64)
    flat = np.concatenate(flats) if flats else np.zeros(0, np.int64)
    return pose, flat, np.bincount(pose, minlength=len(p))
