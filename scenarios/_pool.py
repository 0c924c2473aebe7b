"""Where a study's tasks run: a local process pool, this process, or Ray; results in task order.

The local pool is ``concurrent.futures.ProcessPoolExecutor`` with the ``forkserver`` context where
the platform has it, else ``spawn`` (no forked copies of onnxruntime or OMPL state). ``on_result``
is called in this process as each task finishes (completion order), so a caller can save every
finished task at once (:mod:`._pairs`). Interrupted (Ctrl-C, SIGTERM turned into ``SystemExit`` by
the verb) or when a task fails, the queued tasks are cancelled and the running workers terminated,
not left to finish their tasks; what ``on_result`` saw is all that finished.
"""

from __future__ import annotations

import multiprocessing
import os
from collections.abc import Callable, Sequence
from concurrent.futures import ProcessPoolExecutor, as_completed
from typing import Any

from perception import InputError

__all__ = ["BACKENDS", "default_workers", "run_tasks"]

#: Where the tasks run.
BACKENDS = ("local", "ray")

OnResult = Callable[[int, dict[str, Any]], None]


def default_workers(n_tasks: int) -> int:
    """``min(n_tasks, os.cpu_count())``, at least 1."""
    return max(1, min(n_tasks, os.cpu_count() or 1))


def _context() -> multiprocessing.context.BaseContext:
    methods = multiprocessing.get_all_start_methods()
    return multiprocessing.get_context("forkserver" if "forkserver" in methods else "spawn")


def run_tasks(
    tasks: Sequence[Any],
    *,
    workers: int | None = None,
    backend: str = "local",
    ray_address: str | None = None,
    progress: Callable[[int, int], None] | None = None,
    on_result: OnResult | None = None,
    fn: Callable[[Any], dict[str, Any]] | None = None,
) -> list[dict[str, Any]]:
    """Run tasks in parallel; results in task order.

    Parameters
    ----------
    tasks : sequence of StudyTask
    workers : int, optional
        Processes (local) or CPUs of a local Ray instance; default :func:`default_workers`.
        ``workers=1`` with the local backend runs in this process.
    backend : {"local", "ray"}
    ray_address : str, optional
        A Ray cluster (``ray.init(address=...)``); None starts a local instance.
    progress : callable(done, total), optional
    on_result : callable(index, result), optional
        Called in this process as each task finishes.
    fn : callable(task) -> dict, optional
        A module-level function run per task (default :func:`run_task`).
    """
    if backend not in BACKENDS:
        raise InputError(f"backend must be one of {', '.join(BACKENDS)}, got {backend!r}")
    if workers is not None and (not isinstance(workers, int) or isinstance(workers, bool) or workers < 1):
        raise InputError(f"workers must be an integer >= 1, got {workers!r}")
    if ray_address is not None and backend != "ray":
        raise InputError("ray_address needs backend 'ray'")
    if fn is None:
        from ._study_tasks import run_task

        fn = run_task
    n = len(tasks)
    workers = workers or default_workers(n)
    if n == 0:
        return []
    if backend == "ray":
        from .sim._ray import run_on_ray

        return run_on_ray(
            fn, list(tasks), address=ray_address, num_cpus=workers, progress=progress, on_result=on_result
        )
    results: list[dict[str, Any] | None] = [None] * n

    def finished(i: int, res: dict[str, Any], done: int) -> None:
        results[i] = res
        if on_result:
            on_result(i, res)
        if progress:
            progress(done, n)

    if workers == 1:
        for i, t in enumerate(tasks):
            finished(i, fn(t), i + 1)
        return results  # type: ignore[return-value]
    pool = ProcessPoolExecutor(max_workers=workers, mp_context=_context())
    try:
        futures = {pool.submit(fn, t): i for i, t in enumerate(tasks)}
        for done, fut in enumerate(as_completed(futures), start=1):
            finished(futures[fut], fut.result(), done)
    except BaseException:
        # stop the workers now instead of letting them finish their tasks (the executor has no
        # public way to)
        procs = list((getattr(pool, "_processes", None) or {}).values())  # shutdown() forgets them
        pool.shutdown(wait=False, cancel_futures=True)
        for proc in procs:
            proc.terminate()
        raise
    pool.shutdown(wait=True)
    return results  # type: ignore[return-value]
