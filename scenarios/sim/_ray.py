"""The Ray backend of studies: the only module that imports ray (the optional extra ``cluster``).

``ray.init(address=...)`` joins a running cluster (``ray start --head`` on one machine, ``ray start
--address=HEAD:6379`` on the others; every node needs trav-stack installed in the same Python
environment); without an address a local instance with ``num_cpus`` CPUs is started (no dashboard)
and shut down afterwards. An instance this process had already started is reused and left running.
Each task is ``ray.remote(num_cpus=1)`` of the study's task function: the same picklable
:class:`StudyTask` as on the local pool.
"""

from __future__ import annotations

import socket
import threading
from collections.abc import Callable, Sequence
from typing import Any

from perception import InputError

__all__ = ["RAY_CONNECT_TIMEOUT_S", "run_on_ray"]

#: How long the cluster's address may take to answer (name lookup and TCP connect), s. Ray itself
#: waits minutes for an unreachable head node, retrying.
RAY_CONNECT_TIMEOUT_S = 5.0


def _check_reachable(address: str, timeout_s: float = RAY_CONNECT_TIMEOUT_S) -> None:
    """InputError unless ``HOST:PORT`` (or ``ray://HOST:PORT``) accepts a TCP connection within
    ``timeout_s``; other forms (``auto``) are left to Ray, which rejects bad ones at once."""
    rest = address.split("://", 1)[-1]
    host, _, port = rest.rpartition(":")
    if not host or not port.isdigit():
        return
    outcome: dict[str, object] = {}

    def probe() -> None:  # in a thread: the name lookup has no timeout of its own
        try:
            with socket.create_connection((host.strip("[]"), int(port)), timeout=timeout_s):
                outcome["ok"] = True
        except (OSError, ValueError) as exc:
            outcome["error"] = exc

    thread = threading.Thread(target=probe, name="ray-address-probe", daemon=True)
    thread.start()
    thread.join(timeout_s + 1.0)
    if "ok" not in outcome:
        why = outcome.get("error") or "no answer"
        raise InputError(
            f"ray: cannot reach the cluster at {address} within {timeout_s:g} s ({' '.join(str(why).split())})"
        )


def _import_ray() -> Any:
    try:
        import ray
    except ImportError:
        raise InputError(
            "the ray backend needs the optional extra 'cluster' (pip install 'trav-stack[cluster]')"
        ) from None
    return ray


def run_on_ray(
    fn: Callable[[Any], dict[str, Any]],
    tasks: Sequence[Any],
    *,
    address: str | None = None,
    num_cpus: int = 2,
    progress: Callable[[int, int], None] | None = None,
    on_result: Callable[[int, dict[str, Any]], None] | None = None,
) -> list[dict[str, Any]]:
    """Run ``fn(task)`` for every task as Ray tasks; results in task order.

    Parameters
    ----------
    fn : callable
        A module-level function (importable on the workers).
    tasks : sequence
        Picklable arguments, one per task.
    address : str, optional
        Cluster address (``"auto"``, ``"HOST:6379"``, ``"ray://HOST:10001"``); None: a local instance.
    num_cpus : int
        CPUs of the local instance (ignored with an address).
    progress : callable(done, total), optional
    on_result : callable(index, result), optional
        Called in this process as each task finishes.

    Raises
    ------
    InputError
        Ray not installed, or the cluster cannot be reached.
    """
    if address:
        _check_reachable(address)
    ray = _import_ray()
    started = False
    if not ray.is_initialized():
        try:
            if address:
                ray.init(address=address, log_to_driver=False)
            else:
                ray.init(num_cpus=num_cpus, include_dashboard=False, log_to_driver=False)
        except (ConnectionError, RuntimeError, ValueError) as exc:
            raise InputError(
                f"ray: cannot start or reach the cluster at {address or 'local'}: {exc}"
            ) from None
        started = True
    try:
        remote = ray.remote(num_cpus=1)(fn)
        refs = [remote.remote(t) for t in tasks]
        index = {ref: i for i, ref in enumerate(refs)}
        results: list[dict[str, Any] | None] = [None] * len(refs)
        pending = list(refs)
        while pending:
            ready, pending = ray.wait(pending, num_returns=1)
            for ref in ready:
                results[index[ref]] = ray.get(ref)
                if on_result:
                    on_result(index[ref], results[index[ref]])
            if progress:
                progress(len(refs) - len(pending), len(refs))
        return results  # type: ignore[return-value]
    finally:
        if started:
            ray.shutdown()
