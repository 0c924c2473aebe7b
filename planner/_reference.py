"""The exact grid reference: Dijkstra on an 8-, 16- or 32-connected grid of cell centres.

Each edge joins two cell centres and costs the exact line integral of the cell cost over the cells it
crosses (:mod:`planner._traverse`); an edge is usable when every cell it crosses or touches is
traversable. Because the edge costs are exact, ``OMPL cost / grid optimum`` is a meaningful
suboptimality ratio (any-angle paths can beat the grid, so ratios below 1 are possible).

With a footprint (:class:`planner.FootprintMasks`) the graph follows the rule of the planner's
turn-move-turn search: an edge is usable only where the body is clear along it at its heading, and at
a cell centre the body turns on the spot from the incoming to the outgoing heading, the shorter way,
where every bin the turn sweeps is free there (:meth:`planner.CellCosts.turns`). A cell's node is
therefore split by heading: the connectivity's directions, in circular order, fall into *turn
groups*, the runs of directions between which the body can turn step by step (each step from one
direction to the next, its sweep widened by 1e-9 rad against rounding). Within a group every turn is
valid the shorter way too (a chain of steps covers the shorter arc, or at least half a circle, which
means every bin is free), and between groups none is. A cell where the body turns freely is one node,
a cell in a narrow passage two or a few (e.g. "along the passage" and "back along it"): the graph
stays about as small as without a body, and the result's every turn is valid. The start's and the
goal's cells are one node each (no turn there: the path's yaw at its ends is its first and last
segment's).
"""

from __future__ import annotations

import functools
import math
from collections.abc import Iterator
from dataclasses import dataclass

import numpy as np
from scipy.sparse import csr_matrix
from scipy.sparse.csgraph import dijkstra

from costmap import CostGrid
from perception import InputError

from ._footprint import Footprint, FootprintMasks, footprint_masks, obstacle_cells
from ._traverse import CellCosts, traverse

__all__ = ["CONNECTIVITIES", "GridPath", "grid_offsets", "grid_optimum"]

#: Supported neighbourhoods.
CONNECTIVITIES = (8, 16, 32)


@dataclass(frozen=True, kw_only=True)
class GridPath:
    """The optimum on the grid graph.

    Attributes
    ----------
    cost : float
        Cost integral, cost x m (inf when the goal is unreachable).
    length_m : float
        Length of the path, m.
    xy : (K, 2) float64 ndarray, m, grid frame
        Start, the cell centres visited, goal (empty when unreachable).
    connectivity : int
    """

    cost: float
    length_m: float
    xy: np.ndarray
    connectivity: int

    @property
    def found(self) -> bool:
        """True when the goal is reachable on the graph."""
        return math.isfinite(self.cost)


def grid_offsets(connectivity: int) -> np.ndarray:
    """Neighbour offsets (d_row, d_col), (connectivity, 2) int64: coprime steps up to 1, 2 or 3."""
    if connectivity not in CONNECTIVITIES:
        raise InputError(f"connectivity must be one of {CONNECTIVITIES}, got {connectivity!r}")
    reach = {8: 1, 16: 2, 32: 3}[connectivity]
    r = np.arange(-reach, reach + 1)
    di, dj = np.meshgrid(r, r, indexing="ij")
    di, dj = di.ravel(), dj.ravel()
    keep = (np.gcd(di, dj) == 1) & ((di != 0) | (dj != 0))
    return np.stack([di[keep], dj[keep]], axis=1)


#: Widening of the step-by-step turn sweeps, rad (module text).
_TURN_WIDEN = 1e-9


def _offset_costs(
    cost: np.ndarray, offsets: np.ndarray, footprint: FootprintMasks | None = None
) -> Iterator[np.ndarray]:
    """For each offset, the (H, W) cost, cell units, of the edge from every cell along it (inf where it
    is not usable; with a footprint also where the body is not clear along it at its heading). The
    arrays yielded are one buffer, overwritten by the next offset: copy what is kept."""
    h, w = cost.shape
    pad = 4
    cp = np.full((h + 2 * pad, w + 2 * pad), np.inf)
    cp[pad:-pad, pad:-pad] = np.where(np.isnan(cost), np.inf, cost)
    bad = ~np.isfinite(cp)
    total, piece = np.empty((h, w)), np.empty((h, w))
    acc, blocked = np.empty((h, w), np.uint64), np.empty((h, w), bool)
    for di, dj in offsets.tolist():
        pieces, touches = _edge_pieces(di, dj)
        for k, (r, c, length) in enumerate(pieces):  # the sum in the order of the pieces along the edge
            np.multiply(
                cp[pad + r : pad + r + h, pad + c : pad + c + w], length, out=total if k == 0 else piece
            )
            if k:
                total += piece
        for r, c in touches:
            np.copyto(total, np.inf, where=bad[pad + r : pad + r + h, pad + c : pad + c + w])
        if footprint is not None:
            # edges whose target is off the grid cost inf already (the padding): only the others
            i0, i1, j0, j1 = max(0, -di), min(h, h - di), max(0, -dj), min(w, w - dj)
            region = (slice(0, i1 - i0), slice(0, j1 - j0))
            _body_blocked(footprint, di, dj, acc[region], blocked[region])
            np.copyto(total[i0:i1, j0:j1], np.inf, where=blocked[region])
        yield total


