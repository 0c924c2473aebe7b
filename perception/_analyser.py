"""The incremental traversability analyser: one persistent analysed cloud, updated scan by scan.

Per update: validate, voxelise and fuse the scan (new / old / same / changed voxels), confirm the
voxels the scan supports (the robustness stage, ``_support.py``: voxels no scan has confirmed stay
in the database, held back from the analysis), fuse class votes, then re-analyse what the new,
changed and newly confirmed voxels affect (``_region.py``: layers of their columns, edges and steps
where the max-height image changed, slopes where a neighbourhood changed, T where any input
changed). Everything else keeps its values; the same scan twice analyses nothing.
``docs/method.md`` gives every rule and its reason.
"""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np

from ._classes import NUM_CLASSES
from ._cloud import FIELDS, AnalysedCloud
from ._drops import clear_refuted, record_drops, scan_drops
from ._errors import InputError
from ._footprint import body_returns, ground_fill
from ._fusion import column_keys, fuse, unpack_keys, voxelise
from ._ground import class_solidity
from ._params import AnalysisParams
from ._rays import ray_ceiling
from ._region import analyse_region
from ._results import STAGES, ScanStats, UpdateResult
from ._store import VoxelStore
from ._support import UNCONFIRMED_LAYER, density_radius_px, near_columns, scan_confirmed, support_radius_px
from ._vehicle import Vehicle, load_vehicle
from .io._tf import as_rigid

__all__ = ["TraversabilityAnalyser"]

_EMPTY = np.zeros(0, dtype=np.int64)
# How far above its sensor a scanning vehicle's own parts may reach (mounts, antennas, a camera mast).
_ABOVE_SENSOR_M = 0.3


def _finite_rows(pts: np.ndarray) -> np.ndarray:
    """Rows without NaN or inf; (N, 3) -> (N,) bool.

    A row sum is NaN when a coordinate is NaN (or +inf and -inf meet), and +-inf when a coordinate
    is infinite or finite ones overflow; only those rare infinite sums are checked coordinate-wise.
    """
    with np.errstate(over="ignore", invalid="ignore"):
        total = pts[:, 0] + pts[:, 1] + pts[:, 2]
    ok = np.isfinite(total)
    suspect = np.flatnonzero(np.isinf(total))
    if len(suspect):
        ok[suspect] = np.isfinite(pts[suspect]).all(axis=1)
    return ok


def _not_in_sorted(values: np.ndarray, sorted_rows: np.ndarray) -> np.ndarray:
    """``values`` (sorted, unique) that are not in ``sorted_rows`` (sorted, unique): a binary search
    per value, so a few values against a whole scan's rows cost no sort."""
    if len(sorted_rows) == 0:
        return values
    pos = np.minimum(np.searchsorted(sorted_rows, values), len(sorted_rows) - 1)
    return values[sorted_rows[pos] != values]


def _merge_sorted(sorted_rows: np.ndarray, extra: np.ndarray) -> np.ndarray:
    """The sorted union of ``sorted_rows`` and ``extra`` (both sorted, unique, disjoint)."""
    if len(extra) == 0:
        return sorted_rows
    return np.insert(sorted_rows, np.searchsorted(sorted_rows, extra), extra)


class _Clock:
    """Milliseconds per stage."""

    def __init__(self) -> None:
        self.t0 = self.t = time.perf_counter()
        self.ms = dict.fromkeys(STAGES, 0.0)

    def lap(self, stage: str) -> None:
        now = time.perf_counter()
        self.ms[stage] += (now - self.t) * 1e3
        self.t = now

    def total(self) -> float:
        return (time.perf_counter() - self.t0) * 1e3


