"""Outputs of a verb are written together or not at all, and what every verb checks before its work
(seeds, yaws, ROS names, --resume, --fast) agrees with the libraries it guards. The bad-input cases
themselves are in ``corpus_outputs.py``; here the work is stubbed where it would be slow, and a
failure is made to happen after the work, while the outputs are being written."""

from __future__ import annotations

import json
import math
from pathlib import Path

import corpus_build as cb
import pytest
from test_bad_input import snapshot

from perception import InputError
from scenarios.cli import main


def _leftovers(folder: Path) -> list[str]:
    """Temporary files, staging folders and journals of the atomic writers."""
    return sorted(str(p.relative_to(folder)) for p in folder.rglob(".*trav*"))


# ---- trav plan: the plan and its picture ----------------------------------------------------------


def _plan_argv(d: Path, *extra: str) -> list[str]:
    g = cb.grid(d)
    return [
        "plan",
        g,
        "--vehicle",
        "rover",
        "--start",
        "2,2",
        "--goal",
        "9,5",
        "-o",
        str(d / "keep.json"),
        "--time",
        "0.2",
        "--planner",
        "rrtconnect",
        "--seed",
        "1",
        *extra,
    ]


def test_plan_keeps_the_old_plan_when_its_picture_fails(tmp_path, monkeypatch, capsys):
    import planner

    argv = _plan_argv(tmp_path, "--png", str(tmp_path / "p.png"), "-q")
    (tmp_path / "keep.json").write_text("the old plan")

    def boom(path, *args, **kw):
        Path(path).write_bytes(b"half a picture")
        raise OSError(28, "No space left on device", str(path))

    monkeypatch.setattr(planner, "save_plan_png", boom)
    before = snapshot(tmp_path)
    assert main(argv) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("trav plan: error: No space left on device"), err
    assert snapshot(tmp_path) == before  # the old plan whole, no picture, no temporary file
    monkeypatch.undo()
    assert main(argv) == 0
    assert json.loads((tmp_path / "keep.json").read_text())["status"] == "ok"
    assert (tmp_path / "p.png").read_bytes()[:4] == b"\x89PNG" and _leftovers(tmp_path) == []


# ---- trav regress: the report and its JUnit XML ---------------------------------------------------


def _fake_cases(monkeypatch):
    """``run_pairs`` of the regression returns finished cases at once (every check holds)."""
    import scenarios._regress as reg
    from scenarios._pairs import PairRun

    def run_pairs(tasks, **kw):
        def metrics(t):
            return {
                "ok": True,
                "plan": {"status": "ok"},
                "checks": [{"name": "path_exists", "ok": True, "message": "a path"}],
                "failures": [],
                "labels": t.params.labels,
                "scenario": t.scenario,
                "vehicle": t.vehicle_name,
                "timings_s": {"total_s": 1.0},
            }

        return PairRun(results=tuple({"metrics": metrics(t)} for t in tasks), resumed=0)

    monkeypatch.setattr(reg, "run_pairs", run_pairs)


def test_regress_writes_report_and_junit_together(tmp_path, monkeypatch, capsys):
    import scenarios._junit as junit

    _fake_cases(monkeypatch)
    out, xml = tmp_path / "keep.json", tmp_path / "r.xml"
    out.write_text("the old report")
    argv = ["regress", "--scenarios", "small", "-o", str(out), "--junit", str(xml)]

    def boom(path, report):
        Path(path).write_text("<half")
        raise OSError(28, "No space left on device", str(path))

    real = junit.write_junit
    monkeypatch.setattr(junit, "write_junit", boom)
    before = snapshot(tmp_path)
    assert main(argv) == 2
    assert len(capsys.readouterr().err.strip().splitlines()) == 1
    assert snapshot(tmp_path) == before
    monkeypatch.setattr(junit, "write_junit", real)
    assert main(argv) == 0
    err = capsys.readouterr().err
    assert not err.startswith("\n") and "2/2 cases meet their expectations" in err  # no empty first line
    assert json.loads(out.read_text())["ok"] is True and xml.read_text().startswith("<?xml")
    assert _leftovers(tmp_path) == []


