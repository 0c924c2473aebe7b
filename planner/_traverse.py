"""Exact cell traversal of straight segments (Amanatides-Woo, vectorised over segments).

Coordinates are *cell units*: ``u = (x - origin_x) / res`` and ``v = (y - origin_y) / res``, so that
cell (i, j) covers ``u in [j, j + 1)`` and ``v in [i, i + 1)`` -- the geometry of
:class:`costmap.CostGrid`.

A segment is cut at every grid line it crosses; each piece lies in one cell and has an exact length.
The cost of a segment is the sum over its pieces of ``cell cost x piece length``. Validity is
stricter than "the pieces' cells": a segment that passes exactly through a grid vertex also touches
the other two cells at that vertex (no squeezing between two diagonal obstacles, the MovingAI
no-corner-cutting rule), a piece running along a grid line touches the cells on both sides, and an
endpoint on a grid line or vertex touches every cell whose closed square holds it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np

if TYPE_CHECKING:
    from ._footprint import FootprintMasks

__all__ = ["CellCosts", "Traversal", "traverse"]

#: Distance (cell units) under which a coordinate counts as lying on a grid line.
_ON_LINE = 1e-9
#: Stand-in cost of invalid cells in :meth:`CellCosts.segment`, and the total that reveals one.
_BIG = 1e300
_BIG_HIT = 1e280
_ZERO = np.zeros(1)
_ONE = np.ones(1)


@dataclass(frozen=True, kw_only=True)
class Traversal:
    """The cells a batch of N segments crosses.

    Attributes
    ----------
    seg, row, col : (M,) int64 ndarray
        Segment index and cell of each piece, in order along each segment.
    t0, t1 : (M,) float64 ndarray
        Segment parameters (0 at the start, 1 at the end) where each piece begins and ends.
    length : (M,) float64 ndarray
        Length of each piece inside its cell, cell units.
    touch_seg, touch_row, touch_col : (L,) int64 ndarray
        Further cells that segments touch without a piece of positive length in them (vertices,
        grid lines, endpoints on cell borders); used for validity only.
    """

    seg: np.ndarray
    row: np.ndarray
    col: np.ndarray
    t0: np.ndarray
    t1: np.ndarray
    length: np.ndarray
    touch_seg: np.ndarray
    touch_row: np.ndarray
    touch_col: np.ndarray


def _line_crossings(a: np.ndarray, b: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Integers strictly between ``a[k]`` and ``b[k]``: (segment ids, values)."""
    lo = np.minimum(a, b)
    hi = np.maximum(a, b)
    first = np.floor(lo) + 1.0
    count = np.maximum(np.ceil(hi) - first, 0).astype(np.int64)
    seg = np.repeat(np.arange(len(a)), count)
    starts = np.cumsum(count) - count
    offset = np.arange(count.sum()) - np.repeat(starts, count)
    return seg, np.repeat(first, count) + offset


def _clamp(x: np.ndarray, hi: float) -> np.ndarray:
    """``x`` clipped to ``[0, hi]``: ``np.clip`` without its per-call checks (the hot lookups)."""
    return np.minimum(np.maximum(x, 0), hi)


def _on_line(x: np.ndarray) -> np.ndarray:
    return np.abs(x - np.round(x)) <= _ON_LINE


