"""``trav regress``: the JSON report, the comparison with a baseline and the exit codes."""

from __future__ import annotations

import copy
import json
import math

import pytest

from perception import InputError
from scenarios import TOLERANCES, RunParams, Tolerance, compare_reports, regress
from scenarios.cli import main

FAST = RunParams(labels="truth", attempts=1)


def _case(**metrics):
    base = {k: 1.0 for k in TOLERANCES}
    base.update(metrics)
    return {"ok": True, "status": "ok", "checks": {"path_exists": True, "speed_limit": True}, "failures": [],
            "metrics": base, "labels": "truth"}  # fmt: skip


def test_tolerances_flag_only_what_got_worse_beyond_them():
    base = {"cases": {"a/v": _case(**{"plan.traversal_time_s": 20.0, "perception.lethal_recall": 1.0})}}
    within = {"a/v": _case(**{"plan.traversal_time_s": 20.9, "perception.lethal_recall": 0.995})}
    reg, imp, known, notes = compare_reports(within, base)
    assert reg == [] and imp == [] and known == [] and notes == []
    worse = {"a/v": _case(**{"plan.traversal_time_s": 21.5, "perception.lethal_recall": 0.98})}
    reg, imp, _, _ = compare_reports(worse, base)
    assert {r["metric"] for r in reg} == {"plan.traversal_time_s", "perception.lethal_recall"} and imp == []
    better = {"a/v": _case(**{"plan.traversal_time_s": 15.0})}
    reg, imp, _, _ = compare_reports(better, base)
    assert reg == [] and [r["metric"] for r in imp] == ["plan.traversal_time_s"]
    assert Tolerance("lower", rel_tol=0.05).allowed(20.0) == pytest.approx(1.0)


def test_lost_paths_broken_checks_and_known_failures():
    base = {"cases": {"a/v": _case(), "b/v": _case(), "gone/v": _case()}}
    base["cases"]["b/v"]["checks"]["speed_limit"] = False
    now = {"a/v": copy.deepcopy(_case()), "b/v": _case(), "new/v": _case()}
    now["a/v"]["status"] = "no_path"
    now["a/v"]["checks"]["path_exists"] = False
    now["b/v"]["checks"]["speed_limit"] = False
    reg, _, known, notes = compare_reports(now, base)
    assert {r["metric"] for r in reg} == {"plan.status", "check.path_exists"}
    assert known == ["b/v: speed_limit"]
    assert any("gone/v" in n for n in notes) and any("new/v" in n for n in notes)
    # NaN or missing metrics (no path) are not compared
    nan = {"a/v": _case(**{"plan.traversal_time_s": math.nan})}
    assert compare_reports(nan, {"cases": {"a/v": _case()}})[0] == []


def test_regress_report_and_baseline_round_trip(tmp_path, capsys):
    out = tmp_path / "r.json"
    rep = regress(["small"], out=out, params=FAST, workers=1)
    data = json.loads(out.read_text())
    assert data["format"] == "trav-stack/regress" and set(data["cases"]) == {"small/rover", "small/tall"}
    assert rep.ok and data["ok"] and rep.failing_checks == ()
    # against itself: nothing regressed
    reg, imp, known, notes = compare_reports(rep.cases, data)
    assert reg == imp == known == notes == []
    # a baseline that was faster: the CLI flags the regression and exits 1
    faster = copy.deepcopy(data)
    faster["cases"]["small/rover"]["metrics"]["plan.traversal_time_s"] *= 0.5
    (tmp_path / "faster.json").write_text(json.dumps(faster))
    code = main(["regress", "--scenarios", "small", "--labels", "truth", "--attempts", "1", "--workers", "1",
                 "--baseline", str(tmp_path / "faster.json"), "-o", str(tmp_path / "r2.json")])  # fmt: skip
    assert code == 1
    text = capsys.readouterr().err
    assert "REGRESSION" in text and "plan.traversal_time_s" in text
    assert [r["case"] for r in json.loads((tmp_path / "r2.json").read_text())["regressions"]] == [
        "small/rover"
    ]


def test_bad_baseline_files(tmp_path):
    (tmp_path / "x.json").write_text("{not json")
    with pytest.raises(InputError, match="not JSON"):
        regress(["small"], baseline=tmp_path / "x.json")
    (tmp_path / "y.json").write_text('{"format": "other"}')
    with pytest.raises(InputError, match="trav-stack/regress"):
        regress(["small"], baseline=tmp_path / "y.json")
    assert main(["regress", "--scenarios", "small", "--baseline", str(tmp_path / "missing.json")]) == 2
