"""``trav run``: the end-to-end runner, its files, its safety checks and its exit codes."""

from __future__ import annotations

import json
import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from costmap import CostGrid
from perception import ConfigError, load_vehicle
from planner import Plan, PlanStatus
from scenarios import Check, RunParams, check_expectations, load_scenario, path_safety, run_scenario
from scenarios._by_terrain import terrain_speeds
from scenarios._expect import over_true_limit
from scenarios._safety import resample_path, swept_cells, truth_reachable
from scenarios._score import Scores
from scenarios.cli import main
from scenarios.sim._scenario import Expectations, Region

FAST = RunParams(labels="truth", attempts=1)


@pytest.fixture(scope="module")
def demo(tmp_path_factory):
    """The default demo (small, its first vehicle, camera labels from the shipped model), with files."""
    out = tmp_path_factory.mktemp("demo")
    return run_scenario(out_dir=out)


def test_demo_run_writes_every_output_and_meets_the_expectations(demo):
    out = demo.out_dir
    for name in (
        "run.rrd",
        "report.md",
        "metrics.json",
        "plan.json",
        "grid.npz",
        "cost.png",
        "speed.png",
        "traversability.png",
    ):
        assert (out / name).stat().st_size > 0, name
    assert demo.scenario == "small" and demo.vehicle == "rover" and demo.labels == "model"
    # the one known failure of the demo is the segmentation's (KNOWN in test_regression_suite.py):
    # the model's classes let the rover plan faster than the true terrain allows
    assert demo.plan.ok and {c.name for c in demo.checks if not c.ok} <= {"max_over_true_limit_mps"}, (
        demo.failures
    )
    m = json.loads((out / "metrics.json").read_text())
    assert m["format"] == "trav-stack/run" and m["ok"] is demo.ok
    assert m["counts"]["images"] > 0  # the camera labels were used
    assert m["plan"]["max_overspeed_mps"] <= 1e-6
    assert m["safety"]["violations"] == 0
    assert {c["name"] for c in m["checks"]} >= {
        "path_exists",
        "max_safety_violations",
        "speed_limit",
        "max_over_true_limit_mps",
        "body_in_world",
        "lethal_recall_min",
    }
    # speed per true terrain class: the demo drives the gravel track
    terrain = {t["terrain"]: t for t in m["terrain"]}
    assert terrain["all"]["distance_m"] == pytest.approx(m["plan"]["length_m"], rel=1e-6)
    assert terrain["gravel"]["distance_m"] > 0.5 * m["plan"]["length_m"]
    assert set(m["timings_s"]) >= {"simulate_s", "perceive_s", "plan_s", "score_s", "total_s"}
    report = (out / "report.md").read_text()
    assert "## Expectations" in report and "![cost grid and path](cost.png)" in report
    assert "| gravel |" in report and "profile / optimum" in report and "inside the known world" in report


def test_recording_holds_the_documented_entities(demo):
    raw = (demo.out_dir / "run.rrd").read_bytes()
    assert raw[:4] == b"RRF2"
    # entity paths and archetype names sit in the (uncompressed) chunk schemas
    for name in (
        b"world/scan",
        b"world/terrain/traversability",
        b"world/terrain/class",
        b"world/cost_grid",
        b"world/path",
        b"world/vehicle",
        b"speed/v",
        b"speed/v_limit",
        b"world/camera/",
        b"GridMap",
        b"Pinhole",
        b"Transform3D",
        b"Tensor",
        b"grid/cost",
        b"grid/traversability",
        b"LineStrips3D",
        b"Scalars",
        b"drive",
    ):
        assert name in raw, name
    rec = json.loads((demo.out_dir / "metrics.json").read_text())["recording"]
    assert rec["file"] == "run.rrd" and rec["recording_id"].startswith("small-rover-")
    assert rec["recording_id"].encode() in raw  # the id the viewer keys the recording by
    rerun_cli = Path(sys.executable).with_name("rerun")  # rerun-sdk's viewer binary checks every archetype
    done = subprocess.run(
        [str(rerun_cli), "rrd", "verify", str(demo.out_dir / "run.rrd")], capture_output=True
    )
    assert done.returncode == 0, done.stderr.decode()[-2000:]


def test_recordings_get_ids_of_their_own():
    from scenarios._recording import recording_id

    sc, veh = load_scenario("small"), load_vehicle("rover")
    assert recording_id(sc, veh) != recording_id(sc, veh)


