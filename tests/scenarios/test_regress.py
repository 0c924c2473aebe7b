"""``trav regress``: the JSON report, the comparison with a baseline, JUnit XML and the exit codes."""

from __future__ import annotations

import copy
import json
import math
import xml.etree.ElementTree as ET

import pytest

from perception import InputError
from scenarios import TOLERANCES, RunParams, Tolerance, compare_reports, load_scenario, regress
from scenarios._regress import cases_dir_for
from scenarios.cli import main

FAST = RunParams(labels="truth", attempts=1)
ARGS = ["--labels", "truth", "--attempts", "1", "--workers", "1"]


def _case(**metrics):
    base = {k: 1.0 for k in TOLERANCES}
    base.update(metrics)
    return {
        "ok": True,
        "status": "ok",
        "checks": {"path_exists": True, "speed_limit": True},
        "messages": {
            "path_exists": "a/v: plan status ok (expected ok)",
            "speed_limit": "a/v: speed 0 (expected 0)",
        },
        "failures": [],
        "metrics": base,
        "labels": "truth",
        "scenario_sha256": "a" * 64,
        "vehicle_sha256": "b" * 64,
    }


def test_tolerances_flag_only_what_got_worse_beyond_them():
    base = {"cases": {"a/v": _case(**{"plan.traversal_time_s": 20.0, "perception.lethal_recall": 1.0})}}
    within = {"a/v": _case(**{"plan.traversal_time_s": 20.9, "perception.lethal_recall": 0.995})}
    c = compare_reports(within, base)
    assert (
        c.regressions == c.improvements == c.known_failures == c.notes == c.changed == () and c.compared == 1
    )
    worse = {"a/v": _case(**{"plan.traversal_time_s": 21.5, "perception.lethal_recall": 0.98})}
    c = compare_reports(worse, base)
    assert {r["metric"] for r in c.regressions} == {"plan.traversal_time_s", "perception.lethal_recall"}
    assert c.improvements == ()
    better = {"a/v": _case(**{"plan.traversal_time_s": 15.0})}
    c = compare_reports(better, base)
    assert c.regressions == () and [r["metric"] for r in c.improvements] == ["plan.traversal_time_s"]
    assert Tolerance("lower", rel_tol=0.05).allowed(20.0) == pytest.approx(1.0)


def test_lost_paths_broken_checks_and_known_failures():
    base = {"cases": {"a/v": _case(), "b/v": _case(), "a/gone": _case(), "other/v": _case()}}
    base["cases"]["b/v"]["checks"]["speed_limit"] = False
    now = {"a/v": copy.deepcopy(_case()), "b/v": _case(), "new/v": _case()}
    now["a/v"]["status"] = "no_path"
    now["a/v"]["checks"]["path_exists"] = False
    now["b/v"]["checks"]["speed_limit"] = False
    c = compare_reports(now, base)
    assert {r["metric"] for r in c.regressions} == {"plan.status", "check.path_exists"}
    assert c.known_failures == ("b/v: speed_limit",)
    # a vehicle missing from a scenario that ran is a note; a scenario that did not run is left out
    assert any("a/gone" in n for n in c.notes) and any("new/v" in n for n in c.notes)
    assert not any("other/v" in n for n in c.notes)
    assert any("other/v" in n for n in compare_reports(now, base, full_run=True).notes)
    # NaN or missing metrics (no path) are not compared
    nan = {"a/v": _case(**{"plan.traversal_time_s": math.nan})}
    assert compare_reports(nan, {"cases": {"a/v": _case()}}).regressions == ()


def test_a_changed_scenario_vehicle_or_labels_is_changed_not_a_regression():
    base = {"cases": {"a/v": _case(**{"plan.traversal_time_s": 5.0})}}
    for key, value, word in (
        ("scenario_sha256", "c" * 64, "scenario file changed"),
        ("vehicle_sha256", "d" * 64, "vehicle changed"),
        ("labels", "model", "labels 'model'"),
    ):
        now = {"a/v": _case(**{"plan.traversal_time_s": 50.0})}
        now["a/v"][key] = value
        now["a/v"]["checks"]["speed_limit"] = False
        c = compare_reports(now, base)
        assert c.regressions == () and c.compared == 0 and word in c.changed[0]["message"], key


