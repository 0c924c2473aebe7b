"""The run's report: ``report.md`` with PNG plots (matplotlib, Agg, no pyplot), written atomically.

* ``cost.png`` -- the cost grid (log colour scale, black lethal, grey unknown) with the scans'
  trajectory, the path, start and goal, the regions to avoid and any truly lethal cell under the
  footprint;
* ``speed.png`` -- speed and speed limit along the path (and the limit the true terrain gives);
* ``traversability.png`` -- T along the path: the grid's (what the limits used) and the truth's.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np

from costmap import CostGrid
from perception import atomic_path, traversability_colors, write_text_atomic

from ._expect import OVER_TRUE_SLACK_MPS
from ._safety import resample_path

__all__ = ["cost_rgba", "plot_cost", "plot_speed", "plot_traversability", "t_colors", "write_report"]

_UNKNOWN = np.array([210, 210, 210, 255], np.uint8)
_LETHAL = np.array([13, 13, 13, 255], np.uint8)


def t_colors(t: np.ndarray) -> np.ndarray:
    """(N,) T in [0, 1] (NaN unknown) -> (N, 3) uint8 RGB: red 0, yellow 0.5, green 1, grey unknown
    (:func:`perception.traversability_colors`, the scheme of every output)."""
    return traversability_colors(t)


def cost_rgba(grid: CostGrid) -> np.ndarray:
    """(H, W, 4) uint8 picture of the cost layer (row 0 = lowest y): viridis on log(cost) from 1 to
    the largest finite cost, black lethal, light grey unknown."""
    from matplotlib import colormaps

    c = np.asarray(grid.cost, dtype=np.float64)
    finite = np.isfinite(c)
    hi = max(float(c[finite].max()), 1.0 + 1e-6) if finite.any() else 2.0
    x = np.where(finite, np.log(np.clip(c, 1.0, hi)) / math.log(hi), 0.0)
    out = (colormaps["viridis"](x) * 255).astype(np.uint8)
    out[np.isnan(c)] = _UNKNOWN
    out[np.isposinf(c)] = _LETHAL
    return out


def _figure(size: tuple[float, float]) -> tuple[Any, Any]:
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=size, dpi=110)
    FigureCanvasAgg(fig)
    return fig, fig.add_subplot()


def _save(fig: Any, path: Path) -> Path:
    fig.tight_layout()
    with atomic_path(path) as tmp:
        fig.savefig(tmp, format="png")
    return path


def plot_cost(result: Any, path: str | Path) -> Path:
    """The cost grid with the trajectory, the path, start, goal, regions to avoid and violations."""
    from matplotlib.patches import Patch, Polygon, Rectangle

    grid, pl = result.grid, result.plan
    fig, ax = _figure((7.5, 6.6))
    x0, x1, y0, y1 = grid.extent_m
    ax.imshow(cost_rgba(grid), origin="lower", extent=(x0, x1, y0, y1), interpolation="nearest")
    finite = np.asarray(grid.cost)[np.isfinite(grid.cost)]
    if finite.size and finite.max() > 1.0:
        from matplotlib.cm import ScalarMappable
        from matplotlib.colors import LogNorm

        bar = fig.colorbar(ScalarMappable(LogNorm(1.0, float(finite.max())), "viridis"), ax=ax, shrink=0.8)
        bar.set_label("cost per metre (1 = perfect ground)", fontsize=8)
    traj = np.asarray(result.trajectory)
    if len(traj):
        ax.plot(traj[:, 0, 3], traj[:, 1, 3], "o--", color="white", ms=3, lw=0.8, label="scans")
    for region in result.avoid:
        if region.box_m is not None:
            bx0, by0, bx1, by1 = region.box_m
            ax.add_patch(Rectangle((bx0, by0), bx1 - bx0, by1 - by0, fill=False, ec="orange", lw=1.2, ls=":"))
        else:
            ax.add_patch(
                Polygon(np.asarray(region.polygon_m), closed=True, fill=False, ec="orange", lw=1.2, ls=":")
            )
    if pl.ok:
        ax.plot(
            pl.poses[:, 0], pl.poses[:, 1], "-", color="#1f77ff", lw=2.0, label=f"path {pl.length_m:.1f} m"
        )
    ax.plot(*pl.start[:2], "o", color="white", mec="black", ms=8, label="start")
    ax.plot(*pl.goal[:2], "*", color="gold", mec="black", ms=13, label="goal")
    if result.safety is not None and len(result.safety.violation_xy_m):
        v = result.safety.violation_xy_m
        ax.plot(v[:, 0], v[:, 1], "x", color="red", ms=4, label="truly lethal under footprint")
    handles, _ = ax.get_legend_handles_labels()
    handles += [
        Patch(color=_UNKNOWN[:3] / 255, label="unknown"),
        Patch(color=_LETHAL[:3] / 255, label="lethal"),
    ]
    ax.legend(
        handles=handles, loc="upper center", bbox_to_anchor=(0.5, -0.1), ncol=4, fontsize=7, frameon=False
    )
    ax.set_xlim(x0, x1)
    ax.set_ylim(y0, y1)
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    status = f"{pl.traversal_time_s:.1f} s" if pl.ok else pl.status.value
    ax.set_title(
        f"{result.scenario} / {result.vehicle}: cost grid ({grid.resolution_m:g} m) and path, {status}",
        fontsize=9,
    )
    return _save(fig, Path(path))


def plot_speed(result: Any, path: str | Path) -> Path:
    """Speed, the planned limit and the true terrain's limit along the path."""
    pl = result.plan
    fig, ax = _figure((7.5, 3.4))
    if pl.ok:
        prof = pl.profile
        ax.plot(prof.s, prof.v_limit, color="#d62728", lw=1.2, label="speed limit (planned)")
        if result.true_limit_mps is not None:
            ax.plot(
                prof.s,
                result.true_limit_mps,
                color="#d62728",
                lw=0.8,
                ls=":",
                label="limit of the true terrain",
            )
        ax.plot(prof.s, prof.v, color="#1f77b4", lw=1.6, label="speed (Ruckig)")
        ax.set_ylim(0, max(float(np.nanmax(prof.v_limit)), float(prof.v.max())) * 1.1 + 1e-3)
        ax.set_title(
            f"{result.scenario} / {result.vehicle}: {pl.traversal_time_s:.1f} s "
            f"(profile time {prof.time_ratio:.3f} x the CasADi minimum time, {prof.optimum_time_s:.1f} s)",
            fontsize=9,
        )
        ax.legend(fontsize=7, loc="lower center")
    else:
        ax.text(0.5, 0.5, f"no path: {pl.status.value}", ha="center", va="center", transform=ax.transAxes)
    ax.set_xlabel("arc length s [m]")
    ax.set_ylabel("speed [m/s]")
    return _save(fig, Path(path))


