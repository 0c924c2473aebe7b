"""Building the cost grid from an analysed cloud, at once or incrementally as the perception updates.

The incremental builder keeps, per point, the cell it was counted in, and the points sorted by cell
(a CSR index, plus a short list of points that are new or moved since the index was sorted). An
update re-aggregates only the cells that hold re-analysed points now or held them before, then
re-runs the rules on those cells and on a halo around them as wide as inflation, decay and the
footprint reach; everything outside is untouched. The result equals a full rebuild exactly.
"""

from __future__ import annotations

import numpy as np

from perception import AnalysedCloud, InputError, Vehicle, analysis_differences, load_vehicle

from ._grid import LAYERS, MAX_CELLS, CostGrid, world_to_cell
from ._params import CostmapParams
from ._raster import STAT_LAYERS, accumulate, empty_stats
from ._rules import compose, halo_cells
from ._update import CostmapUpdate, _argsort_ints, _cells_block, _differs, _merge_blocks, _sorted_unique

__all__ = ["FULL_REBUILD_FRACTION", "CostmapBuilder", "build_costmap"]

#: An update that re-analyses more than this fraction of the cloud rebuilds the grid at once.
FULL_REBUILD_FRACTION = 0.5


class CostmapBuilder:
    """Keeps a cost grid in step with a growing analysed cloud.

    Parameters
    ----------
    vehicle : Vehicle, preset name or TOML path
    params : CostmapParams, optional
    origin_xy_m : (2,) float, m, optional
        Fix the grid's lower-left corner; needs ``shape``. Points outside are ignored. Without it,
        the grid covers the cloud's xy bounds plus ``params.margin_m``, on a lattice of multiples of
        the resolution, and grows (by at least ``params.grow_step_cells``) when points fall outside.
    shape : (H, W), optional
        Fixed size in cells, with ``origin_xy_m``.

    Examples
    --------
    >>> import numpy as np
    >>> from perception import TraversabilityAnalyser
    >>> xy = np.stack(np.meshgrid(np.arange(0, 3, 0.05), np.arange(0, 3, 0.05)), -1).reshape(-1, 2)
    >>> analyser, builder = TraversabilityAnalyser("rover"), CostmapBuilder("rover")
    >>> result = analyser.update(np.c_[xy, np.zeros(len(xy))])      # a flat 3 m x 3 m floor
    >>> change = builder.update(analyser.cloud, result.analysed)
    >>> builder.grid.shape, change.full
    ((25, 25), True)
    """

    def __init__(
        self,
        vehicle: Vehicle | str,
        params: CostmapParams | None = None,
        *,
        origin_xy_m: np.ndarray | tuple[float, float] | None = None,
        shape: tuple[int, int] | None = None,
    ) -> None:
        self.vehicle = load_vehicle(vehicle)
        self.params = (params if params is not None else CostmapParams()).validate()
        if (origin_xy_m is None) != (shape is None):
            raise InputError("a fixed grid extent needs both origin_xy_m and shape")
        self._fixed = origin_xy_m is not None
        self._origin_idx = np.zeros(2, np.int64)
        if self._fixed:
            origin = np.asarray(origin_xy_m, dtype=np.float64).reshape(-1)
            if origin.shape != (2,) or not np.isfinite(origin).all():
                raise InputError(f"origin_xy_m must be two finite numbers (x, y), got {origin_xy_m!r}")
            try:
                h, w = (int(v) for v in shape)  # type: ignore[union-attr]
            except (TypeError, ValueError):
                raise InputError(f"shape must be (rows, cols), got {shape!r}") from None
            if h <= 0 or w <= 0 or h * w > MAX_CELLS:
                raise InputError(f"shape must be positive and at most {MAX_CELLS} cells, got {shape!r}")
            self._origin, self._shape = origin, (h, w)
        else:
            self._origin, self._shape = np.zeros(2), (0, 0)
        self._frame_id = "world"
        self._local_origin = np.zeros(3)
        self._reset(self._shape, layers=False)  # layers on first use

    # -- state ------------------------------------------------------------------------------------
    def _reset(self, shape: tuple[int, int], *, layers: bool = True) -> None:
        """Forget every point; empty stat layers (or none yet); the rules not yet run."""
        self._shape = shape
        self._alloc_points(0, 0)
        self._extra = np.zeros(0, np.int64)
        self._set_index(np.zeros(0, np.int64), np.zeros(0, np.int64), np.zeros(0, np.int64))
        self._index_stale = False
        self._layers: dict[str, np.ndarray] | None = empty_stats(shape) if layers else None
        self._ready = False

    @property
    def shape(self) -> tuple[int, int]:
        """(H, W) of the grid now."""
        return self._shape

    @property
    def origin_xy_m(self) -> np.ndarray:
        """(2,) float64 lower-left corner of the grid now, m."""
        return self._origin.copy()

    @property
    def grid(self) -> CostGrid:
        """A snapshot of the grid (copies every layer: O(H W))."""
        return self._snapshot(copy=True)

    def _snapshot(self, *, copy: bool) -> CostGrid:
        if self._layers is None:
            self._layers = empty_stats(self._shape)
        if not self._ready:
            self._layers.update(compose(self._layers, self.vehicle, self.params))
            self._ready = True
        layers = {name: self._layers[name].copy() if copy else self._layers[name] for name in LAYERS}
        # the measured T stays a stat of its own (the rules read it); the grid's T has the gaps filled
        filled = self._layers["filled"].view(bool)
        if filled.any():
            layers["traversability"] = np.where(
                filled, self._layers["filled_traversability"], self._layers["traversability"]
            )
        return CostGrid(
            self._origin.copy(),
            self.params.resolution_m,
            layers,
            self.vehicle.name,
            self.params.describe(self.vehicle),
            self._frame_id,
            self._local_origin.copy(),
            self.vehicle.to_toml(),
        )

    # -- update -----------------------------------------------------------------------------------
    def update(self, cloud: AnalysedCloud, analysed: np.ndarray | None = None) -> CostmapUpdate:
        """Take in a new state of the analysed cloud.

        Parameters
        ----------
        cloud : AnalysedCloud
            The whole cloud; rows are stable across updates (append-only).
        analysed : (K,) int ndarray or (N,) bool ndarray, optional
            Rows re-analysed since the last update (``UpdateResult.analysed``); default
            ``cloud.updated``. Rows beyond the previous cloud's length always count as new; rows
            whose ``last_seen`` rose only raise the ``last_seen`` layer (found by one O(N) compare).

        Returns
        -------
        CostmapUpdate
        """
        if not isinstance(cloud, AnalysedCloud):
            raise InputError(f"cloud must be a perception.AnalysedCloud, got {type(cloud).__name__}")
        if cloud.vehicle and cloud.vehicle != self.vehicle.name:
            raise InputError(
                f"the analysed cloud was made for vehicle '{cloud.vehicle}', not '{self.vehicle.name}'"
            )
        if cloud.vehicle_params:
            diff = analysis_differences(cloud.vehicle_params, self.vehicle)
            if diff:
                raise InputError(
                    f"the analysed cloud was made for a vehicle '{cloud.vehicle}' with other limits than the "
                    f"one given ({', '.join(diff)}); analyse the scans again for it"
                )
        self._frame_id = cloud.frame_id
        self._local_origin = cloud.local_origin_m
        n = len(cloud)
        if n < self._n or self._n == 0:
            return self._full(cloud, n)
        changed = self._changed_rows(cloud, analysed)
        # Points seen again are not re-analysed, but their last_seen rises: cheap to apply alone.
        m = self._n
        seen = np.flatnonzero(cloud.last_seen[:m] != self._seen)
        if seen.size:
            is_changed = np.zeros(m, bool)
            is_changed[changed[changed < m]] = True
            seen = seen[~is_changed[seen]]
            lower = cloud.last_seen[seen] < self._seen[seen]
            if lower.any():  # not from the analyser; re-aggregate those cells
                changed = _sorted_unique(np.concatenate([changed, seen[lower]]))
                seen = seen[~lower]
        if len(changed) > FULL_REBUILD_FRACTION * n:  # cheaper at once, and the same result
            return self._full(cloud, len(changed))
        xy = cloud.xyz[changed, :2]
        rows, cols, inside = world_to_cell(xy, self._origin, self.params.resolution_m, self._shape)
        if not self._fixed and (~inside & np.isfinite(xy[:, 0]) & np.isfinite(xy[:, 1])).any():
            return self._full(cloud, len(changed))
        change = self._incremental(cloud, changed, np.where(inside, rows * self._shape[1] + cols, -1), seen)
        np.copyto(self._seen, cloud.last_seen)
        return change

    def _changed_rows(self, cloud: AnalysedCloud, analysed: np.ndarray | None) -> np.ndarray:
        n = len(cloud)
        if analysed is None:
            rows = np.flatnonzero(cloud.updated)
        else:
            a = np.asarray(analysed)
            if a.dtype == np.bool_:
                if a.shape != (n,):
                    raise InputError(f"analysed mask has shape {a.shape}, the cloud has {n} points")
                rows = np.flatnonzero(a)
            elif a.size == 0 or np.issubdtype(a.dtype, np.integer):
                rows = a.astype(np.int64).reshape(-1)
                if rows.size and (rows.min() < 0 or rows.max() >= n):
                    raise InputError(f"analysed indices must be in [0, {n}), got {rows.min()}..{rows.max()}")
            else:
                raise InputError(f"analysed must be indices or a bool mask, got dtype {a.dtype}")
        if rows.size > 1 and not (np.diff(rows) > 0).all():
            rows = _sorted_unique(rows)
        return np.concatenate([rows[rows < self._n], np.arange(self._n, n, dtype=np.int64)])

    def _extent(self, cloud: AnalysedCloud) -> tuple[np.ndarray, tuple[int, int]] | None:
        """Lattice origin index and shape covering the cloud (and the old grid)."""
        x, y = cloud.xyz[:, 0], cloud.xyz[:, 1]
        finite = np.isfinite(x) & np.isfinite(y)
        if not finite.all():
            x, y = x[finite], y[finite]
        if len(x) == 0:
            return None
        res, m = self.params.resolution_m, self.params.margin_m
        lo = np.floor((np.array([x.min(), y.min()]) - m) / res).astype(np.int64)
        hi = np.ceil((np.array([x.max(), y.max()]) + m) / res).astype(np.int64)
        hi = np.maximum(hi, lo + 1)
        if self._shape[0] > 0:
            old_lo = self._origin_idx
            old_hi = old_lo + np.array([self._shape[1], self._shape[0]])
            step = self.params.grow_step_cells
            lo = np.where(lo < old_lo, np.minimum(lo, old_lo - step), old_lo)
            hi = np.where(hi > old_hi, np.maximum(hi, old_hi + step), old_hi)
        w, h = (hi - lo).tolist()
        if h * w > MAX_CELLS:
            x0, y0 = lo * res
            raise InputError(
                f"the cloud spans {w} x {h} cells at {res} m (x from {x0:.1f} m, y from {y0:.1f} m), "
                f"more than {MAX_CELLS}: far-away points? fix the extent with origin_xy_m and shape"
            )
        return lo, (h, w)

    def _full(self, cloud: AnalysedCloud, points_changed: int) -> CostmapUpdate:
        old_shape = self._shape
        if not self._fixed:
            ext = self._extent(cloud)
            if ext is not None:
                self._origin_idx, shape = ext
                self._origin = self._origin_idx * self.params.resolution_m
                self._shape = shape
        h, w = self._shape
        grew = self._shape != old_shape
        before = self._layers if self._ready and not grew else None
        self._reset(self._shape)
        n = len(cloud)
        rows, cols, inside = world_to_cell(
            cloud.xyz[:, :2], self._origin, self.params.resolution_m, self._shape
        )
        self._alloc_points(n, n + n // 4 + 1024)  # headroom for the points of the next scans
        np.copyto(self._cell_of, np.where(inside, rows * w + cols, -1))
        np.copyto(self._seen, cloud.last_seen)
        flat = {k: self._layers[k].reshape(-1) for k in STAT_LAYERS}
        if inside.all():
            accumulate(flat, cloud, None, self._cell_of)
        else:
            valid = np.flatnonzero(inside)
            accumulate(flat, cloud, valid, self._cell_of[valid])
        self._layers.update(compose(self._layers, self.vehicle, self.params))
        self._index_stale = True  # sorted on the first incremental update (one-shot builds never need it)
        self._ready = True
        outside = n - int(np.count_nonzero(inside))
        if before is None:
            changed = np.ones((h, w), bool)
        else:
            changed = np.zeros((h, w), bool)
            for name in LAYERS:
                changed |= _differs(before[name], self._layers[name])
        return CostmapUpdate(
            (0, h, 0, w),
            changed,
            int(np.count_nonzero(self._layers["count"])),
            points_changed,
            outside,
            True,
            grew,
        )

    def _set_index(self, order: np.ndarray, cells: np.ndarray, counts: np.ndarray) -> None:
        """The CSR base: ``order`` rows sorted by cell; ``cells`` the occupied cells (ascending) and
        ``counts`` their points. O(occupied cells) memory; a query costs O(log) per cell."""
        self._base_order = order
        self._base_cells = cells
        self._base_starts = np.concatenate([[0], np.cumsum(counts)]).astype(np.int64)
        self._in_extra[:] = False
        self._extra = np.zeros(0, np.int64)

    def _rebuild_index(self) -> None:
        """Sort all points by cell again; empties the list of new/moved points."""
        valid = np.flatnonzero(self._cell_of >= 0)
        order = valid[_argsort_ints(self._cell_of[valid])]
        cells = self._cell_of[order]
        first = np.ones(len(cells), bool)
        np.not_equal(cells[1:], cells[:-1], out=first[1:])
        starts = np.flatnonzero(first)
        self._set_index(order, cells[starts], np.diff(starts, append=len(cells)))

    def _alloc_points(self, n: int, cap: int) -> None:
        """Per-point buffers for ``n`` points with room for ``cap``: the cell each point is counted
        in (-1 none), whether it is in the list of new/moved points, its last_seen as counted."""
        self._cell_buf = np.full(cap, -1, np.int64)
        self._extra_buf = np.zeros(cap, bool)
        self._seen_buf = np.full(cap, -1, np.int32)
        self._n = n
        self._views()

    def _views(self) -> None:
        self._cell_of = self._cell_buf[: self._n]
        self._in_extra = self._extra_buf[: self._n]
        self._seen = self._seen_buf[: self._n]

    def _grow_points(self, n: int) -> None:
        """Room for ``n`` points (capacity doubles: amortised O(1) a point); new rows empty."""
        cap = len(self._cell_buf)
        if n > cap:
            cap = max(n, 2 * cap, 1024)
            for name, fill in (("_cell_buf", -1), ("_extra_buf", False), ("_seen_buf", -1)):
                old = getattr(self, name)
                buf = np.full(cap, fill, old.dtype)
                buf[: self._n] = old[: self._n]
                setattr(self, name, buf)
        self._cell_buf[self._n : n] = -1
        self._extra_buf[self._n : n] = False
        self._seen_buf[self._n : n] = -1
        self._n = n
        self._views()

    def _points_in(self, cells: np.ndarray) -> np.ndarray:
        """Rows of all points now in ``cells`` (sorted unique flat ids)."""
        if self._index_stale:
            self._rebuild_index()
            self._index_stale = False
        occupied = self._base_cells
        pos = np.searchsorted(occupied, cells)
        hit = pos < len(occupied)
        hit[hit] = occupied[pos[hit]] == cells[hit]
        pos = pos[hit]
        s, e = self._base_starts[pos], self._base_starts[pos + 1]
        lengths = e - s
        total = int(lengths.sum())
        idx = np.repeat(s - np.cumsum(lengths) + lengths, lengths) + np.arange(total, dtype=np.int64)
        base = self._base_order[idx]
        base = base[~self._in_extra[base]]
        extra = self._extra[np.isin(self._cell_of[self._extra], cells)]  # (cells holds no -1)
        return np.concatenate([base, extra])

    def _incremental(
        self, cloud: AnalysedCloud, changed: np.ndarray, new_cells: np.ndarray, seen: np.ndarray
    ) -> CostmapUpdate:
        n = len(cloud)
        if n > self._n:
            self._grow_points(n)
        old_cells = self._cell_of[changed]
        self._cell_of[changed] = new_cells
        moved = changed[(new_cells != old_cells) & ~self._in_extra[changed]]
        self._in_extra[moved] = True
        self._extra = np.concatenate([self._extra, moved])
        was = old_cells[(old_cells >= 0) & (old_cells != new_cells)]
        touched = _sorted_unique(np.concatenate([new_cells[new_cells >= 0], was]))
        outside = int(np.count_nonzero(new_cells < 0))
        blocks = []  # (window, changed mask) pieces of the report
        if touched.size:
            blocks.append(self._recompute(cloud, touched))
        if seen.size:
            cells = self._cell_of[seen]
            ok = cells >= 0
            cells = cells[ok]
            flat = self._layers["last_seen"].reshape(-1)
            before = flat[cells]
            np.maximum.at(flat, cells, cloud.last_seen[seen[ok]])
            raised = _sorted_unique(cells[flat[cells] != before])
            if raised.size:
                blocks.append(_cells_block(raised, self._shape[1]))
        if len(self._extra) > max(4096, self._n // 8):
            self._rebuild_index()
        window, mask = _merge_blocks(blocks)
        return CostmapUpdate(window, mask, int(touched.size), len(changed), outside, False, False)

    def _recompute(
        self, cloud: AnalysedCloud, touched: np.ndarray
    ) -> tuple[tuple[int, int, int, int], np.ndarray]:
        """Re-aggregate ``touched`` cells and re-run the rules around them; the changed cells."""
        h, w = self._shape
        pts = self._points_in(touched)
        flat = {k: self._layers[k].reshape(-1) for k in STAT_LAYERS}
        before = {k: v[touched] for k, v in flat.items()}
        accumulate(flat, cloud, pts, self._cell_of[pts], touched)
        stat_changed = np.zeros(len(touched), bool)
        for name, values in before.items():
            stat_changed |= _differs(values, flat[name][touched])

        # The rules run on the touched cells' bounding box plus the halo (``inner``), from the
        # stats of a block one halo wider (``outer``) so that every obstacle within reach is seen.
        rows, cols = np.divmod(touched, w)
        halo = halo_cells(self.vehicle, self.params)
        r0, r1, c0, c1 = int(rows.min()), int(rows.max()) + 1, int(cols.min()), int(cols.max()) + 1
        inner = (max(r0 - halo, 0), min(r1 + halo, h), max(c0 - halo, 0), min(c1 + halo, w))
        outer = (max(r0 - 2 * halo, 0), min(r1 + 2 * halo, h), max(c0 - 2 * halo, 0), min(c1 + 2 * halo, w))
        block = (slice(outer[0], outer[1]), slice(outer[2], outer[3]))
        derived = compose({k: self._layers[k][block] for k in STAT_LAYERS}, self.vehicle, self.params)
        win = (slice(inner[0], inner[1]), slice(inner[2], inner[3]))
        sub = (
            slice(inner[0] - outer[0], inner[1] - outer[0]),
            slice(inner[2] - outer[2], inner[3] - outer[2]),
        )
        diff = np.zeros((inner[1] - inner[0], inner[3] - inner[2]), bool)
        diff[rows[stat_changed] - inner[0], cols[stat_changed] - inner[2]] = True
        for name, values in derived.items():
            old = self._layers[name][win]
            diff |= _differs(old, values[sub])
            old[...] = values[sub]
        return inner, diff


def build_costmap(
    cloud: AnalysedCloud,
    vehicle: Vehicle | str,
    params: CostmapParams | None = None,
    *,
    origin_xy_m: np.ndarray | tuple[float, float] | None = None,
    shape: tuple[int, int] | None = None,
) -> CostGrid:
    """Rasterise an analysed cloud into a cost grid with every layer of :data:`LAYERS`.

    Parameters
    ----------
    cloud : AnalysedCloud
    vehicle : Vehicle, preset name or TOML path
        Must be the vehicle the cloud was analysed for (when the cloud names one).
    params : CostmapParams, optional
    origin_xy_m, shape : optional
        A fixed extent (see :class:`CostmapBuilder`); default the cloud's bounds plus the margin.

    Returns
    -------
    CostGrid
    """
    builder = CostmapBuilder(vehicle, params, origin_xy_m=origin_xy_m, shape=shape)
    builder.update(cloud)
    return builder._snapshot(copy=False)  # the builder is dropped: no need to copy
