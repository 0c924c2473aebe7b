"""Point support of a scan's voxels: the robustness stage that holds back isolated returns (beyond the paper).

A LiDAR's spurious returns (dust, rain, insects, mixed pixels: a point in free space in front of the
surface) are single points with no surface around them. A voxel of a scan is **confirmed** by that
scan when the scan has at least ``min_points`` other points within the support ball around it: its
own points beyond the first, plus every point of the scan voxels whose index offset ``(di, dj, dk)``
from it satisfies ``di^2 + dj^2 + dk^2 <= R^2``. The radius grows with the range as the beams
spread (as in the dynamic radius outlier removal of Charron et al., CRV 2018):

    R = clip(floor(max(radius_m, radius_per_m * range) / voxel_m), 1, floor(radius_max_m / voxel_m))  voxels

with ``range`` the distance of the voxel's mean point from the sensor origin. Within ``near_m`` of
the origin the ball is the voxel alone (R = 0): there the spurious returns of one scan are as dense
as the rays (uniform in range along every ray: ~1/range^2), so they support each other, while a
real surface that close collects many points in its own voxel.

Support counts the points of **one scan**, never of the database: a return that no later scan
repeats never gains support, however many scans pile their own spurious returns around the sensor's
path. A voxel no scan has confirmed stays in the database, held back from the analysis; a later scan
that measures it again tests it again when that scan brings new evidence near it (the analyser
decides which: :func:`confirm_scan`). Confirmation is never withdrawn.

The counts are exact and vectorised: the scan's voxels in a column-slot table (per column one slot
per layer, prefix sums of the point counts), columns found through a dense image of their packed
entries (or a search in the sorted column pixels when few voxels are tested over a wide scan), so
each (query, ball column) pair is a few gathers. A query sums its ball's columns nearest first and
leaves as soon as it is confirmed (the sum only grows): dense surfaces cost a few columns, and only
the voxels that stay unconfirmed pay for the whole ball.
"""

from __future__ import annotations

from functools import lru_cache
from typing import TYPE_CHECKING

import cv2
import numpy as np

from ._errors import InputError
from ._fusion import unpack_keys

if TYPE_CHECKING:
    from ._params import AnalysisParams
    from ._store import VoxelStore

__all__ = [
    "UNCONFIRMED_LAYER",
    "ball_columns",
    "confirm_scan",
    "density_radius_px",
    "near_columns",
    "scan_confirmed",
    "support_radius_px",
]

#: ``layer`` of a database point no scan has confirmed yet: kept, but held back from the analysis
#: (``surface`` False; T, slope, roughness, step and free height NaN).
UNCONFIRMED_LAYER = 0

_EMPTY = np.zeros(0, dtype=np.int64)


@lru_cache(maxsize=64)
def ball_columns(radius_px: int) -> np.ndarray:
    """Columns of the voxel ball of integer radius ``radius_px``: rows ``(di, dj, kz)``, (K, 3) int64.

    Column ``(di, dj)`` holds the offsets ``(di, dj, dk)`` with ``|dk| <= kz``,
    ``kz = floor(sqrt(radius_px^2 - di^2 - dj^2))``; ``di^2 + dj^2 <= radius_px^2``. Nearest
    columns first (the own column, then its four face neighbours, ...).
    """
    r = int(radius_px)
    d0, d1 = (a.ravel() for a in np.mgrid[-r : r + 1, -r : r + 1])
    d2 = d0 * d0 + d1 * d1
    keep = d2 <= r * r
    order = np.argsort(d2[keep], kind="stable")
    d0, d1, d2 = d0[keep][order], d1[keep][order], d2[keep][order]
    kz = np.floor(np.sqrt(r * r - d2) + 1e-9).astype(np.int64)
    out = np.stack([d0, d1, kz], axis=1).astype(np.int64)
    out.setflags(write=False)
    return out


def support_radius_px(
    range_m: np.ndarray,
    *,
    voxel_m: float,
    radius_m: float,
    radius_per_m: float,
    radius_max_m: float,
    near_m: float,
) -> np.ndarray:
    """Integer support radius (voxels) at each range; (N,) float m -> (N,) int64 (0 within ``near_m``)."""
    rng = np.asarray(range_m, dtype=np.float64)
    r_max = max(1, int(np.floor(radius_max_m / voxel_m + 1e-9)))
    r = np.maximum(radius_m, radius_per_m * rng)
    px = np.clip(np.floor(r / voxel_m + 1e-9), 1, r_max).astype(np.int64)
    px[rng < near_m] = 0
    return px


