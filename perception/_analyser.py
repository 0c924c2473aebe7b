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

from ._cloud import FIELDS, AnalysedCloud
from ._drops import drop_stage, permeable_hidden_m, refuted_by_class
from ._errors import InputError
from ._footprint import body_returns, fill_ground, replace_synthetic
from ._fusion import fuse, noise_voxels, unpack_keys, voxelise
from ._ground import class_solidity
from ._params import AnalysisParams
from ._rays import ray_stage
from ._region import analyse_region
from ._results import STAGES, ScanStats, UpdateResult
from ._scan_inputs import check_classes, check_footprint, check_origin, check_points, finite_rows
from ._sets import union_sorted
from ._store import VoxelStore
from ._support import confirm_scan
from ._vehicle import Vehicle, load_vehicle
from ._votes import fuse_scan_votes, reassess, relabel, scatter_votes
from .io._tf import as_rigid

__all__ = ["TraversabilityAnalyser"]

_EMPTY = np.zeros(0, dtype=np.int64)
# How far above its sensor a scanning vehicle's own parts may reach (mounts, antennas, a camera mast).
_ABOVE_SENSOR_M = 0.3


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
    >>> round(float(np.nanmin(ana.cloud.traversability)), 3)  # 1 - g: tall's g of unknown ground is 0.1
    0.9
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
            vehicle_params=self.vehicle.analysis_params(),
        )

    def points_near(self, centre: np.ndarray, radius_m: float) -> np.ndarray:
        """The database's points (as ``cloud.xyz``, every row) within ``radius_m`` of ``centre``, in
        row order, without a snapshot of the whole database; (K, 3) float64, m."""
        return self.rows_near(centre, radius_m)[1]

    def rows_near(self, centre: np.ndarray, radius_m: float) -> tuple[np.ndarray, np.ndarray]:
        """The rows of the database (indices of ``cloud``'s arrays, ascending) whose point lies within
        ``radius_m`` of ``centre`` ((3,) m, the world frame), and those points, (K,) int64 and (K, 3)
        float64. The key index gives the columns of the square around ``centre``: the cost follows
        the points near it, not the size of the map."""
        c = np.asarray(centre, dtype=np.float64).reshape(3)
        v = self.params.voxel_m
        lo, hi = np.floor((c[:2] - radius_m) / v), np.floor((c[:2] + radius_m) / v)
        rows = np.sort(self._store.rows_in_rect(lo[0], hi[0], lo[1], hi[1]))
        xyz = np.take(self._store.xyz, rows, axis=0)  # faster than fancy indexing (DEVELOPERS.md)
        near = np.einsum("ij,ij->i", xyz - c, xyz - c) <= radius_m**2
        return rows[near], np.compress(near, xyz, axis=0)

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
        pts = check_points(points)
        ids = None if class_ids is None else check_classes(class_ids, len(pts))
        org = check_origin(origin)
        base = None if base_pose is None else as_rigid(base_pose, "base_pose")
        fp = check_footprint(footprint_m, self.vehicle)
        finite = finite_rows(pts)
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
        noise = noise_voxels(self._store, vox, self.params.noise_tolerance_m)
        n_noise = int(np.count_nonzero(noise))
        if n_noise:  # a known surface's range noise: its returns are left out, like dropouts
            vox, kept = vox.subset(~noise)
            ids = None if kept is None else ids[kept]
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
        back = np.flatnonzero(s.cleared[fu.index])
        revived = fu.index[back]
        s.cleared[revived] = False
        s.xyz[revived] = vox.means[back]  # what stood there left: this scan measures anew
        s.transparent[revived] = False
        s.misses[fu.index] = 0
        replaced = replace_synthetic(s, fu, revived)
        s.synthetic[fu.index] = False
        clock.lap("fuse")

        confirmed = self._confirm(fu, vox, org)
        dirty = np.concatenate([fu.changed, fu.new])  # both sorted; new rows come after all others
        if len(revived):
            dirty = union_sorted(dirty, revived)
        dirty = dirty[s.confirmed[dirty]]  # held-back voxels are not analysed
        if len(confirmed):
            dirty = union_sorted(dirty, confirmed)
        clock.lap("support")

        recheck = lapsed = feet = _EMPTY
        if origin is not None:
            newly, cleared, remeasured, feet = ray_stage(s, fu, vox, org, self.params)
            dirty = union_sorted(dirty, union_sorted(cleared, remeasured))
            recheck = newly
            lapsed = union_sorted(newly, remeasured)
        clock.lap("rays")

        # the scan's classes before the drop rule: a plant's tip may hide the ground it proves a fall from
        hidden = permeable_hidden_m(s.class_id[fu.index], self.params)
        relabelled, resolid = fuse_scan_votes(self._store, fu, vox, ids, reset=union_sorted(feet, revived))
        if len(resolid):
            recheck = union_sorted(recheck, resolid)
        unproved = refuted_by_class(s, fu.index, hidden, self.params)
        clock.lap("classes")

        dropped, self._traced_from = drop_stage(
            s,
            fu,
            vox,
            org if origin is not None else None,
            dirty,
            lapsed,
            self.params,
            theta_max_deg=self.vehicle.theta_max_deg,
            traced_from=self._traced_from,
        )
        clock.lap("drops")

        if len(unproved):
            dropped = union_sorted(dropped, unproved)
        if len(replaced):
            dirty = union_sorted(dirty, replaced)
        if base is not None:
            filled = fill_ground(s, base, fp, scan_index, self.params, slope_deg=self.vehicle.theta_max_deg)
            dirty = union_sorted(dirty, filled)
        clock.lap("footprint")

        analysed = _EMPTY
        if len(dirty) or len(recheck):
            analysed = analyse_region(
                s, dirty, self.vehicle, self.params, self._g_table, lap=clock.lap, recheck=recheck
            )
            analysed = union_sorted(analysed, dirty[s.cleared[dirty]])  # cleared: written, not analysed
        # points whose only change is their class or drop: T re-assessed from the stored slope and step
        relabelled = union_sorted(relabelled, dropped)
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
            noise=n_noise,
        )
        return UpdateResult(stats, analysed, fu.new, fu.changed, self._bbox(analysed), confirmed)

    def _confirm(self, fu, vox, origin: np.ndarray) -> np.ndarray:
        """The robustness stage (``_support.confirm_scan``); keeps the held-back count."""
        confirmed, held = confirm_scan(self._store, fu, vox, origin, self.params)
        self._held += held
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
        cls = check_classes(class_ids, n)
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
        s = self._store
        urows = scatter_votes(s.ensure_votes(), idx[keep], cls[keep], w[keep])
        before = class_solidity(s.class_id[urows])
        hidden = permeable_hidden_m(s.class_id[urows], self.params)
        changed = relabel(s, urows)
        if len(changed):
            refuted_by_class(s, urows, hidden, self.params)  # a plant's tip hides ground: less fall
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
            self._prev_updated = union_sorted(self._prev_updated, touched)
        return changed

    def _bbox(self, rows: np.ndarray) -> np.ndarray | None:
        if len(rows) == 0:
            return None
        i, j, _ = unpack_keys(self._store.keys[rows])
        v = self.params.voxel_m
        return np.array([i.min() * v, j.min() * v, (i.max() + 1) * v, (j.max() + 1) * v])

    def _reassess(self, rows: np.ndarray) -> None:
        """T re-assessed where only the class or the drop changed (``_votes.reassess``)."""
        reassess(self._store, rows, self.vehicle, self._g_table)
