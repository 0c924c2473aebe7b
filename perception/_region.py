"""Re-analysis of the region a scan changed: layers, support, edges, slopes and T of its columns.

What a voxel column's analysis reads, and how far (``docs/method.md``, Section 6):

- Eq. 1 layers, the surface and the free height: the column itself;
- overhead-only columns (Section 2): the Eq. 1 max-height image within ``overhead_radius_px``;
- the support and the vegetation height (Section 2a, ``_ground.py``): the column, and the solid
  tops within ``ground_fill_px`` for a column that has none;
- edges and steps on the support image (Section 3): ``edge_reach_px``;
- the slope (Section 4, PCA of the support points within the largest disc, edges excluded):
  ``slope_reach_px``, and the edges of those columns.

So a change of a column can change the outputs of the columns within ``zone_px`` (the sum of those
reaches), and those outputs read the inputs within ``zone_px`` of them. An update re-analyses
every column in the **zone** (the dirty columns dilated by ``zone_px``) from the database rows of
the **window** (the zone dilated by ``zone_px`` again) and writes the zone's rows only: the result
equals a full re-analysis of the database, at the cost of the dirty region alone. Voxels no scan
has confirmed (``_support.py``) and voxels cleared by later rays (``_rays.py``) are left out.
"""

from __future__ import annotations

import cv2
import numpy as np

from ._assess import assess
from ._edges import detect_edges, window_rise
from ._fusion import KEY_BITS, KEY_OFFSET, column_keys, unpack_keys
from ._ground import class_solidity, support_surface
from ._layers import local_ground, overhead_only_columns, recognise_layers
from ._params import AnalysisParams
from ._slope import adaptive_pca
from ._store import VoxelStore
from ._vehicle import Vehicle

__all__ = ["analyse_region"]

_MASK = (1 << KEY_BITS) - 1


def _per_pixel_last(values: np.ndarray, pix: np.ndarray, mask: np.ndarray, n_pix: int) -> np.ndarray:
    """(n_pix,) float32: the value of the last masked row of each pixel (rows in key order, so the
    highest), NaN where a pixel has none."""
    out = np.full(n_pix, np.nan, dtype=np.float32)
    idx = np.flatnonzero(mask)
    if len(idx):
        p = pix[idx]
        last = np.r_[p[1:] != p[:-1], True]
        out[p[last]] = values[idx[last]]
    return out


def _per_pixel_first(values: np.ndarray, pix: np.ndarray, mask: np.ndarray, n_pix: int) -> np.ndarray:
    """As :func:`_per_pixel_last` for the first (lowest) masked row."""
    out = np.full(n_pix, np.nan, dtype=np.float32)
    idx = np.flatnonzero(mask)
    if len(idx):
        p = pix[idx]
        first = np.r_[True, p[1:] != p[:-1]]
        out[p[first]] = values[idx[first]]
    return out


