"""What one :meth:`TraversabilityAnalyser.update` reports: counts, timings and the rows it analysed."""

from __future__ import annotations

from dataclasses import asdict, dataclass, field

import numpy as np

__all__ = ["STAGES", "ScanStats", "UpdateResult"]

#: Timed stages of an update, in order (keys of :attr:`ScanStats.timings_ms`).
STAGES = (
    "validate",
    "voxelise",
    "fuse",
    "support",
    "rays",
    "classes",
    "drops",
    "footprint",
    "layers",
    "ground",
    "edges",
    "slope",
    "assess",
    "write",
)


@dataclass(frozen=True)
class ScanStats:
    """Counts and timings of one update.

    Attributes
    ----------
    scan_index : int
        0-based index of the update (the value ``last_seen`` gets).
    points_in : int
        Rows passed in.
    points_dropped : int
        Rows dropped because a coordinate was NaN or infinite.
    points_own : int
        Rows dropped as the scanning vehicle's own body (``update(..., base_pose=...)``).
    voxels : int
        Voxels of this scan after voxelisation.
    new, old, same, changed : int
        Fusion cases: scan voxels not in the database; database voxels not in the scan; scan voxels
        within ``change_threshold_m`` of the stored point; scan voxels farther from it.
    analysed : int
        Database points (re)analysed by this update (``updated`` True), including those whose only
        change is a new class (T re-assessed).
    database : int
        Database size after the update.
    timings_ms : dict of str to float
        Milliseconds per stage (:data:`STAGES`).
    total_ms : float
        Milliseconds of the whole update.
    confirmed : int
        Database voxels held back before that this scan confirmed (the robustness stage,
        ``AnalysisParams.support_min_points``); they are analysed now like new voxels.
    unconfirmed : int
        Database voxels held back after the update (no scan has confirmed them yet; ``layer`` 0).
    noise : int
        Scan voxels left out as a known surface's range noise (``AnalysisParams.noise_tolerance_m``);
        not counted in ``voxels``.
    """

    scan_index: int
    points_in: int
    points_dropped: int
    voxels: int
    new: int
    old: int
    same: int
    changed: int
    analysed: int
    database: int
    timings_ms: dict[str, float] = field(default_factory=dict)
    total_ms: float = 0.0
    confirmed: int = 0
    unconfirmed: int = 0
    points_own: int = 0
    noise: int = 0

    def to_dict(self) -> dict[str, object]:
        """A JSON-ready dict (the ``--stats`` entry of one scan)."""
        d = asdict(self)
        d["timings_ms"] = {k: round(float(v), 3) for k, v in self.timings_ms.items()}
        d["total_ms"] = round(float(self.total_ms), 3)
        return d


@dataclass(frozen=True)
class UpdateResult:
    """The outcome of one update.

    Attributes
    ----------
    stats : ScanStats
    analysed : (M,) int64 ndarray
        Sorted database indices of the points (re)analysed in this update; exactly the points whose
        ``updated`` flag is now True.
    new : (K,) int64 ndarray
        Database indices appended by this update (sorted).
    changed : (K,) int64 ndarray
        Database indices whose stored point this update replaced (sorted).
    bbox_xy_m : (4,) float64 ndarray or None
        ``(x_min, y_min, x_max, y_max)`` of the voxel columns holding analysed points, m (the
        region a cost grid must refresh); None when nothing was analysed.
    confirmed : (K,) int64 ndarray
        Database indices held back before that this update confirmed (sorted); they and the
        points that depend on them are in ``analysed``.
    """

    stats: ScanStats
    analysed: np.ndarray
    new: np.ndarray
    changed: np.ndarray
    bbox_xy_m: np.ndarray | None = None
    confirmed: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=np.int64))
