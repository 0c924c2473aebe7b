"""``trav regress``: the built-in scenarios' expectations as a JSON report, compared with a baseline."""

from __future__ import annotations

import argparse

from ._batch import add_batch_arguments

NAME = "regress"
DEFAULT_LABELS = "truth"  # the simulator's classes: expectations independent of the UNet in use
HELP = "run every scenario's expectations, write a JSON report, flag what got worse than a baseline"
EXAMPLES = """
trav regress --fast -o baselines/regress.json    (a baseline on a known-good state)
trav regress --baseline baselines/regress.json -o regress.json
trav regress --scenarios small low_gate --labels model
"""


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
    from perception import check_outputs
    from scenarios import RunParams, regress

    from .._console import err_console, progress_bar, say

    check_outputs([args.output], [args.baseline])
    if args.baseline is not None:
        check_baseline(args.baseline)
    with progress_bar(args, "regression cases") as progress:
        report = regress(
            args.scenarios, baseline=args.baseline, out=args.output, params=RunParams(labels=args.labels, attempts=args.attempts),
            workers=args.workers, backend=args.backend, ray_address=args.ray_address, include_slow=not args.fast,
            progress=progress,
        )  # fmt: skip
    con = err_console(args)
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
    say(
        args,
        f"trav regress: {held}/{len(report.cases)} cases meet their expectations, "
        f"{len(report.regressions)} regression(s) -> {args.output}",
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