@functools.lru_cache(maxsize=512)
def _edge_pieces(di: int, dj: int) -> tuple[tuple[tuple[int, int, float], ...], tuple[tuple[int, int], ...]]:
    """The edge from a cell's centre by (di, dj) cells: its pieces (row, col relative to the source
    cell, length in cell units) in order along it, and the cells it only touches (row, col)."""
    centre = np.array([[0.5, 0.5]])
    tr = traverse(centre, centre + np.array([[dj, di]]))
    pieces = tuple(zip(tr.row.tolist(), tr.col.tolist(), tr.length.tolist(), strict=True))
    return pieces, tuple(zip(tr.touch_row.tolist(), tr.touch_col.tolist(), strict=True))


@functools.lru_cache(maxsize=512)
def _body_pieces(di: int, dj: int, sub: int) -> tuple[tuple[int, int, int, int], ...]:
    """The sub-cells the edge from a cell's centre by (di, dj) cells crosses, relative to its source
    cell's corner: (position row, position col, cell rows away, cell cols away) each (sub-cell
    (r, c) is position (r mod S, c mod S) of the cell (r div S, c div S) away)."""
    centre = np.array([[0.5, 0.5]]) * sub
    ftr = traverse(centre, centre + np.array([[dj, di]]) * sub)
    return tuple(
        (r % sub, c % sub, r // sub, c // sub)
        for r, c in zip(ftr.row.tolist(), ftr.col.tolist(), strict=True)
    )


def _body_blocked(footprint: FootprintMasks, di: int, dj: int, acc: np.ndarray, out: np.ndarray) -> None:
    """Into ``out`` (H', W') bool: the body is not clear along the edge from each cell's centre by
    (di, dj) cells at its heading (a sub-cell the edge crosses is blocked in the heading's bin), over
    the cells whose target lies on the grid, ``[max(0, -di), min(H, H - di)) x [max(0, -dj), min(W, W -
    dj))`` (every sub-cell such an edge crosses lies in the box of its source and target cells);
    ``acc`` (H', W') uint64 is scratch."""
    h, w = footprint.shape
    bit = footprint.bits[footprint.bin_of(math.atan2(di, dj))]
    i0, i1, j0, j1 = max(0, -di), min(h, h - di), max(0, -dj), min(w, w - dj)
    for k, (pr, pc, oi, oj) in enumerate(_body_pieces(di, dj, footprint.subcells)):
        plane = footprint.planes[pr, pc, i0 + oi : i1 + oi, j0 + oj : j1 + oj]
        if k == 0:
            np.copyto(acc, plane)
        else:
            np.bitwise_or(acc, plane, out=acc)
    np.bitwise_and(acc, bit, out=acc)
    np.not_equal(acc, 0, out=out)


def _cell_graph(cost: np.ndarray, offsets: np.ndarray) -> csr_matrix:
    """The graph of cell centres without a body, built row by row: every cell has one entry per
    offset, inf where the edge is not usable (pointing at the cell itself), so that no conversion from
    triplets is needed (Dijkstra never takes an inf edge)."""
    h, w = cost.shape
    n, d = h * w, len(offsets)
    data = np.empty((n, d))
    nbr = np.empty((n, d), np.int64)
    flat = np.arange(n)
    for k, ((di, dj), total) in enumerate(zip(offsets, _offset_costs(cost, offsets), strict=True)):
        data[:, k] = total.ravel()
        nbr[:, k] = np.where(np.isfinite(data[:, k]), flat + (di * w + dj), flat)
    return csr_matrix((data.ravel(), nbr.ravel(), np.arange(0, n * d + 1, d)), shape=(n, n))


def _body_graph(
    cost: np.ndarray, offsets: np.ndarray, footprint: FootprintMasks, usable: np.ndarray
) -> tuple[csr_matrix, np.ndarray, np.ndarray]:
    """The graph of the turn groups (module text).

    Parameters
    ----------
    cost : (H, W) float64 ndarray
        Cost per cell unit, inf lethal, NaN not traversable.
    offsets : (D, 2) int64 ndarray, (d_row, d_col)
    footprint : FootprintMasks
    usable : (H, W) bool ndarray
        Cells split into turn groups (:func:`_turn_groups`).

    Returns
    -------
    graph : (M, M) csr_matrix
        Edge costs between nodes, cell units; only usable edges.
    first : (H * W,) int64 ndarray
        Each cell's first node (its groups are the nodes ``first .. first + count - 1``).

    Notes
    -----
    An edge leaves its source in the group of its heading and arrives at its target in it. The rows
    are built in place, each node's edges in the order of ``offsets`` (so sorted by target, as a
    conversion from triplets would give them), without a conversion from triplets.
    """
    h, w = cost.shape
    n, d = h * w, len(offsets)
    group, count = _turn_groups(footprint, offsets, usable)
    first = np.cumsum(count) - count
    n_nodes = int(first[-1] + count[-1])
    index = np.int32 if n_nodes < 2**31 else np.int64  # scipy's own index type when it fits
    first_i = first.astype(index)
    # entry (cell, direction): the edge's cost and the node it arrives at, the target's node for the
    # same heading (targets of usable edges lie on the grid, so the flat shift is their cell)
    # (written by direction, contiguously; read by cell through the transposed views)
    val_by_dir = np.empty((d, n))
    dst_by_dir = np.zeros((d, n), index)
    for k, ((di, dj), total) in enumerate(
        zip(offsets.tolist(), _offset_costs(cost, offsets, footprint), strict=True)
    ):
        val_by_dir[k] = total.ravel()
        step = di * w + dj
        lo, hi = max(0, -step), min(n, n - step)
        np.add(first_i[lo + step : hi + step], group[k, lo + step : hi + step], out=dst_by_dir[k, lo:hi])
    val, dst = val_by_dir.T, dst_by_dir.T
    # the rows in the order of the nodes: a split cell's edges by group, then in the order of the
    # offsets; every other cell has one group (0)
    split = np.flatnonzero(count > 1)
    if len(split):
        grp = group[:, split].T.astype(np.int64)
        order = np.argsort(grp * d + np.arange(d), axis=1)
        val[split] = np.take_along_axis(val[split], order, axis=1)
        dst[split] = np.take_along_axis(dst[split], order, axis=1)
    ok = np.isfinite(val)
    per_cell = np.count_nonzero(ok, axis=1)
    per_node = np.zeros(n_nodes, np.int64)
    per_node[first] = per_cell
    if len(split):  # a split cell's edges by node
        per_node[first[split]] = 0
        nodes = first[split][:, None] + np.take_along_axis(grp, order, axis=1)
        per_node += np.bincount(nodes[ok[split]], minlength=n_nodes)
    indptr = np.zeros(n_nodes + 1, index)
    np.cumsum(per_node, out=indptr[1:])
    graph = csr_matrix((val[ok], dst[ok], indptr), shape=(n_nodes, n_nodes))
    return graph, first


def _turn_groups(
    footprint: FootprintMasks, offsets: np.ndarray, usable: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """The turn groups of every cell centre (module text).

    Parameters
    ----------
    footprint : FootprintMasks
    offsets : (D, 2) int64 ndarray, (d_row, d_col)
    usable : (H, W) bool ndarray
        Cells that get groups; the others (and the start's and goal's) get one group.

    Returns
    -------
    group : (D, H * W) int8 ndarray
        The group of direction ``offsets[k]`` at each flat cell.
    count : (H * W,) int64 ndarray
        Groups per cell (>= 1).
    """
    h, w = footprint.shape
    n = len(offsets)
    ang = np.arctan2(offsets[:, 0], offsets[:, 1]).astype(np.float64)
    order = np.argsort(ang)
    # the sub-cells whose closed squares hold a cell's centre (points_free's rule): the 2 x 2 round
    # the sub-cell corner at the centre for an even S, the middle one for an odd S
    sub = footprint.subcells
    pos = (sub // 2 - 1, sub // 2) if sub % 2 == 0 else (sub // 2,)
    planes = [footprint.planes[a, b].ravel() for a in pos for b in pos]
    # a cell where every heading is free turns freely; only the others need the steps
    free_all = np.zeros(h * w, bool)
    for p in planes:
        free_all |= p == 0
    idx = np.flatnonzero(usable.ravel() & ~free_all)
    cover = np.stack([p[idx] for p in planes])
    # step k: from the k-th direction (circular order) to the next (the rule of points_free); the
    # other cells take every step: one group
    brk = np.empty((n, len(idx)), bool)  # brk[k]: no step from direction k - 1 to k
    for k in range(n):
        a0, a1 = ang[order[k - 1]], ang[order[k]]
        mask = footprint.sweep_masks(np.array([a0]), np.array([a1]), _TURN_WIDEN)[0]
        brk[k] = np.all((cover & mask) != 0, axis=0)
    breaks = brk.sum(axis=0)
    run = np.cumsum(brk, axis=0)
    sorted_group = np.where(run == breaks, 0, run)  # the run after the last break wraps round to 0
    group = np.zeros((n, h * w), np.int8)  # at most 32 directions
    group[:, idx] = sorted_group[np.argsort(order)]
    count = np.ones(h * w, np.int64)
    count[idx] = np.maximum(breaks, 1)
    return group, count


def grid_optimum(
    grid: CostGrid,
    start: np.ndarray,
    goal: np.ndarray,
    *,
    connectivity: int = 32,
    unknown_cost: float | None = None,
    footprint: Footprint | FootprintMasks | None = None,
) -> GridPath:
    """Cheapest path between the cells of ``start`` and ``goal`` on the grid graph.

    Parameters
    ----------
    grid : CostGrid
        Its ``cost`` layer: cost per metre, ``inf`` lethal, NaN unknown.
    start, goal : (2,) float, m
        Joined to their cells' centres by straight segments (costed exactly).
    connectivity : {8, 16, 32}
    unknown_cost : float, optional
        Cost per metre of unknown cells; None (default) makes them impassable.
    footprint : Footprint or FootprintMasks, optional
        The body (module text: turns on the spot at the cell centres, split by turn group); a
        Footprint is checked against the grid's obstacle cells (:func:`planner.obstacle_cells`, masks
        memoised by :func:`planner.footprint_masks`) and kept on the grid unless ``unknown_cost`` is
        given (as by :func:`planner.plan`). None (default): the centre line only.

    Returns
    -------
    GridPath
        ``cost = inf`` and an empty path when the goal cannot be reached.
    """
    offsets = grid_offsets(connectivity)
    res = grid.resolution_m
    cost = np.asarray(grid.cost, dtype=np.float64)
    if unknown_cost is not None:
        cost = np.where(np.isnan(cost), float(unknown_cost), cost)
    w = cost.shape[1]
    uv = grid.world_to_units(np.array([start, goal], dtype=np.float64).reshape(2, 2))
    cells = np.floor(uv).astype(np.int64)
    fp = footprint
    if isinstance(fp, Footprint):
        # memoised: plan() builds the same (the space beyond the grid free only with an unknown cost)
        fp = footprint_masks(obstacle_cells(grid), fp, res, outside_free=unknown_cost is not None)
    cc = CellCosts(cost)
    for name, p in (("start", uv[0]), ("goal", uv[1])):
        if not cc.point_valid(p[None])[0]:
            raise InputError(
                f"{name} {tuple(p * res + grid.origin_xy_m)} is outside the grid or not traversable"
            )
    s_cell = int(cells[0, 1] * w + cells[0, 0])
    g_cell = int(cells[1, 1] * w + cells[1, 0])
    if fp is None:
        graph, first, s, g = _cell_graph(cost, offsets), None, s_cell, g_cell
    else:
        usable = np.isfinite(np.where(np.isnan(cost), np.inf, cost))
        usable.ravel()[[s_cell, g_cell]] = False  # one node each: no turn at the ends
        graph, first = _body_graph(cost, offsets, fp, usable)
        s, g = int(first[s_cell]), int(first[g_cell])
    dist, pred = dijkstra(graph, directed=True, indices=s, return_predecessors=True)
    if not np.isfinite(dist[g]):
        return GridPath(cost=math.inf, length_m=math.inf, xy=np.zeros((0, 2)), connectivity=connectivity)
    nodes = [g]
    while nodes[-1] != s:
        nodes.append(int(pred[nodes[-1]]))
    nodes = np.array(nodes[::-1])
    if first is not None:  # the cell of each node
        nodes = np.searchsorted(first, nodes, side="right") - 1
    centres = np.stack([nodes % w + 0.5, nodes // w + 0.5], axis=1)
    ends, _ = cc.segments(np.array([uv[0], centres[-1]]), np.array([centres[0], uv[1]]))
    path_uv = np.vstack([uv[0], centres, uv[1]])
    length = float(np.hypot(*np.diff(path_uv, axis=0).T).sum()) * res
    total = (float(dist[g]) + float(ends.sum())) * res
    return GridPath(
        cost=total, length_m=length, xy=path_uv * res + grid.origin_xy_m, connectivity=connectivity
    )
