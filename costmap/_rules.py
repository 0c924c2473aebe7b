"""The cost rules: each a small pure function from per-cell layers to one new layer.

:func:`compose` applies them in the order of :data:`RULES` (a regression test pins it):

0. ``fill_unseen``     unseen cells in narrow gaps between known traversable ones get the lowest
                       T around them (the ``filled`` layer);
1. ``traversability``  the base cost from T (NaN unknown, +inf at T <= the lethal threshold);
2. ``unknown``         MAX: the unknown policy's value on unknown cells;
3. ``height_gap``      MAX: +inf where the free height is below the vehicle's height_min;
4. ``inflation``       MAX: +inf within the inflation radius of an obstacle (rules 1, 3; 2 optionally);
5. ``decay``           ADD: Nav2's exponential decay beyond the inflation radius (finite cells only).

``max_height`` and the ``lethal`` bit mask come from the same steps.
"""

from __future__ import annotations

import cv2
import numpy as np

from perception import Vehicle

from ._grid import LethalReason
from ._params import Combine, CostmapParams, UnknownPolicy

__all__ = [
    "RULES",
    "combine",
    "compose",
    "fill_unseen",
    "footprint_disk",
    "height_gap_lethal",
    "inflation_decay",
    "inflation_lethal",
    "max_height_limit",
    "obstacle_distance",
    "traversability_cost",
    "unknown_cost",
]

#: The rules in the order :func:`compose` merges them, with how each merges.
RULES: tuple[tuple[str, Combine | None], ...] = (
    ("fill_unseen", None),
    ("traversability", None),
    ("unknown", Combine.MAX),
    ("height_gap", Combine.MAX),
    ("inflation", Combine.MAX),
    ("decay", Combine.ADD),
)

_T_FLOOR = 1e-6  # T below this costs as much as T = 1e-6: keeps the cost finite in float32


def traversability_cost(
    t: np.ndarray, *, weight: float = 1.0, exponent: float = 1.0, lethal_at: float = 0.0
) -> np.ndarray:
    """Cost per metre from the aggregate traversability.

    ``cost = 1 + weight * (T**-exponent - 1)``: 1 at T = 1 (a path over perfect ground costs its
    length), strictly falling in T, finite for T > ``lethal_at``; +inf at ``T <= lethal_at``; NaN
    where T is NaN. With the defaults ``cost = 1/T``: a metre at T = 0.5 costs two metres of
    perfect ground.

    Parameters
    ----------
    t : (H, W) float ndarray, [0, 1], NaN unknown

    Returns
    -------
    (H, W) float32 ndarray, per metre
    """
    t = np.asarray(t, dtype=np.float32)
    with np.errstate(invalid="ignore"):
        inv = np.maximum(t, np.float32(_T_FLOOR))  # NaN stays NaN
        inv = np.reciprocal(inv) if exponent == 1 else np.power(inv, np.float32(-exponent))
        c = inv - np.float32(1)
        if weight != 1:
            c *= np.float32(weight)
        c += np.float32(1)
    return np.where(t <= lethal_at, np.float32(np.inf), c)  # (np.where: 5x faster than a masked store)


