"""``trav eval``: fuse a scenario's simulated scans with the perception and score it against the truth."""

from __future__ import annotations

import argparse

NAME = "eval"
HELP = "score the perception on a scenario: lethal recall, false-lethal rate, T/slope/free-height MAE"
EXAMPLES = """
trav eval small                                  (scores of every vehicle -> small.eval.json)
trav eval rubble_field --vehicle rover --classes none -o rubble.json
trav eval my_world.toml --vehicle my_vehicle.toml --range-noise 0.03 --outliers 0.01
"""


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("scenario", metavar="SCENARIO", help="built-in scenario name or a scenario TOML file")
    parser.add_argument(
        "--vehicle", action="append", metavar="V", help="vehicle (repeatable; default: all of the scenario)"
    )
    parser.add_argument(
        "-o", "--output", metavar="OUT.json", help="scores as JSON (default: <scenario>.eval.json)"
    )
    parser.add_argument(
        "--classes", choices=["truth", "none"], help="per-point classes for the analysis (scenario's)"
    )
    parser.add_argument(
        "--range-noise", type=float, metavar="M", help="override the LiDAR's range noise sigma, m"
    )
    parser.add_argument(
        "--outliers", type=float, metavar="RATE", help="override the LiDAR's outlier rate (0-1)"
    )
    parser.add_argument(
        "--params", metavar="FILE.toml", help="[analysis] and [costmap] keys over the scenario's"
    )


def run(args: argparse.Namespace) -> int:
    from dataclasses import replace
    from pathlib import Path

    from costmap import load_params
    from perception import InputError, check_outputs, write_json_atomic
    from scenarios import evaluate, load_scenario, print_report

    from .._console import err_console, say
    from ._checks import check_places, check_suffix

    sc = load_scenario(args.scenario)
    lidar = sc.rig.lidar
    if args.range_noise is not None or args.outliers is not None:
        noise = lidar.range_noise_m if args.range_noise is None else args.range_noise
        rate = lidar.outlier_rate if args.outliers is None else args.outliers
        if not (0 <= noise <= 1 and 0 <= rate < 1):
            raise InputError(
                f"--range-noise must be in [0, 1] m and --outliers in [0, 1), got {noise}, {rate}"
            )
        lidar = replace(lidar, range_noise_m=noise, outlier_rate=rate)
    out = args.output or f"{sc.name}.eval.json"
    check_suffix("scores output", out, ".json")
    inputs = [args.scenario, args.params, *(args.vehicle or [])]
    check_outputs([out], [p for p in inputs if p is not None and Path(p).is_file()])
    check_places([out])
    tables = load_params(args.params) if args.params else None
    report = evaluate(sc, vehicles=args.vehicle, lidar=lidar, classes=args.classes, params=tables)
    print_report(report, console=err_console(args))
    write_json_atomic(out, report.to_dict())
    say(args, f"scores written to {out}")
    return 0 if report.ok else 1
