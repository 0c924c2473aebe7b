"""``trav simulate``: run a scenario's sensors and write scans, images, poses, calibration and truth."""

from __future__ import annotations

import argparse

NAME = "simulate"
HELP = "simulate a scenario (built-in name or TOML): scans, images, masks, poses, calibration, truth"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("scenario", metavar="SCENARIO", help="built-in scenario name or a scenario TOML file")
    parser.add_argument("-o", "--output", required=True, metavar="DIR", help="output folder")
    parser.add_argument("--format", choices=["npz", "ply"], default="npz", help="scan files (npz)")
    parser.add_argument("--no-images", action="store_true", help="skip the cameras")
    parser.add_argument("--no-truth", action="store_true", help="skip the truth layers")


def run(args: argparse.Namespace) -> int:
    from rich.progress import Progress

    from scenarios import simulate

    with Progress(transient=True) as bar:
        task = bar.add_task("simulating", total=None)
        result = simulate(args.scenario, args.output, scan_format=args.format, images=not args.no_images,
                          truth=not args.no_truth, progress=lambda done, total: bar.update(task, completed=done, total=total))  # fmt: skip
    print(f"{result.out_dir}: {result.scans} scans ({result.points} points), {result.images} images, "
          f"{len(result.files['truth'])} truth grids")  # fmt: skip
    return 0