def fill_unseen(
    t: np.ndarray,
    count: np.ndarray,
    ground_m: np.ndarray,
    *,
    reach_cells: int,
    max_rise_m: float,
    lethal_at: float = 0.0,
) -> tuple[np.ndarray, np.ndarray]:
    """Unseen cells in narrow gaps between known traversable cells, and the T they get.

    A LiDAR's rings lie farther apart the farther out they land (0.5-0.9 m at 6 m for an Ouster
    0.5 m above the ground), so beyond a few metres the cells between two rings hold no point. The
    rays to the far ring passed low over them (a few centimetres at the far ring, about the
    sensor's height times the gap over the range at the near one), so nothing much taller than that
    stands there unseen; the ground between is the rings' ground. Such a cell is filled when:

    - no point fell in it (``count`` 0: a cell with points whose T is unknown, e.g. no plane, stays
      unknown);
    - it lies inside the closing of the known cells with a ``(2k + 1)`` square (a gap at most 2k
      cells wide with known cells across it, not beyond the edge of what was seen);
    - every known cell within k is traversable (T above ``lethal_at``: the shadow behind an
      obstacle stays unknown) and their supporting ground rises by at most ``max_rise_m`` across
      the square (no step hidden in the gap).

    It gets the lowest T of those cells (the worst ground around it).

    Parameters
    ----------
    t : (H, W) float ndarray, [0, 1], NaN unknown
    count : (H, W) int ndarray, points per cell
    ground_m : (H, W) float ndarray, m, NaN unknown
    reach_cells : int
        k; 0 fills nothing.
    max_rise_m : float, m

    Returns
    -------
    filled : (H, W) bool ndarray
    t_filled : (H, W) float32 ndarray, the T given to filled cells, NaN elsewhere
    """
    t = np.asarray(t, dtype=np.float32)
    none = np.zeros(t.shape, dtype=bool), np.full(t.shape, np.nan, dtype=np.float32)
    k = int(reach_cells)
    if k <= 0 or t.size == 0:
        return none
    known = np.isfinite(t)
    unseen = ~known & (np.asarray(count) == 0)
    if not (known.any() and unseen.any()):
        return none
    square = np.ones((2 * k + 1, 2 * k + 1), np.uint8)
    kn = known.view(np.uint8)
    closed = cv2.erode(cv2.dilate(kn, square, borderValue=0), square, borderValue=0).view(bool)
    cand = unseen & closed
    if not cand.any():
        return none
    low_t = cv2.erode(np.where(known, t, np.float32(np.inf)), square, borderValue=np.inf)
    g = np.asarray(ground_m, dtype=np.float32)
    has_g = known & np.isfinite(g)
    g_hi = cv2.dilate(np.where(has_g, g, np.float32(-np.inf)), square, borderValue=-np.inf)
    g_lo = cv2.erode(np.where(has_g, g, np.float32(np.inf)), square, borderValue=np.inf)
    with np.errstate(invalid="ignore"):
        flat = ~(g_hi - g_lo > max_rise_m)  # no ground known around (both inf) passes: T decides
        filled = cand & (low_t > lethal_at) & np.isfinite(low_t) & flat
    return filled, np.where(filled, low_t, np.float32(np.nan)).astype(np.float32)


def unknown_cost(t: np.ndarray, *, policy: UnknownPolicy, fixed_cost: float = 3.0) -> np.ndarray:
    """The unknown policy as a layer: its value where T is NaN, NaN (no opinion) elsewhere.

    Returns
    -------
    (H, W) float32 ndarray: NaN everywhere for ``KEEP``; on unknown cells +inf (``LETHAL``),
    ``fixed_cost`` (``FIXED``) or 1 (``FREE``).
    """
    value = {
        UnknownPolicy.KEEP: np.nan,
        UnknownPolicy.LETHAL: np.inf,
        UnknownPolicy.FIXED: fixed_cost,
        UnknownPolicy.FREE: 1.0,
    }[UnknownPolicy(policy)]
    return np.where(np.isnan(t), np.float32(value), np.float32(np.nan))


def height_gap_lethal(gap_m: np.ndarray, *, height_min: float) -> np.ndarray:
    """(H, W) bool: the free height under an overhang is below the lowest the vehicle can be.

    NaN (nothing overhead) is never lethal. For a fixed-height vehicle height_min is its height.
    """
    with np.errstate(invalid="ignore"):
        return np.asarray(gap_m) < height_min


def footprint_disk(radius_m: float, resolution_m: float) -> np.ndarray:
    """(2k+1, 2k+1) uint8: the cells whose centre is within ``radius_m`` of the centre cell."""
    k = int(np.floor(radius_m / resolution_m + 1e-9))
    ii, jj = np.mgrid[-k : k + 1, -k : k + 1]
    return ((ii * ii + jj * jj) * resolution_m**2 <= radius_m**2 + 1e-9).astype(np.uint8)


