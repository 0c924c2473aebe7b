"""What ``trav study`` and ``trav regress`` share: how each run is made, and stopping cleanly."""

from __future__ import annotations

import argparse
import contextlib
import signal
import sys
from collections.abc import Callable, Iterator
from pathlib import Path


def add_batch_arguments(parser: argparse.ArgumentParser, *, default_labels: str) -> None:
    """``--backend``, ``--ray-address``, ``--labels`` (default ``default_labels``) and ``--attempts``."""
    parser.add_argument(
        "--backend", choices=["local", "ray"], default="local", help="process pool or Ray (local)"
    )
    parser.add_argument(
        "--ray-address", metavar="ADDR", help="Ray cluster address (default: a local instance)"
    )
    parser.add_argument(
        "--labels",
        choices=["model", "truth", "none"],
        default=default_labels,
        help=f"ground classes ({default_labels})",
    )
    parser.add_argument(
        "--attempts", type=int, default=4, metavar="N", help="planning attempts per pair, best kept (4)"
    )


def terminate_on_sigterm(signum: int, frame: object) -> None:
    """SIGTERM handler: unwind like Ctrl-C (a batch scheduler, ``kill``), exit code 128 + signum."""
    raise SystemExit(128 + signum)


@contextlib.contextmanager
def batch_progress(description: str) -> Iterator[tuple[Callable[[int, int], None], list[int]]]:
    """A progress bar and SIGTERM turned into ``SystemExit`` (unwinding like Ctrl-C) while the runs go;
    yields ``progress(done, total)`` and the list ``[done, total]`` it keeps up to date."""
    from rich.progress import Progress

    done = [0, 0]
    previous = signal.signal(signal.SIGTERM, terminate_on_sigterm)
    try:
        with Progress() as bar:
            task = bar.add_task(description, total=None)

            def progress(finished: int, total: int) -> None:
                done[:] = [finished, total]
                bar.update(task, completed=finished, total=total)

            yield progress, done
    finally:
        signal.signal(signal.SIGTERM, previous)


def interrupted(verb: str, exc: BaseException, done: list[int], where: Path, resume: str) -> int:
    """Say what an interrupted run kept and how to continue it; returns the exit code (130 Ctrl-C,
    128 + signal number for SIGTERM). The runs kept are the files in ``where`` (saved as each
    finished); ``done`` gives the total of this run."""
    code = exc.code if isinstance(exc, SystemExit) and isinstance(exc.code, int) else 128 + signal.SIGINT
    kept = len(list(where.glob("*.json"))) if where.is_dir() else 0
    of = f" (of {done[1]})" if done[1] else ""
    print(
        f"trav {verb}: interrupted; {kept} finished run(s){of} kept in {where}/ "
        f"(continue with the same arguments and {resume})",
        file=sys.stderr,
    )
    return code
