"""The study's plots (matplotlib, Agg, no pyplot), drawn from the tidy rows, written atomically.

* ``traversal_time.png``: traversal time per scenario and vehicle variant: a bar at the median over
  the seeds, a dot per run, a whisker from the fastest to the slowest; runs without a path are
  marked per failure kind (``no_path``, ``invalid_goal``, ``invalid_start``: each its own marker,
  with the count), never drawn as one "no path";
* ``speed_by_terrain.png``: per true terrain class, what the ground allows (the distance-weighted
  terrain limit ``min(v_max phi(T), slope limit)`` of the cost grid) and what the vehicle drove on
  straight-ish stretches, a dot per run and a bar at the median (classes driven over at least
  :data:`MIN_TERRAIN_M` in a run);
* ``speed_vs_t.png``: speed against the grid's T along every path, with each variant's terrain limit
  ``v_max phi(T)``;
* ``sweep.png`` (with swept settings): traversal time against the first swept key, per scenario, one
  line per vehicle and other settings: the median over the seeds with the min-max band.
"""

from __future__ import annotations

import math
from collections import Counter
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from perception import atomic_path

__all__ = ["FAILURE_MARKERS", "MIN_TERRAIN_M", "plot_study", "variant_label"]

#: Marker of each failure kind (plan status) in the plots; other statuses use a square.
FAILURE_MARKERS = {"no_path": "X", "invalid_goal": "v", "invalid_start": "^"}

#: Least distance on a class within one run for it to count in ``speed_by_terrain.png``, m.
MIN_TERRAIN_M = 1.0


def variant_label(row: dict[str, Any], setting_keys: Sequence[str]) -> str:
    """``"rover"`` or ``"rover v_max=1.5 h_max=0.1"``."""
    extra = " ".join(
        f"{k}={row[k]:g}" if isinstance(row[k], float) else f"{k}={row[k]}" for k in setting_keys
    )
    return f"{row['vehicle']} {extra}".strip()


def _figure(size: tuple[float, float], ncols: int = 1, nrows: int = 1) -> tuple[Any, Any]:
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=size, dpi=110)
    FigureCanvasAgg(fig)
    return fig, fig.subplots(nrows, ncols, squeeze=False)


def _save(fig: Any, path: Path) -> Path:
    fig.tight_layout()
    with atomic_path(path) as tmp:
        fig.savefig(tmp, format="png")
    return path


def _jitter(n: int, width: float) -> np.ndarray:
    return np.linspace(-0.25, 0.25, n) * width if n > 1 else np.zeros(n)


def _spread(ax: Any, x: float, values: list[float], width: float, color: str) -> None:
    """A bar at the median, a dot per value, a min-max whisker."""
    v = np.asarray(values, dtype=np.float64)
    ax.bar(x, float(np.median(v)), width * 0.9, color=color, alpha=0.55)
    ax.scatter(x + _jitter(len(v), width), v, s=9, color="black", zorder=3)
    if len(v) > 1:
        ax.vlines(x, v.min(), v.max(), color="black", lw=0.8, zorder=2)


def _failure_handles() -> list[Any]:
    from matplotlib.lines import Line2D

    marks = [*FAILURE_MARKERS.items(), ("other failure", "s")]
    return [Line2D([], [], ls="", marker=m, color="white", mec="black", ms=7, label=k) for k, m in marks]


def _failures(ax: Any, x: float, statuses: list[str], width: float, color: str) -> None:
    kinds = Counter(statuses)
    for k, (kind, count) in enumerate(sorted(kinds.items())):
        xx = x + (k - (len(kinds) - 1) / 2) * width * 0.3
        ax.scatter(
            xx, 0, marker=FAILURE_MARKERS.get(kind, "s"), s=45, color=color, edgecolor="black", zorder=4
        )
        if count > 1:
            ax.annotate(
                f"x{count}", (xx, 0), xytext=(0, 7), textcoords="offset points", ha="center", fontsize=6
            )


