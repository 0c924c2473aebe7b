"""``trav study``: speed adaptation over (scenario, vehicle) pairs -> results.csv, results.json, plots."""

from __future__ import annotations

import argparse
import signal

from ._batch import add_batch_arguments

NAME = "study"
DEFAULT_LABELS = "model"
HELP = "speed-adaptation study over scenarios x vehicles (local process pool or Ray) -> CSV + plots"
EXAMPLES = """
trav study --scenarios small rubble_field --vehicles rover tall -o build/study
trav study --scenarios small --labels truth --workers 2 -o build/study --runs
trav study --scenarios small --backend ray --ray-address HEAD:6379 -o build/study
"""


def _names(text: str) -> list[str]:
    return [t for t in text.replace(",", " ").split() if t]


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--scenarios", nargs="+", required=True, metavar="S", help="scenario names or TOML files"
    )
    parser.add_argument(
        "--vehicles", nargs="+", metavar="V", help="vehicles paired with every scenario (its own)"
    )
    parser.add_argument("-o", "--output", required=True, metavar="DIR", help="study folder")
    parser.add_argument("--workers", type=int, metavar="N", help="parallel tasks (min(pairs, CPUs))")
    add_batch_arguments(parser, default_labels=DEFAULT_LABELS)
    parser.add_argument("--runs", action="store_true", help="also keep every run's files in DIR/runs/")
    parser.add_argument(
        "--params", metavar="FILE.toml", help="[analysis] and [costmap] keys over each scenario's"
    )


def _terminate(signum: int, frame: object) -> None:
    raise SystemExit(128 + signum)


def run(args: argparse.Namespace) -> int:
    from costmap import load_params
    from scenarios import RunParams, run_study

    from .._console import progress_bar, say

    scenarios = [n for s in args.scenarios for n in _names(s)]
    vehicles = [n for v in args.vehicles for n in _names(v)] if args.vehicles else None
    tables = load_params(args.params) if args.params else None
    # SIGTERM (a batch scheduler, `kill`) unwinds like Ctrl-C: the pool's workers are stopped, not
    # left to finish their tasks, and no results file is written
    previous = signal.signal(signal.SIGTERM, _terminate)
    try:
        with progress_bar(args, "study pairs") as progress:
            result = run_study(
                scenarios, vehicles, out_dir=args.output, workers=args.workers,
                params=RunParams(labels=args.labels, attempts=args.attempts, param_tables=tables),
                backend=args.backend, ray_address=args.ray_address, keep_runs=args.runs,
                progress=progress,
            )  # fmt: skip
    finally:
        signal.signal(signal.SIGTERM, previous)
    found = sum(r["path_found"] for r in result.rows)
    say(
        args,
        f"trav study: {len(result.rows)} pairs ({found} with a path) in {result.wall_s:.1f} s on "
        f"{result.workers} {result.backend} worker(s) -> {args.output}/results.csv",
    )
    return 0
