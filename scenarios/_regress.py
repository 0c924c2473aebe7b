"""``trav regress``: every built-in scenario's expectations, a JSON report, and a comparison with a baseline.

Each (scenario, vehicle) case of the chosen scenarios (default: all built-in ones, each with its own
vehicles) is run as a study task (:func:`run_pairs`: local pool or Ray, every finished case saved at
once in the cases folder, so an interrupted run resumes). The report holds per case the expectation
checks (each with its message: what was measured and the bound), the metrics of :data:`TOLERANCES`,
the labels, and the SHA-256 of the scenario's text and of the vehicle's TOML.

Compared with a baseline (an earlier report, :func:`compare_reports`):

* a case whose scenario text, vehicle or labels differ from the baseline's is **changed**: it is not
  compared (an edited bound is not a regression of the code), and is listed so the baseline gets
  rewritten;
* otherwise a case **regresses** when a metric got worse by more than its tolerance, a path that was
  found is no longer found, or a check that held fails; improvements are listed too; checks that
  failed in the baseline too are ``known_failures``;
* only what ran is compared: baseline cases of scenarios that did not run (a subset, ``--fast``) are
  left out silently; a missing vehicle of a scenario that ran, or a case of a scenario that no longer
  exists (on a full run), is a note.

The verb exits 1 when anything regressed or an expectation fails that is not a known failure.
"""

from __future__ import annotations

import json
import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from perception import InputError, atomic_outputs, write_json_atomic

from ._pairs import PairStore, run_pairs
from ._run import RunParams
from ._study_tasks import StudyTask, study_tasks, task_config
from .sim._scenario import scenario_names

__all__ = [
    "REGRESS_FORMAT",
    "TOLERANCES",
    "Comparison",
    "RegressionReport",
    "Tolerance",
    "cases_dir_for",
    "check_cases_folder",
    "compare_reports",
    "regress",
]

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
        """The change from ``base`` that still counts as no change: ``abs_tol + rel_tol |base|``."""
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


@dataclass(frozen=True, kw_only=True)
class Comparison:
    """Cases compared with a baseline (:func:`compare_reports`).

    Attributes
    ----------
    regressions, improvements : tuple of dict
        ``{case, metric, baseline, value, tolerance, message}``.
    known_failures : tuple of str
        ``"<case>: <check>"`` failing here and in the baseline.
    changed : tuple of dict
        ``{case, what, message}``: cases whose scenario, vehicle or labels differ (not compared).
    notes : tuple of str
    compared : int
        Cases compared with the baseline.
    """

    regressions: tuple[dict[str, Any], ...] = ()
    improvements: tuple[dict[str, Any], ...] = ()
    known_failures: tuple[str, ...] = ()
    changed: tuple[dict[str, Any], ...] = ()
    notes: tuple[str, ...] = ()
    compared: int = 0


@dataclass(frozen=True, kw_only=True)
class RegressionReport:
    """The regression run: per case its checks and metrics, and the comparison with the baseline."""

    cases: dict[str, dict[str, Any]]
    failures: tuple[str, ...]
    comparison: Comparison = field(default_factory=Comparison)
    baseline: str | None = None
    labels: str = "truth"
    scenarios: tuple[str, ...] = ()

    @property
    def regressions(self) -> tuple[dict[str, Any], ...]:
        """The metrics worse than the baseline beyond their tolerance (empty without a baseline)."""
        return self.comparison.regressions

    @property
    def improvements(self) -> tuple[dict[str, Any], ...]:
        """The metrics better than the baseline beyond their tolerance."""
        return self.comparison.improvements

    @property
    def known_failures(self) -> tuple[str, ...]:
        """``"<case>: <check>"`` of the expectations that failed in the baseline too."""
        return self.comparison.known_failures

    @property
    def failing(self) -> tuple[tuple[str, str, str], ...]:
        """``(case, check, message)`` of every failing expectation (the message has value and bound)."""
        return tuple(
            (name, k, c.get("messages", {}).get(k, f"{name}: {k}"))
            for name, c in self.cases.items()
            for k, ok in c["checks"].items()
            if not ok
        )

    @property
    def failing_checks(self) -> tuple[str, ...]:
        """``"<case>: <check>"`` of every failing expectation."""
        return tuple(f"{name}: {k}" for name, k, _ in self.failing)

    @property
    def ok(self) -> bool:
        """At least one case, no regression and no failing expectation, except (with a baseline) those
        that failed there too. No case at all is never a pass."""
        known = set(self.known_failures)
        return bool(self.cases) and not self.regressions and all(f in known for f in self.failing_checks)

    def to_dict(self) -> dict[str, Any]:
        """The report as JSON-ready data (the ``regress.json`` format, version 2)."""
        c = self.comparison
        return {
            "format": REGRESS_FORMAT,
            "version": 2,
            "ok": self.ok,
            "baseline": self.baseline,
            "labels": self.labels,
            "scenarios": list(self.scenarios),
            "failures": list(self.failures),
            "known_failures": list(c.known_failures),
            "regressions": list(c.regressions),
            "improvements": list(c.improvements),
            "changed": list(c.changed),
            "notes": list(c.notes),
            "compared": c.compared,
            "cases": self.cases,
        }


