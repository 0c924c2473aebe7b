"""``trav run``: a scenario end to end (simulate, perceive, map, plan, profile, score) -> run.rrd, report.md."""

from __future__ import annotations

import argparse

from ._checks import count, plan_seed

NAME = "run"
HELP = "run a scenario end to end: scans + camera -> cost grid -> path + speed profile, scored against truth"
EXAMPLES = """
trav run                                         (the built-in 'small' with its first vehicle)
trav run water_crossing --vehicle tall -o build/water_tall --labels truth
trav run my_world.toml --vehicle my_vehicle.toml --view
"""


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "scenario", nargs="?", default="small", metavar="SCENARIO", help="built-in name or TOML (small)"
    )
    parser.add_argument(
        "-o", "--output", metavar="OUTDIR", help="output folder (build/run/<scenario>_<vehicle>)"
    )
    parser.add_argument("--vehicle", metavar="V", help="vehicle (default: the scenario's first)")
    parser.add_argument(
        "--labels",
        choices=["model", "masks", "truth", "none"],
        default="model",
        help="ground classes (model)",
    )
    parser.add_argument("--view", action="store_true", help="also stream the recording to a rerun viewer")
    parser.add_argument("--planner", default="rrtconnect", help="OMPL planner of each attempt (rrtconnect)")
    parser.add_argument(
        "--attempts", type=count, default=4, metavar="N", help="planning attempts, best kept (4)"
    )
    parser.add_argument(
        "--plan-time",
        type=float,
        default=10.0,
        metavar="S",
        help="OMPL time per attempt, s (10; BIT* uses all of it)",
    )
    parser.add_argument(
        "--seed",
        type=plan_seed,
        metavar="N",
        help="first planning seed, 1 to 2^32 - 1 (the scenario seed + 1); the attempts use N, N + 1, ...",
    )
    parser.add_argument(
        "--params", metavar="FILE.toml", help="[analysis] and [costmap] keys over the scenario's"
    )


#: The files of a run in its folder (``docs/running.md``, "Outputs"), replaced all together.
RUN_FILES = (
    "run.rrd",
    "report.md",
    "cost.png",
    "speed.png",
    "traversability.png",
    "metrics.json",
    "plan.json",
    "grid.npz",
)


def run(args: argparse.Namespace) -> int:
    import contextlib
    from pathlib import Path

    from costmap import load_params
    from perception import check_outputs
    from planner import check_planning_seeds
    from scenarios import RunParams, load_scenario, print_run_summary, run_scenario
    from scenarios._run import run_defaults_line
    from scenarios._study_tasks import staged_folder

    from .._console import err_console, say, stage_progress
    from ._batch import on_terminal
    from ._checks import check_files_in, check_places, removed_if_failed

    sc = load_scenario(args.scenario)
    # the Vehicle itself, not its name: a vehicle TOML need not be a preset or one of the scenario's
    vehicle = sc.vehicle(args.vehicle)
    if args.seed is not None:
        check_planning_seeds(args.seed, args.attempts, what=f"--seed {args.seed}")
    else:
        check_planning_seeds(
            sc.seed + 1,
            args.attempts,
            what=f"{sc.source}: key 'scenario.seed' = {sc.seed} (planning from seed + 1)",
        )
    out = args.output or f"build/run/{sc.name}_{vehicle.name}"
    inputs = [args.scenario, args.vehicle, args.params]
    check_outputs([out], [p for p in inputs if p is not None and Path(p).is_file()])
    check_places(folders=[out])
    check_files_in(out, RUN_FILES)
    params = RunParams(
        labels=args.labels,
        planner=args.planner,
        attempts=args.attempts,
        seed=args.seed,
        plan_time_s=args.plan_time,
        param_tables=load_params(args.params) if args.params else None,
    )
    say(args, run_defaults_line(sc, vehicle, chosen=args.vehicle is not None, labels=args.labels))
    con = err_console(args)
    # a progress display on a terminal only (on a pipe it ends with lines of its own: _batch.on_terminal);
    # the files are made in a staging folder and replace those of OUTDIR all together, or none
    shown = stage_progress(con) if on_terminal(args) else contextlib.nullcontext(None)
    with removed_if_failed(out), shown as progress, staged_folder(out) as folder:
        result = run_scenario(
            sc, vehicle=vehicle, out_dir=folder, params=params, view=args.view, progress=progress
        )
    print_run_summary([result], console=con)
    say(args, f"trav run: wrote {out}/run.rrd, report.md, metrics.json (open with: rerun {out}/run.rrd)")
    return 0 if result.ok else 1
