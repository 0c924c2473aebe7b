"""``trav study``: sweeps over seeds and vehicle settings into one tidy table, resumable, on a pool or Ray."""

from __future__ import annotations

import csv
import json
import os
import signal
import subprocess
import sys
import time

import pytest

from perception import ConfigError, InputError, load_vehicle
from scenarios import RunParams, run_study
from scenarios._pairs import PairStore
from scenarios._study import pairs_dir
from scenarios._study_table import table_columns
from scenarios._study_tasks import run_task, study_task, study_tasks, task_key
from scenarios._sweep import parse_setting, vehicle_variants
from scenarios.cli import main

TINY = RunParams(labels="none", attempts=1)


def _rows(path):
    with open(path, newline="") as f:
        return list(csv.DictReader(f))


@pytest.fixture(scope="module")
def sweep(tmp_path_factory):
    """small x rover x seeds 1, 2 x v_max 1, 1.5 on a pool of two workers."""
    out = tmp_path_factory.mktemp("sweep")
    res = run_study(
        ["small"], ["rover"], out_dir=out, params=TINY, seeds=[1, 2], settings={"v_max": [1, 1.5]}, workers=2
    )
    return out, res


def test_a_sweep_with_seeds_gives_one_tidy_table(sweep):
    out, res = sweep
    assert res.runs == 4 and res.resumed == 0 and res.workers == 2
    rows = _rows(out / "results.csv")
    assert tuple(rows[0]) == table_columns(["v_max"]) == res.columns
    runs = [r for r in rows if r["terrain"] == "all"]
    # task order: seeds outside, settings inside
    assert [(r["seed"], r["v_max"]) for r in runs] == [("1", "1.0"), ("1", "1.5"), ("2", "1.0"), ("2", "1.5")]
    for run in runs:
        assert run["status"] == "ok" and run["path_found"] == "True"
        parts = [
            r
            for r in rows
            if r["terrain"] != "all" and (r["seed"], r["v_max"]) == (run["seed"], run["v_max"])
        ]
        assert parts and {r["terrain"] for r in parts} <= {"gravel", "grass", "concrete", "dirt"}
        # the classes split the path: distance and time add up to the whole
        assert sum(float(r["distance_m"]) for r in parts) == pytest.approx(float(run["distance_m"]))
        assert sum(float(r["time_s"]) for r in parts) == pytest.approx(float(run["time_s"]))
        for r in parts:  # the run's own figures repeat on each of its rows
            assert r["profile_time_ratio"] == run["profile_time_ratio"] and r["status"] == "ok"
        assert float(run["v_max_mps"]) <= float(run["v_max"]) + 1e-6
        assert float(run["v_terrain_mps"]) <= float(run["v_max"]) + 1e-6
    slow, fast = (float(runs[0]["time_s"]), float(runs[1]["time_s"]))
    assert slow > 1.2 * fast  # v_max 1 against 1.5 on the same path and seed
    # the swept rover with its own v_max is the scenario's rover: its expectations apply; v_max 1 is not
    assert runs[0]["expectations_ok"] == "" and runs[1]["expectations_ok"] in ("True", "False")
    data = json.loads((out / "results.json").read_text())
    assert (
        data["format"] == "trav-stack/study"
        and len(data["runs"]) == 4
        and data["columns"] == list(res.columns)
    )
    assert {r["config"]["seed"] for r in data["runs"]} == {1, 2}
    for png in ("traversal_time.png", "speed_by_terrain.png", "speed_vs_t.png", "sweep.png"):
        assert (out / png).stat().st_size > 10_000, png
    assert len(list(pairs_dir(out).glob("*.json"))) == 4


def test_the_parquet_table_holds_the_same_rows(sweep):
    pq = pytest.importorskip("pyarrow.parquet", reason="pyarrow is optional")
    out, res = sweep
    table = pq.read_table(out / "results.parquet")
    assert table.column_names == list(res.columns) and table.num_rows == len(res.rows)
    assert (
        str(table.schema.field("distance_m").type) == "double"
        and str(table.schema.field("seed").type) == "int64"
    )
    assert table.column("terrain").to_pylist() == [r["terrain"] for r in res.rows]
    assert table.column("time_s").to_pylist() == [r["time_s"] for r in res.rows]


