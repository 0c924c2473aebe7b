"""What ``trav study`` and ``trav regress`` share: how each run is made, and stopping cleanly."""

from __future__ import annotations

import argparse
import signal
import sys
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


def interrupted(verb: str, exc: BaseException, done: list[int], where: Path, resume: str) -> int:
    """Say what an interrupted run kept and how to continue it; returns the exit code (130 Ctrl-C,
    128 + signal number for SIGTERM)."""
    code = exc.code if isinstance(exc, SystemExit) and isinstance(exc.code, int) else 128 + signal.SIGINT
    finished, total = done
    of = f" of {total}" if total else ""
    print(
        f"trav {verb}: interrupted; {finished}{of} finished run(s) kept in {where}/ "
        f"(continue with the same arguments and {resume})",
        file=sys.stderr,
    )
    return code
