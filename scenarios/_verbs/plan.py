"""``trav plan``: plan a speed-limited path over a cost grid and write PLAN.json."""

from __future__ import annotations

import argparse
import math

from ._checks import check_places, check_suffix, plan_seed

NAME = "plan"
HELP = "plan a path over a cost grid (OMPL) with a terrain-aware speed profile (Ruckig) -> PLAN.json"
EXAMPLES = """
trav plan grid.npz --vehicle rover --start 1,5 --goal 11,5 -o plan.json
trav plan grid.npz --vehicle tractor --start=-3,1,0 --goal 20,4,1.57 -o plan.json --time 5 --seed 7
trav plan grid.npz --vehicle rover --start 1,5 --goal 11,5 -o plan.json --unknown-cost 3 --tolerance 0.5 --png plan.png
"""

#: plan()'s argument names in its messages -> this verb's options.
_FLAGS = {"unknown_cost": "--unknown-cost", "tolerance_m": "--tolerance"}

#: Largest |yaw| taken, rad: 100 turns (planner._validate.MAX_YAW_RAD). Any finite angle could be
#: wrapped, but far out a float has lost the angle's precision (1e300 rad holds no angle at all).
MAX_YAW_RAD = 200 * math.pi


def _pose(text: str) -> tuple[float, ...]:
    try:
        values = tuple(float(v) for v in text.split(","))
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected X,Y or X,Y,YAW (m, m, rad), got {text!r}") from None
    if len(values) not in (2, 3):
        raise argparse.ArgumentTypeError(f"expected X,Y or X,Y,YAW (m, m, rad), got {text!r}")
    if len(values) == 3 and not abs(values[2]) <= MAX_YAW_RAD:
        raise argparse.ArgumentTypeError(
            f"the yaw must be a finite angle within +-{MAX_YAW_RAD:.1f} rad (100 turns), got {values[2]:g}"
        )
    return values


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("grid", metavar="GRID.npz", help="cost grid written by 'trav costmap'")
    parser.add_argument("--vehicle", required=True, help="preset name or vehicle TOML file")
    parser.add_argument(
        "--start",
        required=True,
        type=_pose,
        metavar="X,Y[,YAW]",
        help="start, m (yaw rad); --start=-3,1 for x < 0",
    )
    parser.add_argument("--goal", required=True, type=_pose, metavar="X,Y[,YAW]", help="goal, m (yaw rad)")
    parser.add_argument("-o", "--output", required=True, metavar="PLAN.json", help="where to write the plan")
    parser.add_argument(
        "--time", type=float, default=1.0, metavar="S", help="OMPL's most planning time, s (1.0)"
    )
    parser.add_argument("--planner", default="bitstar", help="OMPL planner (bitstar)")
    parser.add_argument(
        "--seed", type=plan_seed, default=None, help="seed of OMPL's random numbers, 1 to 2^32 - 1"
    )
    parser.add_argument(
        "--unknown-cost",
        type=float,
        default=None,
        metavar="C",
        help="cost per metre (>= 1) of unknown cells, which are then traversable (default: not)",
    )
    parser.add_argument(
        "--tolerance",
        type=float,
        default=0.0,
        metavar="M",
        help="move a start or goal where the vehicle cannot stand, or an unreachable goal, to the "
        "nearest valid cell within M metres (0)",
    )
    parser.add_argument(
        "--png", metavar="PLAN.png", help="also a picture of the cost grid, the path and the body"
    )


def run(args: argparse.Namespace) -> int:
    from pathlib import Path

    from costmap import load_grid
    from perception import InputError, atomic_outputs, check_outputs, load_vehicle
    from planner import plan, save_plan, save_plan_png

    from .._console import say

    check_suffix("plan output", args.output, ".json")
    check_suffix("--png", args.png, ".png")
    check_outputs(
        [args.output, args.png], [args.grid, args.vehicle if Path(args.vehicle).is_file() else None]
    )
    check_places([args.output, args.png])
    grid = load_grid(args.grid)
    vehicle = load_vehicle(args.vehicle)
    try:
        result = plan(
            grid,
            args.start,
            args.goal,
            vehicle=vehicle,
            time_limit_s=args.time,
            planner=args.planner,
            seed=args.seed,
            unknown_cost=args.unknown_cost,
            tolerance_m=args.tolerance,
        )
    except InputError as exc:  # name the options as this verb spells them
        text = str(exc).replace("pass unknown_cost", "pass --unknown-cost C")
        for name, flag in _FLAGS.items():
            text = text.replace(name, flag)
        raise InputError(text) from None
    with atomic_outputs() as stage:  # the plan and its picture appear together, or neither
        save_plan(stage(args.output), result)
        if args.png is not None:
            save_plan_png(stage(args.png), grid, result, vehicle=vehicle)
    for name, snap in result.statistics.get("snapped", {}).items():
        x, y = snap["used"]
        say(args, f"trav plan: {name} moved {snap['distance_m']:.2f} m to ({x:g}, {y:g}) (--tolerance)")
    if not result.ok:
        say(args, f"trav plan: {result.status.value}: {result.reason} (written to {args.output})")
        return 1
    prof = result.profile
    yardstick = "optimum" if prof.statistics.get("optimum", "").startswith("jerk") else "LP bound"
    say(
        args,
        f"trav plan: {result.length_m:.2f} m, cost {result.cost:.2f}, {result.traversal_time_s:.1f} s "
        f"({prof.time_ratio:.3f} x the {yardstick}) -> {args.output}",
    )
    return 0
