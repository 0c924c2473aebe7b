"""``trav study``: scenarios x seeds x vehicles x vehicle settings -> one tidy table (CSV, Parquet), plots."""

from __future__ import annotations

import argparse

from ._batch import add_batch_arguments, interrupted, progress, tracking
from ._checks import count, scenario_seed

NAME = "study"
DEFAULT_LABELS = "model"
HELP = "speed-adaptation study over scenarios x seeds x vehicles x vehicle settings -> tidy table + plots"
EXAMPLES = """
trav study --scenarios small rubble_field --vehicles rover tall -o build/study
trav study --scenarios small ditch_crossing --vehicles tractor --repeats 3 --labels truth -o build/tractor
trav study --scenarios small --vehicles rover --set v_max=1,1.5,2 --set h_max=0.1,0.2 -o build/sweep
trav study --scenarios small --vehicles my_vehicle.toml --seeds 1 2 3 -o build/mine
trav study --scenarios small --vehicles rover --set v_max=1,1.5,2 --resume build/sweep    (after Ctrl-C)
trav study --scenarios small --backend ray --ray-address HEAD:6379 -o build/study
"""


def _names(text: str) -> list[str]:
    return [t for t in text.replace(",", " ").split() if t]


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--scenarios", nargs="+", required=True, metavar="S", help="scenario names or TOML files"
    )
    parser.add_argument(
        "--vehicles",
        nargs="+",
        metavar="V",
        help="vehicles (names, presets or TOML files) for every scenario",
    )
    parser.add_argument("-o", "--output", metavar="DIR", help="study folder (required unless --resume)")
    parser.add_argument(
        "--resume",
        metavar="DIR",
        help="continue the study in DIR (a folder that exists): runs already finished there are kept",
    )
    seeds = parser.add_mutually_exclusive_group()
    seeds.add_argument(
        "--seeds",
        nargs="+",
        type=scenario_seed,
        metavar="N",
        help="scenario seeds, 0 to 2^32 - 2 (the scenario's own)",
    )
    seeds.add_argument(
        "--repeats", type=count, metavar="K", help="K seeds per scenario: its own and the K-1 following ones"
    )
    parser.add_argument(
        "--set",
        action="append",
        default=[],
        metavar="KEY=V1,V2",
        help="sweep a vehicle key (repeatable; the runs cross every value), e.g. --set v_max=1,1.5,2",
    )
    parser.add_argument("--workers", type=count, metavar="N", help="parallel runs (min(runs, CPUs))")
    add_batch_arguments(parser, default_labels=DEFAULT_LABELS)
    parser.add_argument("--runs", action="store_true", help="also keep every run's files in DIR/runs/")
    parser.add_argument(
        "--params", metavar="FILE.toml", help="[analysis] and [costmap] keys over each scenario's"
    )


def run(args: argparse.Namespace) -> int:
    from pathlib import Path

    from costmap import load_params
    from perception import InputError
    from scenarios import RunParams, run_study
    from scenarios._study import check_study_folder, pairs_dir
    from scenarios._sweep import parse_setting

    from .._console import say
    from ._checks import check_places

    out = args.resume or args.output
    if out is None:
        raise InputError("give -o DIR (a new study) or --resume DIR (continue one)")
    if args.resume and args.output and args.output != args.resume:
        raise InputError(f"--resume {args.resume} writes to that folder; -o {args.output} differs")
    if args.resume and not Path(args.resume).is_dir():
        what = "is a file" if Path(args.resume).exists() else "does not exist"
        raise InputError(
            f"--resume {args.resume}: {what}, there is no study to continue (a new one: -o {args.resume})"
        )
    check_places(folders=[out])
    check_study_folder(out, resume=args.resume is not None)
    scenarios = [n for s in args.scenarios for n in _names(s)]
    vehicles = [n for v in args.vehicles for n in _names(v)] if args.vehicles else None
    settings = dict(parse_setting(s) for s in args.set)
    if len(settings) != len(args.set):
        raise InputError("--set: a key is given twice (put every value in one --set KEY=V1,V2)")
    tables = load_params(args.params) if args.params else None
    done = [0, 0]
    try:
        with progress(args, "study runs") as bar:
            result = run_study(
                scenarios,
                vehicles,
                out_dir=out,
                workers=args.workers,
                params=RunParams(labels=args.labels, attempts=args.attempts, param_tables=tables),
                seeds=args.seeds,
                repeats=args.repeats,
                settings=settings,
                backend=args.backend,
                ray_address=args.ray_address,
                keep_runs=args.runs,
                resume=args.resume is not None,
                progress=tracking(bar, done),
            )
    except (KeyboardInterrupt, SystemExit) as exc:  # SystemExit: SIGTERM (scenarios.cli)
        return interrupted("study", exc, done, pairs_dir(out), f"--resume {out}")
    runs = result.run_rows
    found = sum(bool(r["path_found"]) for r in runs)
    resumed = f", {result.resumed} resumed" if result.resumed or args.resume else ""
    say(
        args,
        f"trav study: {result.runs} runs ({found} with a path{resumed}) in {result.wall_s:.1f} s on "
        f"{result.workers} {result.backend} worker(s), labels {args.labels} -> {out}/results.csv",
    )
    return 0
