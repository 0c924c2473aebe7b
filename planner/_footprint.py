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

import numpy as np

from costmap import CostGrid, LethalReason
from perception import InputError, Vehicle

from ._heading_masks import dilated_masks
from ._traverse import _clamp, traverse

__all__ = [
    "MAX_HEADINGS",
    "MAX_SUBCELLS",
    "MAX_SUBCELL_COUNT",
    "Footprint",
    "FootprintMasks",
    "clear_memo",
    "footprint_masks",
    "obstacle_cells",
]

#: Most heading bins (one bit of a uint64 per bin).
MAX_HEADINGS = 64

#: Most sub-cells per cell side.
MAX_SUBCELLS = 8

#: Most sub-cells in all (the masks take 8 bytes each): fewer sub-cells per side on larger grids.
MAX_SUBCELL_COUNT = 6_000_000

_TOL = 1e-9  # cell units: a point this close to a sub-cell border lies on it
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
    outside_free : bool
        False (default): the space beyond the grid's edge is an obstacle for the body, which then
        never leaves the grid; True: it is free (the body may hang over the edge, as over unknown
        cells; :func:`planner.plan` does this when given an ``unknown_cost``).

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
        The masks of the sub-cells, padded by one ring of positions outside the grid (every bin set,
        or none with ``outside_free``; the centre's validity there is the cost's job).
    planes : (S, S, H, W) uint64 ndarray
        The same masks by sub-cell position: ``planes[sy, sx, i, j]`` is sub-cell ``(sx, sy)`` of cell
        ``(i, j)`` (contiguous per position: the grid reference reads whole positions).
    full : numpy.uint64
        The mask with every bin set.
    bits : (K,) uint64 ndarray
        The mask of each bin.
    build_time_s : float
    key : tuple
        What the masks are made of (the obstacles' content, the footprint, the cell size, the extra
        growth, ``outside_free``): equal keys, equal masks.
    """

    def __init__(
        self,
        obstacles: np.ndarray,
        footprint: Footprint,
        resolution_m: float,
        *,
        extra_cells: float = 0.0,
        outside_free: bool = False,
    ) -> None:
        tick = time.perf_counter()
        footprint.validate()
        obs = np.asarray(obstacles, dtype=bool)
        if obs.ndim != 2:
            raise InputError(f"obstacles must be a 2-D array, got shape {obs.shape}")
        if not (math.isfinite(resolution_m) and resolution_m > 0):
            raise InputError(f"resolution_m must be a finite number > 0, got {resolution_m!r}")
        res = float(resolution_m)
        self.outside_free = bool(outside_free)
        self.key = _masks_key(obs, footprint, res, float(extra_cells), self.outside_free)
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
        full = np.uint64((1 << k) - 1)
        self._obstacles = obs
        self._reach = math.hypot(hl + grow, hw + grow) + math.sqrt(2.0) / sub  # cells, from a pose
        self.planes, self._some_free = dilated_masks(
            obs, k, sub, hl + grow, hw + grow, outside_free=self.outside_free
        )
        # the flat layout, its ring of outside positions blocked in every bin (or in none)
        padded = np.empty((sub * h + 2, sub * w + 2), np.uint64)
        padded[[0, -1]] = padded[:, [0, -1]] = 0 if self.outside_free else full
        for sy in range(sub):
            for sx in range(sub):
                padded[1 + sy : 1 + sub * h : sub, 1 + sx : 1 + sub * w : sub] = self.planes[sy, sx]
        self.flat = padded.ravel()
        self.stride = sub * w + 2
        self.full = full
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
        return _clamp(fv + 1, sub * h + 1) * self.stride + _clamp(fu + 1, sub * w + 1)

    def segment_cells(self, p0: np.ndarray, p1: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The sub-cells segments cross: (segment index, flat index) of each piece; every point of a
        segment lies in the closed square of one of its pieces. ``p0, p1`` (N, 2) cell units."""
        sub = self.subcells
        tr = traverse(
            np.asarray(p0, dtype=np.float64) * sub, np.asarray(p1, dtype=np.float64) * sub, touches=False
        )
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
        lo = np.where(edge, _clamp(lo, n - 1), lo)
        hi = np.where(edge, _clamp(hi, n - 1), hi)
        # (N, 2) sub-cell columns and rows of the sides, clipped to the padding ring once
        lo = _clamp(lo + 1, n + 1).astype(np.int64)
        hi = _clamp(hi + 1, n + 1).astype(np.int64)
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

    def blocking(self, u: float, v: float) -> str:
        """What may block the body at point (u, v), cell units, for a message: ``"touches an
        obstacle"``, ``"leaves the grid"`` (no obstacle cell within the body's reach, but the grid's edge
        is and the space beyond it is not free) or ``"touches an obstacle or leaves the grid"``."""
        h, w = self.shape
        r = self._reach
        edge = not self.outside_free and min(u, v, w - u, h - v) < r
        r0, r1 = max(0, math.floor(v - r)), min(h, math.ceil(v + r) + 1)
        c0, c1 = max(0, math.floor(u - r)), min(w, math.ceil(u + r) + 1)
        rows, cols = np.nonzero(self._obstacles[r0:r1, c0:c1])
        # the distance from the point to each obstacle cell's square
        du = np.maximum(np.abs(cols + c0 + 0.5 - u) - 0.5, 0.0)
        dv = np.maximum(np.abs(rows + r0 + 0.5 - v) - 0.5, 0.0)
        near = bool(np.any(np.hypot(du, dv) <= r))
        if edge and not near:
            return "leaves the grid"
        return "touches an obstacle or leaves the grid" if edge else "touches an obstacle"

    def some_heading_free(self) -> np.ndarray:
        """(H, W) bool: cells with a sub-cell where some heading bin is free."""
        return self._some_free.copy()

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


def _masks_key(
    obs: np.ndarray, footprint: Footprint, resolution_m: float, extra_cells: float, outside_free: bool
) -> tuple:
    """The memo key of masks: the obstacles' content (hashed), the footprint, the cell size, the growth,
    whether the space beyond the grid is free."""
    digest = hashlib.blake2b(np.packbits(np.ascontiguousarray(obs, dtype=bool)).tobytes(), digest_size=16)
    return (
        obs.shape,
        digest.digest(),
        footprint,
        float(resolution_m),
        float(extra_cells),
        bool(outside_free),
    )


def clear_memo() -> None:
    """Forget the memoised masks of :func:`footprint_masks`."""
    _CACHE.clear()


def footprint_masks(
    obstacles: np.ndarray,
    footprint: Footprint,
    resolution_m: float,
    *,
    extra_cells: float = 0.0,
    outside_free: bool = False,
) -> FootprintMasks:
    """:class:`FootprintMasks`, memoised on the obstacle array's content and the options (the last few
    are kept: a runner plans several times on one grid)."""
    obs = np.ascontiguousarray(obstacles, dtype=bool)
    key = _masks_key(obs, footprint, resolution_m, extra_cells, outside_free)
    hit = _CACHE.get(key)
    if hit is not None:
        _CACHE.move_to_end(key)
        return hit
    out = FootprintMasks(obs, footprint, resolution_m, extra_cells=extra_cells, outside_free=outside_free)
    _CACHE[key] = out
    while len(_CACHE) > _CACHE_SIZE:
        _CACHE.popitem(last=False)
    return out