def test_zero_cases_are_never_a_pass(tmp_path, monkeypatch):
    from scenarios._regress import RegressionReport, regress

    assert RegressionReport(cases={}, failures=()).ok is False
    assert RegressionReport(cases={}, failures=()).to_dict()["ok"] is False
    _fake_cases(monkeypatch)
    with pytest.raises(InputError, match=r"low_gate is marked slow, and --fast \(include_slow=False\)"):
        regress(["low_gate"], include_slow=False, out=tmp_path / "r.json")
    with pytest.raises(InputError, match="low_gate is marked slow"):
        regress(["small", "low_gate"], include_slow=False, out=tmp_path / "r.json")
    with pytest.raises(InputError, match=r"nothing to resume in .*nosuch: the folder does not exist"):
        regress(["small"], cases_dir=tmp_path / "nosuch", resume=True)
    assert list(tmp_path.iterdir()) == []
    # --fast over the default set leaves the slow ones out, as before
    rep = regress(None, include_slow=False, out=tmp_path / "r.json")
    assert rep.ok and rep.cases and "low_gate" not in rep.scenarios


# ---- trav study: the tables and the plots ---------------------------------------------------------


def test_study_writes_its_tables_together(tmp_path, monkeypatch, capsys):
    import scenarios._study as study
    from scenarios._pairs import PairRun

    monkeypatch.setattr(
        study,
        "run_pairs",
        lambda tasks, **kw: PairRun(results=tuple({"rows": [], "metrics": {}} for _ in tasks), resumed=0),
    )
    monkeypatch.setattr(study, "plot_study", lambda *a: [])
    out = tmp_path / "s"
    out.mkdir()
    (out / "results.csv").write_text("the old table")

    def boom(path, rows, columns):
        Path(path).write_bytes(b"PAR1 half")
        raise OSError(28, "No space left on device", str(path))

    real = study.write_parquet
    monkeypatch.setattr(study, "write_parquet", boom)
    common = ["study", "--scenarios", "small", "--vehicles", "rover", "--labels", "none"]
    argv = [*common, "-o", str(out)]
    before = snapshot(tmp_path)
    assert main(argv) == 2
    assert len(capsys.readouterr().err.strip().splitlines()) == 1
    assert snapshot(tmp_path) == before
    monkeypatch.setattr(study, "write_parquet", real)
    assert main(argv) == 0
    err = capsys.readouterr().err
    assert err.startswith("trav study: 1 runs"), err  # no empty first line
    assert (out / "results.csv").read_text().startswith("scenario,") and (out / "results.json").is_file()
    assert _leftovers(tmp_path) == []
    # a study to resume is a folder that exists (docs/running.md: an empty one is a study not begun)
    with pytest.raises(InputError, match="nothing to resume, the folder does not exist"):
        study.run_study(["small"], ["rover"], out_dir=tmp_path / "nosuch", resume=True)
    (tmp_path / "empty").mkdir()
    assert main([*common, "--resume", str(tmp_path / "empty"), "-q"]) == 0
    assert (tmp_path / "empty" / "results.csv").is_file()


# ---- trav run: the files of a run ------------------------------------------------------------------


def test_run_replaces_its_files_together_or_not_at_all(tmp_path, monkeypatch, capsys):
    import scenarios

    def half_a_run(sc, *, out_dir, **kw):
        for name in ("run.rrd", "plan.json", "grid.npz"):
            (Path(out_dir) / name).write_text("new")
        raise InputError("the report could not be drawn")

    monkeypatch.setattr(scenarios, "run_scenario", half_a_run)
    old = tmp_path / "old"
    old.mkdir()
    for name in ("run.rrd", "plan.json", "metrics.json"):
        (old / name).write_text("old")
    before = snapshot(tmp_path)
    assert main(["run", "small", "-o", str(old), "--labels", "none", "-q"]) == 2
    assert capsys.readouterr().err.strip() == "trav run: error: the report could not be drawn"
    assert snapshot(tmp_path) == before  # every old file as it was, nothing new, no staging folder
    # a folder the failed run would have made is not left behind, nor its parents
    assert main(["run", "small", "-o", str(tmp_path / "a" / "b"), "--labels", "none", "-q"]) == 2
    assert snapshot(tmp_path) == before


