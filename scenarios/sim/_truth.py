"""Ground truth per grid cell for one vehicle, from the world's geometry only (never from a scan).

Every cell is sampled ``oversample`` x ``oversample`` times. At each sample:

* the **support** is the surface a wheel would stand on: the terrain, raised to the top of every
  object solid that rests on it (bottom within ``attach_m`` of the current support), so the top of a
  box, log or rock, or of a trunk with its canopy. Vegetation (``_vegetation.py``: the terrain's
  vegetation layer, bushes, hedges) is never a support: it stands on it;
* the **vegetation height** is the top of the vegetation standing on the support (the layer where
  the support is the terrain, every vegetation volume resting on the support) above the support, m;
* **slope** is the inclination of the plane fitted (PCA, as the analysis does) to the support within
  ``slope_radius_m``, from the samples away from edges: the slope a vehicle feels, not that of a
  centimetre bump, degrees;
* **free height** (``gap_m``) is the distance from the support up to the lowest solid above it
  (a branch, a gate's beam, a canopy), NaN where nothing is above;
* **edges** are terrain faces steeper than ``edge_slope_deg`` and jumps of the support between
  neighbouring samples steeper than that (object outlines); the **step** is the support's height
  range within ``step_reach_m`` of an edge (0 elsewhere). Within that reach the step governs and the
  slope does not count (the analysis, too, leaves edge points out of its slope);
* **lethal** where slope > theta_max_deg (away from edges), on an edge whose step > h_max, where the
  free height < height_min (Eq. 1, 2), where the vegetation is taller than ``vegetation_max_m``
  (the vehicle cannot push through it; lower vegetation is driven through, on the slope and step
  of the ground beneath), and, when classes are used, on ground whose g is 1 (T = 0 by Eq. 2
  whatever the geometry: the cost grid's rule ``T <= 0`` is lethal too). Under vegetation, g is the
  larger of the ground's and the vegetation's (both are driven on), and T has the perception's
  vegetation factor ``1 - w_vegetation min(v / vegetation_max_m, 1)``.

Cells aggregate their samples as the cost grid aggregates points (``costmap._raster``): the
largest slope and step, the smallest free height and T (Eq. 2 corrected, g from the class when
``use_classes``), the mean height and the most frequent class; a cell is lethal when any sample is.
Two masks say where the truth is ambiguous:

* ``dont_care``: cells within ``band_m`` of an edge, a crease (slope jump > ``crease_deg``), a
  change of the free height or of the vegetation height (by more than ``2 attach_m``) -- excluded
  from the continuous scores (T, slope, free height);
* ``lethal_dont_care``: cells whose lethal causes all lie within a margin of the vehicle's limits
  (``slope_margin_deg``, ``step_margin_m``, ``gap_margin_m``, ``vegetation_margin_m``) -- excluded
  from the lethal scores.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy import ndimage

from costmap import LETHAL, CostGrid
from perception import InputError, Vehicle, load_vehicle

from ._schema import param
from ._world import World

__all__ = [
    "CAUSES",
    "CAUSE_GAP",
    "CAUSE_GROUND",
    "CAUSE_SLOPE",
    "CAUSE_STEP",
    "CAUSE_VEGETATION",
    "TRUTH_LAYERS",
    "TruthParams",
    "compute_truth",
]

CAUSE_SLOPE, CAUSE_STEP, CAUSE_GAP, CAUSE_GROUND, CAUSE_VEGETATION = 1, 2, 4, 8, 16
#: Lethal cause name -> bit of the ``cause`` layer.
CAUSES = {
    "slope": CAUSE_SLOPE,
    "step": CAUSE_STEP,
    "gap": CAUSE_GAP,
    "ground": CAUSE_GROUND,
    "vegetation": CAUSE_VEGETATION,
}

#: Layer name -> meaning, as written in ``truth/<vehicle>.npz``.
TRUTH_LAYERS = {
    "height": "mean support height (the ground beneath any vegetation), m",
    "slope_deg": "largest inclination of the support in the cell, degrees",
    "step_m": "largest step height in the cell (0 away from edges), m",
    "gap_m": "smallest free height above the support, m; NaN where nothing is above",
    "vegetation_m": "largest height of the vegetation standing on the support, m (0 where none)",
    "class_id": "most frequent RUGD class of the support, or of the vegetation on it, int16",
    "traversability": "smallest true T in the cell (corrected Eq. 2), 0 where lethal",
    "cost": "reference cost: +inf lethal, else 1 + 4 (1 - T); NaN outside the world",
    "lethal": "bool, any sample lethal",
    "cause": "uint8 bit mask of the lethal causes: 1 slope, 2 step, 4 free height, 8 ground (g = 1), "
    "16 vegetation taller than vegetation_max_m",
    "edge": "bool, an edge of the support runs through the cell",
    "dont_care": "bool, within band_m of an edge, crease or free-height change",
    "lethal_dont_care": "bool, lethal only within the margins of the vehicle's limits",
}


@dataclass(frozen=True)
class TruthParams:
    """How the truth is sampled and where it is ambiguous (``[truth]`` of a scenario)."""

    resolution_m: float = param(
        0.1, gt=0.01, le=2.0, doc="cell size of the truth grid written by simulate, m"
    )
    oversample: int = param(2, ge=1, le=4, doc="samples per cell side")
    attach_m: float = param(0.05, ge=0, doc="a solid this close above the support rests on it, m")
    edge_slope_deg: float = param(60.0, gt=0, lt=90)
    step_reach_m: float = param(0.2, gt=0, doc="step = support range within this distance of an edge, m")
    slope_radius_m: float = param(0.25, gt=0, doc="radius of the plane fit that gives the slope, m")
    crease_deg: float = param(10.0, gt=0)
    band_m: float = param(0.3, ge=0, doc="don't-care band around edges and creases, m")
    slope_margin_deg: float = param(3.0, ge=0)
    step_margin_m: float = param(0.03, ge=0)
    gap_margin_m: float = param(0.1, ge=0)
    vegetation_margin_m: float = param(0.1, ge=0)


def _cells(a: np.ndarray, k: int) -> np.ndarray:
    """(H k, W k) samples -> (H, W, k k) per cell."""
    hk, wk = a.shape
    return a.reshape(hk // k, k, wk // k, k).transpose(0, 2, 1, 3).reshape(hk // k, wk // k, k * k)


def _mode(labels: np.ndarray) -> np.ndarray:
    """Most frequent value along the last axis (ties: the first sample's), (H, W, n) -> (H, W)."""
    votes = np.sum(labels[..., :, None] == labels[..., None, :], axis=-1)
    return np.take_along_axis(labels, np.argmax(votes, axis=-1)[..., None], axis=-1)[..., 0]


def _disc(radius_px: float) -> np.ndarray:
    r = int(np.floor(radius_px))
    yy, xx = np.mgrid[-r : r + 1, -r : r + 1]
    return (xx * xx + yy * yy) <= radius_px * radius_px + 1e-9


def _nanmax_cells(a: np.ndarray, k: int) -> np.ndarray:
    c = _cells(np.where(np.isfinite(a), a, -np.inf), k).max(axis=2)
    return np.where(np.isfinite(c), c, np.nan)


def _plane_slope(z: np.ndarray, weight: np.ndarray, s: float, radius_m: float) -> np.ndarray:
    """Inclination (deg) of the PCA plane of the weighted samples within ``radius_m`` of each sample.

    Moments are summed with one disc convolution each (OpenCV), so the cost does not depend on the
    radius. NaN where fewer than a third of the disc's samples count, or they lie on a line.
    """
    import cv2

    disc = _disc(radius_m / s).astype(np.float64)
    w = weight.astype(np.float64)
    hk, wk = z.shape
    yy, xx = np.mgrid[0:hk, 0:wk].astype(np.float64) * s
    zz = np.where(weight, z - np.nanmean(z[weight]) if np.any(weight) else z, 0.0)

    def conv(a: np.ndarray) -> np.ndarray:
        return cv2.filter2D(a, cv2.CV_64F, disc, borderType=cv2.BORDER_CONSTANT)

    n = conv(w)
    ok = n >= max(disc.sum() / 3, 4)
    inv = np.where(ok, 1.0 / np.maximum(n, 1e-12), 0.0)
    m = [conv(w * a) * inv for a in (xx, yy, zz)]
    cov = np.empty((hk, wk, 3, 3))
    pairs = ((0, 0, xx, xx), (0, 1, xx, yy), (0, 2, xx, zz), (1, 1, yy, yy), (1, 2, yy, zz), (2, 2, zz, zz))
    for i, j, a, b in pairs:
        cov[..., i, j] = cov[..., j, i] = conv(w * a * b) * inv - m[i] * m[j]
    evals, evecs = np.linalg.eigh(cov[ok])
    slope = np.full(z.shape, np.nan)
    line = evals[:, 1] < (0.25 * s) ** 2  # no in-plane spread across the line
    deg = np.degrees(np.arccos(np.clip(np.abs(evecs[:, 2, 0]), 0.0, 1.0)))
    slope[ok] = np.where(line, np.nan, deg)
    return slope


def compute_truth(
    world: World,
    vehicle: Vehicle | str,
    *,
    origin_xy_m: tuple[float, float] | np.ndarray | None = None,
    resolution_m: float | None = None,
    shape: tuple[int, int] | None = None,
    params: TruthParams | None = None,
    use_classes: bool = True,
) -> CostGrid:
    """The true layers of ``world`` for ``vehicle`` on a grid (see the module docstring).

    Parameters
    ----------
    world : World
    vehicle : Vehicle, preset name or TOML path
    origin_xy_m : (2,) m, optional
        Lower-left corner of the grid (default: the world's); pass a cost grid's geometry to align.
    resolution_m : float, m, optional
        Cell size (default ``params.resolution_m``).
    shape : (H, W), optional
        Rows (y) and columns (x) (default: covering the world).
    params : TruthParams, optional
    use_classes : bool
        Take g of Eq. 2 from the true class; otherwise ``ground.unknown`` everywhere (as an analysis
        without camera classes assumes).

    Returns
    -------
    CostGrid
        With the layers of :data:`TRUTH_LAYERS`; ``cost_rule`` names the truth parameters.
    """
    if not isinstance(world, World):
        raise InputError(f"compute_truth: world must be a World (build_world), got {type(world).__name__}")
    vehicle = load_vehicle(vehicle)
    p = params or TruthParams()
    res = float(resolution_m if resolution_m is not None else p.resolution_m)
    if not np.isfinite(res) or res <= 0:
        raise InputError(f"compute_truth: resolution_m must be > 0, got {resolution_m!r}")
    x0w, y0w, x1w, y1w = world.bounds_xy
    origin = np.asarray(origin_xy_m if origin_xy_m is not None else (x0w, y0w), dtype=np.float64)
    if shape is None:
        shape = (int(np.ceil((y1w - origin[1]) / res - 1e-9)), int(np.ceil((x1w - origin[0]) / res - 1e-9)))
    h, w = int(shape[0]), int(shape[1])
    if h <= 0 or w <= 0:
        raise InputError(f"compute_truth: shape must be positive, got {shape!r}")
    k = p.oversample
    s = res / k
    xs = origin[0] + (np.arange(w * k) + 0.5) * s
    ys = origin[1] + (np.arange(h * k) + 0.5) * s
    gx, gy = np.meshgrid(xs, ys)
    x, y = gx.ravel(), gy.ravel()
    valid = (x >= x0w) & (x <= x1w) & (y >= y0w) & (y <= y1w)
    hf = world.heightfield
    xy = np.stack([x, y], axis=1)

    support = hf.height_at(xy)
    slope = np.degrees(np.arctan(np.hypot(*hf.gradient_at(xy).T)))
    label = hf.label_at(xy).astype(np.int16)
    on_terrain = np.ones(len(x), dtype=bool)
    solids = world.column(x, y, vegetation=False)
    for _ in range(len(solids) + 1):  # raise the support through solids resting on it
        changed = False
        for idx, lo, hi, top_slope, lab in solids:
            rest = (lo <= support[idx] + p.attach_m) & (hi > support[idx] + 1e-9)
            if np.any(rest):
                j = idx[rest]
                support[j], slope[j], label[j] = hi[rest], top_slope[rest], lab
                on_terrain[j] = False
                changed = True
        if not changed:
            break
    overhead = np.full(len(x), np.inf)
    for idx, lo, _, _, _ in solids:
        above = lo > support[idx] + p.attach_m
        np.minimum.at(overhead, idx[above], lo[above])
    gap = np.where(np.isfinite(overhead), overhead - support, np.nan)
    # vegetation standing on the support: the layer where the support is the terrain, and every
    # vegetation volume resting on the support (its class where it is the tallest)
    veg, veg_label, _ = hf.vegetation_at(xy)
    veg = np.where(on_terrain, veg, 0.0)
    veg_label = np.where(on_terrain & (veg > 0), veg_label, -1).astype(np.int16)
    for idx, lo, hi, _, lab in world.column(x, y, vegetation=True):
        rest = (lo <= support[idx] + p.attach_m) & (hi - support[idx] > veg[idx])
        veg[idx[rest]] = hi[rest] - support[idx[rest]]
        veg_label[idx[rest]] = lab

    grid = lambda a: a.reshape(h * k, w * k)  # noqa: E731
    sup2, slope2, gap2, veg2 = grid(support), grid(slope), grid(gap), grid(veg)
    # edges: terrain faces steeper than edge_slope_deg, and support jumps steeper than that between
    # 4-neighbouring samples (object outlines)
    edge = grid(on_terrain) & (slope2 > p.edge_slope_deg)
    jump = s * np.tan(np.radians(p.edge_slope_deg))
    for axis in (0, 1):
        d = np.abs(np.diff(sup2, axis=axis)) > jump
        sl = [slice(None)] * 2
        sl[axis] = slice(None, -1)
        edge[tuple(sl)] |= d
        sl[axis] = slice(1, None)
        edge[tuple(sl)] |= d
    reach = _disc(p.step_reach_m / s)
    near_edge = ndimage.binary_dilation(edge, structure=reach)
    step = np.where(
        near_edge,
        ndimage.maximum_filter(sup2, footprint=reach) - ndimage.minimum_filter(sup2, footprint=reach),
        0.0,
    )
    # slope at the vehicle's scale, from samples away from edges; near an edge the step governs
    plane = _plane_slope(sup2, ~near_edge, s, p.slope_radius_m)
    slope_eff = np.where(near_edge | ~np.isfinite(plane), 0.0, plane)
    # creases and free-height changes (for the don't-care band)
    amb = edge.copy()
    has_gap = np.isfinite(gap2)
    g0 = np.where(has_gap, gap2, -10.0)
    for axis in (0, 1):
        ds = np.abs(np.diff(slope2, axis=axis)) > p.crease_deg
        dg = np.abs(np.diff(g0, axis=axis)) > 2 * p.attach_m
        dv = np.abs(np.diff(veg2, axis=axis)) > 2 * p.attach_m
        sl = [slice(None)] * 2
        sl[axis] = slice(None, -1)
        amb[tuple(sl)] |= ds | dg | dv
        sl[axis] = slice(1, None)
        amb[tuple(sl)] |= ds | dg | dv
    band = ndimage.distance_transform_edt(~amb, sampling=s) <= p.band_m if np.any(amb) else np.zeros_like(amb)

    v = vehicle
    gap_c = np.where(has_gap, gap2, np.inf)
    step_on_edge = np.where(edge, step, 0.0)  # a step is lethal on its edge line, not beside it
    vmax = v.vegetation_max_m
    cause = (
        (slope_eff > v.theta_max_deg) * CAUSE_SLOPE
        + (step_on_edge > v.h_max) * CAUSE_STEP
        + (gap_c < v.height_min) * CAUSE_GAP
        + (veg2 > vmax) * CAUSE_VEGETATION
    ).astype(np.uint8)
    strict = (
        (slope_eff > v.theta_max_deg + p.slope_margin_deg)
        | (step_on_edge > v.h_max + p.step_margin_m)
        | (gap_c < v.height_min - p.gap_margin_m)
        | (veg2 > vmax + p.vegetation_margin_m)
    )
    loose = (
        (slope_eff > v.theta_max_deg - p.slope_margin_deg)
        | (step_on_edge > v.h_max - p.step_margin_m)
        | (gap_c < v.height_min + p.gap_margin_m)
        | (veg2 > vmax - p.vegetation_margin_m)
    )
    if use_classes:  # under vegetation both the ground and the vegetation are driven on
        g = np.maximum(v.ground_factor(label), np.where(veg_label >= 0, v.ground_factor(veg_label), 0.0))
        label = np.where(veg_label >= 0, veg_label, label).astype(np.int16)
    else:
        g = np.full(len(label), v.ground.get("unknown", 0.0))
    g = g.reshape(sup2.shape)
    cause |= ((g >= 1.0) * CAUSE_GROUND).astype(np.uint8)
    strict |= g >= 1.0
    loose |= g >= 1.0
    t_s = (1.0 - g) * (1.0 - v.w_theta * slope_eff / v.theta_max_deg - v.w_h * step / v.h_max)
    if vmax > 0:  # the perception's vegetation factor (perception/_assess.py)
        t_s = t_s * (1.0 - v.w_vegetation * np.minimum(veg2 / vmax, 1.0))
    t_s = np.where(cause > 0, 0.0, np.clip(t_s, 0.0, 1.0))

    inside = _cells(grid(valid), k).all(axis=2)
    cell_cause = np.bitwise_or.reduce(_cells(cause, k), axis=2)
    lethal = cell_cause > 0
    cell_gap = _cells(gap_c, k).min(axis=2)
    cell_gap = np.where(np.isfinite(cell_gap), cell_gap, np.nan)
    trav = _cells(t_s, k).min(axis=2)
    layers = {
        "height": _cells(sup2, k).mean(axis=2),
        "slope_deg": _nanmax_cells(plane, k),
        "step_m": _cells(step, k).max(axis=2),
        "gap_m": cell_gap,
        "vegetation_m": _cells(veg2, k).max(axis=2),
        "class_id": _mode(_cells(grid(label), k)).astype(np.int16),
        "traversability": np.where(lethal, 0.0, trav),
        "lethal": lethal,
        "cause": cell_cause.astype(np.uint8),
        "edge": _cells(edge, k).any(axis=2),
        "dont_care": _cells(band, k).any(axis=2),
        "lethal_dont_care": _cells(loose, k).any(axis=2) & ~_cells(strict, k).any(axis=2),
    }
    layers["cost"] = np.where(lethal, LETHAL, 1.0 + 4.0 * (1.0 - layers["traversability"]))
    for name in ("height", "slope_deg", "step_m", "gap_m", "vegetation_m", "traversability", "cost"):
        layers[name] = np.where(inside, layers[name], np.nan).astype(np.float32)
    for name in ("lethal", "edge"):
        layers[name] = layers[name] & inside
    layers["dont_care"] = layers["dont_care"] | ~inside
    layers["lethal_dont_care"] = layers["lethal_dont_care"] | ~inside
    layers["class_id"] = np.where(inside, layers["class_id"], -1).astype(np.int16)
    rule = (
        f"truth: oversample={k} edge_slope_deg={p.edge_slope_deg:g} step_reach_m={p.step_reach_m:g} "
        f"band_m={p.band_m:g} classes={'true' if use_classes else 'unknown'}"
    )
    return CostGrid(origin, res, layers, vehicle=v.name, cost_rule=rule, frame_id="world")