def analyse_region(
    store: VoxelStore,
    dirty: np.ndarray,
    vehicle: Vehicle,
    params: AnalysisParams,
    g_table: np.ndarray,
    lap=lambda stage: None,
) -> np.ndarray:
    """Re-analyse the zone of the ``dirty`` rows' columns; returns the rows written.

    Parameters
    ----------
    store : VoxelStore
        The database, updated in place.
    dirty : (D,) int64 ndarray
        Rows whose column changed (new, moved, newly confirmed, cleared, newly permeable or with a
        new solidity class), sorted, non-empty.
    vehicle, params
        Vehicle limits and analysis settings.
    g_table : (NUM_CLASSES + 1,) float32 ndarray
        Ground factor per class id + 1.
    lap : callable
        ``lap(stage)`` is called after each stage (timing).

    Returns
    -------
    (M,) int64 ndarray
        Sorted rows of the zone (re-analysed; cleared and held-back rows excluded).
    """
    s, p = store, params
    v = p.voxel_m
    zone_r = p.zone_px
    ro = p.overhead_radius_px
    cols = np.unique(column_keys(s.keys[dirty]))
    ci = (cols >> KEY_BITS) - KEY_OFFSET
    cj = (cols & _MASK) - KEY_OFFSET
    halo = 2 * zone_r
    i0, i1 = int(ci.min()) - halo, int(ci.max()) + halo
    j0, j1 = int(cj.min()) - halo, int(cj.max()) + halo
    a, b = i1 - i0 + 1, j1 - j0 + 1
    n_pix = a * b
    dirty_img = np.zeros((a, b), dtype=np.uint8)
    dirty_img[ci - i0, cj - j0] = 1
    zone_pix = cv2.dilate(dirty_img, np.ones((2 * zone_r + 1, 2 * zone_r + 1), np.uint8)).ravel().astype(bool)
    near = cv2.dilate(dirty_img, np.ones((2 * halo + 1, 2 * halo + 1), np.uint8)).ravel().astype(bool)
    rows = s.rows_in_rect(i0, i1, j0, j1)  # key order: by pixel, bottom-up within a pixel
    wi, wj, _ = unpack_keys(s.keys[rows])
    pix = (wi - i0) * b + (wj - j0)
    keep = near[pix] & s.confirmed[rows] & ~s.cleared[rows]
    rows, pix = rows[keep], pix[keep]
    z = s.xyz[rows, 2]

    # -- layers: Eq. 1 per column, then overhead-only columns (Section 2) ---------------------------
    lay = recognise_layers(
        pix, z, height_min=vehicle.height_min, height_max=vehicle.height_max, gap_min_m=p.gap_min_m
    )
    surface, gap = lay.surface, lay.gap_m
    if ro > 0:
        kernel = np.ones((2 * ro + 1, 2 * ro + 1), np.uint8)
        top0 = _per_pixel_last(z, pix, lay.surface, n_pix).reshape(a, b)
        low0 = _per_pixel_first(z, pix, lay.surface, n_pix).reshape(a, b)
        margin = np.sqrt(2) * ro * v * np.tan(np.radians(vehicle.theta_max_deg))
        floating = overhead_only_columns(top0, low0, kernel=kernel, clearance_m=vehicle.height_min + margin)
        floating = floating.ravel()[pix]
        ground0 = local_ground(top0, kernel).ravel()[pix]
        surface = lay.surface & ~floating
        # the free height under the floating points: at least their height over the local ground
        # less the margin (the unseen ground may be that much higher); >= height_min by construction
        gap = np.where(floating, (low0.ravel()[pix] - ground0 - margin).astype(np.float32), lay.gap_m)
    lap("layers")

    # -- support and vegetation (Section 2a) --------------------------------------------------------
    # solid: a rigid class; else not shown permeable by the rays, and not grass or bush standing on
    # something (the lowest surface point of a grass column is the ground the grass grows from)
    solidity = class_solidity(s.class_id[rows])
    lowest = np.zeros(len(rows), dtype=bool)
    sidx = np.flatnonzero(surface)
    if len(sidx):
        lowest[sidx[np.r_[True, pix[sidx][1:] != pix[sidx][:-1]]]] = True
    solid = surface & ((solidity > 0) | ~s.transparent[rows] & ((solidity == 0) | lowest))
    top = _per_pixel_last(z, pix, surface, n_pix).reshape(a, b)
    solid_top = _per_pixel_last(z, pix, solid, n_pix).reshape(a, b)
    rigid = _per_pixel_last(solidity.astype(np.float32), pix, solid, n_pix).reshape(a, b) > 0
    support, vegetation = support_surface(
        top,
        solid_top,
        fill_px=p.ground_fill_px,
        low_px=p.rise_radius_px,
        peak_px=p.peak_px,
        peak_min_m=p.edge_min_step_m,
        rigid=rigid,
    )
    lap("ground")

    # -- edges and steps on the support (Section 3) -------------------------------------------------
    edges = detect_edges(
        support,
        voxel_m=v,
        low_grad=p.edge_grad[0],
        high_grad=p.edge_grad[1],
        sample_px=p.step_sample_px,
        min_step_m=p.edge_min_step_m,
        fill_px=p.hole_fill_px,
    )
    step = edges.step_m.ravel()
    lap("edges")

    # -- slopes: PCA of the support points (Section 4) ----------------------------------------------
    sup = support.ravel()
    known = np.isfinite(sup)
    cand = np.flatnonzero(known & ~edges.edge.ravel())
    query = np.flatnonzero(known & zone_pix & ~(step > vehicle.h_max))
    slope_px = np.full(n_pix, np.nan, dtype=np.float32)
    rough_px = np.full(n_pix, np.nan, dtype=np.float32)
    if len(query) and len(cand):
        pi, pj = np.divmod(np.arange(n_pix, dtype=np.int64), b)
        ij = np.stack([pi + i0, pj + j0], axis=1)
        izs = np.zeros(n_pix, dtype=np.int64)
        izs[known] = np.floor(sup[known] / v).astype(np.int64)
        xyz = np.column_stack([(ij[:, 0] + 0.5) * v, (ij[:, 1] + 0.5) * v, sup.astype(np.float64)])
        res = adaptive_pca(
            ij[cand],
            izs[cand],
            xyz[cand],
            ij[query],
            izs[query],
            radii_px=p.slope_radii_px,
            kz=p.slope_radius_px,
            min_neighbours=p.min_neighbours,
            min_spread_m=p.min_spread_m,
            max_plane_ratio=p.plane_ratio_max,
            min_plane_aspect=p.plane_aspect_min,
        )
        slope_px[query], rough_px[query] = res.slope_deg, res.roughness
    rp = p.rise_radius_px
    if rp > 0:
        # the coarse rule where the fine one has no answer (no plane at any disc: sparse far rings, a
        # car's face at 20 m): more rise above the lowest support within the square than the steepest
        # drivable slope explains plus a step the vehicle can climb
        allowance = np.sqrt(2) * rp * v * np.tan(np.radians(vehicle.theta_max_deg))
        rise = window_rise(support, radius_px=rp).ravel() - allowance
        with np.errstate(invalid="ignore"):
            coarse = np.isnan(slope_px) & known & (rise > vehicle.h_max)
        step = np.where(coarse, np.fmax(step, rise), step)
        slope_px[coarse] = np.nan
    lap("slope")

    # -- assessment and write-back of the zone -------------------------------------------------------
    in_zone = zone_pix[pix]
    zr, zp, zs = rows[in_zone], pix[in_zone], surface[in_zone]
    s.layer[zr] = lay.layer[in_zone]
    s.surface[zr] = zs
    s.gap_m[zr] = gap[in_zone]
    sr, sp_ = zr[zs], zp[zs]
    s.slope_deg[sr] = slope_px[sp_]
    s.roughness[sr] = rough_px[sp_]
    s.step_m[sr] = step[sp_]
    s.vegetation_m[sr] = vegetation.ravel()[sp_]
    s.ground_m[sr] = sup[sp_]
    g = g_table[s.class_id[sr].astype(np.int64) + 1]
    s.traversability[sr] = assess(
        s.slope_deg[sr], s.step_m[sr], g, vehicle, drop_m=s.drop_m[sr], vegetation_m=s.vegetation_m[sr]
    )
    over = zr[~zs]
    for name in ("traversability", "slope_deg", "roughness", "step_m", "vegetation_m", "ground_m"):
        getattr(s, name)[over] = np.nan
    lap("assess")
    return np.sort(zr)
