"""``trav simulate`` and ``trav eval`` on the small scenario (default suite), every built-in (slow)."""

from __future__ import annotations

import json

import numpy as np
import pytest

from costmap import load_grid
from perception import colors_to_ids
from perception.io import read_cloud
from scenarios import evaluate, scenario_names, score_maps, simulate
from scenarios.cli import main
from scenarios.sim._calibration import read_camera_info
from scenarios.sim._files import read_poses_csv


def test_simulate_writes_the_documented_files_reproducibly(tmp_path):
    a = simulate("small", tmp_path / "a")
    b = simulate("small", tmp_path / "b")
    files = sorted(p.relative_to(tmp_path / "a") for p in (tmp_path / "a").rglob("*") if p.is_file())
    assert len(files) == len(list((tmp_path / "b").rglob("*.*")))
    for rel in files:  # same seed, same bytes
        assert (tmp_path / "a" / rel).read_bytes() == (tmp_path / "b" / rel).read_bytes(), rel
    assert a.scans == 4 and a.images == 4 and b.points == a.points
    scan = tmp_path / "a" / a.files["scans"][0]
    with np.load(scan) as z:
        assert (
            z["xyz"].shape[1] == 3 and z["class_id"].shape == (len(z["xyz"]),) and z["pose"].shape == (4, 4)
        )
    assert read_cloud(scan).shape == (len(np.load(scan)["xyz"]), 3)
    stamps, poses = read_poses_csv(tmp_path / "a" / "poses" / "lidar_poses.csv")
    assert len(stamps) == 4 and np.allclose(poses[0], np.load(scan)["pose"])
    cam = read_camera_info(tmp_path / "a" / "calibration" / "cameras" / "camera_front.yaml")
    assert (cam.width, cam.height) == (320, 200)
    from PIL import Image

    mask = colors_to_ids(np.array(Image.open(tmp_path / "a" / a.files["masks"][0])))
    assert mask.shape == (200, 320) and mask.min() >= 0
    truth = load_grid(tmp_path / "a" / "truth" / "tall.npz")
    assert truth.vehicle == "tall" and truth.shape == (100, 140) and truth.layers["lethal"].any()
    meta = json.loads((tmp_path / "a" / "meta.json").read_text())
    assert meta["scans"] == 4 and meta["lidar"]["name"] == "OS1-64"


def test_trav_eval_small(tmp_path, capsys):
    out = tmp_path / "small.json"
    assert main(["eval", "small", "-o", str(out)]) == 0
    report = json.loads(out.read_text())
    assert report["ok"] and set(report["vehicles"]) == {"rover", "tall"}
    for v in report["vehicles"].values():
        assert v["scores"]["lethal_recall"] >= 0.98 and v["scores"]["false_lethal_rate"] <= 0.05
        assert v["scores"]["true_lethal"] > 50
    assert "recall" in capsys.readouterr().err


def test_trav_simulate_and_errors(tmp_path, capsys):
    assert main(["simulate", "small", "-o", str(tmp_path / "s"), "--no-images", "--format", "ply"]) == 0
    assert len(list((tmp_path / "s" / "scans").glob("*.ply"))) == 4
    assert read_cloud(next((tmp_path / "s" / "scans").glob("*.ply"))).shape[1] == 3
    assert main(["eval", str(tmp_path / "missing.toml")]) == 2
    assert "neither a built-in scenario" in capsys.readouterr().err


def _truth(shape=(20, 20)):
    lethal = np.zeros(shape, bool)
    lethal[10, 5:15] = True
    return {
        "lethal": lethal,
        "lethal_dont_care": np.zeros(shape, bool),
        "dont_care": np.zeros(shape, bool),
        "cause": lethal.astype(np.uint8) * 2,
        "traversability": np.where(lethal, 0.0, 0.8),
        "slope_deg": np.full(shape, 5.0),
        "gap_m": np.full(shape, np.nan),
    }


def test_score_maps_rules():
    t = _truth()
    seen = np.ones((20, 20), bool)
    perfect, missed, false = score_maps(t, pred_lethal=t["lethal"], observed=seen, resolution_m=0.1)
    assert (
        perfect.lethal_recall == 1.0
        and perfect.false_lethal_rate == 0.0
        and not missed.any()
        and not false.any()
    )
    shifted = np.roll(t["lethal"], 1, axis=0)  # one cell off: within the 0.15 m tolerance
    s, _, _ = score_maps(t, pred_lethal=shifted, observed=seen, resolution_m=0.1)
    assert s.lethal_recall == 1.0 and s.false_lethal == 0
    half = t["lethal"].copy()
    half[10, 10:] = False
    far = np.zeros((20, 20), bool)
    far[2, 2] = True
    s, missed, false = score_maps(
        t, pred_lethal=half | far, observed=seen, resolution_m=0.1, tolerance_m=0.15
    )
    # cells 5..9 predicted; 10 is within one cell of 9, so 11..14 are missed
    assert s.lethal_recall == pytest.approx(0.6) and s.missed == 4 and s.false_lethal == 1
    assert s.false_lethal_rate == pytest.approx(1 / (400 - 10))
    assert s.recall_by_cause["step"] == pytest.approx(0.6) and np.isnan(s.recall_by_cause["slope"])
    pred_t = np.where(t["lethal"], 0.0, 0.7)
    s, _, _ = score_maps(t, pred_lethal=t["lethal"], observed=seen, pred_t=pred_t, resolution_m=0.1)
    assert s.t_mae == pytest.approx(0.1 * 390 / 400)
    unseen = seen.copy()
    unseen[11, 5:8] = False  # lethal cells next to unobserved ones do not count
    s, _, _ = score_maps(t, pred_lethal=np.zeros((20, 20), bool), observed=unseen, resolution_m=0.1)
    assert s.true_lethal == 6


#: Scenarios whose perception misses its thresholds today, with the cause (the regression suite's
#: KNOWN table and docs/simulation.md name the same).
_PERCEPTION_KNOWN: dict[str, str] = {}


@pytest.mark.slow
@pytest.mark.parametrize(
    "name",
    [
        pytest.param(n, marks=pytest.mark.xfail(strict=True, reason=_PERCEPTION_KNOWN[n]))
        if n in _PERCEPTION_KNOWN
        else n
        for n in scenario_names()
        if n != "small"
    ],
)
def test_builtin_scenarios_meet_the_perception_thresholds(name):
    report = evaluate(name)
    assert report.ok, report.failures
