"""``trav analyse`` through ``scenarios.cli.main``: outputs, stats JSON and exit codes."""

from __future__ import annotations

import json
import re

import numpy as np
import pytest
from analysis_synth import box, surface

from perception import FIELDS, load_analysed
from scenarios.cli import main


@pytest.fixture()
def scans(tmp_path):
    ground = surface(0, 3, 0, 3, 0.0)
    a = tmp_path / "a.npy"
    np.save(a, np.concatenate([ground, box(1, 1.5, 1, 1.5, 0, 0.5)]))
    b = tmp_path / "b.xyz"
    np.savetxt(b, np.concatenate([ground, [[np.nan, 0, 0]]]))
    return a, b


@pytest.mark.parametrize("suffix", [".npz", ".ply"])
def test_analyse_writes_the_cloud_and_stats(tmp_path, scans, capsys, suffix):
    out, stats = tmp_path / f"out{suffix}", tmp_path / "stats.json"
    rc = main(
        ["analyse", str(scans[0]), str(scans[1]), "--vehicle", "tall", "-o", str(out), "--stats", str(stats)]
    )
    assert rc == 0
    line = capsys.readouterr().out
    assert str(out) in line and "2 scan(s)" in line and "lethal" in line and "ms" in line
    cloud = load_analysed(out)
    assert len(cloud) > 900 and cloud.vehicle == "tall" and set(cloud.arrays()) == set(FIELDS)
    assert np.any(cloud.traversability == 0) and np.any(cloud.traversability == 1)
    entries = json.loads(stats.read_text())
    assert [e["scan_index"] for e in entries] == [0, 1]
    assert entries[1]["points_dropped"] == 1 and entries[1]["file"].endswith("b.xyz")
    for key in ("points_in", "voxels", "new", "old", "same", "changed", "analysed", "timings_ms", "total_ms"):
        assert key in entries[0]
    assert entries[0]["new"] == entries[0]["voxels"] and entries[1]["old"] > 0


def test_voxel_option(tmp_path, scans):
    out = tmp_path / "o.npz"
    assert main(["analyse", str(scans[1]), "--vehicle", "rover", "-o", str(out), "--voxel", "0.3"]) == 0
    assert load_analysed(out).voxel_m == 0.3 and len(load_analysed(out)) == 100


@pytest.mark.parametrize(
    "case, match",
    [
        ("missing", "does not exist"),
        ("vehicle", "neither a preset"),
        ("shape", r"\(N, 3\)"),
        ("broken", "unreadable NPY"),
        ("suffix", "unsupported suffix"),
        ("voxel", "voxel_m"),
    ],
)
def test_user_errors_are_one_line_and_exit_2(tmp_path, scans, capsys, case, match):
    good, out = str(scans[0]), str(tmp_path / "o.npz")
    args = {
        "missing": [str(tmp_path / "none.ply"), "--vehicle", "tall", "-o", out],
        "vehicle": [good, "--vehicle", "no-such-vehicle", "-o", out],
        "shape": [str(tmp_path / "flat.npy"), "--vehicle", "tall", "-o", out],
        "broken": [str(tmp_path / "broken.npy"), "--vehicle", "tall", "-o", out],
        "suffix": [good, "--vehicle", "tall", "-o", str(tmp_path / "o.csv")],
        "voxel": [good, "--vehicle", "tall", "-o", out, "--voxel", "-1"],
    }[case]
    np.save(tmp_path / "flat.npy", np.zeros((10, 2)))
    (tmp_path / "broken.npy").write_bytes(b"\x93NUMPY garbage")
    assert main(["analyse", *args]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("trav analyse: error:") and "\n" not in err
    assert re.search(match, err)
    assert not (tmp_path / "o.npz").exists()
