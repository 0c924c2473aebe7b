"""``trav regress``: every built-in scenario's expectations, a JSON report, and a comparison with a baseline.

Each (scenario, vehicle) pair of the chosen scenarios (default: all built-in ones, each with its own
vehicles) is run as a study task (:func:`run_tasks`: local pool or Ray). The report holds per case
the expectation checks and the metrics of :data:`TOLERANCES`. Compared with a baseline (an earlier
report), a case **regresses** when a metric got worse by more than its tolerance, a path that was
found is no longer found, or a check that held fails; improvements are listed too. The exit code
of the verb is 1 when anything regressed or, without a baseline, when any expectation fails;
with a baseline, expectations that already failed there are listed as ``known_failures`` only.
"""

from __future__ import annotations

import json
import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from perception import InputError, write_json_atomic

from ._run import RunParams
from ._study import run_tasks, study_tasks
from .sim._scenario import scenario_names

__all__ = ["REGRESS_FORMAT", "TOLERANCES", "RegressionReport", "Tolerance", "compare_reports", "regress"]

#: ``format`` tag of the report.
REGRESS_FORMAT = "trav-stack/regress"


@dataclass(frozen=True)
class Tolerance:
    """How much worse a metric may get: ``better`` is "higher" or "lower"; worse by more than
    ``abs_tol + rel_tol * |baseline|`` is a regression."""

    better: str
    abs_tol: float = 0.0
    rel_tol: float = 0.0

    def worse(self, base: float, value: float) -> float:
        """How much worse ``value`` is than ``base`` (> 0 worse, < 0 better), in the metric's unit."""
        return (base - value) if self.better == "higher" else (value - base)

    def allowed(self, base: float) -> float:
        return self.abs_tol + self.rel_tol * abs(base)


#: Metric (a dotted path into metrics.json) -> tolerance. Timings are never compared.
TOLERANCES: Mapping[str, Tolerance] = {
    "perception.lethal_recall": Tolerance("higher", abs_tol=0.01),
    "perception.false_lethal_rate": Tolerance("lower", abs_tol=0.01),
    "perception.t_mae": Tolerance("lower", abs_tol=0.01),
    "perception.slope_mae_deg": Tolerance("lower", abs_tol=0.25),
    "plan.traversal_time_s": Tolerance("lower", rel_tol=0.05),
    "plan.length_m": Tolerance("lower", rel_tol=0.05),
    "plan.cost": Tolerance("lower", rel_tol=0.03),
    "plan.time_ratio": Tolerance("lower", abs_tol=0.01),
    "plan.min_traversability": Tolerance("higher", abs_tol=0.05),
    "plan.max_over_true_limit_mps": Tolerance("lower", abs_tol=0.1),
    "safety.violations": Tolerance("lower"),
}


def _get(metrics: Mapping[str, Any], dotted: str) -> float:
    v: Any = metrics
    for part in dotted.split("."):
        if not isinstance(v, Mapping) or part not in v:
            return math.nan
        v = v[part]
    return float(v) if isinstance(v, (int, float)) and v is not None else math.nan


@dataclass(frozen=True)
class RegressionReport:
    """The regression run: per case its checks and metrics, and the comparison with the baseline."""

    cases: dict[str, dict[str, Any]]
    failures: tuple[str, ...]
    regressions: tuple[dict[str, Any], ...] = ()
    improvements: tuple[dict[str, Any], ...] = ()
    known_failures: tuple[str, ...] = ()
    baseline: str | None = None
    notes: tuple[str, ...] = field(default=())

    @property
    def failing_checks(self) -> tuple[str, ...]:
        """``"<case>: <check>"`` of every failing expectation."""
        return tuple(
            f"{name}: {k}" for name, c in self.cases.items() for k, ok in c["checks"].items() if not ok
        )

    @property
    def ok(self) -> bool:
        """No regression and no failing expectation, except (with a baseline) those that failed there too."""
        known = set(self.known_failures)
        return not self.regressions and all(f in known for f in self.failing_checks)

    def to_dict(self) -> dict[str, Any]:
        return {
            "format": REGRESS_FORMAT,
            "version": 1,
            "ok": self.ok,
            "baseline": self.baseline,
            "failures": list(self.failures),
            "known_failures": list(self.known_failures),
            "regressions": list(self.regressions),
            "improvements": list(self.improvements),
            "notes": list(self.notes),
            "cases": self.cases,
        }


def _case(metrics: Mapping[str, Any]) -> dict[str, Any]:
    return {
        "ok": bool(metrics["ok"]),
        "status": metrics["plan"]["status"],
        "checks": {c["name"]: c["ok"] for c in metrics["checks"]},
        "failures": list(metrics["failures"]),
        "metrics": {k: _get(metrics, k) for k in TOLERANCES},
        "labels": metrics["labels"],
    }


