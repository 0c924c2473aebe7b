"""Runs that resume: every finished task of a study or a regression run saved as it ends.

A :class:`PairStore` is a folder with one JSON file per finished task (``trav-stack/study-pair``),
written atomically in the calling process the moment the task's result comes back, so an
interruption (Ctrl-C, SIGTERM, a crash, a killed node) loses only the tasks that were running. The
file holds the task's configuration (:func:`task_config`: scenario name and SHA-256 of its text,
seed, vehicle and SHA-256 of its TOML, swept settings, run parameters) and its result; its name ends
with the configuration's hash. :func:`run_pairs` with ``resume=True`` takes a task whose file is
there and whose stored configuration equals the task's as finished, and runs the others: a changed
scenario, vehicle, seed, setting or parameter is a different task, never a finished one. Without
``resume`` every task runs and its file is overwritten.

The results come back as plain JSON values (NaN and inf as None) whether run now or read back, so a
resumed study writes the same tables as an uninterrupted one.
"""

from __future__ import annotations

import json
import re
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from perception import write_json_atomic

from ._pool import run_tasks
from ._study_tasks import StudyTask, task_config, task_key

__all__ = ["PAIR_FORMAT", "PairRun", "PairStore", "plain", "run_pairs"]

#: ``format`` tag of a pair file.
PAIR_FORMAT = "trav-stack/study-pair"

_UNSAFE = re.compile(r"[^A-Za-z0-9._=+-]+")


def _default(obj: Any) -> Any:
    if hasattr(obj, "tolist"):
        return obj.tolist()
    if hasattr(obj, "item"):
        return obj.item()
    if isinstance(obj, (set, frozenset, tuple)):
        return list(obj)
    if hasattr(obj, "items"):  # MappingProxyType
        return dict(obj.items())
    raise TypeError(f"not JSON-serialisable: {type(obj).__name__}")


def plain(obj: Any) -> Any:
    """``obj`` as plain JSON values: numpy values as Python ones, NaN and inf as None."""
    return json.loads(json.dumps(obj, default=_default), parse_constant=lambda _: None)


@dataclass(frozen=True)
class PairStore:
    """A folder of finished tasks, one JSON file each (see the module text)."""

    folder: Path

    def path(self, task: StudyTask) -> Path:
        """``<scenario>_<vehicle>_seed<N>[_<key>=<value>...]_<hash16>.json`` in the folder."""
        parts = [Path(task.scenario).stem, task.vehicle_name, f"seed{task.seed}"]
        parts += [f"{k}={v}" for k, v in task.settings]
        slug = _UNSAFE.sub("-", "_".join(parts))
        return self.folder / f"{slug}_{task_key(task)[:16]}.json"

    def load(self, task: StudyTask) -> dict[str, Any] | None:
        """The saved result of ``task``, or None when it is not there, unreadable or of another
        configuration."""
        path = self.path(task)
        try:
            data = json.loads(path.read_text())
        except (OSError, UnicodeDecodeError, json.JSONDecodeError):
            return None
        if not isinstance(data, dict) or data.get("format") != PAIR_FORMAT:
            return None
        if data.get("config") != plain(task_config(task)) or not isinstance(data.get("result"), dict):
            return None
        return data["result"]

    def save(self, task: StudyTask, result: dict[str, Any]) -> Path:
        """Write ``task``'s result atomically; returns the file."""
        path = self.path(task)
        write_json_atomic(
            path, {"format": PAIR_FORMAT, "version": 1, "config": task_config(task), "result": result}
        )
        return path


@dataclass(frozen=True, kw_only=True)
class PairRun:
    """The results of :func:`run_pairs` in task order, and how many were read back."""

    results: tuple[dict[str, Any], ...]
    resumed: int


def run_pairs(
    tasks: Sequence[StudyTask],
    *,
    store: PairStore | None,
    resume: bool = False,
    progress: Callable[[int, int], None] | None = None,
    **run_kw: Any,
) -> PairRun:
    """Run the tasks (:func:`run_tasks`), saving each in ``store`` as it finishes; with ``resume``,
    the tasks already finished there are read back instead of run.

    Parameters
    ----------
    tasks : sequence of StudyTask
    store : PairStore or None
        None: nothing saved, nothing resumed.
    resume : bool
    progress : callable(done, total), optional
        ``done`` counts the resumed tasks too.
    **run_kw
        ``workers``, ``backend``, ``ray_address`` of :func:`run_tasks`.
    """
    n = len(tasks)
    results: list[dict[str, Any] | None] = [None] * n
    if store is not None and resume:
        for i, t in enumerate(tasks):
            results[i] = store.load(t)
    todo = [i for i in range(n) if results[i] is None]
    resumed = n - len(todo)
    if progress:
        progress(resumed, n)

    def on_result(j: int, res: dict[str, Any]) -> None:
        if store is not None:
            store.save(tasks[todo[j]], res)

    fresh = run_tasks(
        [tasks[i] for i in todo],
        progress=(lambda done, _total: progress(resumed + done, n)) if progress else None,
        on_result=on_result,
        **run_kw,
    )
    for j, i in enumerate(todo):
        results[i] = plain(fresh[j])
    return PairRun(results=tuple(results), resumed=resumed)  # type: ignore[arg-type]
