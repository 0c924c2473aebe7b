"""Scores of a predicted grid against the truth grid (same geometry), cell by cell.

Only *observed* cells count (``count`` > 0, or a known T or a lethal flag where there is no count).

* **lethal recall**: of the clearly lethal true cells (lethal and not ``lethal_dont_care``) that are
  observed together with all their neighbours within ``tolerance_m``, the share with a predicted
  lethal cell within ``tolerance_m`` (default 0.2 m, the analysis' ``step_sample_m``: an edge is
  found on either side of a step and its step read 0.2 m across it, so an exact cell match would
  score the side, not the detection; boundary matching as in Martin et al., PAMI 2004). A step whose low
  side no scan saw (the near rim of a hole seen from afar, the back of a log) is not counted.
* **false-lethal rate**: of the clearly free true cells (not lethal, not ``lethal_dont_care``; with
  ``surface_seen``, only those whose true surface some scan point reached), the share predicted
  lethal with no true lethal cell within ``tolerance_m``.
* **MAE** of T, slope (deg) and free height (m) over the observed cells outside ``dont_care`` (and,
  with ``surface_seen``, whose surface was seen) where both values are known.

Predicted lethal is the uninflated mask: bits ``TRAVERSABILITY | HEIGHT_GAP`` of the cost grid's
``lethal`` layer (inflation is the planner's margin, not a perception result).
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field

import numpy as np
from scipy import ndimage

from costmap import CostGrid, LethalReason, world_to_cell
from perception import InputError

from .sim._truth import CAUSES

__all__ = [
    "CAUSES",
    "Scores",
    "observed_mask",
    "predicted_lethal",
    "score_grids",
    "score_maps",
    "surface_seen",
]


@dataclass(frozen=True)
class Scores:
    """Perception scores of one grid. Rates in [0, 1] (NaN when their set is empty); MAE in the
    layer's unit; counts in cells."""

    lethal_recall: float
    false_lethal_rate: float
    t_mae: float
    slope_mae_deg: float
    free_height_mae_m: float
    coverage: float
    observed: int
    true_lethal: int
    missed: int
    true_free: int
    false_lethal: int
    recall_by_cause: dict[str, float] = field(default_factory=dict)
    cells_by_cause: dict[str, int] = field(default_factory=dict)

    def to_dict(self) -> dict[str, object]:
        """A JSON-ready dict (NaN stays NaN; the JSON writer turns it into null)."""
        return asdict(self)


def predicted_lethal(grid: CostGrid) -> np.ndarray:
    """(H, W) bool: lethal by the perception, not by inflation or the unknown policy."""
    if "lethal" in grid.layers:
        bits = np.uint8(LethalReason.TRAVERSABILITY | LethalReason.HEIGHT_GAP)
        return (np.asarray(grid.layers["lethal"]).astype(np.uint8) & bits) != 0
    if "traversability" in grid.layers:
        t = np.asarray(grid.layers["traversability"])
        with np.errstate(invalid="ignore"):
            return t <= 0
    raise InputError("predicted grid has neither a 'lethal' nor a 'traversability' layer")


def observed_mask(grid: CostGrid) -> np.ndarray:
    """(H, W) bool: cells with data (``count`` > 0, else a known T or a lethal flag)."""
    if "count" in grid.layers:
        return np.asarray(grid.layers["count"]) > 0
    obs = predicted_lethal(grid)
    if "traversability" in grid.layers:
        obs = obs | np.isfinite(grid.layers["traversability"])
    return obs