def test_run_writes_its_files_into_the_folder(tmp_path, capsys):
    out = tmp_path / "r"
    (out / "stale").mkdir(parents=True)
    (out / "notes.txt").write_text("mine")
    assert main(["run", "small", "-o", str(out), "--labels", "none", "--attempts", "1"]) in (0, 1)
    err = capsys.readouterr().err
    assert err.startswith("trav run: small / rover"), err  # no progress display on a pipe
    names = {p.name for p in out.iterdir()}
    assert names == {"stale", "notes.txt", "run.rrd", "report.md", "cost.png", "speed.png"} | {
        "traversability.png",
        "metrics.json",
        "plan.json",
        "grid.npz",
    }
    metrics = json.loads((out / "metrics.json").read_text())
    assert metrics["recording"]["file"] == "run.rrd" and _leftovers(tmp_path) == []


# ---- trav train-segmentation: the model and its report ---------------------------------------------


def test_train_segmentation_writes_model_and_report_together(tmp_path, monkeypatch, capsys):
    pytest.importorskip("torch")
    import types

    import perception.training as training

    rugd = tmp_path / "rugd"
    for sub in ("images", "annotations"):
        (rugd / sub).mkdir(parents=True)
        cb.good_png(rugd / sub, "a.png")
        cb.good_png(rugd / sub, "b.png")
    model, report = tmp_path / "m.onnx", tmp_path / "r.json"
    model.write_text("the old model")

    def fail(out, **kw):
        Path(out).write_text("half a model")
        raise InputError("out of memory in epoch 3")

    def succeed(out, **kw):
        Path(out).write_text("a model")
        info = types.SimpleNamespace(version="2.test")
        return types.SimpleNamespace(
            path=Path(out), info=info, parameters=1, seconds=1.0, cpu_seconds=1.0, loss=[0.5],
            calibration=None, offsets=None, scores={}, confidence={},
        )  # fmt: skip

    argv = ["train-segmentation", "--rugd", str(rugd), "--hold-out", "a", "-o", str(model)]
    argv += ["--report", str(report)]
    monkeypatch.setattr(training, "train_segmentation_model", fail)
    before = snapshot(tmp_path)
    assert main(argv) == 2
    assert capsys.readouterr().err.strip() == "trav train-segmentation: error: out of memory in epoch 3"
    assert snapshot(tmp_path) == before
    monkeypatch.setattr(training, "train_segmentation_model", succeed)
    assert main([*argv, "-q"]) == 0
    assert model.read_text() == "a model" and json.loads(report.read_text())["model"] == str(model)
    assert _leftovers(tmp_path) == []


# ---- no empty first line on stderr: rich's progress display only on a terminal --------------------


def test_simulate_says_one_line_on_a_pipe(tmp_path, monkeypatch, capsys):
    import scenarios.sim._simulate as sim

    def write(sc, out, **kw):
        (out / "meta.json").write_text(json.dumps({"scenario": sc.name}))
        if kw.get("progress"):
            kw["progress"](1, 1)
        return sim.SimulationResult(out, 1, 10, 0, {"scans": [], "truth": []})

    monkeypatch.setattr(sim, "_write", write)
    assert main(["simulate", "small", "-o", str(tmp_path / "sim")]) == 0
    err = capsys.readouterr().err
    assert err.startswith(f"{tmp_path / 'sim'}: 1 scans") and len(err.splitlines()) == 1, repr(err)
    assert main(["simulate", "nosuch", "-o", str(tmp_path / "sim")]) == 2
    assert capsys.readouterr().err.startswith("trav simulate: error: ")