def test_resume_takes_the_finished_runs_and_runs_only_changed_ones(sweep, tmp_path):
    out, _ = sweep
    before = (out / "results.csv").read_text()
    again = run_study(
        ["small"],
        ["rover"],
        out_dir=out,
        params=TINY,
        seeds=[1, 2],
        settings={"v_max": [1, 1.5]},
        resume=True,
    )
    assert again.resumed == 4 and again.wall_s < 5.0
    assert (out / "results.csv").read_text() == before  # the same table as the uninterrupted study
    # a changed configuration is not a finished one: another labels source runs again
    other = study_tasks(["small"], ["rover"], params=RunParams(labels="truth", attempts=1), seeds=[1])
    assert PairStore(pairs_dir(out)).load(other[0]) is None
    # nor is a run of the same name whose stored configuration differs (an edited file)
    store = PairStore(tmp_path)
    task = study_tasks(["small"], ["rover"], params=TINY, seeds=[1])[0]
    store.save(task, {"rows": [], "metrics": {}, "profile": None})
    assert store.load(task) == {"rows": [], "metrics": {}, "profile": None}
    saved = json.loads(store.path(task).read_text())
    saved["config"]["scenario_sha256"] = "0" * 64
    store.path(task).write_text(json.dumps(saved))
    assert store.load(task) is None


def test_a_task_is_identified_by_its_full_configuration():
    base = study_task("small", "rover", params=TINY)
    assert task_key(base) == task_key(study_task("small", "rover", params=TINY))
    assert base.seed == 1  # the scenario's own
    others = [
        study_task("small", "rover", params=TINY, seed=2),
        study_task("small", "tall", params=TINY),
        study_task("small", "rover", params=RunParams(labels="truth", attempts=1)),
        study_task("small", vehicle_variants(load_vehicle("rover"), {"v_max": [1.0]})[0][0], params=TINY),
    ]
    assert len({task_key(t) for t in [base, *others]}) == 5


def test_settings_are_validated_against_the_vehicles_keys():
    assert parse_setting("v_max=1,1.5,2") == ("v_max", (1, 1.5, 2))
    assert parse_setting("ground.gravel=0.1,0.3") == ("ground.gravel", (0.1, 0.3))
    with pytest.raises(ConfigError, match="vmax: not a vehicle key"):
        parse_setting("vmax=1")
    with pytest.raises(ConfigError, match="KEY=VALUE"):
        parse_setting("v_max")
    with pytest.raises(ConfigError, match="'pebbles' is not a RUGD class"):
        parse_setting("ground.pebbles=0.1")
    with pytest.raises(ConfigError, match="name"):
        parse_setting("name=x")
    rover = load_vehicle("rover")  # v_creep 0.2
    with pytest.raises(ConfigError, match="v_creep"):
        vehicle_variants(rover, {"v_max": [0.1]})
    with pytest.raises(ConfigError, match=r"ground\.gravel"):
        vehicle_variants(rover, {"ground.gravel": [2.0]})
    variants = vehicle_variants(rover, {"v_max": [1, 2], "h_max": [0.1, 0.2]})
    assert [s for _, s in variants] == [
        (("v_max", 1.0), ("h_max", 0.1)),
        (("v_max", 1.0), ("h_max", 0.2)),
        (("v_max", 2.0), ("h_max", 0.1)),
        (("v_max", 2.0), ("h_max", 0.2)),
    ]
    assert all(v.name == "rover" for v, _ in variants) and variants[3][0].h_max == 0.2
    assert vehicle_variants(rover, {"ground.gravel": [0.0]})[0][0].ground["gravel"] == 0.0


def test_study_input_errors(tmp_path):
    from scenarios._pool import run_tasks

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
    with pytest.raises(InputError, match="not both"):
        study_tasks(["small"], seeds=[1], repeats=2)
    with pytest.raises(InputError, match="repeated"):
        study_tasks(["small"], seeds=[1, 1])
    assert [t.seed for t in study_tasks(["small"], ["rover"], repeats=3)] == [1, 2, 3]
    with pytest.raises(InputError, match="resume"):
        run_study(["small"], resume=True)
    assert main(["study", "--scenarios", "small", "--set", "vmax=1", "-o", str(tmp_path)]) == 2
    assert (
        main(["study", "--scenarios", "small", "--set", "v_max=1", "--set", "v_max=2", "-o", str(tmp_path)])
        == 2
    )
    assert main(["study", "--scenarios", "small"]) == 2  # neither -o nor --resume


def test_study_tasks_pair_scenarios_with_their_own_vehicles():
    tasks = study_tasks(["small", "low_gate"])
    assert [(t.scenario, t.vehicle_name) for t in tasks] == [
        ("small", "rover"),
        ("small", "tall"),
        ("low_gate", "rover"),
        ("low_gate", "tall"),
    ]
    assert [t.vehicle_name for t in study_tasks(["small"], ["tractor"])] == ["tractor"]