def surface_seen(
    points: np.ndarray,
    height: np.ndarray,
    origin_xy_m: np.ndarray,
    resolution_m: float,
    *,
    tolerance_m: float = 0.15,
) -> np.ndarray:
    """Cells where at least one point lies within ``tolerance_m`` of the true surface height.

    Parameters
    ----------
    points : (N, 3) float ndarray, m, world frame
    height : (H, W) float ndarray
        The truth's ``height`` layer (support height, m; NaN outside the world).
    origin_xy_m : (2,) m
    resolution_m : float, m
    tolerance_m : float, m

    Returns
    -------
    (H, W) bool ndarray
    """
    h, w = height.shape
    p = np.asarray(points, dtype=np.float64).reshape(-1, 3)
    rows, cols, inside = world_to_cell(p[:, :2], origin_xy_m, resolution_m, (h, w))
    rows, cols = rows[inside], cols[inside]
    with np.errstate(invalid="ignore"):
        on = np.abs(p[inside, 2] - height[rows, cols]) <= tolerance_m
    seen = np.zeros(h * w, dtype=bool)
    seen[rows[on] * w + cols[on]] = True
    return seen.reshape(h, w)


def _disc(radius_cells: float) -> np.ndarray:
    r = int(np.floor(radius_cells + 1e-9))
    yy, xx = np.mgrid[-r : r + 1, -r : r + 1]
    return (xx * xx + yy * yy) <= radius_cells * radius_cells + 1e-9


def _mae(a: np.ndarray, b: np.ndarray, sel: np.ndarray) -> tuple[float, int]:
    m = sel & np.isfinite(a) & np.isfinite(b)
    n = int(m.sum())
    return (float(np.mean(np.abs(a[m].astype(np.float64) - b[m]))) if n else float("nan")), n


def score_maps(
    truth: dict[str, np.ndarray],
    *,
    pred_lethal: np.ndarray,
    observed: np.ndarray,
    pred_t: np.ndarray | None = None,
    pred_slope: np.ndarray | None = None,
    pred_gap: np.ndarray | None = None,
    resolution_m: float,
    tolerance_m: float = 0.2,
    surface_seen: np.ndarray | None = None,
) -> tuple[Scores, np.ndarray, np.ndarray]:
    """Score predicted (H, W) layers against truth layers (the arrays of :func:`compute_truth`).

    Parameters
    ----------
    truth : dict of str to (H, W) ndarray
        Needs ``lethal``, ``lethal_dont_care``, ``dont_care``, ``cause``, ``traversability``,
        ``slope_deg``, ``gap_m``.
    pred_lethal, observed : (H, W) bool ndarray
    pred_t, pred_slope, pred_gap : (H, W) float ndarray, optional
        Predicted T, slope (deg) and free height (m); NaN unknown. Missing ones score NaN.
    resolution_m : float, m
    tolerance_m : float, m
    surface_seen : (H, W) bool ndarray, optional
        Cells where a scan point lay on the true surface (:func:`surface_seen`). When given, only
        those count as clearly free and in the MAE: a cell whose ground no scan reached (under a
        canopy, behind a hedge) cannot be judged by the perception.

    Returns
    -------
    scores : Scores
    missed : (H, W) bool ndarray
        Clearly lethal true cells with no predicted lethal cell within the tolerance.
    false : (H, W) bool ndarray
        Clearly free true cells predicted lethal far from any true lethal cell.
    """
    shape = truth["lethal"].shape
    for name, arr in (("pred_lethal", pred_lethal), ("observed", observed)):
        if np.shape(arr) != shape:
            raise InputError(f"score_maps: {name} has shape {np.shape(arr)}, the truth {shape}")
    obs = np.asarray(observed, dtype=bool)
    lethal = np.asarray(truth["lethal"], dtype=bool)
    ldc = np.asarray(truth["lethal_dont_care"], dtype=bool)
    disc = _disc(tolerance_m / resolution_m)
    pred = np.asarray(pred_lethal, dtype=bool)
    near_pred = ndimage.binary_dilation(pred, structure=disc)
    near_true = ndimage.binary_dilation(lethal | ldc, structure=disc)
    # a lethal cell counts only when it and its neighbours within the tolerance carry data: the far
    # rim of a hole or the back of a log is lethal, but no scan could show it
    seen_around = ndimage.binary_erosion(obs, structure=disc, border_value=1)
    clear_lethal = lethal & ~ldc & seen_around
    clear_free = ~lethal & ~ldc & obs
    if surface_seen is not None:
        clear_free &= np.asarray(surface_seen, dtype=bool)
    missed = clear_lethal & ~near_pred
    false = clear_free & pred & ~near_true
    n_l, n_f = int(clear_lethal.sum()), int(clear_free.sum())
    recall = 1.0 - missed.sum() / n_l if n_l else float("nan")
    false_rate = false.sum() / n_f if n_f else float("nan")
    cause = np.asarray(truth["cause"]).astype(np.uint8)
    by_cause, cells = {}, {}
    for name, bit in CAUSES.items():
        sel = clear_lethal & ((cause & bit) != 0)
        cells[name] = int(sel.sum())
        by_cause[name] = float(1.0 - (missed & sel).sum() / cells[name]) if cells[name] else float("nan")
    care = obs & ~np.asarray(truth["dont_care"], dtype=bool)
    if surface_seen is not None:
        care &= np.asarray(surface_seen, dtype=bool)
    nan = np.full(shape, np.nan)
    t_mae, _ = _mae(nan if pred_t is None else pred_t, truth["traversability"], care)
    s_mae, _ = _mae(nan if pred_slope is None else pred_slope, truth["slope_deg"], care)
    g_mae, _ = _mae(nan if pred_gap is None else pred_gap, truth["gap_m"], care)
    inside = np.isfinite(truth["traversability"])
    coverage = float((obs & inside).sum() / max(int(inside.sum()), 1))
    scores = Scores(
        lethal_recall=float(recall),
        false_lethal_rate=float(false_rate),
        t_mae=t_mae,
        slope_mae_deg=s_mae,
        free_height_mae_m=g_mae,
        coverage=coverage,
        observed=int(obs.sum()),
        true_lethal=n_l,
        missed=int(missed.sum()),
        true_free=n_f,
        false_lethal=int(false.sum()),
        recall_by_cause=by_cause,
        cells_by_cause=cells,
    )
    return scores, missed, false


