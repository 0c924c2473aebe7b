"""Rays through vegetation: the traversal behind :meth:`World.cast` with optical depths.

A ray inside a vegetation volume of density lambda (1/m) spends ``lambda * path`` of its optical
depth; where the depth runs out it returns inside the volume (the volume's class), else it crosses
the volume's hull and goes on. Vectorised over the rays: after the first cast (done by the caller),
only the rays that crossed a hull are cast again, from :data:`STEP_M` beyond it, up to
:data:`MAX_CROSSINGS` crossings. Two shortcuts keep the cost down and are exact up to features
smaller than them: a ray entering a volume away from other objects whose depth runs out within
:data:`SHORT_M` inside it returns there without a cast (checked at both ends), and a hull
crossed within the step of the ground (the rim of a clump, a bush's hull at the ground) ends the
ray on the ground.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    from ._world import World

__all__ = ["MAX_CROSSINGS", "SHORT_M", "STEP_M", "medium_at", "near_objects", "trace"]

#: A ray crosses at most this many vegetation hulls; then it returns on the last one.
MAX_CROSSINGS = 8
#: A ray goes on this far beyond a hull it crossed, m.
STEP_M = 1e-3
#: A ray entering a volume away from other objects, whose depth runs out within this path inside
#: it, returns there without a cast (the cast would find the ground or the hull beyond), m.
SHORT_M = 0.3


def trace(
    world: World,
    o_in: np.ndarray,
    o: np.ndarray,
    d: np.ndarray,
    t: np.ndarray,
    tri: np.ndarray,
    nrm: np.ndarray,
    depth: np.ndarray,
) -> tuple[np.ndarray, ...]:
    """Follow rays through the vegetation volumes from their first hits.

    Parameters
    ----------
    world : World
    o_in : (3,) or (N, 3) float ndarray, m
        The origins as given (one origin: its medium is looked up once).
    o : (N, 3) float32 ndarray, m
        An origin per ray.
    d : (N, 3) float32 ndarray
        Unit directions.
    t, tri, nrm : (N,) float64, (N,) int64, (N, 3) float32 ndarrays
        The first hits (distance, inf where none; triangle; its normal).
    depth : (N,) float ndarray
        Optical depth of each ray.

    Returns
    -------
    t, tri, nrm
        Where each ray ends (a return inside a volume keeps the normal of the hull it entered by).
    inside : (N,) bool
        Ended inside a volume.
    label, part : (N,) int16, int32
        That volume's class and part.
    """
    n = len(d)
    t, tri, nrm = t.copy(), tri.copy(), nrm.copy()
    inside = np.zeros(n, dtype=bool)
    out_lab = np.full(n, -1, dtype=np.int16)
    out_part = np.full(n, -1, dtype=np.int32)
    budget = np.broadcast_to(np.asarray(depth, dtype=np.float64).reshape(-1), (n,))
    tdens = world.triangle_density
    single = o_in.size == 3  # one origin for all rays: its medium is looked up once
    start = o_in.reshape(-1, 3) if single else o.astype(np.float64) + d * STEP_M
    d0, l0, p0 = medium_at(world, start)
    if single:
        d0, l0, p0 = (np.broadcast_to(a, (n,)) for a in (d0, l0, p0))
    # rays that start in a volume, or whose first hit is a hull, go on; the others end there
    idx = np.flatnonzero((d0 > 0) | (np.isfinite(t) & (tdens[tri] > 0)))
    seg_t, seg_tri, seg_nrm = t[idx], tri[idx], nrm[idx]
    t0 = np.zeros(len(idx))
    dens, lab, part = d0[idx].astype(np.float64), l0[idx].astype(np.int16), p0[idx].astype(np.int32)
    left = budget[idx].copy()
    entry = np.zeros((len(idx), 3), dtype=np.float32)
    entry[:, 2] = 1.0
    for crossing in range(MAX_CROSSINGS + 1):
        with np.errstate(divide="ignore"):
            travel = np.where(dens > 0, left / np.where(dens > 0, dens, 1.0), np.inf)
        ret = travel < seg_t  # the depth runs out before the next surface: a return in the volume
        r = idx[ret]
        t[r], inside[r], nrm[r] = t0[ret] + travel[ret], True, entry[ret]
        out_lab[r], out_part[r] = lab[ret], part[ret]
        go = ~ret
        crossing_veg = go & np.isfinite(seg_t)
        crossing_veg[crossing_veg] = tdens[seg_tri[crossing_veg]] > 0
        stop = go & ~crossing_veg  # a solid, or nothing: ends there
        if crossing == MAX_CROSSINGS:
            stop = go  # out of crossings: ends on the hull it reached
        s = idx[stop]
        t[s], tri[s], nrm[s] = t0[stop] + seg_t[stop], seg_tri[stop], seg_nrm[stop]
        k = np.flatnonzero(go & ~stop)
        if len(k) == 0:
            break
        idx, cross_t, cross_tri, cross_nrm = idx[k], seg_t[k], seg_tri[k], seg_nrm[k]
        left = left[k] - dens[k] * cross_t
        t0 = t0[k] + cross_t + STEP_M
        p = (o_in.reshape(3) if single else o[idx]) + d[idx] * t0[:, None]
        # a hull within the step of the ground (the rim of a clump): the ray ends on the ground
        ground_p, ci, cj = world.heightfield.height_and_cell_at(p[:, :2])
        under = p[:, 2] < ground_p
        if under.any():
            u = idx[under]
            t[u], tri[u], nrm[u] = (
                t0[under] - STEP_M,
                _terrain_triangle(world, p[under, :2]),
                cross_nrm[under],
            )
            keep = ~under
            idx, cross_tri, cross_nrm, left, t0, p = (
                idx[keep],
                cross_tri[keep],
                cross_nrm[keep],
                left[keep],
                t0[keep],
                p[keep],
            )
            ground_p, ci, cj = ground_p[keep], ci[keep], cj[keep]
            k = k[keep]
            if len(idx) == 0:
                break
        # entering a hull (against its outward normal): its volume; leaving it: what is around
        enter = np.einsum("ij,ij->i", d[idx], cross_nrm) < 0
        dens, lab, part = (
            tdens[cross_tri].astype(np.float64),
            world.triangle_labels[cross_tri],
            world.triangle_parts[cross_tri],
        )
        leave = np.flatnonzero(~enter)
        if len(leave):
            dl, ll, pl = medium_at(world, p[leave], exclude=part[leave])
            dens[leave], lab[leave], part[leave] = dl, ll, pl
        entry = np.where(enter[:, None], cross_nrm, entry[k])
        # short paths into a volume away from other objects end without a cast (see SHORT_M)
        path = left / np.maximum(dens, 1e-12)
        short = _short_returns(world, p, d[idx], path, enter, part, ground_p, (ci, cj))
        if short.any():
            j = idx[short]
            t[j], inside[j], nrm[j] = t0[short] + left[short] / dens[short], True, entry[short]
            out_lab[j], out_part[j] = lab[short], part[short]
            keep = ~short
            idx, p, t0, left, entry = idx[keep], p[keep], t0[keep], left[keep], entry[keep]
            dens, lab, part = dens[keep], lab[keep], part[keep]
            if len(idx) == 0:
                break
        seg_t, seg_tri, nrm_t = world.first_hits(p.astype(np.float32), d[idx])
        seg_nrm = nrm_t.numpy()
    return t, tri, nrm, inside, out_lab, out_part


def _short_returns(
    world: World,
    p: np.ndarray,
    d: np.ndarray,
    s: np.ndarray,
    enter: np.ndarray,
    part: np.ndarray,
    ground_p: np.ndarray,
    cells: tuple[np.ndarray, np.ndarray],
) -> np.ndarray:
    """Rays that have just entered a volume at ``p`` (part 0: the terrain's layer; k: primitive k - 1;
    ``ground_p`` the ground under p, ``cells`` its cell) whose depth runs out after a path ``s`` of
    at most :data:`SHORT_M` with its end still in that volume (in the layer; in the primitive, above
    the ground and the layer's top) and above the ground, and with no other object (the layer: none;
    a primitive: no solid) within that reach of ``p``: nothing else lies on that path (up to a bump
    of the ground or a dip of a hull shorter than it), so they return there without a cast; (M,)
    bool."""
    out = enter & (s <= SHORT_M)
    if not out.any():
        return out
    near_any, near_solid = world.near_objects
    i, j = cells[0][out], cells[1][out]
    out[out] = ~np.where(part[out] == 0, near_any[i, j], near_solid[i, j])
    q = np.flatnonzero(out)
    end = p[q] + d[q] * s[q, None]
    ground, h, _, _ = world.heightfield.layer_at(end[:, :2])
    ok = end[:, 2] > ground
    in_layer = end[:, 2] < ground + h
    layer = part[q] == 0
    ok &= np.where(layer, in_layer, ~in_layer)
    prim = np.flatnonzero(~layer)
    order = prim[np.argsort(part[q][prim], kind="stable")]
    parts, starts = np.unique(part[q][order], return_index=True)
    groups = np.split(order, starts[1:]) if len(order) else []
    for k, sel in zip(parts, groups, strict=True):  # per primitive entered, not per ray
        inside, lo, hi, _ = world.primitives[k - 1].column(end[sel, 0], end[sel, 1])
        ok[sel] &= inside & (end[sel, 2] >= lo) & (end[sel, 2] <= hi)
    out[q] = ok
    return out


def near_objects(world: World) -> tuple[np.ndarray, np.ndarray]:
    """(Ny, Nx) bool masks of the heightfield cells within :data:`SHORT_M` of the footprint of any
    primitive, and of any solid primitive, that comes down to the vegetation layer (not a crown far
    overhead)."""
    hf = world.heightfield
    ny, nx = hf.labels.shape
    near_any = np.zeros((ny, nx), dtype=bool)
    near_solid = np.zeros((ny, nx), dtype=bool)
    top = hf.z[:-1, :-1] + hf.vegetation_m[:-1, :-1]  # a node per cell (coarse, with the reach)
    lo = (world.primitive_bounds[:, :2] - SHORT_M - hf.origin_xy_m) / hf.resolution_m
    hi = (world.primitive_bounds[:, 2:] + SHORT_M - hf.origin_xy_m) / hf.resolution_m
    bottoms = [float(prim.mesh()[0][:, 2].min()) for prim in world.primitives]
    for (j0, i0), (j1, i1), z0, dens in zip(
        np.floor(lo).astype(int), np.ceil(hi).astype(int), bottoms, world.primitive_density, strict=True
    ):
        box = (slice(max(i0, 0), max(i1, 0)), slice(max(j0, 0), max(j1, 0)))
        if top[box].size and z0 <= top[box].max() + 2 * SHORT_M:  # not a crown high overhead
            near_any[box] = True
            if dens == 0:
                near_solid[box] = True
    return near_any, near_solid


def _terrain_triangle(world: World, xy: np.ndarray) -> np.ndarray:
    """Index of a terrain triangle of the cell under each point (N, 2) m (its class is the cell's)."""
    i, j = world.heightfield.cell_of(xy)
    return 2 * (i * world.heightfield.labels.shape[1] + j)


def medium_at(
    world: World, points: np.ndarray, *, exclude: np.ndarray | None = None
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The vegetation volume each point lies in (the densest where several overlap).

    Parameters
    ----------
    points : (N, 3) float ndarray, m, world frame
    exclude : (N,) int ndarray, optional
        Per point, a volume to leave out: 0 the vegetation layer, k >= 1 primitive k - 1 (the
        hull a ray has just left); any other value none.

    Returns
    -------
    density : (N,) float64, 1/m (0 outside vegetation)
    label : (N,) int16, -1 outside
    part : (N,) int32, 0 the layer, k >= 1 primitive k - 1, -1 outside
    """
    p = np.asarray(points, dtype=np.float64).reshape(-1, 3)
    n = len(p)
    ex = np.full(n, -1) if exclude is None else np.asarray(exclude).reshape(n)
    dens = np.zeros(n)
    lab = np.full(n, -1, dtype=np.int16)
    part = np.full(n, -1, dtype=np.int32)
    hf = world.heightfield
    q = np.flatnonzero(ex != 0)
    if hf.has_vegetation and len(q):
        ground, h, vl, vd = hf.layer_at(p[q, :2])
        j = q[(h > 0) & (p[q, 2] < ground + h)]
        sel = np.isin(q, j, assume_unique=True)
        dens[j], lab[j], part[j] = vd[sel], vl[sel], 0
    boxes = world.primitive_bounds
    for k in np.flatnonzero(world.primitive_density > 0):
        x0, y0, x1, y1 = boxes[k]
        idx = np.flatnonzero(
            (p[:, 0] >= x0) & (p[:, 0] <= x1) & (p[:, 1] >= y0) & (p[:, 1] <= y1) & (ex != k + 1)
        )
        if len(idx) == 0:
            continue
        inside, lo, hi, _ = world.primitives[k].column(p[idx, 0], p[idx, 1])
        z = p[idx, 2]
        denser = inside & (z >= lo) & (z <= hi) & (world.primitive_density[k] > dens[idx])
        j = idx[denser]
        dens[j], lab[j], part[j] = world.primitive_density[k], world.primitives[k].label, k + 1
    return dens, lab, part
