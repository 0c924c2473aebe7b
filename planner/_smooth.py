"""Path post-processing that never enters an invalid cell and never raises the cost.

Every step proposes changes, costs them exactly (:class:`planner._traverse.CellCosts`) and keeps a
change only when it is valid and not costlier than what it replaces; so the result's cost is at most
the input's and its cells are all traversable.

Polylines (2-D vehicles), in this order:

1. **shortcut**: from each kept vertex, jump to the farthest later vertex whose straight segment is
   valid and not costlier than the path it replaces (one batch of segments per kept vertex);
2. **relax**: densify to vertices at most ``spacing`` cells apart, then move every other vertex
   (odd, then even: their moves are independent) by ``step`` in 8 directions, keep the best move that
   lowers the cost of its two segments, and halve ``step`` when a sweep gains less than 1e-5 of the
   cost (an elastic band on the exact cost, in the spirit of OMPL's ``perturbPath``);
3. **round corners**: replace a vertex by two points a quarter of the way along its segments
   (Chaikin), where that is valid and not costlier, then drop vertices whose removal is not costlier.

With a footprint (:attr:`CellCosts.footprint`) every change must also keep the body's turns on the
spot valid at each vertex it touches (:meth:`CellCosts.turns`). A turn depends on three consecutive
vertices, so the vertices that move (or are rounded, or dropped) together are then every third one
instead of every other one, which keeps simultaneous changes independent.

Curved paths (car-like vehicles) are only shortcut, through the planner's own connections.

**A rival.** :func:`planner.plan` post-processes OMPL's path and the grid optimum's and keeps the
cheaper. OMPL's path is only shortcut when that leaves it more than :data:`RIVAL_MARGIN` above the
post-processed grid optimum: the relaxation (the bulk of the work) could not make it the cheaper.

**Budget.** The work is bounded by counts, not by the clock, so that a path and a seed always give the
same result, whatever the machine's load: at most ``max_sweeps`` relaxation sweeps (a sweep moves
each parity once) and, for curved paths, at most ``max_connections`` connections tried.
``SmoothParams.time_limit_s`` adds a wall-clock cap on top (None by default: with a cap the result
can depend on the load). A sweep only re-examines the vertices whose neighbourhood changed since they
were last examined at the current step (a vertex whose two segments and turns are unchanged would
find no better move again), so late sweeps are cheap and the result is the same as re-examining all.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from ._traverse import CellCosts

__all__ = ["RIVAL_MARGIN", "SmoothParams", "shortcut_curved", "smooth_polyline"]

#: A path that still costs more than this fraction above its rival after the shortcut is not relaxed:
#: relaxing gained at most 10 % on 18 OMPL paths (BIT* and RRT-Connect, synthetic grids, point and
#: body), and every one that ended cheaper than its rival was within 2.4 % of it after its shortcut.
RIVAL_MARGIN = 0.15

_EPS = 1e-9  # relative cost tolerance: a change must not raise the cost by more than this
_STALL = 1e-5  # relative gain of a relaxation sweep below which the step is halved


@dataclass(frozen=True)
class SmoothParams:
    """Post-processing settings (lengths in cell units).

    Attributes
    ----------
    max_sweeps : int
        Most relaxation sweeps (the step-count budget; module text).
    max_connections : int
        Most connections tried by the shortcut of curved paths.
    time_limit_s : float or None
        An optional wall-clock cap of the whole post-processing, s (None: none, the default; with a
        cap, results can depend on the machine's load).
    spacing : float
        Densification spacing before relaxing, cells.
    step : float
        First relaxation step, cells; halved down to ``min_step``.
    min_step : float
        Smallest relaxation step, cells.
    corner_passes : int
        Rounds of corner rounding.
    """

    max_sweeps: int = 50
    max_connections: int = 2000
    time_limit_s: float | None = None
    spacing: float = 3.0
    step: float = 1.0
    min_step: float = 1.0 / 64.0
    corner_passes: int = 3

    def validate(self) -> None:
        """Raise ValueError naming a bad field."""
        for name in ("spacing", "step", "min_step"):
            value = getattr(self, name)
            if not (isinstance(value, (int, float)) and math.isfinite(value) and value > 0):
                raise ValueError(f"SmoothParams.{name} must be a finite number > 0, got {value!r}")
        t = self.time_limit_s
        if t is not None and not (isinstance(t, (int, float)) and t > 0):
            raise ValueError(f"SmoothParams.time_limit_s must be None or a number > 0, got {t!r}")
        for name in ("max_sweeps", "max_connections", "corner_passes"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int) or value < 0:
                raise ValueError(f"SmoothParams.{name} must be an integer >= 0, got {value!r}")

    def deadline(self) -> float:
        """``time.perf_counter()`` value at which the cap ends (inf without one)."""
        return math.inf if self.time_limit_s is None else time.perf_counter() + self.time_limit_s


def _segment_costs(costs: CellCosts, p: np.ndarray) -> np.ndarray:
    c, _ = costs.segments(p[:-1], p[1:])
    return c


def _shortcut(costs: CellCosts, p: np.ndarray) -> np.ndarray:
    seg = _segment_costs(costs, p)
    cum = np.concatenate([[0.0], np.cumsum(seg)])
    keep = [0]
    i = 0
    n = len(p)
    while i < n - 1:
        js = np.arange(i + 1, n)
        src = np.repeat(p[i : i + 1], len(js), axis=0)
        # the centre line first (cheap), the body only on the jumps that pass it and are not costlier
        direct, ok = costs.segments(src, p[js], body=False)
        better = ok & (direct <= (cum[js] - cum[i]) * (1.0 + _EPS))
        better[0] = True  # the next vertex is always reachable along the path itself
        if costs.footprint is not None:
            k = np.flatnonzero(better[1:]) + 1
            rows = np.arange(len(k))
            # the turn at i (from the kept path) and at j (onto the rest of the path) must stay valid
            inner = js[k] < n - 1
            turns = [(src[k][inner], p[js[k][inner]], p[js[k][inner] + 1], rows[inner])]
            if len(keep) >= 2:
                turns.append((np.repeat(p[keep[-2] : keep[-2] + 1], len(k), axis=0), src[k], p[js[k]], rows))
            better[k] = costs.body_free(src[k], p[js[k]]) & _turns_ok(costs, len(k), turns)
        i = int(js[np.flatnonzero(better)[-1]])
        keep.append(i)
    return p[keep]


def _densify(p: np.ndarray, spacing: float) -> np.ndarray:
    d = np.hypot(*np.diff(p, axis=0).T)
    k = np.maximum(1, np.ceil(d / spacing).astype(np.int64))
    seg = np.repeat(np.arange(len(d)), k)
    frac = (np.arange(k.sum()) - np.repeat(np.cumsum(k) - k, k)) / np.repeat(k, k)
    out = p[seg] + frac[:, None] * (p[seg + 1] - p[seg])
    return np.vstack([out, p[-1:]])


_DIRS = (
    np.array([[1, 0], [-1, 0], [0, 1], [0, -1], [1, 1], [1, -1], [-1, 1], [-1, -1]])
    / np.array([1, 1, 1, 1, np.sqrt(2), np.sqrt(2), np.sqrt(2), np.sqrt(2)])[:, None]
)


def _stride(costs: CellCosts) -> int:
    """Vertices changed together are this far apart (module text)."""
    return 2 if costs.footprint is None else 3


_Turns = tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]  # (prev, vertex, next, owner) of turns


def _around(p: np.ndarray, idx: np.ndarray, first: np.ndarray, last: np.ndarray) -> list[_Turns]:
    """The turns at the vertices before and after ``idx`` when the path between them runs
    ``p[idx - 1] -> first -> ... -> last -> p[idx + 1]`` ((N, 2) each), owned by row ``i`` of ``idx``."""
    rows = np.arange(len(idx))
    a = idx - 1 >= 1
    b = idx + 1 <= len(p) - 2
    return [
        (p[idx[a] - 2], p[idx[a] - 1], first[a], rows[a]),
        (last[b], p[idx[b] + 1], p[idx[b] + 2], rows[b]),
    ]


def _turns_ok(costs: CellCosts, n: int, turns: list[_Turns]) -> np.ndarray:
    """(n,) bool: every turn owned by each row is valid for the body (one batch for all of them);
    True without a footprint."""
    ok = np.ones(n, bool)
    owner = np.concatenate([t[3] for t in turns]) if turns else np.zeros(0, np.int64)
    if costs.footprint is None or len(owner) == 0:
        return ok
    free = costs.turns(*(np.vstack([t[j] for t in turns]) for j in range(3)))
    ok[owner[~free]] = False
    return ok


def _relax_pass(
    costs: CellCosts, p: np.ndarray, seg: np.ndarray, step: float, parity: int, active: np.ndarray
) -> np.ndarray:
    """Move the interior vertices of one parity that are ``active`` ((len(p),) bool) in place; returns
    the indices of those that moved."""
    idx = np.arange(1 + parity, len(p) - 1, _stride(costs))
    idx = idx[active[idx]]
    if len(idx) == 0:
        return idx
    cand = (p[idx][:, None, :] + step * _DIRS[None]).reshape(-1, 2)
    prev = np.repeat(p[idx - 1], len(_DIRS), axis=0)
    nxt = np.repeat(p[idx + 1], len(_DIRS), axis=0)
    # the centre line of both sides in one batch; the body only where a move would gain
    c12, ok12 = costs.segments(np.vstack([prev, cand]), np.vstack([cand, nxt]), body=False)
    c1, c2 = c12[: len(cand)], c12[len(cand) :]
    current = seg[idx - 1] + seg[idx]
    ok = ok12[: len(cand)] & ok12[len(cand) :] & (c1 + c2 < np.repeat(current, len(_DIRS)) * (1.0 - 1e-12))
    if costs.footprint is not None:
        k = np.flatnonzero(ok)
        both = costs.body_free(np.vstack([prev[k], cand[k]]), np.vstack([cand[k], nxt[k]]))
        rep = np.repeat(idx, len(_DIRS))[k]
        turns = [(prev[k], cand[k], nxt[k], np.arange(len(k))), *_around(p, rep, cand[k], cand[k])]
        ok[k] = both[: len(k)] & both[len(k) :] & _turns_ok(costs, len(k), turns)
    total = np.where(ok, c1 + c2, np.inf).reshape(len(idx), len(_DIRS))
    best = np.argmin(total, axis=1)
    best_cost = total[np.arange(len(idx)), best]
    move = np.isfinite(best_cost)
    m = idx[move]
    if len(m) == 0:
        return m
    p[m] = cand.reshape(len(idx), len(_DIRS), 2)[move, best[move]]
    c1 = c1.reshape(len(idx), len(_DIRS))[move, best[move]]
    c2 = c2.reshape(len(idx), len(_DIRS))[move, best[move]]
    seg[m - 1] = c1
    seg[m] = c2
    return m


def _relax(costs: CellCosts, p: np.ndarray, params: SmoothParams, deadline: float) -> np.ndarray:
    p = _densify(p, params.spacing)
    seg = _segment_costs(costs, p)
    step = params.step
    reach = _stride(costs)  # a move changes what the vertices this far away can do (their segments, turns)
    # active[i]: vertex i may have a better move at this step (its neighbourhood changed since it last
    # had none); vertices move by parity, so a vertex is cleared once its own parity has been examined
    active = np.ones(len(p), bool)
    sweeps = 0
    while step >= params.min_step and sweeps < params.max_sweeps and time.perf_counter() < deadline:
        before = float(seg.sum())
        for parity in range(_stride(costs)):
            idx = np.arange(1 + parity, len(p) - 1, _stride(costs))
            moved = _relax_pass(costs, p, seg, step, parity, active)
            active[idx] = False
            for d in range(-reach, reach + 1):
                active[np.clip(moved + d, 0, len(p) - 1)] = True
        sweeps += 1
        if before - float(seg.sum()) <= _STALL * before:  # (almost) nothing gained: finer steps
            step *= 0.5
            active[:] = True
    return p


def _round_corners(costs: CellCosts, p: np.ndarray, parity: int) -> np.ndarray:
    idx = np.arange(1 + parity, len(p) - 1, _stride(costs))
    if len(idx) == 0:
        return p
    a, b, c = p[idx - 1], p[idx], p[idx + 1]
    q1 = b + 0.25 * (a - b)
    q2 = b + 0.25 * (c - b)
    old, _ = costs.segments(np.vstack([a, b]), np.vstack([b, c]))
    new, ok_new = costs.segments(np.vstack([a, q1, q2]), np.vstack([q1, q2, c]))
    k = len(idx)
    old_c = old[:k] + old[k:]
    new_c = new[:k] + new[k : 2 * k] + new[2 * k :]
    ok = ok_new[:k] & ok_new[k : 2 * k] & ok_new[2 * k :] & (new_c <= old_c * (1.0 + _EPS))
    if costs.footprint is not None:
        rows = np.arange(len(idx))
        ok &= _turns_ok(costs, len(idx), [(a, q1, q2, rows), (q1, q2, c, rows), *_around(p, idx, q1, q2)])
    if not ok.any():
        return p
    counts = np.ones(len(p), np.int64)
    counts[idx[ok]] = 2
    out = np.repeat(p, counts, axis=0)
    at = (np.cumsum(counts) - counts)[idx[ok]]
    out[at] = q1[ok]
    out[at + 1] = q2[ok]
    return out


def _drop_vertices(costs: CellCosts, p: np.ndarray, parity: int) -> np.ndarray:
    idx = np.arange(1 + parity, len(p) - 1, _stride(costs))
    if len(idx) == 0:
        return p
    seg = _segment_costs(costs, p)
    direct, ok = costs.segments(p[idx - 1], p[idx + 1])
    drop = ok & (direct <= (seg[idx - 1] + seg[idx]) * (1.0 + _EPS))
    if costs.footprint is not None:  # the path now runs p[idx - 1] -> p[idx + 1]
        drop &= _turns_ok(costs, len(idx), _around(p, idx, p[idx + 1], p[idx - 1]))
    keep = np.ones(len(p), bool)
    keep[idx[drop]] = False
    return p[keep]


def smooth_polyline(
    costs: CellCosts, uv: np.ndarray, params: SmoothParams | None = None, *, rival_cost: float | None = None
) -> np.ndarray:
    """Shortcut, relax and round a valid polyline without raising its cost.

    Parameters
    ----------
    costs : CellCosts
    uv : (K, 2) float ndarray, cell units
        A valid path (first and last points are kept exactly).
    params : SmoothParams, optional
    rival_cost : float, optional
        The cost (cell units) of a path this one competes with: when the shortcut leaves it more
        than :data:`RIVAL_MARGIN` above, the rest is skipped (it could not win; module text).

    Returns
    -------
    (M, 2) float64 ndarray
        A valid path with ``cost <= cost(uv)`` (the input itself when nothing helps).
    """
    params = params or SmoothParams()
    params.validate()
    p0 = np.asarray(uv, dtype=np.float64).reshape(-1, 2)
    base_cost, base_ok = costs.polyline(p0)
    if len(p0) < 3 or not base_ok:
        return p0.copy()
    deadline = params.deadline()
    p = _shortcut(costs, p0)
    if rival_cost is not None and costs.polyline(p)[0] > (1.0 + RIVAL_MARGIN) * rival_cost:
        return p  # relaxing it could not make it the cheaper one (module text)
    p = _relax(costs, p, params, deadline)
    for _ in range(params.corner_passes):
        if time.perf_counter() >= deadline:
            break
        for parity in range(_stride(costs)):
            p = _round_corners(costs, p, parity)
    for parity in range(_stride(costs)):
        p = _drop_vertices(costs, p, parity)
    cost, ok = costs.polyline(p)
    # guard the promise exactly (each step keeps it, tolerance aside)
    return p if ok and cost <= base_cost * (1.0 + 1e-9) else p0.copy()


def shortcut_curved(
    vertices: np.ndarray,
    connect: Callable[[np.ndarray, np.ndarray], float],
    *,
    max_connections: int = 2000,
    deadline: float = math.inf,
) -> np.ndarray:
    """Greedy shortcut of a curved path through the planner's own connections.

    Parameters
    ----------
    vertices : (K, 3) float ndarray
        Poses (u, v, yaw) of the planner's path.
    connect : callable
        ``connect(a, b) -> cost`` of the planner's curve between two poses, inf when invalid.
    max_connections : int
        Most shortcuts tried (the budget; the path's own connections are not counted).
    deadline : float
        ``time.perf_counter()`` value after which no more are tried (none by default).

    Returns
    -------
    (M, 3) float64 ndarray
        A subset of the vertices whose connections are valid and cost no more.
    """
    v = np.asarray(vertices, dtype=np.float64)
    n = len(v)
    if n < 3:
        return v.copy()
    seg = np.array([connect(v[k], v[k + 1]) for k in range(n - 1)])
    cum = np.concatenate([[0.0], np.cumsum(seg)])
    keep = [0]
    i = 0
    tried = 0
    while i < n - 1:
        nxt = i + 1
        for j in range(n - 1, i + 1, -1):
            if tried >= max_connections or time.perf_counter() >= deadline:
                break
            tried += 1
            if connect(v[i], v[j]) <= (cum[j] - cum[i]) * (1.0 + _EPS):
                nxt = j
                break
        keep.append(nxt)
        i = nxt
    return v[keep]