class TraversabilityAnalyser:
    """Vehicle-specific traversability of a fused, persistent point database.

    Parameters
    ----------
    vehicle : Vehicle or str
        The vehicle (or a preset name / TOML path for :func:`load_vehicle`).
    params : AnalysisParams
        Analysis settings; validated here.

    Notes
    -----
    Database indices are stable: new voxels are appended, changed ones keep their index. After each
    update, ``updated`` is True exactly for the points that update (re)analysed. Voxels that no scan
    has confirmed (``AnalysisParams.support_min_points``) are kept but not analysed: ``layer`` 0,
    ``surface`` False, T, slope, roughness, step and free height NaN, until a scan confirms them.

    Examples
    --------
    >>> import numpy as np
    >>> from perception import TraversabilityAnalyser
    >>> xy = np.stack(np.meshgrid(np.arange(0, 3, 0.05), np.arange(0, 3, 0.05)), -1).reshape(-1, 2)
    >>> ana = TraversabilityAnalyser("tall")
    >>> res = ana.update(np.c_[xy, np.zeros(len(xy))])   # a flat 3 m x 3 m floor
    >>> res.stats.new, ana.update(np.c_[xy, np.zeros(len(xy))]).stats.analysed
    (900, 0)
    >>> float(np.nanmin(ana.cloud.traversability))
    1.0
    """

    def __init__(self, vehicle: Vehicle | str, params: AnalysisParams | None = None) -> None:
        self.vehicle = load_vehicle(vehicle)
        self.params = (params if params is not None else AnalysisParams()).validate()
        self._store = VoxelStore()
        self._scan = 0
        self._prev_updated = _EMPTY
        self._g_table = self.vehicle.ground_factor_table()
        self._held = 0  # database voxels not confirmed yet
        self._traced_from: np.ndarray | None = None  # origin of the last scan the drop rule traced

    def __len__(self) -> int:
        return self._store.n

    def __repr__(self) -> str:
        return f"TraversabilityAnalyser(vehicle={self.vehicle.name!r}, params={self.params!r}) with {len(self)} points"

    @property
    def cloud(self) -> AnalysedCloud:
        """A snapshot (copies) of the analysed database."""
        s = self._store
        return AnalysedCloud(
            **{name: s.view(name).copy() for name in FIELDS},
            voxel_m=self.params.voxel_m,
            vehicle=self.vehicle.name,
        )

    def save(
        self, path: str | Path, *, frame_id: str = "world", local_origin_m: np.ndarray | None = None
    ) -> Path:
        """Write the whole state (database, votes, counters, vehicle, params) to a map NPZ, atomically.

        ``frame_id`` names the world frame of the points, ``local_origin_m`` (3,) where its zero lies
        in the input's coordinates (default 0). :meth:`load` gives back an analyser whose next
        updates are bit for bit those this one would make (``perception/_mapfile.py``).
        """
        from ._mapfile import save_map

        return save_map(path, self, frame_id=frame_id, local_origin_m=local_origin_m)

    @classmethod
    def load(cls, path: str | Path) -> TraversabilityAnalyser:
        """The analyser saved by :meth:`save`.

        Raises
        ------
        InputError
            The file is missing, no map, of another format version, or malformed (named).
        """
        from ._mapfile import load_map

        return load_map(path).analyser

    def drops(self) -> tuple[np.ndarray, np.ndarray]:
        """Rims with a proven drop towards unseen ground (``_drops.py``; their T is 0).

        Returns
        -------
        rows : (M,) int64 ndarray
            Sorted database indices (rows of :attr:`cloud`).
        drop_m : (M,) float32 ndarray
            The largest fall proven beyond each, m: a lower bound on the true one.
        """
        d = self._store.view("drop_m")
        rows = np.flatnonzero(np.isfinite(d))
        return rows, d[rows].copy()

    # -- inputs ---------------------------------------------------------------------------------

    @staticmethod
    def _check_points(points: np.ndarray) -> np.ndarray:
        arr = np.asarray(points)
        if arr.size == 0 and arr.ndim <= 2 and (arr.ndim < 2 or arr.shape[1] in (0, 3)):
            return np.zeros((0, 3))  # an empty scan, however it is spelt
        if arr.ndim != 2 or arr.shape[1] != 3:
            raise InputError(f"points must be an (N, 3) array of x, y, z, got shape {arr.shape}")
        if not (np.issubdtype(arr.dtype, np.floating) or np.issubdtype(arr.dtype, np.integer)):
            raise InputError(f"points must be numeric, got dtype {arr.dtype}")
        return arr.astype(np.float64, copy=False)

    @staticmethod
    def _check_origin(origin: np.ndarray | None) -> np.ndarray:
        if origin is None:
            return np.zeros(3)
        o = np.asarray(origin)
        if o.shape != (3,) or not (np.issubdtype(o.dtype, np.floating) or np.issubdtype(o.dtype, np.integer)):
            raise InputError(
                f"origin must be the sensor position, a (3,) array of x, y, z, got shape {o.shape}"
            )
        o = o.astype(np.float64)
        if not np.isfinite(o).all():
            raise InputError(f"origin must be finite, got {o.tolist()}")
        return o

    @staticmethod
    def _check_classes(class_ids: np.ndarray, n: int, name: str = "class_ids") -> np.ndarray:
        ids = np.asarray(class_ids)
        if ids.shape != (n,):
            raise InputError(f"{name} must have shape ({n},) like the points, got {ids.shape}")
        if not np.issubdtype(ids.dtype, np.integer):
            raise InputError(f"{name} must be integers (RUGD ids, -1 unknown), got dtype {ids.dtype}")
        if n and (ids.min() < -1 or ids.max() >= NUM_CLASSES):
            bad = ids[(ids < -1) | (ids >= NUM_CLASSES)][0]
            raise InputError(f"{name} must be in [-1, {NUM_CLASSES - 1}], got {int(bad)}")
        return ids.astype(np.int64)

    # -- the update -----------------------------------------------------------------------------

    def update(
        self,
        points: np.ndarray,
        *,
        class_ids: np.ndarray | None = None,
        origin: np.ndarray | None = None,
        base_pose: np.ndarray | None = None,
        footprint_m: tuple[float, float] | None = None,
    ) -> UpdateResult:
        """Fuse one scan and re-analyse what it changed.

        Parameters
        ----------
        points : (N, 3) float ndarray, m, world frame (z up)
            The scan. Rows with a NaN or infinite coordinate are dropped and counted; an empty scan
            is a valid no-op (it only clears the ``updated`` flags).
        class_ids : (N,) int ndarray, optional
            RUGD class per point (-1 unknown), e.g. from a simulator; counted as votes of the voxels.
        origin : (3,) float ndarray, m, world frame, optional
            The sensor's position during the scan; the robustness stage widens a voxel's support
            ball with its range from here. Default ``(0, 0, 0)``: right for a scan in its sensor's
            frame; a scan in a world frame should pass it (a wrong origin only weakens the stage:
            most wrong ranges are larger, and larger balls hold back fewer points). The drop rule
            (``_drops.py``) and the ray evidence (``_rays.py``: permeable points, what has left)
            follow the scan's rays back to it and run only when it is given.
        base_pose : (4, 4) float ndarray, optional
            ``T_world_from_base``: the pose of the scanning vehicle's ground-contact frame
            (``base_footprint``: x forward, y left, z up, z = 0 on the ground) during the scan.
            Given, the returns inside the vehicle's body box are dropped (its own body) and the
            ground it stands on, with the blind zone around it (``AnalysisParams.blind_fill_m``), is
            filled on the contact plane where no real return is (``_footprint.py``).
        footprint_m : (2,) float, m, optional
            Length and width of the scanning vehicle (default this analyser's vehicle; a sensor rig
            may scan for another vehicle). Its body reaches up to the analysed vehicle's
            ``height_max`` or 0.3 m above the sensor (``origin``: mounts, antennas), whichever is
            higher.

        Returns
        -------
        UpdateResult

        Raises
        ------
        InputError
            Wrong shape or dtype of ``points``, ``class_ids`` or ``origin``, points beyond the
            grid's range.
        """
        clock = _Clock()
        pts = self._check_points(points)
        ids = None if class_ids is None else self._check_classes(class_ids, len(pts))
        org = self._check_origin(origin)
        base = None if base_pose is None else as_rigid(base_pose, "base_pose")
        fp = self._check_footprint(footprint_m)
        finite = _finite_rows(pts)
        n_own = 0
        if base is not None:  # the vehicle's own body (and what is mounted above its sensor) is no obstacle
            mast = float((org - base[:3, 3]) @ base[:3, 2]) + _ABOVE_SENSOR_M if origin is not None else 0.0
            ok = np.flatnonzero(finite)
            own = ok[
                body_returns(
                    pts[ok],
                    base,
                    length_m=fp[0],
                    width_m=fp[1],
                    height_m=max(self.vehicle.height_max, mast),
                    margin_m=self.params.body_margin_m,
                )
            ]
            finite[own] = False
            n_own = len(own)
        n_in, n_drop = len(pts), int(len(pts) - np.count_nonzero(finite)) - n_own
        if n_drop or n_own:
            pts = np.compress(finite, pts, axis=0)
            ids = None if ids is None else ids[finite]
        clock.lap("validate")
        vox = voxelise(pts, self.params.voxel_m, inverse=ids is not None)  # may raise: no state changed yet
        clock.lap("voxelise")

        scan_index = self._scan
        self._scan += 1
        s = self._store
        s.updated[self._prev_updated] = False
        self._prev_updated = _EMPTY
        fu = fuse(s, vox, self.params.change_threshold_m)
        s.last_seen[fu.index] = scan_index
        # a moved voxel is a new measurement: its ray evidence starts again; a cleared voxel that a
        # scan hits again is back
        s.transparent[fu.changed] = False
        revived = fu.index[s.cleared[fu.index]]
        s.cleared[revived] = False
        s.misses[fu.index] = 0
        replaced = self._replace_synthetic(fu, revived)
        s.synthetic[fu.index] = False
        clock.lap("fuse")

        confirmed = self._confirm(fu, vox, org)
        dirty = np.concatenate([fu.changed, fu.new])  # both sorted; new rows come after all others
        if len(revived):
            dirty = np.union1d(dirty, revived)
        dirty = dirty[s.confirmed[dirty]]  # held-back voxels are not analysed
        if len(confirmed):
            dirty = np.union1d(dirty, confirmed)
        clock.lap("support")

        recheck = _EMPTY
        if origin is not None:
            newly, cleared = self._rays(fu, vox, org)
            dirty = np.union1d(dirty, cleared)
            recheck = newly
        clock.lap("rays")

        dropped = self._drops(fu, vox, org if origin is not None else None, dirty)
        clock.lap("drops")

        relabelled, resolid = self._fuse_classes(fu, vox, ids)
        if len(resolid):
            recheck = np.union1d(recheck, resolid)
        if len(replaced):
            dirty = np.union1d(dirty, replaced)
        if base is not None:
            dirty = np.union1d(dirty, self._fill_ground(base, fp, scan_index))
        clock.lap("classes")

        analysed = _EMPTY
        if len(dirty) or len(recheck):
            analysed = analyse_region(
                s, dirty, self.vehicle, self.params, self._g_table, lap=clock.lap, recheck=recheck
            )
            analysed = np.union1d(analysed, dirty[s.cleared[dirty]])  # cleared: written, not analysed
        # points whose only change is their class or drop: T re-assessed from the stored slope and step
        relabelled = np.union1d(relabelled, dropped)
        if len(relabelled):
            only = _not_in_sorted(relabelled, analysed)
            self._reassess(only)
            analysed = _merge_sorted(analysed, only)
        s.updated[analysed] = True
        self._prev_updated = analysed
        clock.lap("write")

        stats = ScanStats(
            scan_index=scan_index,
            points_in=n_in,
            points_dropped=n_drop,
            points_own=n_own,
            voxels=len(vox),
            new=len(fu.new),
            old=fu.old,
            same=len(fu.same),
            changed=len(fu.changed),
            analysed=len(analysed),
            database=s.n,
            timings_ms=clock.ms,
            total_ms=clock.total(),
            confirmed=len(confirmed),
            unconfirmed=self._held,
        )
        return UpdateResult(stats, analysed, fu.new, fu.changed, self._bbox(analysed), confirmed)

    def _drops(self, fu, vox, origin: np.ndarray | None, dirty: np.ndarray) -> np.ndarray:
        """The drop rule (``_drops.py``): clear the evidence this scan refutes, add the rims this scan
        proves steep on their unseen side (only with a sensor ``origin``); returns the sorted rows
        whose evidence changed (their T must be assessed again)."""
        s, p = self._store, self.params
        gradient = float(np.tan(np.radians(min(p.drop_slope_deg, self.vehicle.theta_max_deg))))
        cleared = clear_refuted(s, fu.changed, dirty, min_drop_m=p.drop_min_m, gradient=gradient)
        if origin is None or p.drop_range_m <= 0 or len(vox) == 0:
            return cleared
        # a scan that repeats the last traced one (no new or changed voxel, the same place within
        # the change threshold) brings no new ray: nothing to trace
        last = self._traced_from
        if (
            len(dirty) == 0
            and len(fu.new) == 0
            and len(fu.changed) == 0
            and last is not None
            and float(np.linalg.norm(origin - last)) <= p.change_threshold_m
        ):
            return cleared
        self._traced_from = origin.copy()
        ev = scan_drops(
            vox.keys,
            vox.means,
            s.confirmed[fu.index],
            origin,
            voxel_m=p.voxel_m,
            max_gradient=gradient,
            min_drop_m=p.drop_min_m,
            window_m=p.drop_window_m,
            reach_m=p.drop_reach_m,
            range_m=p.drop_range_m,
        )
        added = record_drops(s, fu.index[ev.voxels], ev, min_drop_m=p.drop_min_m, gradient=gradient)
        return np.union1d(cleared, added)

    def _check_footprint(self, footprint_m) -> tuple[float, float]:
        if footprint_m is None:
            return float(self.vehicle.length), float(self.vehicle.width)
        f = np.asarray(footprint_m, dtype=np.float64) if np.ndim(footprint_m) == 1 else None
        if f is None or f.shape != (2,) or not np.all(np.isfinite(f)) or np.any(f <= 0):
            raise InputError(
                f"footprint_m must be the vehicle's length and width (two numbers > 0), got {footprint_m!r}"
            )
        return float(f[0]), float(f[1])

    def _clear_rows(self, rows: np.ndarray) -> None:
        """Take rows out of the analysis (cleared: gone, or synthetic ground that real data replaced)."""
        s = self._store
        s.cleared[rows] = True
        s.layer[rows] = UNCONFIRMED_LAYER
        s.surface[rows] = False
        for name in (
            "traversability",
            "slope_deg",
            "roughness",
            "step_m",
            "vegetation_m",
            "ground_m",
            "gap_m",
        ):
            getattr(s, name)[rows] = np.nan

    def _replace_synthetic(self, fu, revived: np.ndarray) -> np.ndarray:
        """Synthetic ground (``_footprint.py``) in the columns of real new, moved or revived voxels
        gives way to them: cleared; returns those rows (sorted)."""
        s = self._store
        if not s.synthetic[: s.n].any():
            return _EMPTY
        real = np.concatenate([fu.new, fu.changed, revived])
        cols = np.unique(column_keys(s.keys[real]))
        rows = s.rows_in_columns(cols)
        rows = np.sort(rows[s.synthetic[rows] & ~s.cleared[rows]])
        rows = rows[~np.isin(rows, fu.index)]
        if len(rows):
            self._clear_rows(rows)
        return rows

    def _fill_ground(self, base: np.ndarray, fp: tuple[float, float], scan_index: int) -> np.ndarray:
        """The ground under the scanning vehicle, and on the first scan its blind zone, where no real
        return is: synthetic voxels (``_footprint.py``). Later scans fill the footprint alone: by then
        the ground around the vehicle was seen from farther away, and a ditch the vehicle drives up
        to must not be filled. Returns the rows added or moved (sorted)."""
        s, p = self._store, self.params
        v = p.voxel_m
        reach = 0.5 * np.hypot(*fp) + p.blind_fill_m + 1.0  # the footprint's ring of real returns too
        ci, cj = np.floor((base[:2, 3][:, None] + reach * np.array([-1.0, 1.0])) / v).astype(np.int64)
        rows = s.rows_in_rect(ci[0], ci[1], cj[0], cj[1])
        rows = rows[s.surface[rows] & s.confirmed[rows] & ~s.cleared[rows] & ~s.synthetic[rows]]
        ri, rj, _ = unpack_keys(s.keys[rows])
        col = (ri - ci[0]) * (cj[1] - cj[0] + 1) + (rj - cj[0])
        order = np.lexsort((s.xyz[rows, 2], col))
        first = order[np.r_[True, col[order][1:] != col[order][:-1]]] if len(order) else order
        ij, z = ground_fill(
            base,
            length_m=fp[0],
            width_m=fp[1],
            fill_m=p.blind_fill_m if scan_index == 0 else 0.0,
            voxel_m=v,
            real_ij=np.stack([ri[first], rj[first]], axis=1),
            real_z=s.xyz[rows[first], 2],
            slope_deg=self.vehicle.theta_max_deg,
        )
        if len(ij) == 0:
            return _EMPTY
        means = np.column_stack([(ij + 0.5) * v, z])
        fvox = voxelise(means, v, inverse=False)
        fu = fuse(s, fvox, p.change_threshold_m)
        added = np.union1d(fu.new, fu.changed)
        back = fu.index[s.cleared[fu.index]]  # synthetic ground cleared earlier, needed again
        s.cleared[back] = False
        s.synthetic[fu.index] = True
        s.confirmed[fu.index] = True
        s.last_seen[fu.index] = scan_index
        return np.union1d(added, back)

    def _rays(self, fu, vox, origin: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The ray evidence of this scan (``_rays.py``): surface points its rays passed below.

        Hit and passed below: transparent (permeable). Not hit, and passed below it (a solid point) or
        through its voxel below it (a transparent one): a miss; after ``clear_misses`` misses in a row the voxel is cleared (left out of
        the analysis, ``layer`` 0).
        Returns the sorted rows newly transparent (to be checked) and the rows cleared (their columns
        changed).
        """
        s, p = self._store, self.params
        if p.ray_reach_m <= 0 or len(vox) == 0:
            return _EMPTY, _EMPTY
        trusted = s.confirmed[fu.index]
        ceil = ray_ceiling(
            vox.keys[trusted],
            vox.means[trusted],
            origin,
            voxel_m=p.voxel_m,
            reach_m=p.ray_reach_m,
            range_m=p.ray_range_m,
        )
        a, b = ceil.ceiling.shape
        if a == 0:
            return _EMPTY, _EMPTY
        rows = s.rows_in_rect(ceil.i0, ceil.i0 + a - 1, ceil.j0, ceil.j0 + b - 1)
        rows = rows[s.surface[rows] & s.confirmed[rows] & ~s.cleared[rows] & ~s.synthetic[rows]]
        i, j, _ = unpack_keys(s.keys[rows])
        z = s.xyz[rows, 2]
        under = z > ceil.at(i, j) + p.ray_margin_m
        through = ceil.below_in_voxel(i, j, z, p.ray_margin_m)
        hit = np.zeros(s.n, dtype=bool)
        hit[fu.index] = True
        seen = rows[under & hit[rows]]
        newly = seen[~s.transparent[seen]]
        # a solid point is gone when a ray passes below it (nothing stands under it any more); a
        # permeable one (rays passed below it while it stood) only when a ray passes through its own
        # voxel below it (a face's voxel is crossed in front of the face by rays that miss it)
        transparent = s.transparent[rows]
        missed = rows[~hit[rows] & np.where(transparent, through, under)]
        s.transparent[newly] = True
        cleared = _EMPTY
        if p.clear_misses > 0 and len(missed):
            s.misses[missed] = np.minimum(s.misses[missed].astype(np.int16) + 1, 127).astype(np.int8)
            cleared = missed[s.misses[missed] >= p.clear_misses]
            if len(cleared):
                self._clear_rows(cleared)
        return newly, cleared

    def _confirm(self, fu, vox, origin: np.ndarray) -> np.ndarray:
        """The robustness stage: confirm the scan voxels this scan supports (``_support.py``).

        New voxels are tested and confirmed or held back. A held-back voxel the scan measured again
        is tested again when the scan brings new evidence within ``support_radius_max_m`` (in
        columns along x and y): a new or changed voxel, or a voxel with more points than any earlier
        scan put into it; those it confirms are returned (sorted) and analysed like new voxels.
        Confirmation is never withdrawn; a scan that repeats earlier ones brings no evidence, so
        it tests and changes nothing.
        """
        s, p = self._store, self.params
        rows = fu.index
        if p.support_min_points == 0:
            s.confirmed[fu.new] = True
            return _EMPTY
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
            return _EMPTY
        d = vox.means[query] - origin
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
        self._held += len(held_new) - len(confirmed)
        return confirmed

    def add_class_votes(
        self, indices: np.ndarray, class_ids: np.ndarray, weights: np.ndarray | None = None
    ) -> np.ndarray:
        """Add camera labels to existing database points.

        ``votes[index, class] += weight`` for each pair; a point's ``class_id`` is its most-voted class
        (ties: the lower id). Points whose class changed get T re-assessed (g from the vehicle's
        ``ground`` table) and ``updated`` set True, in addition to the flags of the last update.

        Parameters
        ----------
        indices : (M,) int ndarray
            Database indices (``0 <= index < len(self)``); repeats add up.
        class_ids : (M,) int ndarray
            RUGD class of each vote; -1 (unknown) votes are ignored.
        weights : (M,) float ndarray, optional
            Non-negative weight of each vote (default 1), e.g. the segmentation confidence.

        Returns
        -------
        (K,) int64 ndarray
            Sorted indices whose class changed.

        Raises
        ------
        InputError
            Shapes that differ, indices out of range, class ids outside [-1, 24], bad weights.
        """
        idx = np.asarray(indices)
        if idx.ndim != 1 or not np.issubdtype(idx.dtype, np.integer):
            raise InputError(f"indices must be a 1-D integer array, got shape {idx.shape} dtype {idx.dtype}")
        n = len(idx)
        if n and (idx.min() < 0 or idx.max() >= len(self)):
            bad = idx[(idx < 0) | (idx >= len(self))][0]
            raise InputError(f"indices must be in [0, {len(self)}) (database size), got {int(bad)}")
        cls = self._check_classes(class_ids, n)
        if weights is None:
            w = np.ones(n)
        else:
            w = np.asarray(weights, dtype=np.float64)
            if w.shape != (n,):
                raise InputError(f"weights must have shape ({n},) like indices, got {w.shape}")
            if not np.all(np.isfinite(w)) or np.any(w < 0):
                raise InputError("weights must be finite and >= 0")
        keep = cls >= 0
        if not keep.any():
            return _EMPTY
        votes = self._store.ensure_votes()
        urows, inv = np.unique(idx[keep].astype(np.int64), return_inverse=True)
        add = np.bincount(inv * NUM_CLASSES + cls[keep], weights=w[keep], minlength=len(urows) * NUM_CLASSES)
        votes[urows] += add.reshape(len(urows), NUM_CLASSES).astype(np.float32)
        s = self._store
        before = class_solidity(s.class_id[urows])
        changed = self._relabel(urows)
        if len(changed):
            # a class that makes a point solid or permeable moves its column's support: re-analyse
            # the columns around it; any other new class only changes g
            resolid = urows[
                (class_solidity(s.class_id[urows]) != before) & s.confirmed[urows] & ~s.cleared[urows]
            ]
            analysed = _EMPTY
            if len(resolid):
                analysed = analyse_region(
                    s, _EMPTY, self.vehicle, self.params, self._g_table, recheck=np.sort(resolid)
                )
            only = _not_in_sorted(changed, analysed)
            self._reassess(only)
            touched = _merge_sorted(analysed, only)
            s.updated[touched] = True
            self._prev_updated = np.union1d(self._prev_updated, touched)
        return changed

    def _bbox(self, rows: np.ndarray) -> np.ndarray | None:
        if len(rows) == 0:
            return None
        i, j, _ = unpack_keys(self._store.keys[rows])
        v = self.params.voxel_m
        return np.array([i.min() * v, j.min() * v, (i.max() + 1) * v, (j.max() + 1) * v])

    def _fuse_classes(self, fu, vox, ids: np.ndarray | None) -> tuple[np.ndarray, np.ndarray]:
        """Reset the votes of changed voxels, add this scan's votes; the rows of *same* voxels
        relabelled, and those whose class changed their solidity (``_ground.py``: their column's
        support must be found again)."""
        s = self._store
        if s.votes is None and ids is None:
            return _EMPTY, _EMPTY
        votes = s.ensure_votes()
        votes[fu.changed] = 0.0
        touched = fu.changed
        if ids is not None:
            labelled = ids >= 0
            rows = fu.index[vox.inverse[labelled]]
            if len(rows):
                urows, inv = np.unique(rows, return_inverse=True)
                add = np.bincount(inv * NUM_CLASSES + ids[labelled], minlength=len(urows) * NUM_CLASSES)
                votes[urows] += add.reshape(len(urows), NUM_CLASSES).astype(np.float32)
                touched = np.union1d(touched, urows)
        if len(touched) == 0:
            return _EMPTY, _EMPTY
        before = class_solidity(s.class_id[touched])
        changed_class = self._relabel(touched)
        resolid = touched[class_solidity(s.class_id[touched]) != before]
        resolid = resolid[s.confirmed[resolid] & ~s.cleared[resolid]]
        return np.intersect1d(changed_class, fu.same), np.sort(resolid)

    def _relabel(self, rows: np.ndarray) -> np.ndarray:
        """Set class_id = most-voted class (-1 without votes) for ``rows``; rows whose class changed."""
        s = self._store
        v = s.votes[rows]
        new = np.where(v.sum(axis=1) > 0, np.argmax(v, axis=1), -1).astype(np.int16)
        diff = new != s.class_id[rows]
        s.class_id[rows] = new
        return np.sort(rows[diff])

    def _reassess(self, rows: np.ndarray) -> None:
        """T from the stored slope and step and the current class, for the surface points of ``rows``."""
        from ._assess import assess

        s = self._store
        rows = rows[s.surface[rows]]
        if len(rows):
            g = self._g_table[s.class_id[rows].astype(np.int64) + 1]
            s.traversability[rows] = assess(
                s.slope_deg[rows],
                s.step_m[rows],
                g,
                self.vehicle,
                drop_m=s.drop_m[rows],
                vegetation_m=s.vegetation_m[rows],
            )