def plot_times(runs: Sequence[dict[str, Any]], setting_keys: Sequence[str], path: Path) -> Path:
    """``traversal_time.png`` (see the module text); ``runs`` are the ``terrain = "all"`` rows."""
    from matplotlib.patches import Patch

    scen = list(dict.fromkeys(r["scenario"] for r in runs))
    variants = list(dict.fromkeys(variant_label(r, setting_keys) for r in runs))
    per_slot = Counter((r["scenario"], variant_label(r, setting_keys)) for r in runs)
    seeds = max(per_slot.values(), default=0)
    fig, axes = _figure((min(16.0, max(7.0, 3.5 + 0.45 * len(scen) * len(variants))), 4.6))
    ax = axes[0, 0]
    width = 0.8 / max(len(variants), 1)
    for i, s in enumerate(scen):
        for j, v in enumerate(variants):
            sel = [r for r in runs if r["scenario"] == s and variant_label(r, setting_keys) == v]
            x = i - 0.4 + (j + 0.5) * width
            times = [r["time_s"] for r in sel if r["path_found"] and r["time_s"] is not None]
            if times:
                _spread(ax, x, times, width, f"C{j % 10}")
            _failures(ax, x, [r["status"] for r in sel if not r["path_found"]], width, f"C{j % 10}")
    ax.set_xticks(
        range(len(scen)), scen, rotation=20 if len(scen) > 3 else 0, ha="right" if len(scen) > 3 else "center"
    )
    ax.set_xlim(-0.6, len(scen) - 0.4)
    ax.set_xlabel("scenario")
    ax.set_ylabel("traversal time [s] (Ruckig profile)")
    ax.set_ylim(bottom=-0.04 * max(ax.get_ylim()[1], 1.0))
    ax.set_title(
        (
            f"traversal time: bar = median over the seeds (up to {seeds} per bar), dots = runs, whisker = min-max;\n"
            if seeds > 1
            else "traversal time (one run per bar);\n"
        )
        + "markers at 0: runs without a path, one marker per failure kind",
        fontsize=8,
    )
    handles = [Patch(color=f"C{j % 10}", alpha=0.55, label=v) for j, v in enumerate(variants)]
    ax.legend(handles=handles + _failure_handles(), fontsize=7, loc="upper left", bbox_to_anchor=(1.0, 1.0))
    return _save(fig, path)


def plot_terrain(rows: Sequence[dict[str, Any]], setting_keys: Sequence[str], path: Path) -> Path:
    """``speed_by_terrain.png`` (see the module text)."""
    from matplotlib.patches import Patch

    parts = [r for r in rows if r["terrain"] != "all" and (r["distance_m"] or 0.0) >= MIN_TERRAIN_M]
    dist = Counter()
    for r in parts:
        dist[r["terrain"]] += r["distance_m"]
    classes = [c for c, _ in dist.most_common()]
    variants = list(dict.fromkeys(variant_label(r, setting_keys) for r in rows))
    size = min(16.0, max(9.0, 4.0 + 0.8 * max(len(classes), 1) * max(len(variants), 1)))
    fig, axes = _figure((size, 4.4), ncols=2)
    width = 0.8 / max(len(variants), 1)
    titles = {
        "v_terrain_mps": "what the ground allows: the terrain limit\nmin(v_max phi(T), slope limit), distance-weighted",
        "v_straight_mps": "what the vehicle drove on straight-ish\nstretches (curvature limit not binding)",
    }
    for ax, (key, title) in zip(axes[0], titles.items(), strict=True):
        for i, c in enumerate(classes):
            for j, v in enumerate(variants):
                vals = [
                    r[key]
                    for r in parts
                    if r["terrain"] == c and variant_label(r, setting_keys) == v and r[key] is not None
                ]
                if vals:
                    _spread(ax, i - 0.4 + (j + 0.5) * width, vals, width, f"C{j % 10}")
        ax.set_xticks(range(len(classes)), classes)
        ax.set_xlim(-0.6, max(len(classes), 1) - 0.4)
        ax.set_xlabel("true terrain class")
        ax.set_ylabel("speed [m/s]")
        ax.set_title(title, fontsize=8)
        if not classes:
            ax.text(0.5, 0.5, "no path crossed a class", ha="center", va="center", transform=ax.transAxes)
    handles = [Patch(color=f"C{j % 10}", alpha=0.55, label=v) for j, v in enumerate(variants)]
    axes[0, 1].legend(handles=handles, fontsize=7, loc="upper left", bbox_to_anchor=(1.0, 1.0))
    fig.suptitle(
        f"speed per true terrain class: bar = median, dots = runs (>= {MIN_TERRAIN_M:g} m on the class)",
        fontsize=9,
    )
    return _save(fig, path)