def test_the_speed_profile_stays_under_its_limit_and_the_path_on_free_truth(demo):
    prof = demo.plan.profile
    assert np.all(prof.v <= prof.v_limit + 1e-6)
    assert demo.safety.violations == 0 and demo.safety.centre_violations == 0
    # the path's own cells are known and traversable in the grid it was planned on
    rows, cols, inside = demo.grid.world_to_index(demo.plan.poses[:, :2])
    assert inside.all() and np.isfinite(demo.grid.cost[rows, cols]).all()


def test_same_scenario_and_seed_give_the_same_metrics(demo):
    again = run_scenario()  # the demo's run again, without files

    def strip(m):
        return json.dumps(
            {k: v for k, v in m.items() if k not in ("timings_s", "recording")}, sort_keys=True, default=str
        )

    assert strip(again.metrics) == strip(demo.metrics)
    assert np.array_equal(again.plan.poses, demo.plan.poses)


def test_cli_exit_codes(tmp_path, capsys):
    assert (
        main(
            [
                "run",
                "small",
                "--vehicle",
                "rover",
                "--labels",
                "truth",
                "--attempts",
                "1",
                "-o",
                str(tmp_path / "ok"),
            ]
        )
        == 0
    )
    text = load_scenario("small").text
    assert "max_traversal_time_s = 17.0" in text  # the rover's bound in small.toml
    (tmp_path / "strict.toml").write_text(
        text.replace("max_traversal_time_s = 17.0", "max_traversal_time_s = 1.0")
    )
    assert (
        main(
            [
                "run",
                str(tmp_path / "strict.toml"),
                "--labels",
                "truth",
                "--attempts",
                "1",
                "-o",
                str(tmp_path / "f"),
            ]
        )
        == 1
    )
    out = capsys.readouterr().err
    assert "FAIL" in out and "traversal time" in out and "expected <= 1 s" in out
    assert main(["run", "no_such_scenario", "-o", str(tmp_path / "x")]) == 2
    assert main(["run", "small", "--vehicle", "no_such_vehicle", "-o", str(tmp_path / "x")]) == 2
    assert "error" in capsys.readouterr().err


def test_cli_runs_a_vehicle_file_and_names_what_it_used(tmp_path, capsys):
    """A vehicle TOML that is neither a preset nor one of the scenario's (it used to be looked up by name)."""
    mule = load_vehicle("rover").to_toml().replace('name = "rover"', 'name = "mule"')
    (tmp_path / "mule.toml").write_text(mule.replace("v_max = 1.5", "v_max = 1.1"))
    code = main(
        [
            "run",
            "small",
            "--vehicle",
            str(tmp_path / "mule.toml"),
            "--labels",
            "truth",
            "--attempts",
            "1",
            "-o",
            str(tmp_path / "m"),
        ]
    )
    out = capsys.readouterr().err
    assert code == 0 and "trav run: small / mule, labels truth (the simulator's class of every point" in out
    m = json.loads((tmp_path / "m" / "metrics.json").read_text())
    assert m["vehicle"] == "mule" and m["plan"]["max_speed_mps"] <= 1.1 + 1e-6
    assert main(["run", "small", "--labels", "truth", "--attempts", "1", "-o", str(tmp_path / "d")]) == 0
    assert "small / rover (the scenario's first vehicle; --vehicle to choose)" in capsys.readouterr().err


def test_run_params_name_the_bad_field():
    for bad, field in (
        (RunParams(labels="perfect"), "labels"),
        (RunParams(attempts=0), "attempts"),
        (RunParams(margin="wide"), "margin"),
        (RunParams(plan_time_s=0), "plan_time_s"),
    ):
        with pytest.raises(ConfigError, match=field):
            bad.validate()


# -- the safety checks on synthetic truth ---------------------------------------------------------


def _truth(lethal: np.ndarray, res: float = 0.1, ldc: np.ndarray | None = None) -> CostGrid:
    h, w = lethal.shape
    t = np.where(lethal, 0.0, 1.0).astype(np.float32)
    layers = {
        "lethal": lethal.astype(bool),
        "lethal_dont_care": np.zeros((h, w), bool) if ldc is None else ldc,
        "cause": np.where(lethal, 2, 0).astype(np.uint8),  # step
        "traversability": t,
        "dont_care": np.zeros((h, w), bool),
        "height": np.zeros((h, w), np.float32),
    }
    return CostGrid(np.zeros(2), res, layers)