def density_radius_px(
    keys: np.ndarray,
    counts: np.ndarray,
    query: np.ndarray,
    *,
    voxel_m: float,
    min_points: int,
    cell_m: float,
    radius_max_m: float,
) -> np.ndarray:
    """The support radius a sparse surface of the scan's own density needs (voxels), per query.

    The range rule above assumes a vehicle LiDAR's spread of beams. Sparser data (an airborne tile
    at ~1 point per m^2, the far rings of a low LiDAR) leave a real surface point fewer than
    ``min_points`` neighbours in that ball, and would hold nearly everything back. The scan's own
    density says how far its surface points are apart: its points per m^2 over the 3 x 3 coarse
    cells of ``cell_m`` around each query, rho; a ball of radius ``sqrt(2 (min_points + 1) / (pi
    rho))`` holds twice the points a confirmation needs on a surface that dense. A lone return in
    free space gains nothing from it unless the ball reaches down to that surface.

    Parameters
    ----------
    keys, counts : (M,) int64 ndarray
        The scan's voxels and their point counts (:class:`perception._fusion.VoxelScan`).
    query : (Q,) int64 ndarray
        Indices into ``keys``.
    voxel_m, min_points
        As :func:`support_radius_px` and :func:`scan_confirmed`.
    cell_m : float, m
        Edge of the coarse cells the density is counted in.
    radius_max_m : float, m
        Largest radius returned (at most 32 voxels).

    Returns
    -------
    (Q,) int64 ndarray
        Radius in voxels (0 where the density alone needs none).
    """
    if len(query) == 0:
        return np.zeros(0, dtype=np.int64)
    i, j, _ = unpack_keys(keys)
    c = max(1, round(cell_m / voxel_m))
    ci, cj = np.floor_divide(i, c), np.floor_divide(j, c)
    i0, j0 = int(ci.min()) - 1, int(cj.min()) - 1
    a, b = int(ci.max()) - i0 + 2, int(cj.max()) - j0 + 2
    img = np.zeros(a * b, dtype=np.float32)
    np.add.at(img, (ci - i0) * b + (cj - j0), counts.astype(np.float32))
    img = cv2.boxFilter(img.reshape(a, b), -1, (3, 3), normalize=False, borderType=cv2.BORDER_CONSTANT)
    rho = img[ci[query] - i0, cj[query] - j0] / np.float32(9 * (c * voxel_m) ** 2)  # points per m^2
    r_m = np.sqrt(2.0 * (min_points + 1) / (np.pi * np.maximum(rho, 1e-6)))
    r_max = max(1, int(np.floor(radius_max_m / voxel_m + 1e-9)))
    return np.minimum(np.ceil(r_m / voxel_m), r_max).astype(np.int64)


def scan_confirmed(
    keys: np.ndarray,
    counts: np.ndarray,
    query: np.ndarray,
    radius_px: np.ndarray,
    *,
    min_points: int,
) -> np.ndarray:
    """Which query voxels the scan confirms.

    Parameters
    ----------
    keys : (M,) int64 ndarray
        The scan's voxel keys, sorted and unique (:class:`perception._fusion.VoxelScan`).
    counts : (M,) int64 ndarray
        The scan's points in each voxel.
    query : (Q,) int64 ndarray
        Indices into ``keys`` of the voxels to test.
    radius_px : (Q,) int64 ndarray
        Support radius of each query, voxels (0: the voxel alone); :func:`support_radius_px`.
    min_points : int
        Fewest other scan points within the ball for a confirmation.

    Returns
    -------
    (Q,) bool ndarray
        True where the scan confirms the voxel.

    Notes
    -----
    Queries sum their ball's columns nearest first, shell by shell (the columns the ball of radius
    1, 2, ... adds, with each query's own half-heights); a query leaves as soon as its sum confirms
    it (the sum only grows) or its ball is complete. Dense surfaces are confirmed by the first few
    columns, and only the voxels that stay unconfirmed pay for their whole ball.
    """
    confirmed = counts[query] - 1 >= min_points
    pending = np.flatnonzero(~confirmed & (radius_px >= 1))
    if len(pending) == 0:
        return confirmed
    radius = radius_px[pending]
    r_max = int(radius.max())
    columns, kz = _ball_table(r_max)
    d2 = columns[:, 0] ** 2 + columns[:, 1] ** 2  # ascending
    n_cols = np.searchsorted(d2, radius * radius, side="right")  # the columns of each query's ball
    table = _ColumnTable(keys, counts, query[pending], r_max, int(n_cols.sum()))
    need = min_points + 1  # the query's own first point is in the sum
    live = np.arange(len(pending))  # index into the table's queries
    total = np.zeros(len(live), dtype=np.int64)  # aligned with live
    start = 0
    for r in range(1, r_max + 1):  # the shell of columns the ball of radius r adds
        stop = len(ball_columns(r))
        total += table.ball_points(live, columns[start:stop], kz[radius[live], start:stop])
        done = total >= need
        confirmed[pending[live[done]]] = True
        keep = ~done & (radius[live] > r)  # unconfirmed, with columns left
        live, total = live[keep], total[keep]
        if len(live) == 0:
            break
        start = stop
    return confirmed