def compare_reports(
    cases: Mapping[str, Mapping[str, Any]],
    baseline: Mapping[str, Any],
    tolerances: Mapping[str, Tolerance] = TOLERANCES,
) -> tuple[list[dict[str, Any]], list[dict[str, Any]], list[str], list[str]]:
    """Compare cases with a baseline report's cases.

    Returns
    -------
    regressions, improvements : list of dict
        ``{case, metric, baseline, value, tolerance, message}``.
    known_failures : list of str
        Failing checks that also failed in the baseline.
    notes : list of str
        Cases missing from either side, label sources that differ.
    """
    base_cases = baseline.get("cases", {})
    regressions: list[dict[str, Any]] = []
    improvements: list[dict[str, Any]] = []
    known: list[str] = []
    notes: list[str] = []
    for name in sorted(set(base_cases) - set(cases)):
        notes.append(f"{name}: in the baseline, not run now")
    for name, case in cases.items():
        base = base_cases.get(name)
        if base is None:
            notes.append(f"{name}: new (not in the baseline)")
            continue
        if base.get("labels") != case["labels"]:
            notes.append(f"{name}: labels {case['labels']!r}, baseline {base.get('labels')!r}")

        def flag(metric: str, b: Any, v: Any, tol: str, msg: str, worse: bool, case: str = name) -> None:
            (regressions if worse else improvements).append(
                {
                    "case": case,
                    "metric": metric,
                    "baseline": b,
                    "value": v,
                    "tolerance": tol,
                    "message": f"{case}: {msg}",
                }
            )

        if base.get("status") == "ok" and case["status"] != "ok":
            flag("plan.status", "ok", case["status"], "-", f"path no longer found ({case['status']})", True)
        elif base.get("status") != "ok" and case["status"] == "ok":
            flag("plan.status", base.get("status"), "ok", "-", "path found now", False)
        for check, ok in case["checks"].items():
            was = base.get("checks", {}).get(check)
            if was and not ok:
                flag(f"check.{check}", True, False, "-", f"expectation '{check}' held, now fails", True)
            elif was is False and ok:
                flag(f"check.{check}", False, True, "-", f"expectation '{check}' holds now", False)
            elif was is False and not ok:
                known.append(f"{name}: {check}")
        for metric, tol in tolerances.items():
            b = base.get("metrics", {}).get(metric)
            v = case["metrics"].get(metric)
            if b is None or v is None or not (math.isfinite(b) and math.isfinite(v)):
                continue
            d = tol.worse(b, v)
            allowed = tol.allowed(b)
            if abs(d) > allowed:
                word = "worse" if d > 0 else "better"
                flag(
                    metric,
                    b,
                    v,
                    f"{allowed:.4g}",
                    f"{metric} {b:.4g} -> {v:.4g} ({word} by {abs(d):.4g} > {allowed:.4g})",
                    d > 0,
                )
    return regressions, improvements, known, notes


def regress(
    scenarios: Sequence[str] | None = None,
    *,
    baseline: str | Path | None = None,
    out: str | Path | None = None,
    params: RunParams | None = None,
    workers: int | None = None,
    backend: str = "local",
    ray_address: str | None = None,
    include_slow: bool = True,
    progress: Callable[[int, int], None] | None = None,
) -> RegressionReport:
    """Run the scenarios' expectations, write a JSON report and compare it with a baseline.

    Parameters
    ----------
    scenarios : sequence of str, optional
        Default: every built-in scenario (without the ``slow`` ones when ``include_slow`` is False).
    baseline : path, optional
        An earlier report of this function.
    out : path, optional
        Where the report goes.
    params : RunParams, optional
        Default ``RunParams(labels="truth")``: the simulator's classes (a perfect segmentation, as
        ``trav eval`` uses by default), so that the expectations do not move with the UNet in use;
        ``labels="model"`` checks the shipped model end to end.
    workers, backend, ray_address, progress
        See :func:`run_tasks`.

    Returns
    -------
    RegressionReport
    """
    from .sim._scenario import load_scenario

    base = None
    if baseline is not None:
        try:
            base = json.loads(Path(baseline).read_text())
        except OSError as exc:
            raise InputError(f"baseline {baseline}: cannot read ({exc.strerror})") from None
        except json.JSONDecodeError as exc:
            raise InputError(f"baseline {baseline}: not JSON ({exc})") from None
        if not isinstance(base, dict) or base.get("format") != REGRESS_FORMAT:
            raise InputError(
                f"baseline {baseline}: not a {REGRESS_FORMAT} report (write one with trav regress -o)"
            )
    names = list(scenarios) if scenarios else scenario_names()
    if not include_slow:
        names = [n for n in names if not load_scenario(n).slow]
    tasks = study_tasks(names, None, params=params or RunParams(labels="truth"))
    results = run_tasks(tasks, workers=workers, backend=backend, ray_address=ray_address, progress=progress)
    cases = {f"{r['row']['scenario']}/{r['row']['vehicle']}": _case(r["metrics"]) for r in results}
    failures = tuple(f for c in cases.values() for f in c["failures"])
    regressions, improvements, known, notes = [], [], [], []
    if base is not None:
        regressions, improvements, known, notes = compare_reports(cases, base)
    report = RegressionReport(
        cases, failures, tuple(regressions), tuple(improvements), tuple(known),
        str(baseline) if baseline is not None else None, tuple(notes),
    )  # fmt: skip
    if out is not None:
        write_json_atomic(out, report.to_dict())
    return report