def test_resample_path_spacing_and_turns():
    poses = np.array([[0.0, 0.0, 0.0], [1.0, 0.0, math.pi / 2], [1.0, 1.0, math.pi / 2]])
    samples, s = resample_path(poses, spacing_m=0.05, max_turn_deg=5.0)
    assert np.all(np.diff(s) >= 0) and s[-1] == pytest.approx(2.0)
    assert np.max(np.diff(s)) <= 0.05 + 1e-12
    at_corner = samples[np.isclose(s, 1.0)]
    assert np.max(np.abs(np.diff(at_corner[:, 2]))) <= math.radians(5) + 1e-12  # the turn in small steps
    assert at_corner[:, 2].min() == pytest.approx(0.0) and at_corner[:, 2].max() == pytest.approx(math.pi / 2)


def test_swept_rectangle_covers_the_expected_cells():
    grid = _truth(np.zeros((40, 40), bool))
    one = np.array([[2.0, 2.0, 0.0]])
    cells, _, _ = swept_cells(one, np.zeros(1), length_m=1.0, width_m=0.4, grid=grid)
    rows, cols = np.divmod(cells, 40)
    assert (cols.min(), cols.max(), rows.min(), rows.max()) == (15, 25, 18, 22)  # x 1.5..2.5, y 1.8..2.2
    turned = np.array([[2.0, 2.0, math.pi / 2]])
    cells, _, _ = swept_cells(turned, np.zeros(1), length_m=1.0, width_m=0.4, grid=grid)
    rows, cols = np.divmod(cells, 40)
    assert (cols.min(), cols.max(), rows.min(), rows.max()) == (18, 22, 15, 25)


def test_path_safety_counts_what_the_body_covers():
    lethal = np.zeros((60, 100), bool)
    lethal[27, 50] = True  # 0.25 m beside a straight path along y = 3.0 (cell row 27: y 2.7..2.8)
    truth = _truth(lethal)
    path = np.array([[1.0, 3.0, 0.0], [9.0, 3.0, 0.0]])
    narrow = load_vehicle("rover")  # width 0.67: reaches y = 2.665, covers row 26.65.. -> the cell
    s = path_safety(path, narrow, truth)
    assert s.violations == 1 and s.centre_violations == 0 and s.causes["step"] == 1
    assert s.first_violation_s_m == pytest.approx(4.0 - narrow.length / 2, abs=0.06)
    far = path.copy()
    far[:, 1] = 3.5
    assert path_safety(far, narrow, truth).violations == 0
    # marginal cells are counted apart
    marg = path_safety(path, narrow, _truth(lethal, ldc=lethal.copy()))
    assert marg.violations == 0 and marg.marginal == 1
    box = Region(name="box", box_m=(4.0, 2.0, 6.0, 4.0))
    assert path_safety(path, narrow, truth, avoid=(box,)).avoid_m["box"] == pytest.approx(2.0, abs=0.06)


@settings(max_examples=25, deadline=None)
@given(st.floats(0.2, 2.0), st.floats(0.2, 1.5), st.floats(-math.pi, math.pi), st.floats(0.0, 0.5))
def test_a_bigger_body_never_covers_fewer_cells(length, width, yaw, grow):
    grid = _truth(np.zeros((80, 80), bool))
    pose = np.array([[4.0, 4.0, yaw]])
    small, _, _ = swept_cells(pose, np.zeros(1), length_m=length, width_m=width, grid=grid)
    big, _, _ = swept_cells(pose, np.zeros(1), length_m=length + grow, width_m=width + grow, grid=grid)
    assert set(small.tolist()) <= set(big.tolist())


def test_the_body_beyond_the_known_world_is_measured():
    truth = _truth(np.zeros((50, 100), bool))  # x 0..10, y 0..5
    rover = load_vehicle("rover")
    inside = path_safety(np.array([[1.0, 2.5, 0.0], [9.0, 2.5, 0.0]]), rover, truth)
    assert inside.outside_reach_m == 0.0 and inside.outside_m == 0.0
    edge = path_safety(np.array([[1.0, 0.2, 0.0], [9.0, 0.2, 0.0]]), rover, truth)
    assert edge.outside_reach_m == pytest.approx(rover.width / 2 - 0.2, abs=1e-9)  # a corner at y = -0.135
    assert edge.outside_m == pytest.approx(8.0, abs=0.06) and edge.violations == 0
    # turning on the spot at x = 9.7, the body's diagonal sweeps past x = 10 (5 degree steps)
    turn = path_safety(np.array([[1.0, 2.5, 0.0], [9.7, 2.5, 0.0], [9.7, 3.0, math.pi / 2]]), rover, truth)
    assert turn.outside_reach_m == pytest.approx(
        9.7 + math.hypot(rover.length, rover.width) / 2 - 10.0, abs=1e-3
    )


