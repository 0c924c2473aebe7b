"""``trav study``: speed adaptation over (scenario, vehicle) pairs, in parallel, as CSV, JSON and plots.

Every pair is one :class:`StudyTask` (picklable: names and a frozen :class:`RunParams`), run by
:func:`run_task` -- :func:`run_scenario` without files -- on a local process pool
(``concurrent.futures`` with the ``forkserver`` context where the platform has it, else ``spawn``:
no forked copies of onnxruntime or OMPL state) or, with ``backend="ray"``, as Ray tasks
(:mod:`._ray`). The rows come back in task order whatever the completion order, so the CSV is
deterministic.

Outputs in the study folder: ``results.csv`` (one row per pair, :data:`COLUMNS`), ``results.json``
(the rows plus each run's full metrics), ``traversal_time.png`` (traversal time per scenario and
vehicle) and ``speed_vs_t.png`` (speed and limit against the grid's T along every path, with each
vehicle's terrain limit ``v_max phi(T)``).
"""

from __future__ import annotations

import csv
import io
import math
import multiprocessing
import os
import time
from collections.abc import Callable, Sequence
from concurrent.futures import ProcessPoolExecutor, as_completed
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from perception import InputError, atomic_path, load_vehicle, write_json_atomic, write_text_atomic

from ._run import RunParams, run_scenario
from .sim._scenario import load_scenario

__all__ = [
    "BACKENDS",
    "COLUMNS",
    "StudyResult",
    "StudyTask",
    "run_study",
    "run_task",
    "run_tasks",
    "study_tasks",
]

#: Where the tasks run.
BACKENDS = ("local", "ray")

#: Columns of results.csv.
COLUMNS = (
    "scenario", "vehicle", "labels", "path_found", "status", "length_m", "traversal_time_s",
    "mean_speed_mps", "max_speed_mps", "min_traversability", "safety_violations", "optimum_time_s",
    "time_ratio", "lp_bound_time_s", "lethal_recall", "false_lethal_rate", "expectations_ok", "failures", "wall_s",
)  # fmt: skip

_PROFILE_SAMPLES = 200  # per path, for the speed-vs-T plot


@dataclass(frozen=True)
class StudyTask:
    """One (scenario, vehicle) pair: a built-in scenario name or TOML path, a vehicle name, the run's params."""

    scenario: str
    vehicle: str
    params: RunParams = field(default_factory=RunParams)
    out_dir: str | None = None


@dataclass(frozen=True)
class StudyResult:
    """A finished study: the rows (task order), where they went and how they ran."""

    rows: tuple[dict[str, Any], ...]
    out_dir: Path | None
    backend: str
    workers: int
    wall_s: float
    files: tuple[Path, ...] = ()


def run_task(task: StudyTask) -> dict[str, Any]:
    """Run one pair; returns its row (:data:`COLUMNS`), ``metrics`` and a sampled ``profile``."""
    tick = time.perf_counter()
    sc = load_scenario(task.scenario)
    own = task.vehicle in [v.name for v in sc.vehicles]
    r = run_scenario(sc, vehicle=task.vehicle, out_dir=task.out_dir, params=task.params)
    pm = r.metrics["plan"]
    row: dict[str, Any] = {
        "scenario": r.scenario,
        "vehicle": r.vehicle,
        "labels": r.labels,
        "path_found": r.plan.ok,
        "status": pm["status"],
        **{
            k: pm[k]
            for k in ("length_m", "traversal_time_s", "mean_speed_mps", "max_speed_mps", "min_traversability")
        },
        "safety_violations": r.safety.violations if r.safety is not None else None,
        **{k: pm[k] for k in ("optimum_time_s", "time_ratio", "lp_bound_time_s")},
        "lethal_recall": r.scores.lethal_recall,
        "false_lethal_rate": r.scores.false_lethal_rate,
        # a vehicle the scenario was not written for has no expectations of its own
        "expectations_ok": r.ok if own else None,
        "failures": "; ".join(r.failures) if own else "",
        "wall_s": round(time.perf_counter() - tick, 2),
    }
    profile = None
    if r.plan.ok and r.limits is not None:
        prof = r.plan.profile
        k = np.unique(np.linspace(0, len(prof.s) - 1, min(_PROFILE_SAMPLES, len(prof.s))).round().astype(int))
        zone = np.clip(
            np.searchsorted(r.limits.boundaries_m, prof.s[k], side="right") - 1,
            0,
            len(r.limits.limit_mps) - 1,
        )
        profile = {"s": prof.s[k].tolist(), "v": prof.v[k].tolist(), "v_limit": prof.v_limit[k].tolist(),
                   "t": r.limits.traversability[zone].tolist()}  # fmt: skip
    return {"row": row, "metrics": dict(r.metrics), "profile": profile}