def plot_speed_vs_t(results: Sequence[dict[str, Any]], setting_keys: Sequence[str], path: Path) -> Path:
    """``speed_vs_t.png``: ``results`` are the task results (their first row and sampled profile)."""
    from planner import phi

    fig, axes = _figure((7.5, 4.6))
    ax = axes[0, 0]
    labels = list(dict.fromkeys(variant_label(r["rows"][0], setting_keys) for r in results))
    tt = np.linspace(0.001, 1, 200)
    for j, lab in enumerate(labels):
        mine = [r for r in results if variant_label(r["rows"][0], setting_keys) == lab and r["profile"]]
        if not mine:
            continue
        t = np.concatenate([m["profile"]["t"] for m in mine]).astype(np.float64)
        v = np.concatenate([m["profile"]["v"] for m in mine]).astype(np.float64)
        ax.scatter(t, v, s=4, color=f"C{j % 10}", alpha=0.4, label=f"{lab}: speed")
        p = mine[0]["profile"]
        floor = p["v_creep"] if p["v_creep"] > 0 else 0.05 * p["v_max"]
        limit = p["v_max"] * phi(tt, creep_ratio=floor / p["v_max"])
        ax.plot(tt, limit, color=f"C{j % 10}", lw=1, label=f"{lab}: v_max phi(T)")
    ax.set_xlim(0, 1.02)
    ax.set_ylim(bottom=0)
    ax.set_xlabel("T of the cost grid along the path")
    ax.set_ylabel("speed [m/s]")
    ax.set_title("speed against traversability (below the terrain limit: curvature, braking)", fontsize=9)
    ax.legend(fontsize=6, loc="upper left", bbox_to_anchor=(1.0, 1.0))
    return _save(fig, path)


def plot_sweep(runs: Sequence[dict[str, Any]], setting_keys: Sequence[str], path: Path) -> Path:
    """``sweep.png``: traversal time against the first swept key (see the module text)."""
    key, rest = setting_keys[0], list(setting_keys[1:])
    scen = list(dict.fromkeys(r["scenario"] for r in runs))
    ncols = min(3, len(scen))
    nrows = math.ceil(len(scen) / ncols)
    fig, axes = _figure((4.6 * ncols + 1.8, 3.6 * nrows), ncols=ncols, nrows=nrows)
    lines = list(dict.fromkeys(variant_label(r, rest) for r in runs))
    for k, s in enumerate(scen):
        ax = axes[k // ncols, k % ncols]
        for j, lab in enumerate(lines):
            sel = [r for r in runs if r["scenario"] == s and variant_label(r, rest) == lab]
            xs = sorted({r[key] for r in sel})
            med, lo, hi = [], [], []
            for x in xs:
                times = [
                    r["time_s"] for r in sel if r[key] == x and r["path_found"] and r["time_s"] is not None
                ]
                med.append(float(np.median(times)) if times else math.nan)
                lo.append(min(times) if times else math.nan)
                hi.append(max(times) if times else math.nan)
                for fail in (r for r in sel if r[key] == x and not r["path_found"]):
                    mark = FAILURE_MARKERS.get(fail["status"], "s")
                    ax.scatter(x, 0, marker=mark, s=40, color=f"C{j % 10}", edgecolor="black", zorder=4)
            ax.plot(xs, med, "o-", color=f"C{j % 10}", ms=4, label=lab)
            ax.fill_between(xs, lo, hi, color=f"C{j % 10}", alpha=0.2)
        ax.set_xlabel(key)
        ax.set_ylabel("traversal time [s]")
        ax.set_ylim(bottom=-0.5)
        ax.set_title(s, fontsize=9)
    for k in range(len(scen), nrows * ncols):
        axes[k // ncols, k % ncols].set_visible(False)
    handles, labels = axes[0, 0].get_legend_handles_labels()
    axes[0, ncols - 1].legend(
        handles + _failure_handles(),
        labels + [h.get_label() for h in _failure_handles()],
        fontsize=7,
        loc="upper left",
        bbox_to_anchor=(1.0, 1.0),
    )
    fig.suptitle(f"traversal time against {key}: median over the seeds, band = min-max", fontsize=9)
    return _save(fig, path)


def plot_study(
    results: Sequence[dict[str, Any]], rows: Sequence[dict[str, Any]], setting_keys: Sequence[str], out: Path
) -> list[Path]:
    """Every plot of the module text into ``out``; returns the files."""
    runs = [r for r in rows if r["terrain"] == "all"]
    files = [
        plot_times(runs, setting_keys, out / "traversal_time.png"),
        plot_terrain(rows, setting_keys, out / "speed_by_terrain.png"),
        plot_speed_vs_t(results, setting_keys, out / "speed_vs_t.png"),
    ]
    if setting_keys:
        files.append(plot_sweep(runs, setting_keys, out / "sweep.png"))
    return files