def plot_traversability(result: Any, path: str | Path) -> Path:
    """T along the path: the grid's per speed zone, and the truth's (half a truth cell apart)."""
    pl = result.plan
    fig, ax = _figure((7.5, 3.0))
    if pl.ok and result.limits is not None:
        lim = result.limits
        ax.stairs(
            lim.traversability,
            lim.boundaries_m,
            baseline=None,
            color="#2ca02c",
            lw=1.4,
            label="T of the cost grid",
        )
        samples, s = resample_path(pl.poses, spacing_m=0.5 * result.truth.resolution_m)
        t_true = result.truth.sample("traversability", samples[:, :2])
        ax.plot(s, t_true, color="black", lw=0.8, ls=":", label="true T")
        ax.legend(fontsize=7, loc="lower left")
        ax.set_title(f"{result.scenario} / {result.vehicle}: T along the path", fontsize=9)
    else:
        ax.text(0.5, 0.5, f"no path: {pl.status.value}", ha="center", va="center", transform=ax.transAxes)
    ax.set_ylim(-0.02, 1.02)
    ax.set_xlabel("arc length s [m]")
    ax.set_ylabel("T")
    return _save(fig, Path(path))


def _num(v: Any, fmt: str = ".3f") -> str:
    if v is None or (isinstance(v, float) and not math.isfinite(v)):
        return "-"
    return format(v, fmt) if isinstance(v, float) else str(v)


def _terrain_table(rows: list[dict[str, Any]]) -> list[str]:
    """Markdown lines of the speed per true terrain class (``metrics.json`` ``terrain``)."""
    if not rows:
        return []
    out = [
        "Speed per true terrain class (straight: where the curvature limit does not bind; terrain "
        "limit: min(v_max phi(T), slope limit), distance-weighted, on the cost grid and on the truth):",
        "",
        "| terrain | m | s | mean m/s | max m/s | straight m | straight m/s | terrain limit m/s | true limit m/s | T | true T |",
        "|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    keys = (
        ("distance_m", ".2f"),
        ("time_s", ".1f"),
        ("v_mean_mps", ".2f"),
        ("v_max_mps", ".2f"),
        ("straight_m", ".2f"),
        ("v_straight_mps", ".2f"),
        ("v_terrain_mps", ".2f"),
        ("v_terrain_true_mps", ".2f"),
        ("t_mean", ".2f"),
        ("t_true_mean", ".2f"),
    )
    for r in rows:
        out.append(f"| {r['terrain']} | " + " | ".join(_num(r[k], f) for k, f in keys) + " |")
    return [*out, ""]