def study_tasks(
    scenarios: Sequence[str], vehicles: Sequence[str] | None = None, *, params: RunParams | None = None
) -> list[StudyTask]:
    """The pairs of a study: every scenario with ``vehicles`` (default: each scenario's own vehicles)."""
    params = (params or RunParams()).validate()
    tasks = []
    for name in scenarios:
        sc = load_scenario(name)  # fail early, naming the bad scenario
        names = list(vehicles) if vehicles else [v.name for v in sc.vehicles]
        for v in names:
            load_vehicle(sc.vehicle(v))  # a bad vehicle name fails here, before any work
            tasks.append(StudyTask(str(name), v, params))
    return tasks


def _context() -> multiprocessing.context.BaseContext:
    methods = multiprocessing.get_all_start_methods()
    return multiprocessing.get_context("forkserver" if "forkserver" in methods else "spawn")


def run_tasks(
    tasks: Sequence[StudyTask],
    *,
    workers: int | None = None,
    backend: str = "local",
    ray_address: str | None = None,
    progress: Callable[[int, int], None] | None = None,
) -> list[dict[str, Any]]:
    """Run tasks in parallel; results in task order.

    Parameters
    ----------
    tasks : sequence of StudyTask
    workers : int, optional
        Processes (local) or CPUs of a local Ray instance; default ``min(len(tasks), os.cpu_count())``.
        ``workers=1`` with the local backend runs in this process.
    backend : {"local", "ray"}
    ray_address : str, optional
        A Ray cluster (``ray.init(address=...)``); None starts a local instance.
    progress : callable(done, total), optional
    """
    if backend not in BACKENDS:
        raise InputError(f"backend must be one of {', '.join(BACKENDS)}, got {backend!r}")
    if workers is not None and (not isinstance(workers, int) or workers < 1):
        raise InputError(f"workers must be an integer >= 1, got {workers!r}")
    if ray_address is not None and backend != "ray":
        raise InputError("ray_address needs backend 'ray'")
    n = len(tasks)
    workers = workers or max(1, min(n, os.cpu_count() or 1))
    if backend == "ray":
        from .sim._ray import run_on_ray

        return run_on_ray(run_task, list(tasks), address=ray_address, num_cpus=workers, progress=progress)
    results: list[dict[str, Any] | None] = [None] * n
    if workers == 1:
        for i, t in enumerate(tasks):
            results[i] = run_task(t)
            if progress:
                progress(i + 1, n)
        return results  # type: ignore[return-value]
    pool = ProcessPoolExecutor(max_workers=workers, mp_context=_context())
    try:
        futures = {pool.submit(run_task, t): i for i, t in enumerate(tasks)}
        for done, fut in enumerate(as_completed(futures), start=1):
            results[futures[fut]] = fut.result()
            if progress:
                progress(done, n)
    except BaseException:
        # interrupted (Ctrl-C, SIGTERM turned into SystemExit by `trav`) or a task failed: stop the
        # workers now instead of letting them finish their tasks (the executor has no public way)
        procs = list((getattr(pool, "_processes", None) or {}).values())  # shutdown() forgets them
        pool.shutdown(wait=False, cancel_futures=True)
        for proc in procs:
            proc.terminate()
        raise
    pool.shutdown(wait=True)
    return results  # type: ignore[return-value]


def _csv(rows: Sequence[dict[str, Any]]) -> str:
    buf = io.StringIO()
    w = csv.DictWriter(buf, fieldnames=COLUMNS, lineterminator="\n")
    w.writeheader()
    for row in rows:
        w.writerow(
            {
                k: ("" if v is None or (isinstance(v, float) and not math.isfinite(v)) else v)
                for k, v in row.items()
            }
        )
    return buf.getvalue()


def _plot_times(rows: Sequence[dict[str, Any]], path: Path) -> None:
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    scen = list(dict.fromkeys(r["scenario"] for r in rows))
    vehs = list(dict.fromkeys(r["vehicle"] for r in rows))
    fig = Figure(figsize=(min(12.0, 3.0 + 1.0 * len(scen)), 4.2), dpi=110)
    FigureCanvasAgg(fig)
    ax = fig.add_subplot()
    width = 0.8 / max(len(vehs), 1)
    for j, v in enumerate(vehs):
        for i, s in enumerate(scen):
            row = next((r for r in rows if r["scenario"] == s and r["vehicle"] == v), None)
            if row is None:
                continue
            x = i - 0.4 + (j + 0.5) * width
            if row["path_found"]:
                ax.bar(x, row["traversal_time_s"], width, color=f"C{j}", label=v if i == 0 else None)
            else:
                ax.text(x, 0.5, "no path", rotation=90, ha="center", va="bottom", fontsize=7, color=f"C{j}")
    ax.set_xticks(range(len(scen)), scen, rotation=20, ha="right", fontsize=8)
    ax.set_ylabel("traversal time [s]")
    ax.set_title("traversal time per scenario and vehicle (Ruckig profile)", fontsize=9)
    handles = [ax.bar(0, 0, color=f"C{j}", label=v) for j, v in enumerate(vehs)]
    ax.legend(handles=handles, labels=vehs, fontsize=7)
    fig.tight_layout()
    with atomic_path(path) as tmp:
        fig.savefig(tmp, format="png")