def near_columns(keys: np.ndarray, sources: np.ndarray, targets: np.ndarray, radius_px: int) -> np.ndarray:
    """Which target voxels have a source voxel within ``radius_px`` columns along x and along y.

    Parameters
    ----------
    keys : (M,) int64 ndarray
        Voxel keys.
    sources, targets : int64 ndarrays
        Indices into ``keys``.
    radius_px : int
        Reach in columns (a square of 2 radius_px + 1 columns), any height.

    Returns
    -------
    (T,) bool ndarray
    """
    if len(sources) == 0 or len(targets) == 0:
        return np.zeros(len(targets), dtype=bool)
    i, j, _ = unpack_keys(keys)
    ti, tj = i[targets], j[targets]
    i0, j0 = int(ti.min()) - radius_px, int(tj.min()) - radius_px
    a, b = int(ti.max()) + radius_px - i0 + 1, int(tj.max()) + radius_px - j0 + 1
    si, sj = i[sources] - i0, j[sources] - j0
    inside = (si >= 0) & (si < a) & (sj >= 0) & (sj < b)
    img = np.zeros((a, b), dtype=np.uint8)
    img[si[inside], sj[inside]] = 1
    size = 2 * radius_px + 1
    img = cv2.dilate(img, np.ones((size, size), np.uint8), borderType=cv2.BORDER_CONSTANT, borderValue=0)
    return img[ti - i0, tj - j0].astype(bool)


@lru_cache(maxsize=8)
def _ball_table(r_max: int) -> tuple[np.ndarray, np.ndarray]:
    """The columns of the largest ball (nearest first) and, per radius 0..r_max, each column's
    half-height ``kz`` in that radius' ball (-1 outside it: the column adds nothing)."""
    columns = ball_columns(r_max)
    d2 = columns[:, 0] ** 2 + columns[:, 1] ** 2
    r2 = np.arange(r_max + 1)[:, None] ** 2 - d2[None, :]
    kz = np.where(r2 >= 0, np.floor(np.sqrt(np.maximum(r2, 0)) + 1e-9), -1).astype(np.int64)
    kz.setflags(write=False)
    return columns, kz


_FIELD = 16  # bits of each layer field of a packed column
_LOW = (1 << _FIELD) - 1
_CHUNK = 1 << 14  # (query, ball column) pairs per pass of ``ball_points``
_DENSE = 16  # a dense image of column ids when the box has at most this many pixels per look-up


