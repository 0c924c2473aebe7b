"""``trav study``: scenarios x seeds x vehicles x vehicle settings, in parallel, into one tidy table.

Every run is one :class:`StudyTask` (:mod:`._study_tasks`), run on a local process pool or Ray
(:mod:`._pool`); each finished run is saved at once in ``DIR/pairs/`` (:mod:`._pairs`), so an
interrupted study keeps what finished and ``resume=True`` (``--resume DIR``) runs only the rest. The
results are written when every run is there: ``results.csv`` (and ``results.parquet`` with
pyarrow), the tidy table of :mod:`._study_table` (one row per run and true terrain class);
``results.json`` (the rows, and each run's configuration and full metrics); the plots of
:mod:`._study_plots`. Rows come in task order whatever finishes first, so the table is
deterministic.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

from perception import InputError, Vehicle, atomic_outputs, write_json_atomic

from ._pairs import PairStore, run_pairs
from ._pool import BACKENDS, default_workers, run_tasks
from ._run import RunParams
from ._study_plots import plot_study
from ._study_table import table_columns, write_csv, write_parquet
from ._study_tasks import StudyTask, run_task, study_task, study_tasks, task_config

__all__ = [
    "BACKENDS",
    "STUDY_FILES",
    "STUDY_FORMAT",
    "StudyResult",
    "StudyTask",
    "check_study_folder",
    "run_study",
    "run_task",
    "run_tasks",
    "study_task",
    "study_tasks",
]

#: ``format`` tag of results.json.
STUDY_FORMAT = "trav-stack/study"

#: What a study writes into its folder at the end (all together), besides ``pairs/`` and ``runs/``.
STUDY_FILES = (
    "results.csv",
    "results.parquet",
    "results.json",
    "traversal_time.png",
    "speed_by_terrain.png",
    "speed_vs_t.png",
    "sweep.png",
)


@dataclass(frozen=True, kw_only=True)
class StudyResult:
    """A finished study.

    Attributes
    ----------
    rows : tuple of dict
        The tidy table (:func:`table_columns`), task order.
    columns : tuple of str
    runs : int
        Tasks of the study.
    resumed : int
        Of those, read back from an earlier, interrupted study.
    out_dir : Path or None
    backend : str
    workers : int
    wall_s : float
    files : tuple of Path
        What was written.
    """

    rows: tuple[dict[str, Any], ...]
    columns: tuple[str, ...]
    runs: int
    resumed: int
    out_dir: Path | None
    backend: str
    workers: int
    wall_s: float
    files: tuple[Path, ...] = ()

    @property
    def run_rows(self) -> tuple[dict[str, Any], ...]:
        """The rows over whole paths (``terrain = "all"``), one per run."""
        return tuple(r for r in self.rows if r["terrain"] == "all")


def pairs_dir(out_dir: str | Path) -> Path:
    """Where a study in ``out_dir`` keeps its finished runs."""
    return Path(out_dir) / "pairs"


def run_study(
    scenarios: Sequence[str],
    vehicles: Sequence[str | Vehicle] | None = None,
    *,
    out_dir: str | Path | None = None,
    params: RunParams | None = None,
    seeds: Sequence[int] | None = None,
    repeats: int | None = None,
    settings: Mapping[str, Sequence[Any]] | None = None,
    workers: int | None = None,
    backend: str = "local",
    ray_address: str | None = None,
    keep_runs: bool = False,
    resume: bool = False,
    progress: Callable[[int, int], None] | None = None,
) -> StudyResult:
    """Run every scenario x seed x vehicle x setting and write the table, results.json and the plots.

    Parameters
    ----------
    scenarios : sequence of str
        Built-in names or TOML paths.
    vehicles : sequence of str or Vehicle, optional
        Paired with every scenario: names of its vehicles, presets, vehicle TOML paths or Vehicles
        (default: each scenario's own).
    out_dir : path, optional
        Where the results go (nothing is written when None).
    params : RunParams, optional
    seeds, repeats, settings
        See :func:`study_tasks`.
    workers, backend, ray_address, progress
        See :func:`run_tasks` (``progress`` counts resumed runs as done).
    keep_runs : bool
        Also write each run's files to ``out_dir/runs/<run>/``.
    resume : bool
        Take the runs already finished in ``out_dir/pairs/`` (same configuration) instead of
        running them again.

    Returns
    -------
    StudyResult

    Raises
    ------
    InputError
        No scenario; ``keep_runs`` or ``resume`` without ``out_dir``.
    ConfigError
        A bad scenario, vehicle or setting (named).
    """
    if not scenarios:
        raise InputError("study: give at least one scenario")
    if (keep_runs or resume) and out_dir is None:
        raise InputError("study: keep_runs and resume need out_dir")
    if out_dir is not None:
        check_study_folder(out_dir, resume=resume)
    tasks = study_tasks(scenarios, vehicles, params=params, seeds=seeds, repeats=repeats, settings=settings)
    store = PairStore(pairs_dir(out_dir)) if out_dir is not None else None
    if keep_runs and store is not None:
        tasks = [replace(t, out_dir=str(Path(out_dir) / "runs" / store.path(t).stem)) for t in tasks]
    tick = time.perf_counter()
    done = run_pairs(
        tasks,
        store=store,
        resume=resume,
        progress=progress,
        workers=workers,
        backend=backend,
        ray_address=ray_address,
    )
    wall = time.perf_counter() - tick
    keys = list(settings or {})
    columns = table_columns(keys)
    rows = tuple(row for r in done.results for row in r["rows"])
    files: list[Path] = []
    if out_dir is not None:
        out = Path(out_dir)
        with atomic_outputs() as stage:  # the tables and plots appear together, or none of them
            folder = stage(out / "results.json").parent
            files += _write_results(folder, tasks, done.results, rows, columns, keys, backend, workers)
        files = [out / f.name for f in files]
    return StudyResult(
        rows=rows,
        columns=columns,
        runs=len(tasks),
        resumed=done.resumed,
        out_dir=Path(out_dir) if out_dir is not None else None,
        backend=backend,
        workers=workers or default_workers(len(tasks) - done.resumed),
        wall_s=wall,
        files=tuple(files),
    )


def check_study_folder(out_dir: str | Path, *, resume: bool) -> None:
    """InputError unless ``out_dir`` can take a study: a folder (or nothing yet, unless ``resume``:
    a study to resume is a folder that exists) in which none of :data:`STUDY_FILES` is a folder."""
    out = Path(out_dir)
    if resume and not out.exists():
        raise InputError(f"study {out}: nothing to resume, the folder does not exist")
    if out.exists() and not out.is_dir():
        raise InputError(f"study folder {out} is a file")
    for name in STUDY_FILES:
        if (out / name).is_dir():
            raise InputError(f"study output {out / name} is a folder; move it away or write elsewhere")
    for name in ("pairs", "runs"):
        if (out / name).exists() and not (out / name).is_dir():
            raise InputError(f"study folder {out / name} is a file; move it away or write elsewhere")


def _write_results(
    out: Path,
    tasks: Sequence[StudyTask],
    results: Sequence[dict[str, Any]],
    rows: tuple[dict[str, Any], ...],
    columns: tuple[str, ...],
    keys: list[str],
    backend: str,
    workers: int | None,
) -> list[Path]:
    """Write the table, results.json and the plots into ``out``; returns the files."""
    files = [write_csv(out / "results.csv", rows, columns)]
    parquet = write_parquet(out / "results.parquet", rows, columns)
    files += [parquet] if parquet is not None else []
    write_json_atomic(
        out / "results.json",
        {
            "format": STUDY_FORMAT,
            "version": 2,
            "backend": backend,
            "workers": workers,
            "columns": list(columns),
            "rows": list(rows),
            "runs": [
                {"config": task_config(t), "metrics": r["metrics"]}
                for t, r in zip(tasks, results, strict=True)
            ],
        },
    )
    files.append(out / "results.json")
    return files + list(plot_study(results, rows, keys, out))
