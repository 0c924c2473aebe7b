"""Re-analysis of the region a scan changed: the Point-Update-State rule, change by change.

Sources and what depends on them (``docs/method.md``, "Which points are re-analysed"):

- new and changed voxels (their point moved) -> their whole column's layers (Eq. 1), and the
  overhead-only test of every column within ``overhead_radius_px`` of theirs (it reads the
  max-height image of the Eq. 1 surface there);
- rows whose layer, surface flag or free height changed -> neighbour candidates changed;
- max-height pixels whose value changed -> edges and steps within ``edge_reach_px`` are recomputed;
  pixels whose step changed -> T of their surface points; whose edge flag flipped -> neighbour
  candidates changed (edge points are not neighbours);
- moved points and changed candidates -> the slope of every surface point whose neighbourhood (the
  columns within ``slope_radius_m``, +-``slope_radius_px`` layers) may hold one.

All work is on a window of columns around the dirty ones: a dense image for edges, per-row arrays
in key order (by pixel, bottom-up) for the rest. Nothing outside the window is read or written.
Voxels no scan has confirmed (``_support.py``) are left out of the window: held back, they take no
part in layers, images, steps or slopes (a voxel that becomes confirmed is a dirty row).
"""

from __future__ import annotations

from dataclasses import fields

import cv2
import numpy as np

from ._assess import assess
from ._edges import detect_edges
from ._fusion import KEY_BITS, KEY_OFFSET, column_keys, unpack_keys
from ._layers import local_ground, overhead_only_columns, recognise_layers
from ._params import AnalysisParams
from ._slope import SlopeResult, adaptive_pca, disc_offsets
from ._store import VoxelStore
from ._vehicle import Vehicle

__all__ = ["analyse_region"]

_MASK = (1 << KEY_BITS) - 1
# Layers above a column's lowest surface voxel within which a point is "ground" for the slope: only
# those look for the ground plane in the grown discs. Higher points stand on something seen below
# them; a wide disc cut to their few layers is a thin horizontal slab of clutter that passes for a
# plane, so they keep the first disc's result.
_GROUND_LAYERS = 1


def _changed(new: np.ndarray, old: np.ndarray) -> np.ndarray:
    """Elementwise ``new != old`` where NaN equals NaN."""
    return (new != old) & ~(np.isnan(new) & np.isnan(old))


