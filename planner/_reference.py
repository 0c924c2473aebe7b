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
    is not usable; with a footprint also where the body is not clear along it at its heading)."""
    h, w = cost.shape
    pad = 4
    cp = np.full((h + 2 * pad, w + 2 * pad), np.inf)
    cp[pad:-pad, pad:-pad] = np.where(np.isnan(cost), np.inf, cost)
    if footprint is not None:
        sub = footprint.subcells
        fpad = pad * sub
        masks = np.zeros((sub * h + 2 * fpad, sub * w + 2 * fpad), np.uint64)
        masks[fpad:-fpad, fpad:-fpad] = footprint.grid()
    centre = np.array([[0.5, 0.5]])
    for di, dj in offsets:
        tr = traverse(centre, centre + np.array([[dj, di]]))
        total = np.zeros((h, w))
        for r, c, length in zip(tr.row, tr.col, tr.length, strict=True):
            total += length * cp[pad + r : pad + r + h, pad + c : pad + c + w]
        for r, c in zip(tr.touch_row, tr.touch_col, strict=True):
            total[~np.isfinite(cp[pad + r : pad + r + h, pad + c : pad + c + w])] = np.inf
        if footprint is not None:
            # the sub-cells the edge crosses, relative to its source cell's corner (sub-cell units)
            bit = footprint.bits[footprint.bin_of(math.atan2(di, dj))]
            ftr = traverse(centre * sub, (centre + np.array([[dj, di]])) * sub)
            for r, c in zip(ftr.row, ftr.col, strict=True):
                r0, c0 = fpad + r, fpad + c
                total[(masks[r0 : r0 + sub * h : sub, c0 : c0 + sub * w : sub] & bit) != 0] = np.inf
        yield total


def _edge_costs(
    cost: np.ndarray, offsets: np.ndarray, footprint: FootprintMasks | None = None
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """All usable edges: (source flat cell, target flat cell, cost in cell units, offset index); with a
    footprint, only edges clear for the body at their heading."""
    h, w = cost.shape
    src_all = np.arange(h * w).reshape(h, w)
    srcs, dsts, vals, dirs = [], [], [], []
    for k, ((di, dj), total) in enumerate(zip(offsets, _offset_costs(cost, offsets, footprint), strict=True)):
        ok = np.isfinite(total)
        srcs.append(src_all[ok])
        dsts.append(src_all[ok] + di * w + dj)
        vals.append(total[ok])
        dirs.append(np.full(int(ok.sum()), k))
    return np.concatenate(srcs), np.concatenate(dsts), np.concatenate(vals), np.concatenate(dirs)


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
    group : (D, H * W) int64 ndarray
        The group of direction ``offsets[k]`` at each flat cell.
    count : (H * W,) int64 ndarray
        Groups per cell (>= 1).
    """
    h, w = footprint.shape
    n = len(offsets)
    ang = np.arctan2(offsets[:, 0], offsets[:, 1]).astype(np.float64)
    order = np.argsort(ang)
    rows, cols = np.nonzero(usable)
    uv = np.column_stack([cols + 0.5, rows + 0.5])
    # a cell where every heading is free turns freely; only the others need the steps
    some = ~footprint.points_free(uv, footprint.full)
    uv, idx = uv[some], (rows * w + cols)[some]
    # step k: from the k-th direction (circular order) to the next (the rule of points_free)
    cover = footprint.covering_masks(uv)
    step = np.ones((n, h * w), bool)
    for k in range(n):
        a0, a1 = ang[order[k]], ang[order[(k + 1) % n]]
        mask = footprint.sweep_masks(np.array([a0]), np.array([a1]), _TURN_WIDEN)[0]
        step[k, idx] = np.any((cover & mask) == 0, axis=0)
    brk = ~np.roll(step, 1, axis=0)  # brk[k]: no step from direction k - 1 to k
    breaks = brk.sum(axis=0)
    run = np.cumsum(brk, axis=0)
    sorted_group = np.where(run == breaks, 0, run)  # the run after the last break wraps round to 0
    group = np.empty_like(sorted_group)
    group[order] = sorted_group
    return group, np.maximum(breaks, 1)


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
        memoised by :func:`planner.footprint_masks`). None (default): the centre line only.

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
    h, w = cost.shape
    uv = grid.world_to_units(np.array([start, goal], dtype=np.float64).reshape(2, 2))
    cells = np.floor(uv).astype(np.int64)
    fp = footprint
    if isinstance(fp, Footprint):
        fp = footprint_masks(obstacle_cells(grid), fp, res)  # memoised: plan() builds the same
    cc = CellCosts(cost)
    for name, p in (("start", uv[0]), ("goal", uv[1])):
        if not cc.point_valid(p[None])[0]:
            raise InputError(
                f"{name} {tuple(p * res + grid.origin_xy_m)} is outside the grid or not traversable"
            )
    s_cell = int(cells[0, 1] * w + cells[0, 0])
    g_cell = int(cells[1, 1] * w + cells[1, 0])
    if fp is None:
        graph, node_cell, s, g = _cell_graph(cost, offsets), None, s_cell, g_cell
    else:
        src, dst, val, k = _edge_costs(cost, offsets, fp)
        usable = np.isfinite(np.where(np.isnan(cost), np.inf, cost))
        usable.ravel()[[s_cell, g_cell]] = False  # one node each: no turn at the ends
        group, count = _turn_groups(fp, offsets, usable)
        first = np.cumsum(count) - count  # each cell's first node
        n_nodes = int(count.sum())
        # an edge leaves its source in the group of its heading and arrives at its target in it
        src_node = first[src] + group[k, src]
        dst_node = first[dst] + group[k, dst]
        node_cell = np.repeat(np.arange(h * w), count)
        s, g = int(first[s_cell]), int(first[g_cell])
        graph = csr_matrix((val, (src_node, dst_node)), shape=(n_nodes, n_nodes))
    dist, pred = dijkstra(graph, directed=True, indices=s, return_predecessors=True)
    if not np.isfinite(dist[g]):
        return GridPath(cost=math.inf, length_m=math.inf, xy=np.zeros((0, 2)), connectivity=connectivity)
    nodes = [g]
    while nodes[-1] != s:
        nodes.append(int(pred[nodes[-1]]))
    nodes = np.array(nodes[::-1])
    if node_cell is not None:
        nodes = node_cell[nodes]
    centres = np.stack([nodes % w + 0.5, nodes // w + 0.5], axis=1)
    ends, _ = cc.segments(np.array([uv[0], centres[-1]]), np.array([centres[0], uv[1]]))
    path_uv = np.vstack([uv[0], centres, uv[1]])
    length = float(np.hypot(*np.diff(path_uv, axis=0).T).sum()) * res
    total = (float(dist[g]) + float(ends.sum())) * res
    return GridPath(
        cost=total, length_m=length, xy=path_uv * res + grid.origin_xy_m, connectivity=connectivity
    )