def _closure_cells(u: np.ndarray, v: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Cells whose closed squares hold points that lie on grid lines: (point index, rows, cols).

    Points off every line are skipped (their cell is a piece's cell already); a point on one line
    gives the two cells beside it, a vertex the four around it.
    """
    on_u, on_v = _on_line(u), _on_line(v)
    k = np.flatnonzero(on_u | on_v)
    if len(k) == 0:
        return k, k, k
    u, v, on_u, on_v = u[k], v[k], on_u[k], on_v[k]
    ju = np.where(on_u, np.round(u), np.floor(u)).astype(np.int64)
    iv = np.where(on_v, np.round(v), np.floor(v)).astype(np.int64)
    # each point: its own cell and the ones across the lines it lies on (duplicates are harmless)
    rows = np.concatenate([iv, iv - on_v, iv, iv - on_v])
    cols = np.concatenate([ju, ju, ju - on_u, ju - on_u])
    return np.tile(k, 4), rows, cols


def _by_segment_then_t(seg: np.ndarray, t: np.ndarray, n: int) -> np.ndarray:
    """The order of the breakpoints of ``n`` segments by segment, then by parameter: ``seg[order]`` and
    ``t[order]`` are those of ``np.lexsort((t, seg))``. An (unstable) sort by ``t``, then a stable radix
    sort by segment (16-bit ids): several times faster; equal ``t`` of one segment are interchangeable
    (the piece between them has length 0)."""
    if n > 2**16:
        return np.lexsort((t, seg))
    by_t = np.argsort(t)
    return by_t[np.argsort(seg[by_t].astype(np.uint16), kind="stable")]


def traverse(p0: np.ndarray, p1: np.ndarray, *, touches: bool = True) -> Traversal:
    """Cut segments ``p0[k] -> p1[k]`` at the grid lines they cross.

    Parameters
    ----------
    p0, p1 : (N, 2) float ndarray, cell units (u, v)
    touches : bool
        Also find the cells the segments only touch (default); False leaves ``touch_*`` empty (the
        body's checks use the pieces alone).

    Returns
    -------
    Traversal
        Pieces sorted by segment, then along the segment. A zero-length segment gives one piece
        of length 0 in the cell of its point.
    """
    p0 = np.asarray(p0, dtype=np.float64).reshape(-1, 2)
    p1 = np.asarray(p1, dtype=np.float64).reshape(-1, 2)
    n = len(p0)
    d = p1 - p0
    seg_len = np.hypot(d[:, 0], d[:, 1])
    sx, xs = _line_crossings(p0[:, 0], p1[:, 0])
    sy, ys = _line_crossings(p0[:, 1], p1[:, 1])
    tx = (xs - p0[sx, 0]) / d[sx, 0]
    ty = (ys - p0[sy, 1]) / d[sy, 1]
    ids = np.arange(n)
    seg = np.concatenate([ids, ids, sx, sy])
    t = np.concatenate([np.zeros(n), np.ones(n), tx, ty])
    order = _by_segment_then_t(seg, t, n)
    seg, t = seg[order], t[order]
    # consecutive breakpoints of the same segment bound one piece
    same = seg[1:] == seg[:-1]
    ps = seg[:-1][same]
    ta, tb = t[:-1][same], t[1:][same]
    # zero-length pieces are vertex crossings (tx == ty); their cells become touches below
    keep = (tb - ta > 1e-12) | (seg_len[ps] == 0)
    ps, ta, tb = ps[keep], ta[keep], tb[keep]
    tm = 0.5 * (ta + tb)
    um = p0[ps, 0] + tm * d[ps, 0]
    vm = p0[ps, 1] + tm * d[ps, 1]
    col = np.floor(um).astype(np.int64)
    row = np.floor(vm).astype(np.int64)
    length = (tb - ta) * seg_len[ps]
    if not touches:
        none = np.zeros(0, np.int64)
        return Traversal(
            seg=ps,
            row=row,
            col=col,
            t0=ta,
            t1=tb,
            length=length,
            touch_seg=none,
            touch_row=none,
            touch_col=none,
        )

    # touches: pieces along grid lines, endpoints on cell borders, vertex crossings
    ends = np.concatenate([p0, p1])
    k, r, c = _closure_cells(np.concatenate([um, ends[:, 0]]), np.concatenate([vm, ends[:, 1]]))
    owner = np.concatenate([ps, ids, ids])
    touch = [(owner[k], r, c)]
    vx = p0[sx, 1] + tx * d[sx, 1]  # v where the segments cross u-lines: vertices when on a v-line
    kx = np.flatnonzero(_on_line(vx))
    if len(kx):
        k, r, c = _closure_cells(xs[kx], vx[kx])
        touch.append((sx[kx][k], r, c))
    return Traversal(
        seg=ps,
        row=row,
        col=col,
        t0=ta,
        t1=tb,
        length=length,
        touch_seg=np.concatenate([x[0] for x in touch]),
        touch_row=np.concatenate([x[1] for x in touch]),
        touch_col=np.concatenate([x[2] for x in touch]),
    )


class CellCosts:
    """Segment costs and validity over one cost array, in cell units.

    Parameters
    ----------
    cost : (H, W) float ndarray
        Cost per unit length; ``+inf`` lethal; NaN unknown.
    unknown_cost : float or None
        Cost given to unknown (NaN) cells; None makes them invalid.
    footprint : FootprintMasks, optional
        The vehicle's oriented footprint on the same cells: a segment is then also invalid where a
        cell it crosses is blocked in the heading bin of its direction (or, with ``yaw0``/``yaw1``,
        in the bins of its yaw range), and a polyline where the body cannot sweep a vertex's turn.

    Notes
    -----
    Cells outside the array are invalid. The cost of a piece on a grid line is its length times the
    cost of the cell above or right of the line (the floor convention); validity needs both sides.
    The cost is always the centre line's; the footprint only adds validity.
    """

    def __init__(
        self, cost: np.ndarray, unknown_cost: float | None = None, *, footprint: FootprintMasks | None = None
    ) -> None:
        c = np.asarray(cost, dtype=np.float64)
        if unknown_cost is not None:
            c = np.where(np.isnan(c), float(unknown_cost), c)
        h, w = c.shape
        self.shape = (h, w)
        # padded by one ring of lethal cells so that indices -1 and H/W stay readable
        padded = np.full((h + 2, w + 2), np.inf)
        padded[1:-1, 1:-1] = np.where(np.isnan(c), np.inf, c)
        self._cost = padded
        self._bad = ~np.isfinite(padded)
        self._bad_flat = self._bad.ravel()
        self._flat_big = np.where(self._bad, _BIG, padded).ravel()
        self._stride = w + 2
        if footprint is not None and footprint.shape != (h, w):
            raise ValueError(f"footprint masks of shape {footprint.shape} for a cost grid of shape {(h, w)}")
        self.footprint = footprint

    def _at(self, arr: np.ndarray, row: np.ndarray, col: np.ndarray) -> np.ndarray:
        h, w = self.shape
        r = _clamp(row + 1, h + 1)
        c = _clamp(col + 1, w + 1)
        return arr[r, c]

    def cell_cost(self, row: np.ndarray, col: np.ndarray) -> np.ndarray:
        """Cost of cells (inf outside the grid, lethal or invalid unknown)."""
        return self._at(self._cost, np.asarray(row), np.asarray(col))

    def point_valid(self, uv: np.ndarray) -> np.ndarray:
        """(N,) bool: the cell of each point (N, 2) is traversable."""
        p = np.asarray(uv, dtype=np.float64).reshape(-1, 2)
        with np.errstate(invalid="ignore"):
            col = np.floor(p[:, 0])
            row = np.floor(p[:, 1])
        ok = np.isfinite(col) & np.isfinite(row)
        out = np.zeros(len(p), bool)
        out[ok] = ~self._at(self._bad, row[ok].astype(np.int64), col[ok].astype(np.int64))
        return out

    def segments(
        self,
        p0: np.ndarray,
        p1: np.ndarray,
        *,
        yaw0: np.ndarray | None = None,
        yaw1: np.ndarray | None = None,
        widen_rad: float = 0.0,
        body: bool = True,
    ) -> tuple[np.ndarray, np.ndarray]:
        """Exact costs and validity of segments.

        Parameters
        ----------
        p0, p1 : (N, 2) float ndarray, cell units
        yaw0, yaw1 : (N,) float ndarray, rad, optional
            The body's yaw at both ends (car-like motions, whose yaw is not the chord's direction);
            the footprint is checked over the shorter turn between them, widened by ``widen_rad``.
            Default: the direction of each segment.
        body : bool
            Check the footprint too (default); False checks the centre line only, a cheap first
            screen (:meth:`body_free` then checks the body on the survivors).

        Returns
        -------
        cost : (N,) float64 ndarray
            Line integral of the cell cost, cost x cell units; ``inf`` where invalid.
        valid : (N,) bool ndarray
        """
        p0 = np.asarray(p0, dtype=np.float64).reshape(-1, 2)
        n = len(p0)
        tr = traverse(p0, p1)
        piece_cost = self._at(self._cost, tr.row, tr.col)
        bad = np.zeros(n, bool)
        bad[tr.seg[~np.isfinite(piece_cost)]] = True
        bad[tr.touch_seg[self._at(self._bad, tr.touch_row, tr.touch_col)]] = True
        fp = self.footprint
        if fp is not None and body:
            if yaw0 is None or yaw1 is None:
                bad |= ~self.body_free(p0, p1)
            else:
                masks = fp.sweep_masks(yaw0, yaw1, widen_rad)
                fseg, fcell = fp.segment_cells(p0, p1)
                bad[fseg[(fp.flat[fcell] & masks[fseg]) != 0]] = True
        with np.errstate(invalid="ignore"):
            total = np.bincount(
                tr.seg, weights=np.where(np.isfinite(piece_cost), piece_cost * tr.length, 0.0), minlength=n
            )
        total[bad] = np.inf
        return total, ~bad

    def body_free(self, p0: np.ndarray, p1: np.ndarray) -> np.ndarray:
        """(N,) bool: the body is clear along each straight segment ``p0 -> p1`` ((N, 2) cell units) at
        its heading (every sub-cell it crosses free in the heading's bin); True without a footprint.
        The footprint half of :meth:`segments`."""
        p0 = np.asarray(p0, dtype=np.float64).reshape(-1, 2)
        fp = self.footprint
        if fp is None or len(p0) == 0:
            return np.ones(len(p0), bool)
        d = np.asarray(p1, dtype=np.float64).reshape(-1, 2) - p0
        masks = fp.bits[fp.bins(np.arctan2(d[:, 1], d[:, 0]))]
        fseg, fcell = fp.segment_cells(p0, p1)
        free = np.ones(len(p0), bool)
        free[fseg[(fp.flat[fcell] & masks[fseg]) != 0]] = False
        return free

    def cell_bad(self, row: int, col: int) -> bool:
        """One cell (row, col): outside the grid or not traversable (the scalar :meth:`point_valid`)."""
        h, w = self.shape
        if row < 0 or col < 0 or row >= h or col >= w:
            return True
        return bool(self._bad[row + 1, col + 1])

    def _point_bad(self, u: float, v: float) -> bool:
        """The closed squares around a point hold an invalid cell."""
        if not (math.isfinite(u) and math.isfinite(v)):
            return True
        ru, rv = round(u), round(v)
        on_u, on_v = abs(u - ru) <= _ON_LINE, abs(v - rv) <= _ON_LINE
        cols = (ru - 1, ru) if on_u else (math.floor(u),)
        rows = (rv - 1, rv) if on_v else (math.floor(v),)
        return any(self.cell_bad(r, c) for r in rows for c in cols)

    def segment(self, u0: float, v0: float, u1: float, v1: float) -> float:
        """Exact cost of one segment in cell units, ``inf`` when invalid.

        The same rule as :meth:`segments` with as few numpy calls as possible: the planner's
        callbacks call it once per motion, where numpy's per-call overhead dominates.
        """
        if (
            (
                u0 % 1.0 <= _ON_LINE
                or u0 % 1.0 >= 1.0 - _ON_LINE
                or v0 % 1.0 <= _ON_LINE
                or v0 % 1.0 >= 1.0 - _ON_LINE
            )
            and self._point_bad(u0, v0)
        ) or (
            (
                u1 % 1.0 <= _ON_LINE
                or u1 % 1.0 >= 1.0 - _ON_LINE
                or v1 % 1.0 <= _ON_LINE
                or v1 % 1.0 >= 1.0 - _ON_LINE
            )
            and self._point_bad(u1, v1)
        ):
            return math.inf
        du, dv = u1 - u0, v1 - v0
        length = math.hypot(du, dv)
        if not length > 0.0:
            if length != 0.0 or self._point_bad(u0, v0):
                return math.inf
            fp = self.footprint  # heading 0 (arctan2(0, 0)), in the point's sub-cell, as in segments()
            if fp is not None and fp.segment_blocked(u0, v0, u0, v0, fp.bits[0]):
                return math.inf
            return 0.0
        parts = [_ZERO]
        if du != 0.0:
            lo, hi = (u0, u1) if du > 0 else (u1, u0)
            parts.append((np.arange(math.floor(lo) + 1.0, math.ceil(hi)) - u0) * (1.0 / du))
        if dv != 0.0:
            lo, hi = (v0, v1) if dv > 0 else (v1, v0)
            parts.append((np.arange(math.floor(lo) + 1.0, math.ceil(hi)) - v0) * (1.0 / dv))
        parts.append(_ONE)
        t = np.concatenate(parts)
        t.sort()
        dt = t[1:] - t[:-1]
        tm = t[:-1] + 0.5 * dt
        # cells of the pieces' midpoints as flat indices into the padded array
        cell = np.floor(np.multiply.outer(tm, (du, dv)) + np.array((u0 + 1.0, v0 + 1.0))) @ (
            1.0,
            self._stride,
        )
        flat = cell.astype(np.intp)
        # invalid cells hold _BIG, not inf: inf x 0 would warn; a piece there scores >= _BIG * 1e-12
        total = float(self._flat_big[flat] @ dt)
        if total >= _BIG_HIT:
            return math.inf
        if dt.min() <= 1e-12:  # passes through a grid vertex: the two side cells count too
            for tv in tm[dt <= 1e-12].tolist():
                if self._point_bad(u0 + tv * du, v0 + tv * dv):
                    return math.inf
        fp = self.footprint
        if fp is not None and fp.segment_blocked(u0, v0, u1, v1, fp.bits[fp.bin_of(math.atan2(dv, du))]):
            return math.inf  # the body, along the segment, touches an obstacle
        if du == 0.0 and abs(u0 - round(u0)) <= _ON_LINE and np.any(self._bad_flat[flat - 1]):
            return math.inf  # along a vertical grid line: the cells left of it count too
        if dv == 0.0 and abs(v0 - round(v0)) <= _ON_LINE and np.any(self._bad_flat[flat - self._stride]):
            return math.inf  # along a horizontal grid line: the cells below it count too
        return total * length

    def _turns_free(self, uv: Any, yaw0: Any, yaw1: Any) -> np.ndarray:
        fp = self.footprint
        if fp is None:
            return np.ones(len(uv), bool)
        return fp.points_free(np.asarray(uv, dtype=np.float64), fp.sweep_masks(yaw0, yaw1))

    def turns(self, prev: np.ndarray, vertex: np.ndarray, nxt: np.ndarray) -> np.ndarray:
        """(N,) bool: the body can turn on the spot at ``vertex`` from the direction ``prev -> vertex``
        to ``vertex -> nxt`` (the shorter way), all (N, 2) cell units; True without a footprint."""
        if self.footprint is None:
            return np.ones(len(np.asarray(vertex).reshape(-1, 2)), bool)
        a, v, c = (np.asarray(x, dtype=np.float64).reshape(-1, 2) for x in (prev, vertex, nxt))
        h0 = np.arctan2(v[:, 1] - a[:, 1], v[:, 0] - a[:, 0])
        h1 = np.arctan2(c[:, 1] - v[:, 1], c[:, 0] - v[:, 0])
        return self._turns_free(v, h0, h1)

    def polyline(self, uv: np.ndarray) -> tuple[float, bool]:
        """Cost and validity of a polyline (K, 2) in cell units (with a footprint: also its turns on
        the spot at the vertices; no turn at the ends, where the yaw is the segment's)."""
        p = np.asarray(uv, dtype=np.float64).reshape(-1, 2)
        if len(p) == 1:
            return 0.0, bool(self.point_valid(p)[0])
        c, ok = self.segments(p[:-1], p[1:])
        ok_turns = bool(self.turns(p[:-2], p[1:-1], p[2:]).all()) if len(p) > 2 else True
        return float(c.sum()), bool(ok.all()) and ok_turns