def test_a_vehicle_file_reaches_the_workers(tmp_path, capsys):
    """A vehicle TOML that is no preset (issue: its name was looked up again in every worker)."""
    mule = (
        load_vehicle("rover")
        .to_toml()
        .replace('name = "rover"', 'name = "mule"')
        .replace("v_max = 1.5", "v_max = 1.2")
    )
    (tmp_path / "mule.toml").write_text(mule)
    code = main(
        [
            "study",
            "--scenarios",
            "small",
            "--vehicles",
            str(tmp_path / "mule.toml"),
            "tall",
            "--labels",
            "none",
            "--attempts",
            "1",
            "--workers",
            "2",
            "-o",
            str(tmp_path / "s"),
        ]
    )
    assert code == 0 and "2 runs (2 with a path)" in capsys.readouterr().err
    runs = [r for r in _rows(tmp_path / "s" / "results.csv") if r["terrain"] == "all"]
    assert [r["vehicle"] for r in runs] == ["mule", "tall"]
    assert float(runs[0]["v_max_mps"]) <= 1.2 + 1e-6
    # in this process too, the task carries the vehicle itself
    task = study_task("small", str(tmp_path / "mule.toml"), params=TINY)
    (tmp_path / "mule.toml").unlink()
    assert run_task(task)["rows"][0]["vehicle"] == "mule"


@pytest.mark.ray
def test_study_on_a_local_ray_instance(tmp_path):
    pytest.importorskip("ray", reason="the optional extra 'cluster' (ray) is not installed")
    res = run_study(["small"], ["rover", "tall"], out_dir=tmp_path, params=TINY, workers=2, backend="ray")
    assert res.backend == "ray"
    runs = [r for r in _rows(tmp_path / "results.csv") if r["terrain"] == "all"]
    assert [r["vehicle"] for r in runs] == ["rover", "tall"] and all(r["path_found"] == "True" for r in runs)
    assert len(list(pairs_dir(tmp_path).glob("*.json"))) == 2  # saved as they came back
    local = run_task(study_task("small", "tall", params=TINY))["rows"][0]
    assert float(runs[1]["time_s"]) == pytest.approx(local["time_s"], abs=1e-9)


def _descendants(pid: int) -> list[int]:
    """Every process below ``pid`` (Linux /proc; the pool's workers hang below a forkserver)."""
    try:
        with open(f"/proc/{pid}/task/{pid}/children") as f:
            kids = [int(c) for c in f.read().split()]
    except FileNotFoundError:
        return []
    return kids + [d for k in kids for d in _descendants(k)]


def _state(pid: int) -> str:
    try:
        with open(f"/proc/{pid}/stat") as f:
            return f.read().rsplit(")", 1)[1].split()[0]
    except FileNotFoundError:
        return "gone"


_TRAV = [sys.executable, "-c", "import sys; from scenarios.cli import main; sys.exit(main(sys.argv[1:]))"]


@pytest.mark.skipif(not os.path.exists("/proc/self/task"), reason="needs Linux /proc")
def test_sigterm_stops_the_study_and_its_workers(tmp_path):
    cmd = [
        *_TRAV,
        "study",
        "--scenarios",
        "forest_trail",
        "--vehicles",
        "rover",
        "tall",
        "--labels",
        "none",
        "--workers",
        "2",
        "-o",
        str(tmp_path / "study"),
    ]
    with subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True) as proc:
        _sigterm_at_once(proc, tmp_path)


def _sigterm_at_once(proc: subprocess.Popen, tmp_path) -> None:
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
        assert "interrupted; 0 finished run(s) (of 2) kept in" in proc.stderr.read()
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


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM], ids=["ctrl-c", "sigterm"])
@pytest.mark.usefixtures("ctrl_c")
def test_an_interrupted_study_keeps_what_finished_and_resumes(tmp_path, sig):
    out = tmp_path / "study"
    args = [
        "study",
        "--scenarios",
        "small",
        "--vehicles",
        "rover",
        "--seeds",
        "1",
        "2",
        "3",
        "--labels",
        "none",
        "--attempts",
        "1",
        "--workers",
        "1",
    ]
    with subprocess.Popen(
        [*_TRAV, *args, "-o", str(out)], stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True
    ) as proc:
        try:
            deadline = time.monotonic() + 120
            # a finished file, not the hidden temporary it is written to (.<name>.trav-...tmp.json)
            while time.monotonic() < deadline and not list(pairs_dir(out).glob("[!.]*.json")):
                assert proc.poll() is None, proc.stderr.read()
                time.sleep(0.1)
            proc.send_signal(sig)
            code = proc.wait(timeout=30)
            err = proc.stderr.read()
        finally:
            if proc.poll() is None:
                proc.kill()
    assert code == (130 if sig == signal.SIGINT else 128 + signal.SIGTERM), err
    kept = list(pairs_dir(out).glob("*.json"))
    assert 1 <= len(kept) < 3 and f"{len(kept)} finished run(s) (of 3) kept in {pairs_dir(out)}/" in err
    assert f"--resume {out}" in err
    assert not (out / "results.csv").exists()
    assert main([*args, "--resume", str(out)]) == 0
    rows = [r for r in _rows(out / "results.csv") if r["terrain"] == "all"]
    assert [r["seed"] for r in rows] == ["1", "2", "3"]