def write_report(result: Any, out_dir: str | Path) -> Path:
    """Write ``report.md`` and its three PNGs into ``out_dir``; returns the report's path."""
    out = Path(out_dir)
    plot_cost(result, out / "cost.png")
    plot_speed(result, out / "speed.png")
    plot_traversability(result, out / "traversability.png")
    m = result.metrics
    pm, sm, sc = m["plan"], m.get("safety") or {}, result.scores
    verdict = "all expectations hold" if result.ok else f"{len(result.failures)} expectation(s) FAIL"
    lines = [
        f"# trav run: {result.scenario} / {result.vehicle}",
        "",
        f"Labels: `{result.labels}`. Scans {m['counts']['scans']}, points {m['counts']['points']:,}, "
        f"images {m['counts']['images']}. **{verdict}.**",
        "",
        "## Expectations",
        "",
        "| check | value | expected | |",
        "|---|---|---|---|",
    ]
    for c in result.checks:
        value = (
            c.value
            if isinstance(c.value, str)
            else _num(c.value if not isinstance(c.value, bool) else str(c.value), ".4g")
        )
        lines.append(f"| `{c.name}` | {value} | {c.bound} | {'ok' if c.ok else '**FAIL**'} |")
    lines += [
        "",
        "## Plan",
        "",
        f"Status `{pm['status']}`" + (f": {pm['reason']}" if pm["reason"] else "") + ".",
        "",
        "| length m | cost | time s | optimum s | profile / optimum | mean m/s | min T | min true T | overspeed m/s | over true limit m/s | m above true limit |",
        "|---|---|---|---|---|---|---|---|---|---|---|",
        "| "
        + " | ".join(
            _num(pm[k], f)
            for k, f in (
                ("length_m", ".2f"),
                ("cost", ".2f"),
                ("traversal_time_s", ".1f"),
                ("optimum_time_s", ".1f"),
                ("time_ratio", ".4f"),
                ("mean_speed_mps", ".2f"),
                ("min_traversability", ".3f"),
                ("min_traversability_true", ".3f"),
                ("max_overspeed_mps", ".2g"),
                ("max_over_true_limit_mps", ".2f"),
                ("over_true_limit_m", ".2f"),
            )
        )
        + " |",
        "",
        "Time: the Ruckig speed profile's; *profile / optimum*: that time over the CasADi minimum time "
        "on the same path and limits (1 = the profile is optimal; it says nothing of the path). "
        "*Over true limit*: the largest speed above the limit the true terrain gives, and the metres "
        f"driven more than {OVER_TRUE_SLACK_MPS:g} m/s above it.",
        "",
        *_terrain_table(m.get("terrain") or []),
        "![cost grid and path](cost.png)",
        "",
        "![speed and limit](speed.png)",
        "",
        "![T along the path](traversability.png)",
        "",
        "## Safety against the truth",
        "",
    ]
    if sm:
        fl, fw = sm["footprint_m"]
        lines += [
            f"Footprint {fl:g} m x {fw:g} m swept along the path ({sm['samples']} poses): "
            f"**{sm['violations']}** clearly lethal true cells under it "
            f"({', '.join(f'{k} {v}' for k, v in sm['causes'].items() if v) or 'none'}), "
            f"{sm['marginal']} marginal ones (lethal only within the margins of the vehicle's limits), "
            f"{sm['centre_violations']} on the centre line. "
            + (
                f"**The body reaches {sm['outside_reach_m']:.2f} m beyond the known world** (the truth "
                f"grid) over {sm['outside_m']:.2f} m of the path."
                if sm.get("outside_reach_m", 0.0) > 0
                else "The body stays inside the known world."
            ),
        ]
    else:
        lines.append("No path, nothing to check.")
    lines += [
        "",
        "## Perception (as trav eval)",
        "",
        "| lethal recall | false lethal | T MAE | slope MAE deg | gap MAE m | coverage | true lethal cells |",
        "|---|---|---|---|---|---|---|",
        f"| {_num(sc.lethal_recall)} | {_num(sc.false_lethal_rate)} | {_num(sc.t_mae)} | {_num(sc.slope_mae_deg, '.2f')} | "
        f"{_num(sc.free_height_mae_m)} | {_num(sc.coverage, '.2f')} | {sc.true_lethal} |",
        "",
        "## Timings (s)",
        "",
        ", ".join(f"{k} {v:.2f}" for k, v in m.get("timings_s", {}).items()) or "(see metrics.json)",
        "",
        "Files: `run.rrd` (`rerun run.rrd`), `metrics.json`, `plan.json`, `grid.npz`.",
        "",
    ]
    path = out / "report.md"
    write_text_atomic(path, "\n".join(lines))
    return path