def analyse_region(
    store: VoxelStore,
    dirty: np.ndarray,
    vehicle: Vehicle,
    params: AnalysisParams,
    disc: np.ndarray,
    g_table: np.ndarray,
    lap=lambda stage: None,
) -> np.ndarray:
    """Re-analyse what the ``dirty`` rows (new and changed voxels) affect; returns the analysed rows.

    Parameters
    ----------
    store : VoxelStore
        The database, updated in place.
    dirty : (D,) int64 ndarray
        Rows of the new, changed and newly confirmed voxels, sorted, non-empty; all confirmed.
    vehicle, params
        Vehicle limits and analysis settings.
    disc : (K, 2) int64 ndarray
        Column offsets of the first slope neighbourhood (the grown ones follow from ``params``).
    g_table : (NUM_CLASSES + 1,) float32 ndarray
        Ground factor per class id + 1.
    lap : callable
        ``lap(stage)`` is called after each stage (timing).

    Returns
    -------
    (M,) int64 ndarray
        Sorted rows (re)analysed.
    """
    s, p = store, params
    reach, kz, kr, ro = p.edge_reach_px, p.slope_radius_px, p.slope_reach_px, p.overhead_radius_px
    # Overhead-only columns can change within `ro` of a dirty column (the zone) and read the image
    # `ro` further. Edges can change within `reach` of the zone and read the image `reach` further;
    # slopes can change within `kr` (the largest disc) of those and read candidates `kr` further.
    # Two more pixels give Canny's hysteresis some context beyond the pixels it decides.
    halo = max(2 * ro, ro + max(2 * reach, reach + 2 * kr)) + 2
    ro_kernel = np.ones((2 * ro + 1, 2 * ro + 1), np.uint8) if ro > 0 else None  # a square: separable, fast
    cols = np.sort(column_keys(s.keys[dirty]))  # (new rows come in key order: nearly sorted)
    cols = cols[np.r_[True, cols[1:] != cols[:-1]]]
    ci = (cols >> KEY_BITS) - KEY_OFFSET
    cj = (cols & _MASK) - KEY_OFFSET
    i0, i1 = int(ci.min()) - halo, int(ci.max()) + halo
    j0, j1 = int(cj.min()) - halo, int(cj.max()) + halo
    a, b = i1 - i0 + 1, j1 - j0 + 1
    n_pix = a * b
    dirty_img = np.zeros((a, b), dtype=np.uint8)
    dirty_img[ci - i0, cj - j0] = 1
    near = cv2.dilate(dirty_img, np.ones((2 * halo + 1, 2 * halo + 1), np.uint8)).ravel().astype(bool)
    rows = s.rows_in_rect(i0, i1, j0, j1)  # key order: by pixel, bottom-up within a pixel
    wi, wj, wk = unpack_keys(s.keys[rows])
    pix = (wi - i0) * b + (wj - j0)
    keep = near[pix] & s.confirmed[rows]
    rows, pix, wi, wj, wk = rows[keep], pix[keep], wi[keep], wj[keep], wk[keep]
    dirty_pix = dirty_img.ravel().astype(bool)
    in_dirty = dirty_pix[pix]
    mark = np.zeros(s.n, dtype=bool)
    mark[dirty] = True
    is_src = mark[rows]  # the window holds every dirty row
    xyz = s.xyz[rows]
    starts = np.flatnonzero(np.r_[True, pix[1:] != pix[:-1]])
    upix = pix[starts]

    # -- layers: Eq. 1 in every window column (column-local: the stored result again outside the
    # zone), then overhead-only columns within the zone of the dirty ones ----------------------------
    lay = recognise_layers(
        pix, xyz[:, 2], height_min=vehicle.height_min, height_max=vehicle.height_max, gap_min_m=p.gap_min_m
    )
    new_surface, new_gap = lay.surface, lay.gap_m
    grp = np.cumsum(np.r_[True, pix[1:] != pix[:-1]]) - 1  # row -> its pixel's index in upix
    if ro > 0:
        sp0 = np.flatnonzero(lay.surface)
        first0 = np.r_[True, grp[sp0][1:] != grp[sp0][:-1]]  # key order: bottom-up in a pixel
        last0 = np.r_[grp[sp0][1:] != grp[sp0][:-1], True]
        top0 = np.full(n_pix, np.nan, dtype=np.float32)
        low0 = np.full(n_pix, np.nan, dtype=np.float32)
        top0[pix[sp0[last0]]] = xyz[sp0[last0], 2]
        low0[pix[sp0[first0]]] = xyz[sp0[first0], 2]
        # a variable-height vehicle passes under by lowering itself: height_min, as Eq. 1's surface
        margin = np.sqrt(2) * ro * p.voxel_m * np.tan(np.radians(vehicle.theta_max_deg))
        floating = overhead_only_columns(
            top0.reshape(a, b), low0.reshape(a, b), kernel=ro_kernel, clearance_m=vehicle.height_min + margin
        ).ravel()[pix]
        ground0 = local_ground(top0.reshape(a, b), ro_kernel).ravel()[pix]
        low_pix = low0[pix]
        new_surface = lay.surface & ~floating
        # the free height under the floating points: at least their height over the local ground
        # less the margin (the unseen ground may be that much higher); >= height_min by construction
        new_gap = np.where(floating, (low_pix - ground0 - margin).astype(np.float32), lay.gap_m)
    in_zone = cv2.dilate(dirty_img, ro_kernel).ravel().astype(bool)[pix] if ro > 0 else in_dirty
    # the surface as the slopes stored saw it (new and newly confirmed rows: never analysed, col_height NaN)
    surface_before = s.surface[rows] & np.isfinite(s.col_height[rows])
    rc = rows[in_zone]
    old_layer, old_surface, old_gap = s.layer[rc], s.surface[rc], s.gap_m[rc]
    lz, sz, gz = lay.layer[in_zone], new_surface[in_zone], new_gap[in_zone]
    s.layer[rc], s.surface[rc], s.gap_m[rc] = lz, sz, gz
    layer_changed = np.zeros(len(rows), dtype=bool)
    layer_changed[in_zone] = (lz != old_layer) | (sz != old_surface) | _changed(gz, old_gap)
    layer_changed |= is_src
    surface = s.surface[rows]
    lap("layers")

    # -- max-height image, edges and steps (per occupied pixel u; images only for OpenCV) ----------
    sp_idx = np.flatnonzero(surface)
    top = sp_idx[np.r_[grp[sp_idx][1:] != grp[sp_idx][:-1], True]] if len(sp_idx) else sp_idx
    height_u = np.full(len(upix), np.nan, dtype=np.float32)
    height_u[grp[top]] = xyz[top, 2]  # the highest surface point of each pixel
    old_height_u = np.fmax.reduceat(s.col_height[rows], starts)
    moved = np.zeros(n_pix, dtype=np.uint8)
    moved[upix[_changed(height_u, old_height_u)]] = 1
    square = np.ones((2 * reach + 1, 2 * reach + 1), np.uint8)
    dep_u = cv2.dilate(moved.reshape(a, b), square).ravel()[upix].astype(bool)
    height = np.full(n_pix, np.nan, dtype=np.float32)
    height[upix] = height_u
    edges = detect_edges(
        height.reshape(a, b),
        voxel_m=p.voxel_m,
        low_grad=p.edge_grad[0],
        high_grad=p.edge_grad[1],
        sample_px=p.step_sample_px,
        min_step_m=p.edge_min_step_m,
        fill_px=p.hole_fill_px,
    )
    old_step_u = np.fmax.reduceat(s.col_step[rows], starts)
    step_u = np.where(dep_u, edges.step_m.ravel()[upix], np.nan_to_num(old_step_u, nan=0.0))
    step_changed_u = dep_u & _changed(step_u, old_step_u)
    with np.errstate(invalid="ignore"):
        flipped_u = dep_u & ((step_u > 0) != (old_step_u > 0))
        relieved_u = step_changed_u & (old_step_u > vehicle.h_max) & (step_u <= vehicle.h_max)
    step_pt = step_u[grp]
    edge_pt = surface & (step_pt > 0)
    lethal_pt = surface & (step_pt > vehicle.h_max)
    s.col_height[rows] = height_u[grp]
    s.col_step[rows] = step_pt
    lap("edges")

    # -- slopes where a neighbourhood changed -------------------------------------------------------
    k0 = int(np.abs(disc).max())
    near_disc = np.zeros((2 * k0 + 1, 2 * k0 + 1), np.uint8)  # the first disc
    near_disc[disc[:, 0] + k0, disc[:, 1] + k0] = 1
    src = layer_changed | (surface & flipped_u[grp])
    near_src = _within_neighbourhood(src, pix, wk, (a, b), kz, near_disc)  # the first disc changed
    ground = _ground_rows(surface, wk, grp, starts)  # the rows that may grow, now and before
    col_src = ground != _ground_rows(surface_before, wk, grp, starts)
    redo = near_src | col_src | relieved_u[grp]
    if len(p.slope_radii_px) > 1:
        # The grown disc is the blocks (f x f columns, world-aligned) within its radius in blocks of
        # the query's block: a source matters to a query whose block's disc holds the source's block,
        # and only to rows that may grow.
        f = max(1, round(p.slope_radii_px[1] / p.slope_radii_px[0]))
        bdisc = disc_offsets(p.slope_radii_px[1] / f)
        kb = int(np.abs(bdisc).max())
        bkernel = np.zeros((2 * kb + 1, 2 * kb + 1), np.uint8)
        bkernel[bdisc[:, 0] + kb, bdisc[:, 1] + kb] = 1
        bi, bj = np.floor_divide(wi, f), np.floor_divide(wj, f)
        bi0, bj0 = int(np.floor_divide(i0, f)), int(np.floor_divide(j0, f))
        bshape = ((i1 - i0) // f + 3, (j1 - j0) // f + 3)
        bpix = (bi - bi0) * bshape[1] + (bj - bj0)
        redo |= ground & _within_neighbourhood(src, bpix, wk, bshape, kz, bkernel, sorted_pix=False)
        query = surface & ~lethal_pt & redo
        cand = surface & ~edge_pt & _near_columns(bpix[query], bpix, bshape, bkernel)
    else:
        query = surface & ~lethal_pt & redo
        cand = surface & ~edge_pt & _near_columns(pix[query], pix, (a, b), near_disc)
    grow = ground[query]
    wij = np.stack([wi, wj], axis=1)
    slope = adaptive_pca(
        wij[cand],
        wk[cand],
        xyz[cand],
        wij[query],
        wk[query],
        radii_px=p.slope_radii_px,
        kz=kz,
        min_neighbours=p.min_neighbours,
        min_spread_m=p.min_spread_m,
        max_plane_ratio=p.plane_ratio_max,
        min_plane_aspect=p.plane_aspect_min,
        grow=grow,
    )
    # A query that only a grown disc reaches from a change keeps its stored slope where its first
    # disc (unchanged) decides: the stored slope came from that disc too.
    qi = np.flatnonzero(query)
    same = (slope.level == 0) & ~(near_src | col_src | relieved_u[grp])[qi]
    if same.any():
        query[qi[same]] = False
        slope = SlopeResult(*(getattr(slope, f.name)[~same] for f in fields(SlopeResult)))
    lap("slope")

    # -- assessment and write-back --------------------------------------------------------------
    reassess = query | (surface & (step_changed_u[grp] | layer_changed))
    ra = rows[reassess]
    qrows = rows[query]
    s.slope_deg[qrows], s.roughness[qrows] = slope.slope_deg, slope.roughness
    lethal_rows = rows[reassess & lethal_pt]
    s.slope_deg[lethal_rows] = np.nan  # not evaluated: the step already decides
    s.roughness[lethal_rows] = np.nan
    s.step_m[ra] = step_pt[reassess]
    g = g_table[s.class_id[ra].astype(np.int64) + 1]
    s.traversability[ra] = assess(
        s.slope_deg[ra], s.step_m[ra], g, vehicle, roughness_m=s.roughness[ra], drop_m=s.drop_m[ra]
    )
    overhead = rows[layer_changed & ~surface]
    for name in ("traversability", "slope_deg", "roughness", "step_m"):
        getattr(s, name)[overhead] = np.nan
    lap("assess")
    return np.sort(rows[layer_changed | reassess])


def _ground_rows(surface: np.ndarray, wk: np.ndarray, grp: np.ndarray, starts: np.ndarray) -> np.ndarray:
    """Surface rows within ``_GROUND_LAYERS`` of their pixel's lowest surface layer (key order)."""
    low = np.minimum.reduceat(np.where(surface, wk, np.iinfo(np.int64).max), starts)
    return surface & (wk - low[grp] <= _GROUND_LAYERS)


def _within_neighbourhood(
    src: np.ndarray,
    pix: np.ndarray,
    iz: np.ndarray,
    shape: tuple[int, int],
    kr: int,
    kernel: np.ndarray,
    *,
    sorted_pix: bool = True,
) -> np.ndarray:
    """Rows (``pix``, ``iz``) that may have a ``src`` row within their neighbourhood.

    Per pixel the lowest and highest source layer, spread over the disc ``kernel`` by a min/max
    filter: a row depends when that interval comes within ``kr`` layers of its own (a superset of
    the exact rule when a pixel's sources are far apart in height). ``sorted_pix``: rows are in key
    order (by pixel, bottom-up); otherwise ``pix`` may be any pixel index (blocks of columns).
    """
    si = np.flatnonzero(src)
    if len(si) == 0:
        return np.zeros(len(pix), dtype=bool)
    n_pix = shape[0] * shape[1]
    sp = pix[si]
    z0 = int(iz[si].min())
    lo = np.full(n_pix, np.inf, dtype=np.float32)
    hi = np.full(n_pix, -np.inf, dtype=np.float32)
    if sorted_pix:
        first = np.r_[True, sp[1:] != sp[:-1]]
        last = np.r_[sp[1:] != sp[:-1], True]
        lo[sp[first]] = iz[si[first]] - z0  # key order: bottom-up within a pixel
        hi[sp[last]] = iz[si[last]] - z0
    else:
        np.minimum.at(lo, sp, (iz[si] - z0).astype(np.float32))
        np.maximum.at(hi, sp, (iz[si] - z0).astype(np.float32))
    lo = cv2.erode(lo.reshape(shape), kernel, borderType=cv2.BORDER_CONSTANT, borderValue=np.inf).ravel()
    hi = cv2.dilate(hi.reshape(shape), kernel, borderType=cv2.BORDER_CONSTANT, borderValue=-np.inf).ravel()
    z = (iz - z0).astype(np.float32)
    return (lo[pix] <= z + kr) & (hi[pix] >= z - kr)


def _near_columns(
    query_pix: np.ndarray, pix: np.ndarray, shape: tuple[int, int], kernel: np.ndarray
) -> np.ndarray:
    """Rows whose pixel lies within the disc of some query pixel (the candidates worth summing)."""
    img = np.zeros(shape[0] * shape[1], dtype=np.uint8)
    img[query_pix] = 1
    return cv2.dilate(img.reshape(shape), kernel).ravel().astype(bool)[pix]