def test_speed_above_the_true_limit_and_how_far():
    s = np.linspace(0.0, 10.0, 101)
    v = np.full(101, 1.0)
    limit = np.where(s < 4.0, 1.5, 0.7)  # 0.3 m/s too fast from 4 m on
    top, metres = over_true_limit(s, v, limit)
    assert top == pytest.approx(0.3) and metres == pytest.approx(6.1, abs=1e-9)
    assert over_true_limit(s, v, limit, slack_mps=0.31)[1] == 0.0
    assert over_true_limit(s, v, np.full(101, 2.0)) == (0.0, 0.0)


def test_speed_per_true_terrain_class_on_a_straight_path():
    from planner import speed_limits, speed_profile

    h, w = 50, 100
    cls = np.full((h, w), 11, np.int16)  # gravel
    cls[:, 50:] = 3  # grass from x = 5 m
    t = np.where(cls == 11, 1.0, 0.5).astype(np.float32)
    grid = CostGrid(np.zeros(2), 0.1, {"traversability": t, "class_id": cls})
    rover = load_vehicle("rover")
    poses = np.array([[1.0, 2.5, 0.0], [9.0, 2.5, 0.0]])
    limits = speed_limits(grid, poses, rover)
    prof = speed_profile(limits, rover)
    rows = {r["terrain"]: r for r in terrain_speeds(poses, prof, limits, limits, grid)}
    assert list(rows) == ["all", "gravel", "grass"] or list(rows) == ["all", "grass", "gravel"]
    assert rows["gravel"]["distance_m"] == pytest.approx(4.0, abs=0.01)
    assert rows["grass"]["distance_m"] == pytest.approx(4.0, abs=0.01)
    assert rows["gravel"]["time_s"] + rows["grass"]["time_s"] == pytest.approx(
        prof.traversal_time_s, abs=1e-6
    )
    floor = rover.v_creep / rover.v_max
    assert rows["gravel"]["v_terrain_mps"] == pytest.approx(rover.v_max)
    assert rows["grass"]["v_terrain_mps"] == pytest.approx(rover.v_max * (floor + (1 - floor) * 0.5))
    assert rows["grass"]["t_mean"] == pytest.approx(0.5) and rows["gravel"]["t_true_mean"] == pytest.approx(
        1.0
    )
    assert rows["all"]["straight_m"] == pytest.approx(8.0)  # a straight path: the curvature never binds
    assert rows["gravel"]["v_max_mps"] <= rover.v_max + 1e-6


def test_truth_reachable_follows_the_inflated_walls():
    lethal = np.zeros((50, 100), bool)
    lethal[:, 50] = True
    lethal[20:30, 50] = False  # a 1 m gap
    truth = _truth(lethal)
    assert truth_reachable(truth, (1.0, 2.5), (9.0, 2.5), radius_m=0.3)
    assert not truth_reachable(truth, (1.0, 2.5), (9.0, 2.5), radius_m=0.6)


def _plan(status: PlanStatus, goal=(9.0, 2.5)) -> Plan:
    return Plan(
        status=status,
        poses=np.zeros((0, 3)),
        length_m=math.inf,
        cost=math.inf,
        profile=None,
        traversal_time_s=math.inf,
        planner="rrtconnect",
        start=np.array([1.0, 2.5, 0.0]),
        goal=np.array([*goal, 0.0]),
        reason="why",
    )


def test_no_path_expectation_needs_a_truly_blocked_refusal():
    lethal = np.zeros((50, 100), bool)
    lethal[20:30, 85:95] = True
    truth = _truth(lethal)
    scores = Scores(*([math.nan] * 6), 0, 0, 0, 0, 0)
    ex = Expectations(path_exists=False, lethal_recall_min=None, false_lethal_max=None)

    def check(pl: Plan) -> Check:
        (c,) = check_expectations(
            ex,
            label="t/v",
            plan=pl,
            scores=scores,
            safety=None,
            min_traversability=math.nan,
            truth=truth,
            half_width_m=0.3,
        )
        return c

    assert check(_plan(PlanStatus.NO_PATH)).ok
    assert check(_plan(PlanStatus.INVALID_GOAL, goal=(9.0, 2.5))).ok  # the goal is on the lethal block
    c = check(_plan(PlanStatus.INVALID_GOAL, goal=(5.0, 2.5)))  # refused, but free in the truth
    assert not c.ok and "free in the truth" in c.message