def obstacle_distance(obstacle: np.ndarray, *, resolution_m: float) -> np.ndarray:
    """Exact Euclidean distance from each cell centre to the nearest obstacle cell centre.

    Parameters
    ----------
    obstacle : (H, W) bool ndarray

    Returns
    -------
    (H, W) float32 ndarray, m: 0 on obstacles, +inf everywhere when there is none.
    """
    obstacle = np.asarray(obstacle, dtype=bool)
    if not obstacle.any():
        return np.full(obstacle.shape, np.inf, dtype=np.float32)
    free = np.ascontiguousarray((~obstacle).astype(np.uint8))
    d = cv2.distanceTransform(free, cv2.DIST_L2, cv2.DIST_MASK_PRECISE)  # exact (Felzenszwalb)
    # OpenCV's square root is off by an ulp in some code paths (it differs between a window and the
    # whole grid); the squared distance is an integer number of cells, so round it and take IEEE sqrt.
    d2 = np.rint(np.square(d, out=d), out=d)
    return np.multiply(np.sqrt(d2, out=d2), np.float32(resolution_m), out=d2)


def inflation_lethal(distance_m: np.ndarray, *, radius_m: float) -> np.ndarray:
    """(H, W) bool: non-obstacle cells within ``radius_m`` (inclusive) of an obstacle.

    Centre to centre: with the vehicle's half-width as radius, a vehicle centred in such a cell
    reaches into the obstacle's cell.
    """
    d = np.asarray(distance_m)
    return (d > 0) & (d <= radius_m + 1e-6)


def inflation_decay(
    distance_m: np.ndarray, *, radius_m: float, decay_radius_m: float, cost_per_m: float, rate_per_m: float
) -> np.ndarray:
    """Nav2-style soft cost beyond the inflation radius, to be added to the cost.

    ``cost_per_m * exp(-rate_per_m * (d - radius_m))`` for ``radius_m < d <= radius_m +
    decay_radius_m``, 0 elsewhere.

    Returns
    -------
    (H, W) float32 ndarray, per metre, >= 0
    """
    d = np.asarray(distance_m, dtype=np.float32)
    if cost_per_m <= 0 or decay_radius_m <= 0:
        return np.zeros(d.shape, dtype=np.float32)
    band = (d > radius_m + 1e-6) & (d <= radius_m + decay_radius_m + 1e-6)
    near = np.minimum(d, np.float32(radius_m + decay_radius_m + 1.0))  # no exp of inf distances
    value = np.float32(cost_per_m) * np.exp(np.float32(-rate_per_m) * (near - np.float32(radius_m)))
    return np.where(band, value, np.float32(0))


def max_height_limit(
    gap_m: np.ndarray, vehicle: Vehicle, *, radius_m: float, resolution_m: float
) -> np.ndarray:
    """The height a variable-height vehicle must not exceed, over its footprint.

    A cell limits the vehicle where ``height_min <= gap < height_max`` (below height_min it is lethal,
    at or above height_max there is no limit). A vehicle centred in a cell is limited by the lowest
    limit within ``radius_m`` (the same disk as the inflation), so the mast clears the whole canopy.

    Returns
    -------
    (H, W) float32 ndarray, m: NaN where there is no limit (and everywhere for fixed-height vehicles).
    """
    gap = np.asarray(gap_m, dtype=np.float32)
    out = np.full(gap.shape, np.nan, dtype=np.float32)
    if not vehicle.is_variable_height or gap.size == 0:
        return out
    with np.errstate(invalid="ignore"):
        limits = (gap >= vehicle.height_min) & (gap < vehicle.height_max)
    if not limits.any():
        return out
    src = np.where(limits, gap, np.float32(np.inf)).astype(np.float32)
    low = cv2.erode(src, footprint_disk(radius_m, resolution_m), borderValue=np.inf)
    return np.where(np.isfinite(low), low, out)


def combine(cost: np.ndarray, layer: np.ndarray, how: Combine) -> np.ndarray:
    """Merge a rule's layer into the cost (see :class:`Combine`); returns a new float32 array."""
    cost = np.asarray(cost, dtype=np.float32)
    layer = np.asarray(layer, dtype=np.float32)
    if Combine(how) is Combine.MAX:
        return np.fmax(cost, layer)
    return cost + np.where(np.isfinite(layer), layer, np.float32(0))


