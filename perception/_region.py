"""Re-analysis of the region a scan changed: the Point-Update-State rule, change by change.

What a voxel column's analysis reads, and how far (``docs/method.md``, Section 6):

- Eq. 1 layers, the surface and the free height: the column itself; overhead-only columns
  (Section 2): the Eq. 1 max-height image within ``overhead_radius_px``;
- the support and the vegetation height (Section 2a, ``_ground.py``): the column's solid points, and
  the solid tops within the fills' reach, the tuft opening and the 3 x 3 canopy: together with the
  layers, ``support_reach_px`` from a changed column;
- edges and steps on the support image (Section 3): ``edge_reach_px``, and a step is handed to its
  top sample up to ``step_sample_px`` away; the coarse step rule: ``rise_radius_px``;
- the slope (Section 4, PCA of the support points within the disc that first decides, edge columns
  left out): the disc's reach (``slope_level_reach_px``), plus the edges it leaves out.

An update recomputes the layers and the support of every column within ``support_reach_px`` of the
dirty ones and compares them with the stored ones: the **changed** columns are those whose support,
vegetation height or rows' layers changed (the dirty ones among them). Steps and T are re-assessed
within ``analysis_reach_px`` of a changed column; slopes are recomputed where a changed column lies
within the reach of the disc that decided the stored slope (a query the first disc decides, and
whose first disc saw no change, keeps its slope: the wider discs are never read for it), and a row
whose slope is recomputed gets its step (the coarse rule included) and T anew. Every other row
keeps its values bit for bit; the result equals a full re-analysis of the database
(``tests/perception/test_fusion.py``). Voxels no scan has confirmed (``_support.py``) and voxels
cleared by later rays (``_rays.py``) are left out.

The slope's neighbours are gathered disc by disc (``_slope.adaptive_pca_from``): for the first disc
those within its reach of every query, for a grown one those within its reach of the queries the
smaller discs left undecided (a few hundred), not the whole window that the widest disc's reach
spans (on a long drive that window holds the map around the view, three times the queries' own
neighbourhood: ``bench/perception_drive.py``).
"""

from __future__ import annotations

import cv2
import numpy as np

from ._assess import assess
from ._classes import CLASS_NAMES
from ._edges import detect_edges, window_rise
from ._fusion import KEY_BITS, KEY_OFFSET, column_keys, pack_keys, unpack_keys
from ._ground import class_solidity, support_surface
from ._layers import local_ground, overhead_only_columns, recognise_layers
from ._params import AnalysisParams
from ._sets import union_sorted, unique_sorted
from ._slope import adaptive_pca_from
from ._store import VoxelStore
from ._vehicle import Vehicle

__all__ = ["analyse_region"]

_MASK = (1 << KEY_BITS) - 1
#: The per-point results of the assessment: NaN for points that are not surface.
_ASSESSED = (
    "traversability",
    "slope_deg",
    "roughness",
    "slope_radius_m",
    "step_m",
    "vegetation_m",
    "ground_m",
)


BUSH = CLASS_NAMES.index("bush")


class _PixelRows:
    """Per window pixel, the lowest and the highest of the rows where a mask holds (rows in key
    order, so bottom-up within a pixel), found once for every value read at them.

    ``rows`` (R,) are database rows with their window pixels ``pix`` (R,); ``mask`` (R,) bool. The
    readers give (n_pix,) float32 images, NaN where a pixel has no masked row.
    """

    def __init__(self, rows: np.ndarray, pix: np.ndarray, mask: np.ndarray, n_pix: int) -> None:
        idx = np.flatnonzero(mask)
        p = pix[idx]
        new = p[1:] != p[:-1]
        top, low = (np.r_[new, True], np.r_[True, new]) if len(idx) else (new, new)  # no masked row: none
        self.top_at, self.top_pix = idx[top], p[top]
        self.low_at, self.low_pix = idx[low], p[low]
        self.rows, self.n_pix = rows, n_pix

    def highest(self, values: np.ndarray) -> np.ndarray:
        """The highest masked row's value of ``values`` (R,) per pixel."""
        out = np.full(self.n_pix, np.nan, dtype=np.float32)
        out[self.top_pix] = values[self.top_at]
        return out

    def lowest(self, values: np.ndarray) -> np.ndarray:
        """The lowest masked row's value of ``values`` (R,) per pixel."""
        out = np.full(self.n_pix, np.nan, dtype=np.float32)
        out[self.low_pix] = values[self.low_at]
        return out

    def highest_of(self, field: np.ndarray) -> np.ndarray:
        """The highest masked row's value of a store field (indexed by database row) per pixel."""
        out = np.full(self.n_pix, np.nan, dtype=np.float32)
        out[self.top_pix] = field[self.rows[self.top_at]]
        return out


