"""``trav regress``: the built-in scenarios' expectations as a JSON report, compared with a baseline."""

from __future__ import annotations

import argparse

from ._batch import add_batch_arguments, batch_progress, interrupted

NAME = "regress"
DEFAULT_LABELS = "truth"  # the simulator's classes: expectations independent of the UNet in use
HELP = "run every scenario's expectations, write a JSON report, flag what got worse than a baseline"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--baseline", metavar="FILE", help="an earlier report to compare with")
    parser.add_argument(
        "-o", "--output", default="regress.json", metavar="REPORT.json", help="report (regress.json)"
    )
    parser.add_argument("--junit", metavar="FILE.xml", help="also write the result as JUnit XML (for CI)")
    parser.add_argument(
        "--resume",
        metavar="DIR",
        help="keep the cases already finished in DIR (default folder of each case: REPORT.cases/)",
    )
    parser.add_argument("--scenarios", nargs="+", metavar="S", help="scenarios (default: all built-in ones)")
    parser.add_argument("--fast", action="store_true", help="leave out the scenarios marked slow")
    parser.add_argument("--workers", type=int, metavar="N", help="parallel cases (min(cases, CPUs))")
    add_batch_arguments(parser, default_labels=DEFAULT_LABELS)


def run(args: argparse.Namespace) -> int:
    from rich.console import Console
    from rich.markup import escape

    from scenarios import RunParams, regress
    from scenarios._regress import cases_dir_for
    from scenarios._run import LABEL_MEANING

    cases_dir = args.resume or cases_dir_for(args.output)
    which = " ".join(args.scenarios) if args.scenarios else "every built-in scenario"
    print(
        f"trav regress: {which}{' (no slow ones)' if args.fast else ''}, each with its own vehicles; "
        f"labels {args.labels} ({LABEL_MEANING[args.labels]}"
        + ("; trav run's default is model)" if args.labels != "model" else ")")
    )
    done = [0, 0]
    try:
        with batch_progress("regression cases") as (progress, done):
            report = regress(
                args.scenarios,
                baseline=args.baseline,
                out=args.output,
                params=RunParams(labels=args.labels, attempts=args.attempts),
                workers=args.workers,
                backend=args.backend,
                ray_address=args.ray_address,
                include_slow=not args.fast,
                cases_dir=cases_dir,
                resume=args.resume is not None,
                junit=args.junit,
                progress=progress,
            )
    except (KeyboardInterrupt, SystemExit) as exc:  # SystemExit: SIGTERM (batch_progress)
        return interrupted("regress", exc, done, cases_dir, f"--resume {cases_dir}")
    con = Console(highlight=False, soft_wrap=True)
    known = set(report.known_failures)
    for name, check, message in report.failing:
        key = f"{name}: {check}"
        con.print(
            f"[yellow]known[/yellow] {escape(message)}"
            if key in known
            else f"[red]FAIL[/red] {escape(message)}"
        )
    for r in report.regressions:
        con.print(f"[red]REGRESSION[/red] {escape(r['message'])}")
    for r in report.improvements:
        con.print(f"[green]better[/green] {escape(r['message'])}")
    for c in report.comparison.changed:
        con.print(f"[cyan]changed[/cyan] {escape(c['message'])}")
    for n in report.comparison.notes:
        con.print(f"note: {escape(n)}")
    held = sum(all(c["checks"].values()) for c in report.cases.values())
    compared = f", {report.comparison.compared} compared with the baseline" if report.baseline else ""
    junit = f" and {args.junit}" if args.junit else ""
    print(
        f"trav regress: {held}/{len(report.cases)} cases meet their expectations, "
        f"{len(report.regressions)} regression(s){compared} -> {args.output}{junit}"
    )
    return 0 if report.ok else 1