def score_grids(truth: CostGrid, predicted: CostGrid, *, tolerance_m: float = 0.2) -> Scores:
    """Score a predicted cost grid against a truth grid of the same geometry (see the module text).

    Raises
    ------
    InputError
        When the grids' origin, resolution or shape differ.
    """
    if (
        truth.shape != predicted.shape
        or not np.isclose(truth.resolution_m, predicted.resolution_m)
        or not np.allclose(truth.origin_xy_m, predicted.origin_xy_m)
    ):
        raise InputError(
            f"score_grids: grids differ (truth {truth.shape} at {truth.origin_xy_m.tolist()} / "
            f"{truth.resolution_m} m, predicted {predicted.shape} at {predicted.origin_xy_m.tolist()} / "
            f"{predicted.resolution_m} m); compute the truth on the predicted grid's geometry"
        )
    return score_grid_maps(truth, predicted, tolerance_m=tolerance_m)[0]


def score_grid_maps(
    truth: CostGrid, predicted: CostGrid, *, tolerance_m: float, surface_seen: np.ndarray | None = None
) -> tuple[Scores, np.ndarray, np.ndarray]:
    """:func:`score_maps` of a predicted grid against a truth grid of the same geometry (unchecked):
    the scores and the missed and false lethal cell masks."""
    layers = predicted.layers
    return score_maps(
        dict(truth.layers),
        pred_lethal=predicted_lethal(predicted),
        observed=observed_mask(predicted),
        pred_t=layers.get("traversability"),
        pred_slope=layers.get("slope_deg"),
        pred_gap=layers.get("gap_m"),
        resolution_m=truth.resolution_m,
        tolerance_m=tolerance_m,
        surface_seen=surface_seen,
    )
