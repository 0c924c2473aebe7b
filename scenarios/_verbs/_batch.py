"""What ``trav study`` and ``trav regress`` share: how each run is made, and stopping cleanly; and
the progress bar of the verbs that run long (also ``trav simulate``, ``trav run``)."""

from __future__ import annotations

import argparse
import contextlib
import signal
import sys
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

from ._checks import count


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
        choices=["model", "masks", "truth", "none"],
        default=default_labels,
        help=f"ground classes ({default_labels})",
    )
    parser.add_argument(
        "--attempts", type=count, default=4, metavar="N", help="planning attempts per pair, best kept (4)"
    )


def on_terminal(args: argparse.Namespace) -> bool:
    """Whether a progress display goes to a terminal (stderr one, and not ``-q``). On a pipe or a
    file there is none: rich's Progress ends there with an empty line (its ``stop`` prints one when
    the console is not interactive), which would come before every summary and every error line."""
    from .._console import err_console

    return not getattr(args, "quiet", False) and err_console(args).is_interactive


@contextlib.contextmanager
def progress(args: argparse.Namespace, description: str) -> Iterator[Callable[[int, int], None]]:
    """``progress(done, total)``: a progress bar on a terminal (``_console.progress_bar``), nothing
    elsewhere (:func:`on_terminal`)."""
    if not on_terminal(args):
        yield _nothing
        return
    from .._console import progress_bar

    with progress_bar(args, description) as bar:
        yield bar


def _nothing(*_: Any) -> None:
    return None


def tracking(progress: Callable[[int, int], None], done: list[int]) -> Callable[[int, int], None]:
    """``progress`` that also keeps ``done`` = [finished, total] up to date (for :func:`interrupted`)."""

    def update(finished: int, total: int) -> None:
        done[:] = [finished, total]
        progress(finished, total)

    return update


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
