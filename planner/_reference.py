"""The exact grid reference: Dijkstra on an 8-, 16- or 32-connected grid of cell centres.

Each edge joins two cell centres and costs the exact line integral of the cell cost over the cells it
crosses (:mod:`planner._traverse`); an edge is usable when every cell it crosses or touches is
traversable. Because the edge costs are exact, ``OMPL cost / grid optimum`` is a meaningful
suboptimality ratio (any-angle paths can beat the grid, so ratios below 1 are possible).

With a footprint (:class:`planner.FootprintMasks`) the graph follows the rule of the planner's 2-D
search: an edge is also usable only where the body is clear along it at its heading, and the cells
it joins, except the start's and the goal's, are cells where the body can turn on the spot at any
heading (so every turn of the result is valid).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy.sparse import csr_matrix
from scipy.sparse.csgraph import dijkstra

from costmap import CostGrid
from perception import InputError

from ._footprint import Footprint, FootprintMasks, obstacle_cells
from ._traverse import CellCosts, traverse

__all__ = ["CONNECTIVITIES", "GridPath", "grid_offsets", "grid_optimum"]

#: Supported neighbourhoods.
CONNECTIVITIES = (8, 16, 32)


@dataclass(frozen=True)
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


def _edge_costs(
    cost: np.ndarray,
    offsets: np.ndarray,
    footprint: FootprintMasks | None = None,
    node_ok: np.ndarray | None = None,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """All usable edges (source flat index, target flat index, cost in cell units); with a footprint,
    only edges clear for the body at their heading between cells where ``node_ok``."""
    h, w = cost.shape
    pad = 4
    cp = np.full((h + 2 * pad, w + 2 * pad), np.inf)
    cp[pad:-pad, pad:-pad] = np.where(np.isnan(cost), np.inf, cost)
    if footprint is not None:
        sub = footprint.subcells
        fpad = pad * sub
        masks = np.zeros((sub * h + 2 * fpad, sub * w + 2 * fpad), np.uint64)
        masks[fpad:-fpad, fpad:-fpad] = footprint.grid()
        nodes = np.zeros((h + 2 * pad, w + 2 * pad), bool)
        nodes[pad:-pad, pad:-pad] = node_ok
    src_all = np.arange(h * w).reshape(h, w)
    srcs, dsts, vals = [], [], []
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
            total[~node_ok | ~nodes[pad + di : pad + di + h, pad + dj : pad + dj + w]] = np.inf
        ok = np.isfinite(total)
        srcs.append(src_all[ok])
        dsts.append(src_all[ok] + di * w + dj)
        vals.append(total[ok])
    return np.concatenate(srcs), np.concatenate(dsts), np.concatenate(vals)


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
        The body (module text); a Footprint is checked against the grid's obstacle cells
        (:func:`planner.obstacle_cells`). None (default): the centre line only.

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
    uv = (np.array([start, goal], dtype=np.float64).reshape(2, 2) - grid.origin_xy_m) / res
    cells = np.floor(uv).astype(np.int64)
    fp = footprint
    if isinstance(fp, Footprint):
        fp = FootprintMasks(obstacle_cells(grid), fp, res)
    cc = CellCosts(cost)
    for name, p in (("start", uv[0]), ("goal", uv[1])):
        if not cc.point_valid(p[None])[0]:
            raise InputError(
                f"{name} {tuple(p * res + grid.origin_xy_m)} is outside the grid or not traversable"
            )
    node_ok = None
    if fp is not None:
        rows, cols = np.indices((h, w))
        node_ok = fp.points_free(np.column_stack([cols.ravel() + 0.5, rows.ravel() + 0.5]), fp.full).reshape(
            h, w
        )
        node_ok[cells[:, 1], cells[:, 0]] = True
    src, dst, val = _edge_costs(cost, offsets, fp, node_ok)
    graph = csr_matrix((val, (src, dst)), shape=(h * w, h * w))
    s = int(cells[0, 1] * w + cells[0, 0])
    g = int(cells[1, 1] * w + cells[1, 0])
    dist, pred = dijkstra(graph, directed=True, indices=s, return_predecessors=True)
    if not np.isfinite(dist[g]):
        return GridPath(math.inf, math.inf, np.zeros((0, 2)), connectivity)
    nodes = [g]
    while nodes[-1] != s:
        nodes.append(int(pred[nodes[-1]]))
    nodes = np.array(nodes[::-1])
    centres = np.stack([nodes % w + 0.5, nodes // w + 0.5], axis=1)
    ends, _ = cc.segments(np.array([uv[0], centres[-1]]), np.array([centres[0], uv[1]]))
    path_uv = np.vstack([uv[0], centres, uv[1]])
    length = float(np.hypot(*np.diff(path_uv, axis=0).T).sum()) * res
    total = (float(dist[g]) + float(ends.sum())) * res
    return GridPath(total, length, path_uv * res + grid.origin_xy_m, connectivity)