class _ColumnTable:
    """The scan's point counts by column and layer, for ball sums around a fixed set of queries.

    Per column one slot per layer from its lowest to its highest voxel, with prefix sums of the
    point counts over all slots; each column is packed into one int64 (its first slot minus its
    lowest layer, its lowest and highest layer, layers counted from ``pad`` below the scan's
    lowest). Columns are found by their pixel in the queries' bounding box plus ``pad`` (scan
    columns outside it can reach no query's ball): through a dense image of their packed entries
    (one gather a pair) when the box is small against the ``pairs`` to look up (a first scan), else
    by ``searchsorted`` in the sorted column pixels (a few voxels re-tested over a wide scan). A
    missing column is an empty one, so a (query, ball column) pair is the same few gathers and
    clamps, without masks.
    """

    def __init__(self, keys: np.ndarray, counts: np.ndarray, query: np.ndarray, pad: int, pairs: int) -> None:
        i, j, k = unpack_keys(keys)
        qi, qj, qk = i[query], j[query], k[query]
        i0, j0 = int(qi.min()) - pad, int(qj.min()) - pad
        a, b = int(qi.max()) + pad - i0 + 1, int(qj.max()) + pad - j0 + 1
        z0 = int(k.min()) - pad
        if int(k.max()) + pad - z0 >= _LOW:  # 6553 m at 0.1 m voxels
            raise InputError(
                f"the scan spans {int(k.max()) - int(k.min()) + 1} voxel layers, more than the "
                f"robustness stage takes ({_LOW - 2 * pad}); use larger voxels"
            )
        inside = (i >= i0) & (i < i0 + a) & (j >= j0) & (j < j0 + b)
        if inside.all():
            pix, k, n = (i - i0) * b + (j - j0), k - z0, counts
        else:
            pix, k, n = (i[inside] - i0) * b + (j[inside] - j0), k[inside] - z0, counts[inside]
        # pix is non-decreasing: keys sort by column, then by layer
        new_col = np.empty(len(pix), dtype=bool)
        new_col[0] = True
        np.not_equal(pix[1:], pix[:-1], out=new_col[1:])
        first = np.flatnonzero(new_col)
        zmin = k[first]
        zmax = k[np.r_[first[1:], len(k)] - 1]
        length = zmax - zmin + 1
        base = np.cumsum(length) - length
        # each voxel's slot: one layer up within its column, the next slot at a new column
        step = np.empty(len(k), dtype=np.int64)
        step[0] = 0
        np.subtract(k[1:], k[:-1], out=step[1:])
        step[new_col] = 1
        step[0] = 0
        slots = np.zeros(int(length.sum()) + 1, dtype=np.int32)  # + the empty column's one slot
        slots[np.cumsum(step)] = n
        self.prefix = np.zeros(len(slots) + 1, dtype=np.int32)
        np.cumsum(slots, out=self.prefix[1:])
        empty = (len(slots) - 1 + _LOW) << (2 * _FIELD)  # one empty slot, at layer 0
        packed = ((base - zmin + _LOW) << (2 * _FIELD)) | (zmin << _FIELD) | zmax
        self.packed = np.r_[packed, empty]
        self.empty = len(first)
        self.column_pix = pix[first]
        self.image = None  # per pixel of the box its column's packed entry (the empty one where none)
        if a * b <= _DENSE * pairs:
            self.image = np.full(a * b, self.packed[self.empty], dtype=np.int64)
            self.image[self.column_pix] = packed
        self.q_pix = (qi - i0) * b + (qj - j0)
        self.q_k = qk - z0
        self.width = b

    def _packed_at(self, pix: np.ndarray) -> np.ndarray:
        """Packed entry of the column (the empty one where none) of each pixel in the box."""
        if self.image is not None:
            return np.take(self.image, pix)
        pos = np.searchsorted(self.column_pix, pix)
        np.minimum(pos, self.empty - 1, out=pos)
        return np.take(self.packed, np.where(np.take(self.column_pix, pos) == pix, pos, self.empty))

    def ball_points(self, local: np.ndarray, columns: np.ndarray, half: np.ndarray) -> np.ndarray:
        """Scan points of ``columns`` ((K, 2+) offsets) around queries ``local``, in layers within
        ``half`` ((Q, K) int64; -1: none) of each query's; (Q,) int64.

        Columns go in chunks over all queries, in place, so that the (Q, chunk) temporaries stay in
        the cache (several times faster than one (Q, K) pass) while few queries make few passes.
        """
        q_pix, q_k = np.take(self.q_pix, local)[:, None], np.take(self.q_k, local)[:, None]
        total = np.zeros(len(local), dtype=np.int64)
        step = max(1, _CHUNK // len(local))
        for c in range(0, len(columns), step):
            di, dj = columns[c : c + step, 0], columns[c : c + step, 1]
            kz = half[:, c : c + step]
            info = self._packed_at(q_pix + (di * self.width + dj))
            zmin = info >> _FIELD
            zmin &= _LOW
            zmax = info & _LOW
            lo = q_k - kz
            np.maximum(lo, zmin, out=lo)
            zmax += 1
            np.minimum(lo, zmax, out=lo)  # lo in [zmin, zmax + 1]
            hi = q_k + (kz + 1)
            np.minimum(hi, zmax, out=hi)
            np.maximum(hi, lo, out=hi)  # the slot after the range; hi = lo: empty
            off = info >> (2 * _FIELD)
            off -= _LOW
            hi += off
            lo += off
            points = np.take(self.prefix, hi)
            points -= np.take(self.prefix, lo)
            # one column a pass (many queries): a sum over a length-1 axis costs 100x the copy
            total += points[:, 0] if points.shape[1] == 1 else points.sum(axis=1)
        return total


def confirm_scan(
    store: VoxelStore, fu, vox, origin: np.ndarray, params: AnalysisParams
) -> tuple[np.ndarray, int]:
    """The robustness stage on the store: confirm the voxels this scan supports.

    New voxels are tested and confirmed or held back. A held-back voxel the scan measured again
    is tested again when the scan brings new evidence within ``support_radius_max_m`` (in
    columns along x and y): a new or changed voxel, or a voxel with more points than any earlier
    scan put into it; those it confirms are returned (sorted) and analysed like new voxels.
    Confirmation is never withdrawn; a scan that repeats earlier ones brings no evidence, so
    it tests and changes nothing.

    Parameters
    ----------
    store : VoxelStore (``_store.py``), updated in place (``confirmed``, ``max_points``; held-back new
        voxels get ``layer`` :data:`UNCONFIRMED_LAYER` and ``surface`` False)
    fu : the scan's fusion result (``_fusion.fuse``: ``index``, ``new``, ``moved``)
    vox : the scan's voxels (``keys``, ``means``, ``counts``)
    origin : (3,) float ndarray, the sensor origin, m, in the store's frame
    params : AnalysisParams (the ``support_*`` keys)

    Returns
    -------
    confirmed : (K,) int64 ndarray
        Sorted rows of earlier held-back voxels this scan confirmed.
    held : int
        Change in the number of held-back voxels (new ones held back less those confirmed).
    """
    s, p = store, params
    rows = fu.index
    if p.support_min_points == 0:
        s.confirmed[fu.new] = True
        return _EMPTY, 0
    before = s.max_points[rows]
    s.max_points[rows] = np.maximum(before, vox.counts)
    held = ~s.confirmed[rows]  # new voxels start held back
    first_new = s.n - len(fu.new)
    is_new = rows >= first_new
    again = held & ~is_new
    if again.any():
        evidence = np.flatnonzero(is_new | fu.moved | (vox.counts > before))
        reach = max(1, int(np.floor(p.support_radius_max_m / p.voxel_m + 1e-9)))
        cand = np.flatnonzero(again)
        again[cand] = near_columns(vox.keys, evidence, cand, reach)
    query = np.flatnonzero((held & is_new) | again)
    if len(query) == 0:
        return _EMPTY, 0
    d = np.take(vox.means, query, axis=0) - origin
    rng = np.sqrt(np.einsum("ij,ij->i", d, d))
    radius = support_radius_px(
        rng,
        voxel_m=p.voxel_m,
        radius_m=p.support_radius_m,
        radius_per_m=p.support_radius_per_m,
        radius_max_m=p.support_radius_max_m,
        near_m=p.support_near_m,
    )
    ok = scan_confirmed(vox.keys, vox.counts, query, radius, min_points=p.support_min_points)
    if p.support_density_max_m > 0 and not ok.all():
        # sparse data: what the range's ball did not confirm gets the ball the scan's own density
        # needs there (never near the sensor)
        left = np.flatnonzero(~ok & (rng >= p.support_near_m))
        dense = density_radius_px(
            vox.keys,
            vox.counts,
            query[left],
            voxel_m=p.voxel_m,
            min_points=p.support_min_points,
            cell_m=p.support_density_cell_m,
            radius_max_m=p.support_density_max_m,
        )
        wider = dense > radius[left]
        if wider.any():
            more = left[wider]
            ok[more] = scan_confirmed(
                vox.keys, vox.counts, query[more], dense[wider], min_points=p.support_min_points
            )
    qrows = rows[query]
    s.confirmed[qrows[ok]] = True
    held_new = qrows[~ok & (qrows >= first_new)]
    s.layer[held_new] = UNCONFIRMED_LAYER
    s.surface[held_new] = False
    confirmed = np.sort(qrows[ok & (qrows < first_new)])
    return confirmed, len(held_new) - len(confirmed)
