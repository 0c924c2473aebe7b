"""``trav regress``: the built-in scenarios' expectations as a JSON report, compared with a baseline."""

from __future__ import annotations

import argparse

from ._batch import add_batch_arguments, interrupted, progress, tracking
from ._checks import count

NAME = "regress"
DEFAULT_LABELS = "truth"  # the simulator's classes: expectations independent of the model in use
HELP = "run every scenario's expectations, write a JSON report, flag what got worse than a baseline"
EXAMPLES = """
trav regress --fast -o baselines/regress.json    (a baseline on a known-good state)
trav regress --baseline baselines/regress.json -o regress.json
trav regress --scenarios small low_gate --labels model
trav regress --fast --baseline baselines/regress.json --junit regress.xml    (for CI)
trav regress --resume regress.cases    (continue an interrupted run)
"""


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
    parser.add_argument(
        "--fast",
        action="store_true",
        help="leave out the scenarios marked slow (with --scenarios: an error when one named is slow)",
    )
    parser.add_argument("--workers", type=count, metavar="N", help="parallel cases (min(cases, CPUs))")
    add_batch_arguments(parser, default_labels=DEFAULT_LABELS)


def run(args: argparse.Namespace) -> int:
    from rich.markup import escape

    from perception import check_outputs
    from scenarios import RunParams, regress
    from scenarios._regress import cases_dir_for, check_cases_folder
    from scenarios._run import LABEL_MEANING

    from .._console import err_console, say
    from ._checks import check_places, check_suffix

    check_suffix("report", args.output, ".json")
    check_suffix("--junit", args.junit, ".xml")
    cases_dir = args.resume or cases_dir_for(args.output)
    check_outputs([args.output, args.junit], [args.baseline])
    check_places([args.output, args.junit], [cases_dir])
    check_cases_folder(cases_dir, resume=args.resume is not None)
    if args.baseline is not None:
        check_baseline(args.baseline)
    done = [0, 0]
    try:
        with progress(args, "regression cases") as bar:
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
                progress=tracking(bar, done),
            )
    except (KeyboardInterrupt, SystemExit) as exc:  # SystemExit: SIGTERM (scenarios.cli)
        return interrupted("regress", exc, done, cases_dir, f"--resume {cases_dir}")
    which = " ".join(args.scenarios) if args.scenarios else "every built-in scenario"
    say(  # what it used (after the run: a bad input gives one error line only)
        args,
        f"trav regress: {which}{' (no slow ones)' if args.fast else ''}, each with its own vehicles; "
        f"labels {args.labels} ({LABEL_MEANING[args.labels]}"
        + ("; trav run's default is model)" if args.labels != "model" else ")"),
    )
    con = err_console(args)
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
    say(
        args,
        f"trav regress: {held}/{len(report.cases)} cases meet their expectations, "
        f"{len(report.regressions)} regression(s){compared} -> {args.output}{junit}",
    )
    return 0 if report.ok else 1


def check_baseline(path: str) -> None:
    """Check a baseline report's shape before any case runs (they take minutes), so that a binary,
    truncated or hand-edited file fails at once with the key named.

    Raises
    ------
    InputError
        Unreadable, not JSON, not a ``trav-stack/regress`` report, or a case whose ``checks`` are not
        true/false, whose ``metrics`` are not numbers (or null), or whose ``status`` is not a string.
    """
    import json
    import math
    from pathlib import Path

    from perception import InputError
    from scenarios._regress import REGRESS_FORMAT

    where = f"baseline {path}"
    try:
        doc = json.loads(Path(path).read_text(encoding="utf-8"))
    except OSError as exc:
        raise InputError(f"{where}: cannot read ({exc.strerror})") from None
    except UnicodeDecodeError:
        raise InputError(f"{where}: not a text file (a regress.json is JSON)") from None
    except json.JSONDecodeError as exc:
        raise InputError(f"{where}: not JSON ({exc})") from None
    except RecursionError:
        raise InputError(f"{where}: JSON nested too deeply") from None
    if not isinstance(doc, dict) or doc.get("format") != REGRESS_FORMAT:
        raise InputError(f"{where}: not a {REGRESS_FORMAT} report (write one with trav regress -o)")
    cases = doc.get("cases")
    if not isinstance(cases, dict):
        raise InputError(f"{where}: key 'cases' must be a table of cases, got {type(cases).__name__}")
    for name, case in cases.items():
        key = f"{where}: key 'cases.{name}"
        if not isinstance(case, dict):
            raise InputError(f"{key}' must be a table, got {type(case).__name__}")
        checks, metrics = case.get("checks", {}), case.get("metrics", {})
        if not isinstance(checks, dict) or not all(isinstance(v, bool) for v in checks.values()):
            raise InputError(f"{key}.checks' must map names to true or false")
        if not isinstance(metrics, dict) or not all(
            v is None or (isinstance(v, int | float) and not isinstance(v, bool) and math.isfinite(v))
            for v in metrics.values()
        ):
            raise InputError(f"{key}.metrics' must map names to numbers or null")
        for field in ("status", "labels"):
            if field in case and not isinstance(case[field], str):
                raise InputError(f"{key}.{field}' must be a string, got {case[field]!r}")
