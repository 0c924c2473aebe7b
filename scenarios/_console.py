"""Terminal output of the runner's verbs (rich): a progress bar per stage and the summary tables."""

from __future__ import annotations

import contextlib
import math
from collections.abc import Callable, Iterator, Sequence
from typing import Any

__all__ = ["err_console", "print_run_summary", "progress_bar", "say", "stage_progress"]

_STAGES = {"scans": "scans fused", "plan": "planning", "score": "scoring"}


@contextlib.contextmanager
def stage_progress(console: Any = None) -> Iterator[Callable[[str, int, int], None]]:
    """A rich progress display; yields ``progress(stage, done, total)`` for :func:`run_scenario`."""
    from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn

    bar = Progress(
        TextColumn("{task.description:<12}"),
        BarColumn(),
        MofNCompleteColumn(),
        TimeElapsedColumn(),
        console=console,
        transient=False,
    )
    tasks: dict[str, Any] = {}

    def progress(stage: str, done: int, total: int) -> None:
        n = total if total > 0 else None  # 0: open-ended (planning queries)
        if stage not in tasks:
            tasks[stage] = bar.add_task(_STAGES.get(stage, stage), total=n)
        bar.update(tasks[stage], completed=done, total=n)

    with bar:
        yield progress


def _f(v: Any, fmt: str) -> str:
    if v is None or (isinstance(v, float) and not math.isfinite(v)):
        return "-"
    return format(v, fmt)


def print_run_summary(results: Sequence[Any], console: Any = None) -> None:
    """Print the runs (one: a two-column table; several: one row each) and the failed expectations."""
    from rich.console import Console
    from rich.table import Table

    con = console if console is not None else Console()

    def cells(r: Any) -> dict[str, str]:
        pm = r.metrics["plan"]
        passed = sum(c.ok for c in r.checks)
        return {
            "run": f"{r.scenario}/{r.vehicle} ({r.labels})",
            "path": pm["status"],
            "length m": _f(pm["length_m"], ".1f"),
            "time s": _f(pm["traversal_time_s"], ".1f"),
            "profile / optimum": _f(pm["time_ratio"], ".3f"),
            "min T": _f(pm["min_traversability"], ".2f"),
            "violations": str(r.safety.violations) if r.safety is not None else "-",
            "over true limit m/s": _f(pm.get("max_over_true_limit_mps"), ".2f"),
            "recall": _f(r.scores.lethal_recall, ".3f"),
            "false lethal": _f(r.scores.false_lethal_rate, ".3f"),
            "checks": f"{passed}/{len(r.checks)}" if r.ok else f"[red]{passed}/{len(r.checks)}[/red]",
        }

    rows = [cells(r) for r in results]
    if len(rows) == 1:
        table = Table(title="trav run", show_header=False)
        table.add_column("what")
        table.add_column("value", justify="right")
        for k, v in rows[0].items():
            table.add_row(k, v)
    else:
        table = Table(title="trav run")
        for k in rows[0] if rows else ():
            table.add_column(k, justify="left" if k in ("run", "path") else "right")
        for row in rows:
            table.add_row(*row.values())
    table.caption = (
        "time: the Ruckig speed profile's; profile / optimum: that time over the CasADi minimum time on "
        "the same path and limits (1 = the profile is optimal; it says nothing of the path); "
        "violations: truly lethal cells under the footprint; over true limit: speed above what the true "
        "terrain allows"
    )
    con.print(table)
    for r in results:
        for msg in r.failures:
            con.print(f"[red]FAIL[/red] {msg}")


def say(args: Any, text: str) -> None:
    """Print a verb's summary line to stderr (stdout is for data), unless ``args.quiet``."""
    import sys

    if not getattr(args, "quiet", False):
        print(text, file=sys.stderr)


def err_console(args: Any) -> Any:
    """A rich console on stderr, silent with ``args.quiet``."""
    from rich.console import Console

    return Console(stderr=True, quiet=bool(getattr(args, "quiet", False)))


@contextlib.contextmanager
def progress_bar(args: Any, description: str) -> Iterator[Callable[[int, int], None]]:
    """A rich progress bar on stderr (none with ``args.quiet``); yields ``progress(done, total)``."""
    from rich.progress import Progress

    with Progress(
        console=err_console(args), transient=True, disable=bool(getattr(args, "quiet", False))
    ) as bar:
        task = bar.add_task(description, total=None)
        yield lambda done, total: bar.update(task, completed=done, total=total or None)
