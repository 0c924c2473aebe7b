"""A picture of a plan: the cost grid around the path, the path, and the vehicle's body along it
(matplotlib, Agg; written atomically)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from costmap import CostGrid
from perception import InputError, Vehicle, atomic_path, load_vehicle

from ._result import Plan

__all__ = ["save_plan_png"]

_UNKNOWN_RGB = (0.82, 0.82, 0.82)
_LETHAL_RGB = (0.05, 0.05, 0.05)
_MARGIN = 0.2  # of the path's extent, on each side of the view (at least _MIN_MARGIN_M)
_MIN_MARGIN_M = 4.0
_BODIES = 40  # about this many body outlines along the path


def _bodies(poses: np.ndarray, length_m: float, width_m: float) -> np.ndarray:
    """(N, 4, 2) corners, m, of the body at poses spread along the path (every vertex of a short path,
    else about :data:`_BODIES` evenly in arc length, the ends included)."""
    xy = poses[:, :2]
    s = np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(xy, axis=0).T))])
    step = max(s[-1] / _BODIES, 0.5 * length_m, 1e-9)
    at = np.unique(np.concatenate([np.arange(0.0, s[-1], step), [s[-1]]]))
    k = np.clip(np.searchsorted(s, at, side="right") - 1, 0, len(poses) - 1)
    seg = np.clip(k, 0, max(len(poses) - 2, 0))
    frac = np.where(s[seg + 1] > s[seg], (at - s[seg]) / np.maximum(s[seg + 1] - s[seg], 1e-12), 0.0)
    centre = xy[seg] + np.clip(frac, 0, 1)[:, None] * (xy[np.minimum(seg + 1, len(xy) - 1)] - xy[seg])
    yaw = poses[seg, 2]
    c, sn = np.cos(yaw), np.sin(yaw)
    hl, hw = 0.5 * length_m, 0.5 * width_m
    local = np.array([[hl, hw], [-hl, hw], [-hl, -hw], [hl, -hw]])
    rot = np.stack([np.stack([c, -sn], -1), np.stack([sn, c], -1)], -2)  # (N, 2, 2)
    return centre[:, None, :] + np.einsum("nij,kj->nki", rot, local)


def save_plan_png(
    path: str | Path,
    grid: CostGrid,
    plan: Plan,
    *,
    vehicle: Vehicle | str | None = None,
    title: str | None = None,
    dpi: int = 120,
) -> Path:
    """Draw ``plan`` over the ``cost`` layer of ``grid`` to a PNG, atomically.

    The view is the path's (or the start's and goal's) extent with a margin; cost on a log scale
    from 1, unknown cells light grey, lethal ones black; the path in white, the body's
    ``length x width`` rectangle along it (yaw = the poses'), the start and goal as requested
    (circle, cross) and, where the tolerance moved them, where the path starts and ends.

    Parameters
    ----------
    path : str or Path
        Ends in ``.png``.
    grid : CostGrid
    plan : Plan
    vehicle : Vehicle or str, optional
        The body's size; default the preset named in ``plan.vehicle`` (none drawn when that is not
        a preset).

    Returns
    -------
    Path

    Raises
    ------
    InputError
        A path without ``.png``.
    """
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.collections import PolyCollection
    from matplotlib.colors import ListedColormap, LogNorm
    from matplotlib.figure import Figure

    path = Path(path)
    if path.suffix.lower() != ".png":
        raise InputError(f"PNG output {path}: use the .png suffix")
    veh = vehicle if isinstance(vehicle, Vehicle) else None
    if veh is None:
        try:
            veh = load_vehicle(vehicle or plan.vehicle)
        except InputError:
            veh = None  # a vehicle file that is not at hand: no body outlines
    cost = np.asarray(grid.cost, dtype=np.float64)
    lethal = np.isposinf(cost)
    shown = np.where(np.isfinite(cost), cost, np.nan)
    fig = Figure(figsize=(7.0, 6.0), dpi=dpi)
    FigureCanvasAgg(fig)
    ax = fig.add_subplot()
    ax.set_facecolor(_UNKNOWN_RGB)
    kw = {"origin": "lower", "extent": grid.extent_m, "interpolation": "nearest"}
    hi = float(np.nanmax(shown)) if np.isfinite(shown).any() else 2.0
    im = ax.imshow(
        np.ma.masked_invalid(shown), cmap="viridis", norm=LogNorm(vmin=1.0, vmax=max(hi, 1.0 + 1e-6)), **kw
    )
    if lethal.any():
        ax.imshow(np.ma.masked_where(~lethal, lethal.astype(float)), cmap=ListedColormap([_LETHAL_RGB]), **kw)
    fig.colorbar(im, ax=ax, shrink=0.85).set_label("cost per metre (grey unknown, black lethal)", fontsize=7)
    pts = [plan.start[:2], plan.goal[:2]]
    if len(plan.poses):
        if veh is not None:
            corners = _bodies(plan.poses, float(veh.length), float(veh.width))
            ax.add_collection(
                PolyCollection(corners, facecolors="none", edgecolors="#ff7f0e", linewidths=0.6)
            )
        ax.plot(plan.poses[:, 0], plan.poses[:, 1], "-", color="white", lw=1.4, label="path")
        ax.plot(*plan.poses[[0, -1], :2].T, "o", color="white", ms=3)
        pts.append(plan.poses[:, :2])
    ax.plot(*plan.start[:2], "o", mfc="none", mec="#d62728", ms=8, label="start")
    ax.plot(*plan.goal[:2], "x", color="#d62728", ms=8, label="goal")
    xy = np.vstack([np.asarray(p, dtype=np.float64).reshape(-1, 2) for p in pts])
    lo, hi_xy = xy.min(axis=0), xy.max(axis=0)
    pad = max(_MIN_MARGIN_M, _MARGIN * float(np.max(hi_xy - lo)))
    x0, x1, y0, y1 = grid.extent_m
    ax.set_xlim(max(x0, lo[0] - pad), min(x1, hi_xy[0] + pad))
    ax.set_ylim(max(y0, lo[1] - pad), min(y1, hi_xy[1] + pad))
    ax.set_aspect("equal")
    ax.legend(loc="upper right", fontsize=7, framealpha=0.8)
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    if title is None:
        what = f"{plan.length_m:.1f} m, cost {plan.cost:.1f}" if plan.ok else plan.status.value
        body = f", body {veh.length:g} x {veh.width:g} m" if veh is not None and len(plan.poses) else ""
        source = {"ompl": f"OMPL ({plan.planner})", "grid_reference": "the grid optimum, post-processed"}
        src = source.get(plan.statistics.get("source", ""), plan.planner)
        title = f"plan for the {plan.vehicle or 'vehicle'}: {what}{body}; path from {src}"
    ax.set_title(title, fontsize=9)
    with atomic_path(path) as tmp:
        fig.savefig(tmp, format="png")
    return path
