"""Parameters of the geometric traversability analysis (vehicle-independent; the vehicle is separate).

Every length is in metres, every angle in degrees; gradient thresholds are height change per
horizontal metre (m/m, dimensionless). ``docs/method.md`` explains each step that uses them.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields

from ._errors import ConfigError
from ._ray_ceiling import MAX_WINDOW_PX
from ._slope import PlaneTest, level_reach_px
from ._vehicle import LIMITS

__all__ = ["VOXEL_RANGE_M", "AnalysisParams"]

#: Voxel edges the analysis takes, m: below 1 cm a scan's noise fills every voxel with one point;
#: above 10 m (the cost grid's coarsest cell too) a voxel is bigger than any vehicle it is for.
VOXEL_RANGE_M = (0.01, 10.0)

#: Upper bounds of lengths in voxels of ``voxel_m``: field -> (0 allowed, most voxels); ``docs/method.md``
#: ("Parameters") gives each one's reason. Neighbourhoods, stencils and fills of the max-height image
#: size its windows (memory and time grow with their square): 32 voxels, as the slope discs; the
#: ground fills 10 or 20, the body margin 10; heights read on the grid: 30, as a Canny threshold; traces
#: back along a ray: 100; ranges from the sensor: the ray trace's window (``MAX_WINDOW_PX``, 1024).
_VOXEL_BOUNDS: dict[str, tuple[bool, int]] = {
    "slope_radius_m": (False, 32),
    "slope_radius_far_m": (True, 32),
    "overhead_radius_m": (True, 32),
    "step_sample_m": (False, 32),
    "hole_fill_m": (True, 32),
    "rise_radius_m": (True, 32),
    "peak_width_m": (True, 32),
    "support_radius_max_m": (False, 32),
    "support_density_max_m": (True, 32),
    "support_density_cell_m": (False, 32),
    "blind_fill_m": (True, 32),
    "ground_fill_m": (True, 10),
    "ground_low_m": (True, 10),
    "ground_bound_m": (True, 20),
    "body_margin_m": (True, 10),
    "edge_high_m": (False, 30),
    "edge_min_step_m": (True, 30),
    "drop_min_m": (True, 30),
    "drop_permeable_m": (True, 30),
    "ray_margin_m": (True, 30),
    "drop_window_m": (False, 100),
    "drop_reach_m": (False, 100),
    "ray_reach_m": (True, 100),
    "support_near_m": (True, MAX_WINDOW_PX),
    "drop_range_m": (True, MAX_WINDOW_PX),
    "ray_range_m": (True, MAX_WINDOW_PX),
}
_GAP_MAX_M = LIMITS["height_max"][1]  # the tallest vehicle: a wider gap clears every one
_PEAK_HEIGHT_MAX_M = LIMITS["vegetation_max_m"][1]  # the tuft height is capped by the vehicle's anyway
_MAX_SUPPORT_POINTS = 1000  # the robustness stage asks for a few (3; 2-4 tuned): more holds back real ground
_MAX_CLEAR_MISSES = 127  # the store's miss counter (int8) stops there: more would never clear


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
    noise_tolerance_m : float
        Range noise a known surface may show, m: a scan voxel not in the database whose mean point
        lies within this height of the stored point of the measured, level surface voxel straight
        above or below it is that surface's noise, no new surface, and its returns are left out
        (``_fusion.noise_voxels``); about three times the sensor's range noise sigma (0.03 for a
        1 cm sensor); at most half a voxel. Default 0: off (``docs/method.md``, "Range noise of a
        known surface": on, it costs a regression case).
    slope_radius_m : float
        Radius of the slope neighbourhood, m: voxel columns whose centres lie within this distance
        of the query's column and voxels within ``floor(slope_radius_m / voxel_m)`` layers above or
        below the query's voxel (at least one column/layer).
    slope_radius_growth : float
        Grown slope neighbourhood radius as a multiple of ``slope_radius_m`` (>= 1; 1: no growth).
        Where the neighbourhood at ``slope_radius_m`` is no plane (too few neighbours, a line, or
        thicker than ``plane_ratio_max``: one LiDAR ring, a ring plus a few points of grass), the
        disc of ``slope_radius_growth * slope_radius_m`` (1 m at the defaults) is tried, summed over
        world-aligned blocks of ``round(slope_radius_growth)`` columns squared; where it gives no
        plane either, the slope is NaN (unknown). Only the two lowest surface voxels of a column
        grow (higher points stand on something seen below them, and a wide disc cut to their few
        layers is a thin slab of clutter that passes for a plane); the layers
        (``floor(slope_radius_m / voxel_m)`` above and below) stay the same, so clutter higher up
        does not join the ground's neighbourhood. The grown radius is at most 32 voxels.
    slope_radius_far_m : float
        The last, widest slope disc, m: where neither disc above holds a plane (sparse far rings,
        a few returns between obstacles) this one is tried, summed over blocks of
        ``round(slope_radius_far_m / slope_radius_m)`` columns; 0 (or not wider than the grown disc):
        none. At most 32 voxels.
    min_neighbours : int
        Fewest neighbours (the query included when it is a neighbour candidate) for a PCA slope;
        fewer: no plane at this radius.
    min_spread_m : float
        Smallest in-plane spread (square root of the middle PCA eigenvalue), m. A neighbourhood that
        is thinner than this is a line (one LiDAR ring, a pole): its plane is undefined, so it is no
        plane at this radius, except for steep lines (more than 45 degrees from the horizontal:
        poles, trunks, thin walls), whose slope is the line's inclination.
    plane_aspect_min : float
        Conditioning test, dimensionless: smallest ratio of the two eigenvalues of the neighbours'
        horizontal (x, y) covariance. The ground is a height field: its neighbourhood spreads in two
        horizontal directions. A strip (one LiDAR ring and a few points of the next ring, or of grass
        beside or above it) is no such plane: a plane through the ring fits it at any tilt (40-90
        deg "slopes" on flat ground). 0.1: the footprint is at least ~1/3 as wide as it is long.
        Vertical surfaces fail it too: poles and trunks keep the steep-line rule, walls and faces
        their steps (and the roughness rule of ``_assess.py``).
    plane_ratio_max : float
        Planarity test, dimensionless: largest ratio of the smallest to the middle PCA eigenvalue
        (``lam_min / lam_mid``) of a plane. A thicker neighbourhood (a ring plus a few points of
        grass or a bush above it, a blob of clutter) has no well-defined normal: its PCA "slope" is
        a tilt of the fit, not of the ground. 0.1 lets the RMS distance to the plane reach ~1/3 of
        the in-plane spread (0.04 m of roughness at 0.25 m radius, 0.16 m at 1 m).
    overhead_radius_m : float
        Overhead-only columns (beyond the paper, ``docs/method.md``): a column whose lowest surface
        point lies more than the vehicle's ``height_max`` above the lowest max-height pixel within
        ``overhead_radius_m`` along both axes (a square of columns), plus the rise of the vehicle's
        steepest slope (``theta_max_deg``) over that square's half-diagonal (the unseen ground under
        the column may be that much higher), is overhead: a tree crown, a canopy over unseen ground.
        Its points are not surface and its ground is unknown, m. 0 turns the rule off.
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
    rise_radius_m : float
        The coarse step rule (``docs/method.md``, Section 3): a column of the support that rises
        above the lowest known column within this distance (a square) by more than the vehicle's
        ``h_max`` plus what its steepest slope (``theta_max_deg``) explains over the square's
        half-diagonal stands on a step the vehicle cannot climb, even where holes in the image leave
        Canny nothing to find (sparse far rings), m; 0 turns it off.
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
    support_density_max_m : float
        Sparse data (``_support.density_radius_px``): the support ball grows to what a surface as
        dense as the scan's own points around the voxel needs (its points per m^2 over 3 x 3 cells
        of ``support_density_cell_m``), up to this radius, m (at most 32 voxels); 0: the range rule
        alone.
    support_density_cell_m : float
        Edge of the cells that density is counted in (at least one voxel), m.
    support_near_m : float
        Within this range of the sensor origin only a voxel's own points count (its support ball
        is the voxel alone): spurious returns crowd around the sensor, real surfaces there are
        densely sampled, m.
    drop_range_m : float
        Drops towards unseen ground (beyond the paper, ``perception/_drops.py``): returns of a scan
        within this horizontal range of its sensor origin are followed back towards the sensor; a
        rim beyond which they prove the unseen ground to fall steeper than ``drop_slope_deg`` (or
        the vehicle's ``theta_max_deg``, if less) gets T = 0. Needs the scan's ``origin``; 0 turns
        the rule off, m.
    drop_slope_deg : float
        Steepest fall into unseen ground that is not a drop, degrees: a fall the sensor cannot see
        the foot of may be a slope the vehicle could drive or a step it could not, and is lethal.
    drop_min_m : float
        Smallest proven fall beyond a rim, m (the noise margin of the proof).
    drop_permeable_m : float
        How much ground a rim of a permeable class (grass, bush: its camera class) may hide, m:
        such a rim is the tip of a plant, the ground it stands on up to this much lower, so its
        proven fall is this much less (short grass and litter; taller plants that the rays pass
        below are no rim at all).
    drop_window_m : float
        How far beyond a rim (horizontally) a proof may look, m.
    drop_reach_m : float
        How far back from its return a ray is followed (the widest unseen stretch a proof can
        span; under two voxels nothing is traced), m.
    ray_reach_m : float
        Ray evidence (beyond the paper, ``perception/_rays.py``): how far back from its return
        (horizontally) each ray of a scan is followed to find where it passed below measured points
        (permeable vegetation; objects that have left), m. Needs the scan's ``origin``; 0 turns the
        ray evidence off (every point is then solid and nothing is cleared).
    ray_range_m : float
        Returns farther than this (horizontally) from the sensor are not followed back, m.
    ray_margin_m : float
        A ray passes *below* a point only when it is at least this much lower in the point's
        column (noise, and the ground's own tilt within a column), m.
    clear_misses : int
        Scans in a row whose rays pass through a surface point's voxel (or below it, for a point not
        shown permeable) without hitting it before it is cleared (gone: left out of the analysis
        until a scan hits it again); 0 never clears.
    peak_width_m : float
        The lowest consistent returns (``_ground.py``): a support narrower than this square (a grey
        opening removes it) standing more than half the vehicle's ``h_max`` (at least
        ``edge_min_step_m``: less is noise) above the surface around it is a tuft of grass or litter:
        its rise is vegetation, not a step (a rigid class from the camera keeps it solid), m; at most
        0.1 m keeps every support.
    peak_height_max_m : float
        The tallest such tuft (and never more than the vehicle's ``vegetation_max_m``): a narrower
        thing standing higher is a post, a pole or a stem, and stays a step, m.
    body_margin_m : float
        Given the scanning vehicle's pose (``update(..., base_pose=...)``), returns within this
        margin of its body box are its own and dropped, m.
    blind_fill_m : float
        Given that pose, the ground the vehicle stands on is filled where no real return is, and on
        the analyser's first scan also its blind zone up to this far beyond its footprint
        (``_footprint.py``), m; 0: the footprint alone.
    ground_fill_m : float
        A column whose surface points are all permeable takes the mean support of the columns with
        a solid point within this distance (a square), m; 0: none.
    ground_low_m : float
        Where there is none that close, the lowest support within this distance (a square): the
        deepest its ground can be, so that the vegetation height (a body floating over ground seen
        beside it) is not underestimated, m; 0: none (its ground is unknown).
    ground_bound_m : float
        A bush column's lowest return may be a leaf mid-plant, only an upper bound of its ground:
        its support is the lower of it and the mean support of the other solid columns within this
        distance (a square), m; 0: the lowest return is the ground.
    """

    voxel_m: float = 0.1
    change_threshold_m: float = 0.1
    noise_tolerance_m: float = 0.0
    slope_radius_m: float = 0.25
    slope_radius_growth: float = 4.0
    slope_radius_far_m: float = 2.0
    min_neighbours: int = 5
    min_spread_m: float = 0.03
    plane_aspect_min: float = 0.1
    plane_ratio_max: float = 0.1
    overhead_radius_m: float = 0.3
    gap_min_m: float = 0.5
    step_sample_m: float = 0.2
    edge_low_m: float = 0.03
    edge_high_m: float = 0.05
    edge_min_step_m: float = 0.03
    hole_fill_m: float = 0.1
    rise_radius_m: float = 1.0
    support_min_points: int = 3
    support_radius_m: float = 0.1
    support_radius_per_m: float = 0.05
    support_radius_max_m: float = 0.8
    support_near_m: float = 1.0
    support_density_max_m: float = 3.0
    support_density_cell_m: float = 1.0
    drop_range_m: float = 20.0
    drop_slope_deg: float = 10.0
    drop_min_m: float = 0.05
    drop_permeable_m: float = 0.15
    drop_window_m: float = 1.0
    drop_reach_m: float = 4.0
    ray_reach_m: float = 3.0
    ray_range_m: float = 30.0
    ray_margin_m: float = 0.05
    clear_misses: int = 4
    ground_fill_m: float = 0.2
    ground_low_m: float = 0.5
    ground_bound_m: float = 1.0
    peak_width_m: float = 0.3
    peak_height_max_m: float = 0.3
    body_margin_m: float = 0.1
    blind_fill_m: float = 1.0

    def validate(self) -> AnalysisParams:
        """Check every field against its range (``docs/method.md``, "Parameters"); return ``self``.

        Raises
        ------
        ConfigError
            Naming the field, its allowed range and its bad value.
        """
        for f in fields(self):
            v = getattr(self, f.name)
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
                raise ConfigError(f"analysis parameter '{f.name}' must be a finite number, got {v!r}")
        lo, hi = VOXEL_RANGE_M
        if not lo <= self.voxel_m <= hi:
            raise ConfigError(
                f"analysis parameter 'voxel_m' must be in [{lo:g}, {hi:g}] m, got {self.voxel_m:g}"
            )
        vox = self.voxel_m

        def need(ok: bool, name: str, what: str) -> None:
            if not ok:
                raise ConfigError(f"analysis parameter '{name}' must be {what}, got {getattr(self, name)!r}")

        def within(name: str, zero: bool, most_m: float, what: str) -> None:
            """``name`` in [0, most_m] (``zero``) or (0, most_m], m; ``what`` says the range."""
            v = getattr(self, name)
            need((v >= 0 if zero else v > 0) and v <= most_m * (1 + 1e-9), name, what)

        def count(name: str, least: int, most: int, note: str) -> None:
            v = getattr(self, name)
            need(isinstance(v, int) and least <= v <= most, name, f"an integer in [{least}, {most}] ({note})")

        for name, (zero, most) in _VOXEL_BOUNDS.items():
            low = "[0" if zero else "(0"
            within(name, zero, most * vox, f"in {low}, {most} voxels] ({low}, {most * vox:g}] m)")
        within(
            "change_threshold_m",
            False,
            2 * vox,
            f"in (0, 2 voxels] ((0, {2 * vox:g}] m; from the voxel's diagonal, sqrt(3) voxels, on no voxel "
            "ever changes)",
        )
        need(
            0 <= self.noise_tolerance_m <= 0.5 * vox,
            "noise_tolerance_m",
            f"in [0, voxel_m / 2] ([0, {0.5 * vox:g}] m)",
        )
        within("gap_min_m", False, _GAP_MAX_M, f"in (0, {_GAP_MAX_M:g}] m (the tallest vehicle's height_max)")
        within(
            "peak_height_max_m",
            True,
            _PEAK_HEIGHT_MAX_M,
            f"in [0, {_PEAK_HEIGHT_MAX_M:g}] m (the largest vegetation_max_m of a vehicle)",
        )
        within(
            "support_radius_per_m",
            True,
            1.0,
            "in [0, 1] m per m (a support ball at most as wide as its range from the sensor)",
        )
        need(
            1 <= self.slope_radius_growth <= 32 * vox / self.slope_radius_m,
            "slope_radius_growth",
            f">= 1 and keep the largest slope radius within 32 voxels ({32 * vox:g} m)",
        )
        within(
            "min_spread_m",
            True,
            self.slope_radius_m,
            f"in [0, slope_radius_m] ([0, {self.slope_radius_m:g}] m: no neighbourhood of the first slope "
            "disc spreads wider)",
        )
        need(0 <= self.plane_aspect_min <= 1, "plane_aspect_min", "in [0, 1] (0: no test)")
        need(self.plane_ratio_max > 0, "plane_ratio_max", "> 0 (1: no planarity test)")
        columns, layers = 2 * self.slope_reach_px + 1, 2 * self.slope_radius_px + 1
        count(
            "min_neighbours",
            3,
            columns * columns * layers,
            f"at most the voxels the widest slope disc reads, {columns}^2 columns x {layers} layers",
        )
        need(
            0 < self.edge_low_m <= self.edge_high_m,
            "edge_low_m",
            f"in (0, edge_high_m = {self.edge_high_m!r}]",
        )
        count("support_min_points", 0, _MAX_SUPPORT_POINTS, "0: no robustness stage")
        need(
            0 < self.support_radius_m <= self.support_radius_max_m,
            "support_radius_m",
            f"in (0, support_radius_max_m = {self.support_radius_max_m!r}]",
        )
        need(0 < self.drop_slope_deg < 90, "drop_slope_deg", "in (0, 90) degrees")
        count("clear_misses", 0, _MAX_CLEAR_MISSES, "0: never clear; the miss counter stops there")
        return self

    # Derived sizes in voxels/pixels ------------------------------------------------------------

    @property
    def slope_radius_px(self) -> int:
        """Slope neighbourhood radius in voxels (columns and layers), at least 1."""
        return max(1, math.floor(self.slope_radius_m / self.voxel_m + 1e-9))

    @property
    def slope_radii_px(self) -> tuple[float, ...]:
        """Slope neighbourhood radii in columns (not rounded): the first, the grown one (with growth)
        and the far one (when wider)."""
        r = self.slope_radius_m / self.voxel_m
        radii = (r,) if self.slope_radius_growth <= 1 else (r, r * self.slope_radius_growth)
        far = self.slope_radius_far_m / self.voxel_m
        return (*radii, far) if far > radii[-1] else radii

    @property
    def slope_level_reach_px(self) -> tuple[int, ...]:
        """Per slope disc (:attr:`slope_radii_px`): columns (along either axis) from a query to the
        farthest column that disc reads, at least 1; a grown disc is summed over blocks of ``f``
        columns (``_slope.adaptive_pca``)."""
        return level_reach_px(self.slope_radii_px)

    @property
    def plane_test(self) -> PlaneTest:
        """The slope's plane tests (``min_neighbours``, ``min_spread_m``, ``plane_ratio_max``,
        ``plane_aspect_min``) as ``_slope`` takes them."""
        return PlaneTest(
            min_neighbours=self.min_neighbours,
            min_spread_m=self.min_spread_m,
            max_plane_ratio=self.plane_ratio_max,
            min_plane_aspect=self.plane_aspect_min,
        )

    @property
    def slope_reach_px(self) -> int:
        """Columns (along either axis) from a query to the farthest column any of its slope discs
        reads, at least 1."""
        return self.slope_level_reach_px[-1]

    @property
    def overhead_radius_px(self) -> int:
        """Overhead-only neighbourhood radius in columns (0: the rule is off)."""
        return math.floor(self.overhead_radius_m / self.voxel_m + 1e-9)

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
    def peak_px(self) -> int:
        """Half-width of the tuft opening's square, pixels (0: none)."""
        return max(0, round((self.peak_width_m / self.voxel_m - 1) / 2))

    @property
    def rise_radius_px(self) -> int:
        """Half-width of the coarse step rule's square, pixels (0: off)."""
        return round(self.rise_radius_m / self.voxel_m)

    @property
    def ground_low_px(self) -> int:
        """Reach of the lowest-support fill of all-permeable columns, pixels (0: none)."""
        return round(self.ground_low_m / self.voxel_m)

    @property
    def ground_bound_px(self) -> int:
        """Reach of the ground beside a bush that bounds its support, pixels (0: none)."""
        return round(self.ground_bound_m / self.voxel_m)

    @property
    def ground_fill_px(self) -> int:
        """Reach of the ground fill of all-permeable columns, pixels (0: none)."""
        return round(self.ground_fill_m / self.voxel_m)

    @property
    def support_reach_px(self) -> int:
        """Pixels around a changed column whose layers, support or vegetation height can change
        (``_region.py``): the overhead-only radius, the ground fills, the tuft opening and the 3 x 3
        canopy of the vegetation height, one after the other."""
        fill = max(self.ground_fill_px, self.ground_low_px, self.ground_bound_px) + 2 * self.peak_px + 1
        return self.overhead_radius_px + fill

    @property
    def analysis_reach_px(self) -> int:
        """Pixels around a changed support whose step, slope or T can change: the edge stencil and a
        step handed to its top sample, or those and the widest slope disc (columns on a lethal step
        are no slope neighbours), or the coarse step rule's square."""
        return max(
            self.edge_reach_px + self.step_sample_px,
            self.edge_reach_px + self.step_sample_px + self.slope_reach_px,
            self.rise_radius_px,
        )

    @property
    def zone_px(self) -> int:
        """Pixels around a changed column whose analysis can change at most (``_region.py``)."""
        return self.support_reach_px + self.analysis_reach_px

    @property
    def edge_reach_px(self) -> int:
        """Pixels around a changed column whose edge or step can change (the image stencil reach).

        A pixel's step reads samples ``step_sample_px`` away, the Sobel gradient at each sample (one
        more pixel) and the hole filling around that (``hole_fill_px``); non-maximum suppression reads
        one pixel around, its gradients one more.
        """
        return max(2, self.step_sample_px + 1) + self.hole_fill_px