@pytest.fixture(scope="module")
def small(tmp_path_factory):
    """``regress(["small"])`` with its report and its saved cases."""
    root = tmp_path_factory.mktemp("regress")
    rep = regress(["small"], out=root / "r.json", params=FAST, workers=1)
    return root, rep


def test_regress_report_and_baseline_round_trip(small):
    root, rep = small
    data = json.loads((root / "r.json").read_text())
    assert data["format"] == "trav-stack/regress" and set(data["cases"]) == {"small/rover", "small/tall"}
    assert data["labels"] == "truth" and data["scenarios"] == ["small"]
    # every check holds (the planner keeps the body inside the world: no body_in_world failure)
    assert rep.failing_checks == () and rep.ok and data["ok"]
    sha = data["cases"]["small/rover"]["scenario_sha256"]
    assert len(sha) == 64 and sha == data["cases"]["small/tall"]["scenario_sha256"]
    assert len(list(cases_dir_for(root / "r.json").glob("*.json"))) == 2  # each case saved as it ended
    c = compare_reports(rep.cases, data)
    assert c.regressions == c.improvements == c.notes == () and c.compared == 2
    assert c.known_failures == ()


def test_cli_flags_a_regression_in_junit_xml(small, capsys):
    junitparser = pytest.importorskip("junitparser")
    root, _ = small
    data = json.loads((root / "r.json").read_text())
    faster = copy.deepcopy(data)
    faster["cases"]["small/rover"]["metrics"]["plan.traversal_time_s"] *= 0.5
    (root / "faster.json").write_text(json.dumps(faster))
    xml = root / "junit.xml"
    cases = str(cases_dir_for(root / "r.json"))
    code = main(
        [
            "regress",
            "--scenarios",
            "small",
            *ARGS,
            "--baseline",
            str(root / "faster.json"),
            "-o",
            str(root / "r2.json"),
            "--junit",
            str(xml),
            "--resume",
            cases,
        ]
    )
    assert code == 1
    text = capsys.readouterr().err
    assert "REGRESSION" in text and "plan.traversal_time_s" in text and "labels truth" in text
    assert [r["case"] for r in json.loads((root / "r2.json").read_text())["regressions"]] == ["small/rover"]
    # a JUnit parser reads it: two cases, the rover's failing with the regression
    suites = list(junitparser.JUnitXml.fromfile(str(xml)))
    assert len(suites) == 1 and suites[0].tests == 2 and suites[0].failures == 1
    by_name = {c.name: c for c in suites[0]}
    assert set(by_name) == {"rover (truth)", "tall (truth)"}
    assert not by_name["tall (truth)"].result  # it passes
    (fail,) = by_name["rover (truth)"].result
    assert isinstance(fail, junitparser.Failure) and fail.type == "regression"
    assert "plan.traversal_time_s" in fail.message
    assert by_name["rover (truth)"].classname == "trav.regress.small"
    # and its structure is JUnit's: testsuites > testsuite > testcase, counts as attributes
    root_el = ET.parse(xml).getroot()
    assert root_el.tag == "testsuites" and [e.tag for e in root_el] == ["testsuite"]
    assert {e.tag for e in root_el[0]} == {"properties", "testcase"}
    assert root_el[0].get("failures") == "1" and float(root_el[0].get("time")) > 0