def _case(task: StudyTask, metrics: Mapping[str, Any]) -> dict[str, Any]:
    config = task_config(task)
    return {
        "ok": bool(metrics["ok"]),
        "status": metrics["plan"]["status"],
        "checks": {c["name"]: c["ok"] for c in metrics["checks"]},
        "messages": {c["name"]: c["message"] for c in metrics["checks"]},
        "failures": list(metrics["failures"]),
        "metrics": {k: _get(metrics, k) for k in TOLERANCES},
        "labels": metrics["labels"],
        "scenario_sha256": config["scenario_sha256"],
        "vehicle_sha256": config["vehicle_sha256"],
        "time_s": (metrics.get("timings_s") or {}).get("total_s"),
    }


def _changes(case: Mapping[str, Any], base: Mapping[str, Any]) -> list[str]:
    """What differs between a case's inputs and the baseline's (empty: comparable)."""
    out = []
    for key, what in (("scenario_sha256", "scenario file"), ("vehicle_sha256", "vehicle")):
        if base.get(key) is not None and case.get(key) is not None and base[key] != case[key]:
            out.append(f"{what} changed (sha256 {base[key][:12]} -> {case[key][:12]})")
    if base.get("labels") != case.get("labels"):
        out.append(f"labels {case.get('labels')!r}, baseline {base.get('labels')!r}")
    return out


def compare_reports(
    cases: Mapping[str, Mapping[str, Any]],
    baseline: Mapping[str, Any],
    tolerances: Mapping[str, Tolerance] = TOLERANCES,
    *,
    full_run: bool = False,
) -> Comparison:
    """Compare cases with a baseline report's cases (see the module text).

    Parameters
    ----------
    cases : mapping of "<scenario>/<vehicle>" to case
    baseline : mapping
        An earlier report (``to_dict``).
    tolerances : mapping of metric to Tolerance
    full_run : bool
        The run was the full default set: a baseline case of a scenario that no longer ran is a note.
    """
    base_cases = baseline.get("cases", {})
    ran = {name.split("/")[0] for name in cases}
    regressions: list[dict[str, Any]] = []
    improvements: list[dict[str, Any]] = []
    known: list[str] = []
    changed: list[dict[str, Any]] = []
    notes: list[str] = []
    for name in sorted(set(base_cases) - set(cases)):
        if name.split("/")[0] in ran:
            notes.append(f"{name}: in the baseline, not run now (the scenario's vehicles changed)")
        elif full_run:
            notes.append(f"{name}: in the baseline, its scenario is no longer a built-in one")
    if any("scenario_sha256" not in b for b in base_cases.values()):
        notes.append("the baseline records no scenario hashes (an older report): edits cannot be told apart")
    compared = 0
    for name, case in cases.items():
        base = base_cases.get(name)
        if base is None:
            notes.append(f"{name}: new (not in the baseline)")
            continue
        diff = _changes(case, base)
        if diff:
            changed.append(
                {
                    "case": name,
                    "what": diff,
                    "message": f"{name}: {'; '.join(diff)}: not compared (rewrite the baseline)",
                }
            )
            continue
        compared += 1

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
            detail = case.get("messages", {}).get(check, "")
            if was and not ok:
                flag(
                    f"check.{check}",
                    True,
                    False,
                    "-",
                    f"expectation '{check}' held, now fails: {detail}",
                    True,
                )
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
                msg = f"{metric} {b:.4g} -> {v:.4g} ({word} by {abs(d):.4g} > {allowed:.4g})"
                flag(metric, b, v, f"{allowed:.4g}", msg, d > 0)
    return Comparison(
        regressions=tuple(regressions),
        improvements=tuple(improvements),
        known_failures=tuple(known),
        changed=tuple(changed),
        notes=tuple(notes),
        compared=compared,
    )


