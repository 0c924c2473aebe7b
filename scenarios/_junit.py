"""A regression run as JUnit XML, the test-report format CI servers read (GitLab, Jenkins, GitHub actions).

One ``<testsuite name="trav regress">`` in a ``<testsuites>`` root; one ``<testcase>`` per case,
``classname`` ``trav.regress.<scenario>``, ``name`` the vehicle and the labels, ``time`` the run's
wall time. A case with an expectation failing that is not a known failure, or with a regression
against the baseline, holds one ``<failure>`` (``message``: the first line, each with its value and
bound; the text: every line); a case whose only failing expectations failed in the baseline too is
``<skipped>`` (a known failure); a case whose scenario, vehicle or labels changed since the baseline
says so in ``<system-out>``. The suite's ``<properties>`` name the labels and the baseline.
"""

from __future__ import annotations

import xml.etree.ElementTree as ET
from pathlib import Path
from typing import Any

from perception import write_text_atomic

__all__ = ["junit_xml", "write_junit"]


def _time(v: Any) -> str:
    return f"{float(v):.3f}" if isinstance(v, (int, float)) else "0"


def junit_xml(report: Any) -> str:
    """The report (:class:`RegressionReport`) as JUnit XML text."""
    known = set(report.known_failures)
    regressed: dict[str, list[str]] = {}
    for r in report.regressions:
        regressed.setdefault(r["case"], []).append(f"REGRESSION {r['message']}")
    changed = {c["case"]: c["message"] for c in report.comparison.changed}
    failing: dict[str, list[tuple[str, str]]] = {}
    for name, check, message in report.failing:
        failing.setdefault(name, []).append((check, message))
    suite = ET.Element("testsuite", name="trav regress")
    props = ET.SubElement(suite, "properties")
    ET.SubElement(props, "property", name="labels", value=str(report.labels))
    ET.SubElement(props, "property", name="baseline", value=str(report.baseline or ""))
    n_fail = n_skip = 0
    total = 0.0
    for name, case in report.cases.items():
        scenario, _, vehicle = name.partition("/")
        tc = ET.SubElement(
            suite,
            "testcase",
            classname=f"trav.regress.{scenario}",
            name=f"{vehicle} ({case['labels']})",
            time=_time(case.get("time_s")),
        )
        total += float(case.get("time_s") or 0.0)
        new = [f"FAIL {m}" for check, m in failing.get(name, []) if f"{name}: {check}" not in known]
        lines = new + regressed.get(name, [])
        old = [f"known {m}" for check, m in failing.get(name, []) if f"{name}: {check}" in known]
        if lines:
            n_fail += 1
            kind = "regression" if not new else failing[name][0][0]
            fail = ET.SubElement(tc, "failure", message=lines[0], type=kind)
            fail.text = "\n".join(lines + old)
        elif old:
            n_skip += 1
            ET.SubElement(tc, "skipped", message=f"known failure: {old[0]}").text = "\n".join(old)
        if name in changed:
            ET.SubElement(tc, "system-out").text = changed[name]
    for key, value in (
        ("tests", len(report.cases)),
        ("failures", n_fail),
        ("errors", 0),
        ("skipped", n_skip),
    ):
        suite.set(key, str(value))
    suite.set("time", _time(total))
    root = ET.Element("testsuites", name="trav regress")
    for key in ("tests", "failures", "errors", "skipped", "time"):
        root.set(key, suite.get(key, "0"))
    root.append(suite)
    ET.indent(root)
    return '<?xml version="1.0" encoding="UTF-8"?>\n' + ET.tostring(root, encoding="unicode") + "\n"


def write_junit(path: str | Path, report: Any) -> Path:
    """Write :func:`junit_xml` to ``path`` atomically; returns the path."""
    write_text_atomic(path, junit_xml(report))
    return Path(path)