# ---- the verbs' limits are the libraries' ----------------------------------------------------------


def test_the_verbs_limits_are_those_of_the_libraries():
    import planner._validate as pv
    import scenarios._verbs._checks as checks
    import scenarios._verbs.plan as plan_verb
    from scenarios.sim._scenario import MAX_PLAN_YAW_DEG, MAX_SCENARIO_SEED

    assert checks.MAX_PLAN_SEED == pv.MAX_SEED
    assert checks.MAX_SCENARIO_SEED == MAX_SCENARIO_SEED == pv.MAX_SEED - 1
    assert plan_verb.MAX_YAW_RAD == pv.MAX_YAW_RAD == pytest.approx(math.radians(MAX_PLAN_YAW_DEG))
    torch_train = pytest.importorskip("perception.training._train")
    assert checks.MAX_TRAIN_SEED == torch_train.MAX_SEED


def test_training_seeds_the_trainer_takes():
    pytest.importorskip("torch")
    from dataclasses import replace

    import torch

    from perception import ConfigError
    from perception.training import TrainConfig
    from scenarios._verbs._checks import MAX_TRAIN_SEED

    torch.manual_seed(MAX_TRAIN_SEED)  # the largest seed the verb takes is one torch takes
    replace(TrainConfig(), seed=MAX_TRAIN_SEED).validate()
    for bad in (-1, MAX_TRAIN_SEED + 1, 1.5, True):
        with pytest.raises(ConfigError, match=r"TrainConfig\.seed must be an integer in \[0, 1844"):
            replace(TrainConfig(), seed=bad).validate()


def test_plan_refuses_a_yaw_that_holds_no_angle():
    import numpy as np

    from costmap import CostGrid
    from planner import plan

    grid = CostGrid(
        origin_xy_m=np.zeros(2),
        resolution_m=0.2,
        layers={"cost": np.ones((40, 60), np.float32)},
        vehicle="rover",
    )
    with pytest.raises(
        InputError, match=r"start yaw must be within \+-628\.3 rad \(100 turns\), got 1e\+300"
    ):
        plan(grid, (2, 2, 1e300), (9, 5), vehicle="rover")
    with pytest.raises(InputError, match=r"goal yaw must be within"):
        plan(grid, (2, 2), (9, 5, -700.0), vehicle="rover")


def test_the_highest_seeds_a_study_takes(tmp_path):
    from scenarios import RunParams
    from scenarios._study_tasks import study_task, study_tasks

    one = RunParams(labels="none", attempts=1)
    top = [t.seed for t in study_tasks(["small"], ["rover"], params=one, seeds=[4294967294])]
    assert top == [4294967294]  # planning with 4294967295 only: the largest planning seed
    with pytest.raises(InputError, match=r"seeds 4294967295 to 4294967296"):
        study_tasks(["small"], ["rover"], params=RunParams(labels="none", attempts=2), seeds=[4294967294])
    with pytest.raises(InputError, match=r"a scenario seed must be an integer in \[0, 4294967294\]"):
        study_tasks(["small"], ["rover"], params=one, seeds=[4294967295])
    with pytest.raises(InputError, match=r"planning seed 4294967295: 4 planning attempt"):
        study_task("small", "rover", params=RunParams(labels="none", seed=4294967295))
    with pytest.raises(InputError, match=r"seed 4294967295 \(its seed 1 and the repeats after it\)"):
        study_task("small", "rover", params=one, seed=4294967295)


@pytest.mark.parametrize("topic", ["/grid_map", "/a/b_c/d1", "/_x", "/A9/z", "/" + "a" * 246])
def test_valid_ros2_topics_pass(topic):
    from scenarios._verbs._checks import ros2_topic

    assert ros2_topic(topic) == topic