def _changed(new: np.ndarray, old: np.ndarray) -> np.ndarray:
    """Elementwise ``new != old`` where NaN equals NaN."""
    return (new != old) & ~(np.isnan(new) & np.isnan(old))


def _dilate(mask: np.ndarray, r: int) -> np.ndarray:
    """(A, B) bool dilated by a (2r + 1)^2 square."""
    if r <= 0:
        return mask.copy()
    return cv2.dilate(mask.astype(np.uint8), np.ones((2 * r + 1, 2 * r + 1), np.uint8)).astype(bool)


def analyse_region(
    store: VoxelStore,
    dirty: np.ndarray,
    vehicle: Vehicle,
    params: AnalysisParams,
    g_table: np.ndarray,
    lap=lambda stage: None,
    *,
    recheck: np.ndarray | None = None,
) -> np.ndarray:
    """Re-analyse what the ``dirty`` rows' columns affect; returns the rows written.

    Parameters
    ----------
    store : VoxelStore
        The database, updated in place.
    dirty : (D,) int64 ndarray
        Rows whose column changed (new, moved, newly confirmed, cleared, synthetic ground added or
        replaced), sorted.
    recheck : (R,) int64 ndarray, optional
        Rows whose evidence changed (newly permeable by the rays, a class of another solidity): their
        columns changed only if that changes a point's solidity, the support or the layers.
    vehicle, params
        Vehicle limits and analysis settings.
    g_table : (NUM_CLASSES + 1,) float32 ndarray
        Ground factor per class id + 1.
    lap : callable
        ``lap(stage)`` is called after each stage (timing).

    Returns
    -------
    (M,) int64 ndarray
        Sorted rows (re)analysed; cleared and held-back rows are never among them.
    """
    s, p = store, params
    v = p.voxel_m
    ro = p.overhead_radius_px
    sup_r, reach = p.support_reach_px, p.analysis_reach_px
    recheck = np.zeros(0, dtype=np.int64) if recheck is None else recheck
    cols = unique_sorted(column_keys(s.keys[np.concatenate([dirty, recheck])]))
    ci = (cols >> KEY_BITS) - KEY_OFFSET
    cj = (cols & _MASK) - KEY_OFFSET
    di, dj, _ = unpack_keys(s.keys[dirty])
    # outputs can change within sup_r + reach of a dirty column and read the inputs within reach of
    # those (two more pixels give Canny's hysteresis some context beyond the pixels it decides)
    halo = sup_r + 2 * reach + 2
    i0, i1 = int(ci.min()) - halo, int(ci.max()) + halo
    j0, j1 = int(cj.min()) - halo, int(cj.max()) + halo
    a, b = i1 - i0 + 1, j1 - j0 + 1
    touched = np.zeros((a, b), dtype=bool)
    touched[ci - i0, cj - j0] = True
    near = _dilate(touched, halo).ravel()
    rows = s.rows_in_rect(i0, i1, j0, j1)  # key order: by pixel, bottom-up within a pixel
    wi, wj, _ = unpack_keys(s.keys[rows])
    keep = near[(wi - i0) * b + (wj - j0)] & s.confirmed[rows] & ~s.cleared[rows]
    rows, wi, wj = rows[keep], wi[keep], wj[keep]
    # The images need only the box of those rows and the touched columns, and a margin: beyond it
    # every pixel is unknown, as each filter's constant border is, except the edge stage's filled
    # rim (hole_fill_px) and the gradient stencil round it (one more pixel). The halo's empty rim
    # was up to 76 columns wide on each side of a first scan (bit for bit the same analysis).
    margin = p.hole_fill_px + 1
    hi0, hj0 = i0, j0  # the halo's window
    i0 = max(i0, min(int(ci.min()), int(wi.min(initial=ci.min()))) - margin)
    i1 = min(i1, max(int(ci.max()), int(wi.max(initial=ci.max()))) + margin)
    j0 = max(j0, min(int(cj.min()), int(wj.min(initial=cj.min()))) - margin)
    j1 = min(j1, max(int(cj.max()), int(wj.max(initial=cj.max()))) + margin)
    a, b = i1 - i0 + 1, j1 - j0 + 1
    n_pix = a * b
    touched = touched[i0 - hi0 : i1 - hi0 + 1, j0 - hj0 : j1 - hj0 + 1]
    dirty_img = np.zeros((a, b), dtype=bool)
    dirty_img[di - i0, dj - j0] = True
    maybe = _dilate(touched, sup_r).ravel()  # where layers and support may have changed
    pix = (wi - i0) * b + (wj - j0)
    z = s.xyz[rows, 2]

    # -- layers: Eq. 1 per column, then overhead-only columns (Section 2) ---------------------------
    lay = recognise_layers(
        pix, z, height_min=vehicle.height_min, height_max=vehicle.height_max, gap_min_m=p.gap_min_m
    )
    surface, gap = lay.surface, lay.gap_m
    if ro > 0:
        kernel = np.ones((2 * ro + 1, 2 * ro + 1), np.uint8)
        at0 = _PixelRows(rows, pix, lay.surface, n_pix)
        top0, low0 = at0.highest(z).reshape(a, b), at0.lowest(z).reshape(a, b)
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
    # a permeable point with a free height below it (Eq. 1's gap_min_m, to the next point down) is no
    # vegetation growing from the ground but something hanging in the vehicle's way (a branch, a
    # table top): solid
    below = np.full(len(rows), np.nan)
    if len(sidx) > 1:
        same = pix[sidx][1:] == pix[sidx][:-1]
        below[sidx[1:][same]] = z[sidx[1:][same]] - z[sidx[:-1][same]]
    with np.errstate(invalid="ignore"):
        hanging = below >= p.gap_min_m
    permeable = (s.transparent[rows] & ~hanging) | (solidity < 0) & ~lowest
    solid = surface & ((solidity > 0) | ~permeable)
    top = _PixelRows(rows, pix, surface, n_pix).highest(z).reshape(a, b)
    at_solid = _PixelRows(rows, pix, solid, n_pix)
    solid_top = at_solid.highest(z).reshape(a, b)
    rigid = at_solid.highest(solidity.astype(np.float32)).reshape(a, b) > 0
    # a bush's lowest return may be a leaf mid-plant: only an upper bound of the ground below it
    bound_row = (lowest & (s.class_id[rows] == BUSH)).astype(np.float32)
    bound = at_solid.highest(bound_row).reshape(a, b) > 0
    support, vegetation = support_surface(
        top,
        solid_top,
        fill_px=p.ground_fill_px,
        low_px=p.ground_low_px,
        peak_px=p.peak_px,
        peak_min_m=max(p.edge_min_step_m, 0.5 * vehicle.h_max),
        peak_max_m=min(p.peak_height_max_m, vehicle.vegetation_max_m),
        rigid=rigid,
        upper_bound=bound,
        bound_px=p.ground_bound_px,
    )
    sup, veg = support.ravel(), vegetation.ravel()
    # what changed, against the stored analysis (a column's surface rows all hold its support)
    stored = _PixelRows(rows, pix, s.surface[rows], n_pix)  # the stored analysis, per column
    old_sup, old_veg = stored.highest_of(s.ground_m), stored.highest_of(s.vegetation_m)
    row_changed = (
        (lay.layer != s.layer[rows])
        | (surface != s.surface[rows])
        | _changed(gap, s.gap_m[rows])
        | (solid != s.solid[rows])
    ) & maybe[pix]
    changed = dirty_img.ravel() | maybe & (_changed(sup, old_sup) | _changed(veg, old_veg))
    changed[pix[row_changed]] = True
    changed_img = changed.reshape(a, b)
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
    # a face inside one column (a wall or a ditch's side seen edge-on, its foot in the same column):
    # its solid points reach from below the support by more than the vehicle can step up
    low_solid = at_solid.lowest(z)
    with np.errstate(invalid="ignore"):
        face = sup - low_solid
        step = np.where(face > vehicle.h_max, np.fmax(step, face), step)
    lap("edges")

    # -- slopes: PCA of the support points (Section 4), where a disc that decides may have changed ---
    known = np.isfinite(sup)
    levels = p.slope_level_reach_px
    radii_m = np.asarray(p.slope_radii_px, dtype=np.float32) * np.float32(v)
    old_level = stored.highest_of(s.slope_radius_m)
    redo = _dilate(changed_img, p.edge_reach_px + p.step_sample_px).ravel()  # a step may have gone
    for k, r in enumerate(levels):
        near_k = _dilate(changed_img, p.edge_reach_px + p.step_sample_px + r).ravel()
        # level k's disc reads this far: a query decided at a smaller disc keeps it (that disc saw
        # nothing change); undecided ones (NaN) may now decide at any level
        if k == 0:
            redo |= near_k
        else:
            redo |= near_k & ~(old_level < radii_m[k] - 1e-6)
    query = np.flatnonzero(known & redo & ~(step > vehicle.h_max))
    slope_px = np.full(n_pix, np.nan, dtype=np.float32)
    rough_px = np.full(n_pix, np.nan, dtype=np.float32)
    level_px = np.full(n_pix, np.nan, dtype=np.float32)
    if len(query):
        pi, pj = np.divmod(query, b)
        q_ij = np.stack([pi + i0, pj + j0], axis=1)
        q_iz = np.floor(sup[query] / v).astype(np.int64)
        points = _SupportPoints(
            s, rows, pix, z, solid, sup, solid_top.ravel(), step > vehicle.h_max, (i0, j0, b), v
        )

        def candidates(todo: np.ndarray, reach_px: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
            # the support points within the disc's reach of the queries still undecided
            wanted = np.zeros(n_pix, dtype=bool)
            wanted[query[todo]] = True
            return points.within(_dilate(wanted.reshape(a, b), reach_px).ravel())

        res = adaptive_pca_from(
            candidates,
            q_ij,
            q_iz,
            radii_px=p.slope_radii_px,
            kz=p.slope_radius_px,
            plane=p.plane_test,
        )
        slope_px[query], rough_px[query] = res.slope_deg, res.roughness
        decided = res.level >= 0
        level_px[query[decided]] = radii_m[res.level[decided]]
    lap("slope")

    # -- assessment and write-back ------------------------------------------------------------------
    # steps may change within their stencils' reach of a changed column (``redo`` holds it) and T where
    # a step, a support, a vegetation height or a slope changed: every row given a new slope gets its
    # step and T anew, and the coarse rule decides on each of them (a slope redone may have found or
    # lost the plane the rule waits for) and on those within its square of a changed support
    reassess = redo.copy()
    rp = p.rise_radius_px
    if rp > 0:
        # the coarse rule where the fine one has no answer (no plane at any disc: sparse far rings, a
        # car's face at 20 m): more rise above the lowest support within the square than the steepest
        # drivable slope explains plus a step the vehicle can climb
        allowance = np.sqrt(2) * rp * v * np.tan(np.radians(vehicle.theta_max_deg))
        rise = window_rise(support, radius_px=rp).ravel() - allowance
        stored_slope = stored.highest_of(s.slope_deg)
        no_plane = np.where(redo, np.isnan(slope_px), np.isnan(stored_slope)) & known
        reassess |= _dilate(changed_img, rp).ravel() & no_plane
        with np.errstate(invalid="ignore"):
            coarse = reassess & no_plane & (rise > vehicle.h_max)
        step = np.where(coarse, np.fmax(step, rise), step)
        slope_px[coarse], level_px[coarse] = np.nan, np.nan
    write_layers = changed[pix] | row_changed
    lr = rows[write_layers]
    s.layer[lr], s.surface[lr], s.gap_m[lr] = (
        lay.layer[write_layers],
        surface[write_layers],
        gap[write_layers],
    )
    s.solid[lr] = solid[write_layers]
    sel = surface & reassess[pix]
    sr, sp = rows[sel], pix[sel]
    re = redo[sp]  # these got a new slope (or none: lethal by step)
    s.slope_deg[sr[re]], s.roughness[sr[re]] = slope_px[sp[re]], rough_px[sp[re]]
    s.slope_radius_m[sr[re]] = level_px[sp[re]]
    s.step_m[sr] = step[sp]
    s.vegetation_m[sr] = veg[sp]
    s.ground_m[sr] = sup[sp]
    g = g_table[s.class_id[sr].astype(np.int64) + 1]
    s.traversability[sr] = assess(
        s.slope_deg[sr], s.step_m[sr], g, vehicle, drop_m=s.drop_m[sr], vegetation_m=s.vegetation_m[sr]
    )
    over = rows[~surface & write_layers]
    for name in _ASSESSED:
        getattr(s, name)[over] = np.nan
    lap("assess")
    return union_sorted(lr, sr)


class _SupportPoints:
    """The slope neighbours: the measured support points, with the solid voxel under each (a slope
    puts two voxels of ground in a column; one point per column would tilt with the voxel grid), and
    the filled or opened supports at their columns' centres; no column on a lethal step
    (``on_edge``: the paper leaves the points its edges made untraversable out; a crossable step is
    terrain). :meth:`within` gives those of some pixels."""

    def __init__(
        self,
        s: VoxelStore,
        rows: np.ndarray,
        pix: np.ndarray,
        z: np.ndarray,
        solid: np.ndarray,
        sup: np.ndarray,
        solid_top: np.ndarray,
        on_edge: np.ndarray,
        window: tuple[int, int, int],
        v: float,
    ) -> None:
        """``rows`` (R,) in key order with their window pixels ``pix``, heights ``z`` (m) and ``solid``
        flags; per window pixel (A * B,) the support ``sup`` (m), the highest solid point
        ``solid_top`` (m) and ``on_edge`` (a lethal step); ``window`` = (i0, j0, B); voxel ``v`` m."""
        known = np.isfinite(sup)
        with np.errstate(invalid="ignore"):
            near_top = solid & (z >= sup[pix] - v - 1e-6) & (z <= sup[pix] + 1e-6) & ~on_edge[pix]
        self.rows, self.pix = rows[near_top], pix[near_top]  # in key order: by column, then layer
        self.synth = np.flatnonzero(known & ~on_edge & ~(solid_top == sup))  # not a measured point
        self.store, self.sup, self.window, self.v = s, sup, window, v

    def within(self, wanted: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(E, 2) columns, (E,) layers and (E, 3) points of the neighbours in the pixels where
        ``wanted`` ((A * B,) bool) holds, sorted by column, then layer (a measured point before a
        synthetic one in the same voxel)."""
        s, v, (i0, j0, b) = self.store, self.v, self.window
        wr = self.rows[wanted[self.pix]]  # key order
        synth = self.synth[wanted[self.synth]]  # pixel order, one per column
        keys = np.take(s.keys, wr)
        ri, rj, rk = unpack_keys(keys)
        si, sj = np.divmod(synth, b)
        si += i0
        sj += j0
        sk = np.floor(self.sup[synth] / v).astype(np.int64)
        # merge the two sorted lists (a synthetic point after a measured one of its voxel)
        at = np.searchsorted(keys, pack_keys(np.column_stack([si, sj, sk])), side="right")
        at += np.arange(len(synth))
        is_synth = np.zeros(len(wr) + len(synth), dtype=bool)
        is_synth[at] = True
        measured = np.flatnonzero(~is_synth)
        e_ij = np.empty((len(is_synth), 2), dtype=np.int64)
        e_ij[measured, 0], e_ij[measured, 1], e_ij[at, 0], e_ij[at, 1] = ri, rj, si, sj
        e_iz = np.empty(len(is_synth), dtype=np.int64)
        e_iz[measured], e_iz[at] = rk, sk
        e_xyz = np.empty((len(is_synth), 3))
        xyz = np.take(s.xyz, wr, axis=0)
        for c in range(3):  # column by column: numpy scatters rows of an (N, 3) array slowly
            e_xyz[measured, c] = xyz[:, c]
        e_xyz[at, 0], e_xyz[at, 1], e_xyz[at, 2] = (si + 0.5) * v, (sj + 0.5) * v, self.sup[synth]
        return e_ij, e_iz, e_xyz
