"""``trav simulate``'s output folder: replaced whole for the same scenario, refused when it holds
something else, replaced anyway with ``--force`` (the simulation itself is stubbed: this is about
the folder, ``tests/scenarios`` runs the real one)."""

from __future__ import annotations

import json

import pytest

import scenarios.sim._simulate as sim
from scenarios.cli import main


@pytest.fixture()
def fake_write(monkeypatch):
    def write(sc, out, **kw):
        (out / "scans").mkdir()
        (out / "scans" / "000000_000000000.npz").write_text("scan")
        (out / "meta.json").write_text(json.dumps({"scenario": sc.name}))
        return sim.SimulationResult(out, 1, 10, 0, {"scans": ["scans/000000_000000000.npz"], "truth": []})

    monkeypatch.setattr(sim, "_write", write)


def test_same_scenario_is_replaced_whole(tmp_path, fake_write, capsys):
    out = tmp_path / "sim"
    (out / "images").mkdir(parents=True)
    (out / "images" / "stale.png").write_text("from a run with images")
    (out / "meta.json").write_text(json.dumps({"scenario": "small"}))
    assert main(["simulate", "small", "-o", str(out)]) == 0
    assert sorted(p.name for p in out.iterdir()) == ["meta.json", "scans"]
    assert sorted(p.name for p in tmp_path.iterdir()) == ["sim"]
    assert str(out) in capsys.readouterr().err


def test_a_foreign_folder_needs_force(tmp_path, fake_write, capsys):
    out = tmp_path / "sim"
    out.mkdir()
    (out / "notes.txt").write_text("mine")
    assert main(["simulate", "small", "-o", str(out)]) == 2
    assert "--force" in capsys.readouterr().err and (out / "notes.txt").exists()
    assert main(["simulate", "small", "-o", str(out), "--force", "-q"]) == 0
    assert sorted(p.name for p in out.iterdir()) == ["meta.json", "scans"]


def test_an_empty_folder_is_taken(tmp_path, fake_write):
    (tmp_path / "sim").mkdir()
    assert main(["simulate", "small", "-o", str(tmp_path / "sim"), "-q"]) == 0
