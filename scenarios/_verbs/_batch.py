"""The options ``trav study`` and ``trav regress`` share: where the runs go and how each is run."""

from __future__ import annotations

import argparse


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
