"""The perception benchmarks that the docs' figures come from still run (slow: they simulate scans)."""

from __future__ import annotations

import importlib.util
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[2]
DATA = Path(os.environ.get("TRAV_SHARED_DATA", ROOT.parent / "shared" / "data"))

pytestmark = pytest.mark.slow


def _bench(name: str):
    spec = importlib.util.spec_from_file_location(f"bench_{name}", ROOT / "bench" / f"{name}.py")
    mod = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = mod
    spec.loader.exec_module(mod)
    return mod


def test_the_map_size_benchmark_runs_and_its_far_ground_is_one_voxel_per_column(capsys):
    mod = _bench("perception_map_size")
    far = mod.far_ground(10_000, 0.1)
    assert far.shape == (10_000, 3)
    cols = np.unique(np.floor(far[:, :2] / 0.1).astype(np.int64), axis=0)
    assert len(cols) == len(far)
    mod.main(["--sizes", "3000", "--scans", "3", "--skip", "1", "--repeats", "1"])
    out = capsys.readouterr().out
    assert "N = 3,000: total" in out and "load average" in out


def test_the_map_size_benchmark_names_bad_options():
    mod = _bench("perception_map_size")
    with pytest.raises(SystemExit):
        mod.main(["--sizes", "many"])


@pytest.mark.skipif(
    subprocess.run(["git", "-C", str(ROOT), "rev-parse", "HEAD"], capture_output=True).returncode != 0
    or not (DATA / "monoforce").is_dir(),
    reason="needs a git checkout and ../shared/data/monoforce",
)
def test_the_ab_benchmark_compares_with_a_revision(capsys):
    mod = _bench("perception_ab")
    mod.main(["--against", "HEAD", "--scans", "tradr_2022", "--repeats", "1"])
    out = capsys.readouterr().out
    assert "tradr_2022 (131,072 points, same cloud: " in out  # True unless the tree changes the analysis
    with pytest.raises(SystemExit, match="no revision"):
        mod.main(["--against", "no-such-revision-here", "--scans", "tradr_2022"])


def test_the_drive_and_rescan_benchmarks_run(capsys):
    _bench("perception_drive").main(
        ["--scenario", "small", "--step", "0.8", "--repeats", "3", "--blocks", "3"]
    )
    _bench("perception_rescan").main(
        ["--scenarios", "small", "--poses", "2", "--rounds", "1", "--repeats", "3"]
    )
    out = capsys.readouterr().out
    assert "small" in out and "load average" in out