def _read_baseline(baseline: str | Path) -> dict[str, Any]:
    try:
        base = json.loads(Path(baseline).read_text())
    except OSError as exc:
        raise InputError(f"baseline {baseline}: cannot read ({exc.strerror})") from None
    except (json.JSONDecodeError, UnicodeDecodeError) as exc:
        raise InputError(f"baseline {baseline}: not JSON ({exc})") from None
    if (
        not isinstance(base, dict)
        or base.get("format") != REGRESS_FORMAT
        or not isinstance(base.get("cases"), dict)
    ):
        raise InputError(
            f"baseline {baseline}: not a {REGRESS_FORMAT} report (write one with trav regress -o)"
        )
    return base


def cases_dir_for(out: str | Path) -> Path:
    """Where a report's finished cases are kept: ``regress.json`` -> ``regress.cases/``."""
    out = Path(out)
    return out.with_name(f"{out.stem}.cases")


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
    cases_dir: str | Path | None = None,
    resume: bool = False,
    junit: str | Path | None = None,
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
        ``trav eval`` uses by default), so that the expectations do not move with the segmentation
        model in use; ``labels="model"`` checks the shipped model end to end.
    workers, backend, ray_address, progress
        See :func:`run_tasks`.
    cases_dir : path, optional
        Where each finished case is saved as it ends (default :func:`cases_dir_for` ``out``; none
        without ``out``).
    resume : bool
        Take the cases already finished in ``cases_dir`` (same configuration) instead of running them.
    junit : path, optional
        Also write the result as JUnit XML (:func:`write_junit`); it and ``out`` are written
        together or not at all.

    Returns
    -------
    RegressionReport

    Raises
    ------
    InputError
        A bad baseline; scenarios named that ``include_slow=False`` would leave out (they are marked
        slow); no case to run; ``resume`` with a cases folder that does not exist; a cases folder
        that is a file.
    """
    from ._junit import write_junit
    from .sim._scenario import load_scenario

    base = _read_baseline(baseline) if baseline is not None else None
    full = not scenarios
    names = list(scenarios) if scenarios else scenario_names()
    if not include_slow:
        slow = [n for n in names if load_scenario(n).slow]
        if slow and not full:  # named, then left out: a run of nothing, or of less than was asked
            raise InputError(
                f"regress: {', '.join(slow)} {'is' if len(slow) == 1 else 'are'} marked slow, and --fast "
                "(include_slow=False) leaves out the slow scenarios: drop --fast to run "
                f"{'it' if len(slow) == 1 else 'them'}, or leave {'it' if len(slow) == 1 else 'them'} "
                "out of --scenarios"
            )
        names = [n for n in names if n not in slow]
    params = params or RunParams(labels="truth")
    tasks = study_tasks(names, None, params=params)
    if not tasks:
        raise InputError("regress: no case to run (zero cases are never a pass)")
    folder = Path(cases_dir) if cases_dir is not None else cases_dir_for(out) if out is not None else None
    if resume and folder is None:
        raise InputError("regress: resume needs a cases folder (cases_dir or out)")
    if folder is not None:
        check_cases_folder(folder, resume=resume)
    done = run_pairs(
        tasks,
        store=PairStore(folder) if folder is not None else None,
        resume=resume,
        progress=progress,
        workers=workers,
        backend=backend,
        ray_address=ray_address,
    )
    cases = {
        f"{r['metrics']['scenario']}/{r['metrics']['vehicle']}": _case(t, r["metrics"])
        for t, r in zip(tasks, done.results, strict=True)
    }
    failures = tuple(f for c in cases.values() for f in c["failures"])
    comparison = (
        compare_reports(cases, base, full_run=full and include_slow) if base is not None else Comparison()
    )
    report = RegressionReport(
        cases=cases,
        failures=failures,
        comparison=comparison,
        baseline=str(baseline) if baseline is not None else None,
        labels=params.labels,
        scenarios=tuple(names),
    )
    with atomic_outputs() as stage:  # the report and its JUnit XML appear together, or neither
        if out is not None:
            write_json_atomic(stage(out), report.to_dict())
        if junit is not None:
            write_junit(stage(junit), report)
    return report


def check_cases_folder(folder: str | Path, *, resume: bool) -> None:
    """InputError unless ``folder`` can keep the finished cases: a folder, or nothing yet (unless
    ``resume``: the cases to resume are in a folder that exists)."""
    folder = Path(folder)
    if resume and not folder.exists():
        raise InputError(f"regress: nothing to resume in {folder}: the folder does not exist")
    if folder.exists() and not folder.is_dir():
        raise InputError(f"regress: the cases folder {folder} is a file")
