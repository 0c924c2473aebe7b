"""``trav regress``: the built-in scenarios' expectations as a JSON report, compared with a baseline."""

from __future__ import annotations

import argparse

from ._batch import add_batch_arguments

NAME = "regress"
DEFAULT_LABELS = "truth"  # the simulator's classes: expectations independent of the UNet in use
HELP = "run every scenario's expectations, write a JSON report, flag what got worse than a baseline"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--baseline", metavar="FILE", help="an earlier report to compare with")
    parser.add_argument(
        "-o", "--output", default="regress.json", metavar="REPORT.json", help="report (regress.json)"
    )
    parser.add_argument("--scenarios", nargs="+", metavar="S", help="scenarios (default: all built-in ones)")
    parser.add_argument("--fast", action="store_true", help="leave out the scenarios marked slow")
    parser.add_argument("--workers", type=int, metavar="N", help="parallel cases (min(cases, CPUs))")
    add_batch_arguments(parser, default_labels=DEFAULT_LABELS)


def run(args: argparse.Namespace) -> int:
    from rich.console import Console
    from rich.progress import Progress

    from scenarios import RunParams, regress

    with Progress() as bar:
        task = bar.add_task("regression cases", total=None)
        report = regress(
            args.scenarios, baseline=args.baseline, out=args.output, params=RunParams(labels=args.labels, attempts=args.attempts),
            workers=args.workers, backend=args.backend, ray_address=args.ray_address, include_slow=not args.fast,
            progress=lambda done, total: bar.update(task, completed=done, total=total),
        )  # fmt: skip
    con = Console()
    known = set(report.known_failures)
    for f in report.failing_checks:
        con.print(f"[yellow]known[/yellow] {f}" if f in known else f"[red]FAIL[/red] {f}")
    for r in report.regressions:
        con.print(f"[red]REGRESSION[/red] {r['message']}")
    for r in report.improvements:
        con.print(f"[green]better[/green] {r['message']}")
    for n in report.notes:
        con.print(f"note: {n}")
    held = sum(all(c["checks"].values()) for c in report.cases.values())
    print(
        f"trav regress: {held}/{len(report.cases)} cases meet their expectations, "
        f"{len(report.regressions)} regression(s) -> {args.output}"
    )
    return 0 if report.ok else 1