def _plot_speed_vs_t(results: Sequence[dict[str, Any]], path: Path) -> None:
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    from planner import phi

    fig = Figure(figsize=(6.5, 4.5), dpi=110)
    FigureCanvasAgg(fig)
    ax = fig.add_subplot()
    vehs = list(dict.fromkeys(r["row"]["vehicle"] for r in results))
    tt = np.linspace(0.001, 1, 200)
    for j, v in enumerate(vehs):
        pts = [r["profile"] for r in results if r["row"]["vehicle"] == v and r["profile"]]
        if pts:
            t = np.concatenate([p["t"] for p in pts])
            ax.scatter(
                t, np.concatenate([p["v"] for p in pts]), s=5, color=f"C{j}", alpha=0.5, label=f"{v}: speed"
            )
        veh = load_vehicle(v)
        floor = veh.v_creep if veh.v_creep > 0 else 0.05 * veh.v_max
        ax.plot(
            tt,
            veh.v_max * phi(tt, creep_ratio=floor / veh.v_max),
            color=f"C{j}",
            lw=1,
            label=f"{v}: v_max phi(T)",
        )
    ax.set_xlim(0, 1.02)
    ax.set_xlabel("T of the cost grid along the path")
    ax.set_ylabel("speed [m/s]")
    ax.set_title("speed against traversability (below the terrain limit: curvature, braking)", fontsize=9)
    ax.legend(fontsize=7, loc="upper left")
    fig.tight_layout()
    with atomic_path(path) as tmp:
        fig.savefig(tmp, format="png")


def run_study(
    scenarios: Sequence[str],
    vehicles: Sequence[str] | None = None,
    *,
    out_dir: str | Path | None = None,
    params: RunParams | None = None,
    workers: int | None = None,
    backend: str = "local",
    ray_address: str | None = None,
    keep_runs: bool = False,
    progress: Callable[[int, int], None] | None = None,
) -> StudyResult:
    """Run every (scenario, vehicle) pair and write results.csv, results.json and two plots.

    Parameters
    ----------
    scenarios : sequence of str
        Built-in names or TOML paths.
    vehicles : sequence of str, optional
        Vehicles paired with every scenario (default: each scenario's own).
    out_dir : path, optional
        Where the results go (nothing is written when None).
    params : RunParams, optional
    workers, backend, ray_address, progress
        See :func:`run_tasks`.
    keep_runs : bool
        Also write each run's files to ``out_dir/runs/<scenario>_<vehicle>/``.

    Returns
    -------
    StudyResult
    """
    if not scenarios:
        raise InputError("study: give at least one scenario")
    if keep_runs and out_dir is None:
        raise InputError("study: keep_runs needs out_dir")
    tasks = study_tasks(scenarios, vehicles, params=params)
    if keep_runs:
        tasks = [
            StudyTask(
                t.scenario,
                t.vehicle,
                t.params,
                str(Path(out_dir) / "runs" / f"{Path(t.scenario).stem}_{t.vehicle}"),
            )
            for t in tasks
        ]
    tick = time.perf_counter()
    results = run_tasks(tasks, workers=workers, backend=backend, ray_address=ray_address, progress=progress)
    wall = time.perf_counter() - tick
    rows = tuple(r["row"] for r in results)
    files: list[Path] = []
    if out_dir is not None:
        out = Path(out_dir)
        write_text_atomic(out / "results.csv", _csv(rows))
        write_json_atomic(out / "results.json", {
            "format": "trav-stack/study", "version": 1, "backend": backend, "workers": workers,
            "rows": list(rows), "runs": [r["metrics"] for r in results],
        })  # fmt: skip
        _plot_times(rows, out / "traversal_time.png")
        _plot_speed_vs_t(results, out / "speed_vs_t.png")
        files = [out / n for n in ("results.csv", "results.json", "traversal_time.png", "speed_vs_t.png")]
    n_workers = workers or max(1, min(len(tasks), os.cpu_count() or 1))
    return StudyResult(
        rows, Path(out_dir) if out_dir is not None else None, backend, n_workers, wall, tuple(files)
    )
