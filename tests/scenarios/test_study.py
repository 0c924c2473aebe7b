"""``trav study``: (scenario, vehicle) pairs on a local process pool and on a local Ray instance."""

from __future__ import annotations

import csv
import json
import os
import signal
import subprocess
import sys
import time

import pytest

from perception import ConfigError, InputError
from scenarios import RunParams, run_study
from scenarios._study import COLUMNS, StudyTask, run_task, run_tasks, study_tasks
from scenarios.cli import main

TINY = RunParams(labels="none", attempts=1)


def _rows(path):
    with open(path, newline="") as f:
        return list(csv.DictReader(f))


def test_study_on_a_local_process_pool(tmp_path):
    res = run_study(["small"], ["rover", "tall"], out_dir=tmp_path, params=TINY, workers=2)
    assert res.backend == "local" and res.workers == 2
    rows = _rows(tmp_path / "results.csv")
    assert list(rows[0]) == list(COLUMNS)
    assert [(r["scenario"], r["vehicle"]) for r in rows] == [
        ("small", "rover"),
        ("small", "tall"),
    ]  # task order
    for r in rows:
        assert (
            r["path_found"] == "True" and float(r["traversal_time_s"]) > 0 and float(r["time_ratio"]) >= 0.99
        )
        assert float(r["mean_speed_mps"]) == pytest.approx(
            float(r["length_m"]) / float(r["traversal_time_s"])
        )
        assert r["safety_violations"] != ""
    data = json.loads((tmp_path / "results.json").read_text())
    assert data["format"] == "trav-stack/study" and len(data["runs"]) == 2
    for png in ("traversal_time.png", "speed_vs_t.png"):
        assert (tmp_path / png).stat().st_size > 10_000
    # the same task run in this process gives the same row (the pool does not change results)
    here = run_task(StudyTask("small", "rover", TINY))["row"]
    for k in ("length_m", "traversal_time_s", "min_traversability", "safety_violations"):
        assert str(here[k]) == rows[0][k], k


@pytest.mark.ray
def test_study_on_a_local_ray_instance(tmp_path):
    pytest.importorskip("ray", reason="the optional extra 'cluster' (ray) is not installed")
    res = run_study(["small"], ["rover", "tall"], out_dir=tmp_path, params=TINY, workers=2, backend="ray")
    assert res.backend == "ray"
    rows = _rows(tmp_path / "results.csv")
    assert [r["vehicle"] for r in rows] == ["rover", "tall"] and all(r["path_found"] == "True" for r in rows)
    local = run_tasks([StudyTask("small", "tall", TINY)], workers=1)[0]["row"]
    assert rows[1]["traversal_time_s"] == str(local["traversal_time_s"])


def test_study_input_errors(tmp_path):
    with pytest.raises(InputError, match="backend"):
        run_tasks([], backend="slurm")
    with pytest.raises(InputError, match="ray_address"):
        run_tasks([], backend="local", ray_address="auto")
    with pytest.raises(InputError, match="workers"):
        run_tasks([], workers=0)
    with pytest.raises(ConfigError):
        study_tasks(["no_such_scenario"])
    with pytest.raises(ConfigError):
        study_tasks(["small"], ["no_such_vehicle"])
    with pytest.raises(InputError, match="at least one"):
        run_study([], out_dir=tmp_path)


def test_study_tasks_pair_scenarios_with_their_own_vehicles():
    tasks = study_tasks(["small", "low_gate"])
    assert [(t.scenario, t.vehicle) for t in tasks] == [
        ("small", "rover"),
        ("small", "tall"),
        ("low_gate", "rover"),
        ("low_gate", "tall"),
    ]
    assert [t.vehicle for t in study_tasks(["small"], ["tractor"])] == ["tractor"]


def test_cli_study(tmp_path, capsys):
    code = main(
        [
            "study",
            "--scenarios",
            "small",
            "--vehicles",
            "rover",
            "--labels",
            "none",
            "--workers",
            "1",
            "-o",
            str(tmp_path),
        ]
    )
    assert code == 0 and "1 pairs (1 with a path)" in capsys.readouterr().err
    assert (
        main(
            [
                "study",
                "--scenarios",
                "small",
                "--backend",
                "ray",
                "--ray-address",
                "x",
                "--workers",
                "0",
                "-o",
                str(tmp_path),
            ]
        )
        == 2
    )


def _descendants(pid: int) -> list[int]:
    """Every process below ``pid`` (Linux /proc; the pool's workers hang below a forkserver)."""
    try:
        with open(f"/proc/{pid}/task/{pid}/children") as f:
            kids = [int(c) for c in f.read().split()]
    except FileNotFoundError:
        return []
    return kids + [d for k in kids for d in _descendants(k)]


@pytest.mark.skipif(not os.path.exists("/proc/self/task"), reason="needs Linux /proc")
def test_sigterm_stops_the_study_and_its_workers(tmp_path):
    cmd = [sys.executable, "-c", "import sys; from scenarios.cli import main; sys.exit(main(sys.argv[1:]))",
           "study", "--scenarios", "forest_trail", "--vehicles", "rover", "tall", "--labels", "none",
           "--workers", "2", "-o", str(tmp_path / "study")]  # fmt: skip
    proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        deadline = time.monotonic() + 60
        below: list[int] = []
        while time.monotonic() < deadline and len(below) < 4:  # forkserver, tracker, 2 workers
            time.sleep(0.2)
            below = _descendants(proc.pid)
            assert proc.poll() is None, "the study ended before it could be interrupted"
        assert len(below) >= 4
        time.sleep(1.0)  # into the tasks
        below = _descendants(proc.pid)
        proc.send_signal(signal.SIGTERM)
        # at once, not after the running tasks (each takes > 10 s; measured 0.1 s to exit)
        assert proc.wait(timeout=5) == 128 + signal.SIGTERM
        deadline = time.monotonic() + 5
        alive = below
        while alive and time.monotonic() < deadline:
            time.sleep(0.2)
            alive = [w for w in below if _state(w) not in ("gone", "Z")]
        assert not alive, f"processes left running: {alive}"
        assert not (tmp_path / "study" / "results.csv").exists()
    finally:
        if proc.poll() is None:
            proc.kill()


def _state(pid: int) -> str:
    try:
        with open(f"/proc/{pid}/stat") as f:
            return f.read().rsplit(")", 1)[1].split()[0]
    except FileNotFoundError:
        return "gone"
