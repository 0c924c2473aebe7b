"""``trav`` under SIGTERM and SIGKILL (real processes): the old output stays whole, SIGTERM removes the
temporary files on the way out, and the next run removes what a SIGKILL left."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

TRAV = [sys.executable, "-m", "scenarios"]


def _old_simulation(folder: Path) -> Path:
    out = folder / "sim"
    out.mkdir()
    (out / "meta.json").write_text(json.dumps({"scenario": "small"}))
    (out / "old.txt").write_text("from an earlier run")
    return out


def _start_and_signal(folder: Path, sig: int) -> subprocess.CompletedProcess:
    """``trav simulate small`` into ``folder/sim``; ``sig`` once it writes its new folder."""
    cmd = [*TRAV, "simulate", "small", "-o", str(folder / "sim"), "--no-images", "--no-truth", "-q"]
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    deadline = time.monotonic() + 60
    while time.monotonic() < deadline and proc.poll() is None:
        temps = list(folder.glob(".sim.trav-*.tmpdir/scans/*.npz"))
        if temps:
            break
        time.sleep(0.02)
    else:
        proc.kill()
        pytest.fail(f"the simulation never started writing: {proc.communicate()}")
    os.kill(proc.pid, sig)
    out, err = proc.communicate(timeout=60)
    return subprocess.CompletedProcess(cmd, proc.returncode, out, err)


def test_sigterm_keeps_the_old_output_and_removes_the_temporaries(tmp_path):
    out = _old_simulation(tmp_path)
    done = _start_and_signal(tmp_path, signal.SIGTERM)
    assert done.returncode == 128 + signal.SIGTERM, done.stderr
    assert done.stderr.strip() == "trav simulate: terminated"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["sim"]
    assert sorted(p.name for p in out.iterdir()) == ["meta.json", "old.txt"]


def test_after_sigkill_the_next_run_removes_the_leftovers(tmp_path):
    out = _old_simulation(tmp_path)
    done = _start_and_signal(tmp_path, signal.SIGKILL)
    assert done.returncode == -signal.SIGKILL
    assert sorted(p.name for p in out.iterdir()) == ["meta.json", "old.txt"]
    assert list(tmp_path.glob(".sim.trav-*.tmpdir"))  # a SIGKILL cannot clean up ...
    cmd = [*TRAV, "simulate", "small", "-o", str(out), "--no-images", "--no-truth", "-q"]
    subprocess.run(cmd, check=True, capture_output=True, timeout=120)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["sim"]  # ... the next run does
    assert "old.txt" not in {p.name for p in out.iterdir()} and (out / "scans").is_dir()
