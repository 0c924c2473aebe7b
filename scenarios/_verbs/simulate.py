"""``trav simulate``: run a scenario's sensors and write scans, images, poses, calibration and truth."""

from __future__ import annotations

import argparse

NAME = "simulate"
HELP = "simulate a scenario (built-in name or TOML): scans, images, masks, poses, calibration, truth"
EXAMPLES = """
trav simulate small -o build/sim/small
trav simulate my_world.toml -o build/sim/mine --format ply --no-images
trav simulate small -o build/sim/small --force    (replace a folder of another scenario)
"""


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("scenario", metavar="SCENARIO", help="built-in scenario name or a scenario TOML file")
    parser.add_argument("-o", "--output", required=True, metavar="DIR", help="output folder")
    parser.add_argument("--format", choices=["npz", "ply"], default="npz", help="scan files (npz)")
    parser.add_argument("--no-images", action="store_true", help="skip the cameras")
    parser.add_argument("--no-truth", action="store_true", help="skip the truth layers")
    parser.add_argument(
        "--force",
        action="store_true",
        help="replace DIR even when it holds something else than this scenario",
    )


def run(args: argparse.Namespace) -> int:
    from scenarios import simulate

    from .._console import say
    from ._batch import progress as progress_bar

    with progress_bar(args, "simulating") as progress:
        result = simulate(
            args.scenario,
            args.output,
            scan_format=args.format,
            images=not args.no_images,
            truth=not args.no_truth,
            force=args.force,
            progress=progress,
        )
    say(
        args,
        f"{result.out_dir}: {result.scans} scans ({result.points} points), {result.images} images, "
        f"{len(result.files['truth'])} truth grids",
    )
    return 0