def compose(stats: dict[str, np.ndarray], vehicle: Vehicle, params: CostmapParams) -> dict[str, np.ndarray]:
    """All rules on a block of cells.

    Parameters
    ----------
    stats : dict with ``traversability``, ``gap_m``, ``ground_m`` (H, W) float32 (NaN unknown /
        none) and ``count`` (H, W) int

    Returns
    -------
    dict with ``cost`` (H, W) float32 per metre, ``lethal`` (H, W) uint8 (:class:`LethalReason`
    bits), ``max_height`` (H, W) float32 m, ``filled`` (H, W) uint8 (1: an unseen cell filled by
    :func:`fill_unseen`) and ``filled_traversability`` (H, W) float32 (its T, NaN elsewhere; the
    grid's ``traversability`` layer is the measured T with these filled in).
    """
    gap = stats["gap_m"]
    res = params.resolution_m
    radius = params.inflation_radius_for(vehicle)
    k = params.fill_unseen_cells
    filled, t_filled = fill_unseen(
        stats["traversability"],
        stats["count"],
        stats["ground_m"],
        reach_cells=k,
        max_rise_m=vehicle.h_max + 2 * np.sqrt(2) * k * res * np.tan(np.radians(vehicle.theta_max_deg)),
        lethal_at=params.lethal_traversability,
    )
    t = np.where(filled, t_filled, stats["traversability"]).astype(np.float32)
    unknown = np.isnan(t)

    cost = traversability_cost(
        t, weight=params.cost_weight, exponent=params.cost_exponent, lethal_at=params.lethal_traversability
    )
    bit = {r: np.uint8(r.value) for r in LethalReason}
    lethal = np.where(np.isposinf(cost), bit[LethalReason.TRAVERSABILITY], np.uint8(0))
    if params.unknown_policy is not UnknownPolicy.KEEP:  # KEEP's layer is all NaN: MAX is a no-op
        policy = unknown_cost(t, policy=params.unknown_policy, fixed_cost=params.unknown_cost_per_m)
        cost = combine(cost, policy, Combine.MAX)
    if params.unknown_policy is UnknownPolicy.LETHAL:
        lethal |= unknown.view(np.uint8) * bit[LethalReason.UNKNOWN]  # (masked stores are slow)
    gap_lethal = height_gap_lethal(gap, height_min=vehicle.height_min)
    lethal |= gap_lethal.view(np.uint8) * bit[LethalReason.HEIGHT_GAP]
    cost = combine(cost, np.where(gap_lethal, np.float32(np.inf), np.float32(np.nan)), Combine.MAX)

    sources = LethalReason.TRAVERSABILITY | LethalReason.HEIGHT_GAP
    if params.inflate_unknown:
        sources |= LethalReason.UNKNOWN
    dist = obstacle_distance((lethal & np.uint8(sources.value)) != 0, resolution_m=res)
    inflated = inflation_lethal(dist, radius_m=radius)
    lethal |= inflated.view(np.uint8) * bit[LethalReason.INFLATION]
    cost = combine(cost, np.where(inflated, np.float32(np.inf), np.float32(np.nan)), Combine.MAX)
    decay = inflation_decay(
        dist,
        radius_m=radius,
        decay_radius_m=params.decay_radius_m,
        cost_per_m=params.decay_cost_per_m,
        rate_per_m=params.decay_rate_per_m,
    )
    if params.decay_radius_m > 0 and params.decay_cost_per_m > 0:
        cost = combine(cost, decay, Combine.ADD)
    return {
        "cost": cost,
        "lethal": lethal,
        "max_height": max_height_limit(gap, vehicle, radius_m=radius, resolution_m=res),
        "filled": filled.view(np.uint8),
        "filled_traversability": t_filled,
    }


def halo_cells(vehicle: Vehicle, params: CostmapParams) -> int:
    """Cells beyond which a change cannot reach through inflation, decay or the footprint."""
    reach = params.inflation_radius_for(vehicle) + params.decay_radius_m
    # a filled cell reads the known cells within 2k (the closing); it is never an obstacle, so the
    # two reaches do not add up
    return max(int(np.ceil(reach / params.resolution_m + 1e-9)) + 1, 2 * params.fill_unseen_cells + 1)
