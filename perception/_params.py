"""Parameters of the geometric traversability analysis (vehicle-independent; the vehicle is separate).

Every length is in metres, every angle in degrees; gradient thresholds are height change per
horizontal metre (m/m, dimensionless). ``docs/method.md`` explains each step that uses them.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields

from ._errors import ConfigError

__all__ = ["AnalysisParams"]


@dataclass(frozen=True)
class AnalysisParams:
    """Settings of :class:`TraversabilityAnalyser`.

    Attributes
    ----------
    voxel_m : float
        Edge of the world-aligned voxel grid, m. One point (the mean of a scan's points in it) per
        voxel; the max-height image has one pixel per voxel column.
    change_threshold_m : float
        Distance between the stored and the new mean point of a voxel above which the voxel counts
        as *changed* (re-analysed); at or below it the voxel is the *same* (stored point kept), m.
    slope_radius_m : float
        Radius of the slope neighbourhood, m: voxel columns whose centres lie within this distance
        of the query's column and voxels within ``floor(slope_radius_m / voxel_m)`` layers above or
        below the query's voxel (at least one column/layer).
    min_neighbours : int
        Fewest neighbours (the query included when it is a neighbour candidate) for a PCA slope;
        fewer give slope NaN (unknown).
    min_spread_m : float
        Smallest in-plane spread (square root of the middle PCA eigenvalue), m. A neighbourhood that
        is thinner than this is a line (one LiDAR ring, a pole): its plane is undefined, so the slope
        is NaN, except for steep lines (more than 45 degrees from the horizontal: poles, trunks, thin
        walls), whose slope is the line's inclination.
    gap_min_m : float
        Smallest vertical empty stretch between consecutive points of a column that counts as a free
        height (``gap_m``), m.
    step_sample_m : float
        Distance from an edge pixel, along the gradient, at which the top and the bottom heights are
        read, m (at least two pixels are used).
    edge_low_m, edge_high_m : float
        Canny hysteresis thresholds, as the height of a sharp step between two pixels, m: a step h
        gives a Sobel gradient of h / (2 voxel_m) on the pixels beside it, and the thresholds are
        compared with that (``edge_high_m`` starts an edge, ``edge_low_m`` continues one). Even
        slopes steeper than ``atan(edge_high_m / (2 voxel_m))`` (14 degrees at the defaults) pass
        the thresholds too; the step filter below removes them.
    edge_min_step_m : float
        Canny edges whose step height (slope-compensated, see ``docs/method.md``) is below this are
        dropped: they are slopes or noise, not steps, m.
    hole_fill_m : float
        Unknown pixels of the max-height image within this distance of known ones are filled by a
        normalised box average, for the gradients only (never as edges, never as step samples), m.
    support_min_points : int
        Robustness stage (beyond the paper, ``perception/_support.py``): fewest other points of one
        scan within a voxel's support ball for that scan to confirm the voxel. Voxels no scan has
        confirmed stay in the database but are held back from the analysis (``layer`` 0). 0 turns
        the stage off (every voxel confirmed).
    support_radius_m : float
        Support radius at short range, m. The radius at range r is
        ``max(support_radius_m, support_radius_per_m * r)``, in whole voxels (at least one).
    support_radius_per_m : float
        Growth of the support radius with the range from the sensor origin, m per m (the beams
        spread: an Ouster's 1024 azimuth steps are 0.006 m apart per metre of range).
    support_radius_max_m : float
        Largest support radius, m (at most 32 voxels); also how far (in columns) new evidence in a
        scan makes it test a held-back voxel again.
    support_near_m : float
        Within this range of the sensor origin only a voxel's own points count (its support ball
        is the voxel alone): spurious returns crowd around the sensor, real surfaces there are
        densely sampled, m.
    """

    voxel_m: float = 0.1
    change_threshold_m: float = 0.1
    slope_radius_m: float = 0.25
    min_neighbours: int = 5
    min_spread_m: float = 0.03
    gap_min_m: float = 0.5
    step_sample_m: float = 0.2
    edge_low_m: float = 0.03
    edge_high_m: float = 0.05
    edge_min_step_m: float = 0.03
    hole_fill_m: float = 0.1
    support_min_points: int = 3
    support_radius_m: float = 0.1
    support_radius_per_m: float = 0.05
    support_radius_max_m: float = 0.8
    support_near_m: float = 1.0

    def validate(self) -> AnalysisParams:
        """Check every field; return ``self``.

        Raises
        ------
        ConfigError
            Naming the field and its bad value.
        """
        for f in fields(self):
            v = getattr(self, f.name)
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
                raise ConfigError(f"analysis parameter '{f.name}' must be a finite number, got {v!r}")
        positive = ("voxel_m", "change_threshold_m", "slope_radius_m", "gap_min_m", "step_sample_m")
        for name in positive:
            if getattr(self, name) <= 0:
                raise ConfigError(f"analysis parameter '{name}' must be > 0, got {getattr(self, name)!r}")
        for name in (
            "min_spread_m",
            "edge_min_step_m",
            "hole_fill_m",
            "support_radius_per_m",
            "support_near_m",
        ):
            if getattr(self, name) < 0:
                raise ConfigError(f"analysis parameter '{name}' must be >= 0, got {getattr(self, name)!r}")
        if not isinstance(self.min_neighbours, int) or self.min_neighbours < 3:
            raise ConfigError(
                f"analysis parameter 'min_neighbours' must be an integer >= 3, got {self.min_neighbours!r}"
            )
        if not 0 < self.edge_low_m <= self.edge_high_m:
            raise ConfigError(
                "analysis parameter 'edge_low_m' must be in (0, edge_high_m = "
                f"{self.edge_high_m!r}], got {self.edge_low_m!r}"
            )
        if self.edge_high_m > 30 * self.voxel_m:
            raise ConfigError(
                f"analysis parameter 'edge_high_m' must be <= 30 voxels ({30 * self.voxel_m:g} m), "
                f"got {self.edge_high_m!r}"
            )
        if not isinstance(self.support_min_points, int) or self.support_min_points < 0:
            raise ConfigError(
                "analysis parameter 'support_min_points' must be an integer >= 0 (0: no robustness stage), "
                f"got {self.support_min_points!r}"
            )
        if not 0 < self.support_radius_m <= self.support_radius_max_m:
            raise ConfigError(
                "analysis parameter 'support_radius_m' must be in (0, support_radius_max_m = "
                f"{self.support_radius_max_m!r}], got {self.support_radius_m!r}"
            )
        if self.support_radius_max_m > 32 * self.voxel_m:
            raise ConfigError(
                f"analysis parameter 'support_radius_max_m' must be <= 32 voxels ({32 * self.voxel_m:g} m), "
                f"got {self.support_radius_max_m!r}"
            )
        if self.voxel_m < 0.01:
            raise ConfigError(f"analysis parameter 'voxel_m' must be >= 0.01 m, got {self.voxel_m!r}")
        return self

    # Derived sizes in voxels/pixels ------------------------------------------------------------

    @property
    def slope_radius_px(self) -> int:
        """Slope neighbourhood radius in voxels (columns and layers), at least 1."""
        return max(1, math.floor(self.slope_radius_m / self.voxel_m + 1e-9))

    @property
    def step_sample_px(self) -> int:
        """Step sampling distance in pixels, at least 2 (so the slope at a sample misses the edge)."""
        return max(2, round(self.step_sample_m / self.voxel_m))

    @property
    def edge_grad(self) -> tuple[float, float]:
        """Canny (low, high) thresholds as Sobel gradients, m/m."""
        return self.edge_low_m / (2 * self.voxel_m), self.edge_high_m / (2 * self.voxel_m)

    @property
    def hole_fill_px(self) -> int:
        """Hole filling reach in pixels (0 = no filling)."""
        return round(self.hole_fill_m / self.voxel_m)

    @property
    def edge_reach_px(self) -> int:
        """Pixels around a changed column whose edge or step can change (the image stencil reach).

        A pixel's step reads samples ``step_sample_px`` away, the Sobel gradient at each sample (one
        more pixel) and the hole filling around that (``hole_fill_px``); non-maximum suppression reads
        one pixel around, its gradients one more.
        """
        return max(2, self.step_sample_px + 1) + self.hole_fill_px