def test_an_edited_scenario_reads_changed_and_fails_with_value_and_bound(small, tmp_path, capsys):
    root, _ = small
    text = load_scenario("small").text
    assert "max_traversal_time_s = 17.0" in text
    edited = tmp_path / "small.toml"
    edited.write_text(text.replace("max_traversal_time_s = 17.0", "max_traversal_time_s = 1.0"))
    code = main(
        [
            "regress",
            "--scenarios",
            str(edited),
            *ARGS,
            "--baseline",
            str(root / "r.json"),
            "-o",
            str(tmp_path / "r.json"),
        ]
    )
    out = capsys.readouterr().err
    assert code == 1  # the new bound fails ...
    assert "REGRESSION" not in out  # ... but it is no regression of the code
    assert "changed small/rover: scenario file changed" in out and "changed small/tall" in out
    fail = [line for line in out.splitlines() if line.startswith("FAIL")]
    rover = [line for line in fail if "small/rover" in line]
    assert len(rover) == 1 and "small/rover: traversal time" in rover[0] and "(expected <= 1 s)" in rover[0]
    report = json.loads((tmp_path / "r.json").read_text())
    assert report["regressions"] == [] and len(report["changed"]) == 2 and report["compared"] == 0


def test_a_subset_compares_only_its_subset(small, capsys):
    root, _ = small
    data = json.loads((root / "r.json").read_text())
    full = copy.deepcopy(data)
    for name in ("low_gate/rover", "low_gate/tall", "water_crossing/rover"):
        full["cases"][name] = copy.deepcopy(data["cases"]["small/rover"])
    (root / "full.json").write_text(json.dumps(full))
    code = main(
        [
            "regress",
            "--scenarios",
            "small",
            *ARGS,
            "--baseline",
            str(root / "full.json"),
            "-o",
            str(root / "r3.json"),
            "--resume",
            str(cases_dir_for(root / "r.json")),
        ]
    )
    out = capsys.readouterr().err
    assert code == 0 and "note:" not in out and "2 compared with the baseline" in out


def test_resumed_cases_are_read_back_not_run(small, tmp_path):
    root, _ = small
    folder = tmp_path / "cases"
    for f in cases_dir_for(root / "r.json").glob("*.json"):
        saved = json.loads(f.read_text())
        saved["result"]["metrics"]["plan"]["length_m"] = 123.0  # marks what is read back
        (folder / f.name).parent.mkdir(exist_ok=True)
        (folder / f.name).write_text(json.dumps(saved))
    rep = regress(["small"], params=FAST, workers=1, cases_dir=folder, resume=True)
    assert {c["metrics"]["plan.length_m"] for c in rep.cases.values()} == {123.0}


def test_bad_baseline_files(tmp_path):
    (tmp_path / "x.json").write_text("{not json")
    with pytest.raises(InputError, match="not JSON"):
        regress(["small"], baseline=tmp_path / "x.json")
    (tmp_path / "y.json").write_text('{"format": "other"}')
    with pytest.raises(InputError, match="trav-stack/regress"):
        regress(["small"], baseline=tmp_path / "y.json")
    assert main(["regress", "--scenarios", "small", "--baseline", str(tmp_path / "missing.json")]) == 2


def test_an_interrupted_regression_keeps_its_finished_cases_and_resumes(tmp_path):
    import signal
    import subprocess
    import sys
    import time

    out = tmp_path / "r.json"
    cases = cases_dir_for(out)
    args = ["regress", "--scenarios", "small", *ARGS, "-o", str(out)]
    cmd = [
        sys.executable,
        "-c",
        "import sys; from scenarios.cli import main; sys.exit(main(sys.argv[1:]))",
        *args,
    ]
    with subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True) as proc:
        try:
            deadline = time.monotonic() + 120
            # a finished file, not the hidden temporary it is written to (.<name>.trav-...tmp.json)
            while time.monotonic() < deadline and not list(cases.glob("[!.]*.json")):
                assert proc.poll() is None, proc.stderr.read()
                time.sleep(0.1)
            proc.send_signal(signal.SIGTERM)
            code = proc.wait(timeout=30)
            err = proc.stderr.read()
        finally:
            if proc.poll() is None:
                proc.kill()
    assert code == 128 + signal.SIGTERM, err
    assert f"1 finished run(s) (of 2) kept in {cases}/" in err and f"--resume {cases}" in err
    assert not out.exists() and len(list(cases.glob("*.json"))) == 1
    assert main([*args, "--resume", str(cases)]) == 0  # every check holds, no baseline
    assert set(json.loads(out.read_text())["cases"]) == {"small/rover", "small/tall"}
