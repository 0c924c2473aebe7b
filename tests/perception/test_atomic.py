"""Atomic writes: single files, groups that appear together, folder swaps, leftovers of killed runs,
and outputs that would replace inputs."""

from __future__ import annotations

import os
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

from perception import InputError, atomic_dir, atomic_outputs, atomic_path, atomic_paths, check_outputs
from perception._atomic import remove_stale


def _names(folder: Path) -> list[str]:
    return sorted(p.name for p in folder.iterdir())


def test_a_group_appears_together_or_not_at_all(tmp_path):
    a, b = tmp_path / "a.txt", tmp_path / "sub" / "b.txt"
    a.write_text("old a")
    with pytest.raises(RuntimeError), atomic_paths(a, b) as (ta, tb):
        ta.write_text("new a")
        tb.write_text("new b")
        raise RuntimeError("the second writer failed")
    assert a.read_text() == "old a" and not b.exists()
    assert _names(tmp_path) == ["a.txt", "sub"] and _names(tmp_path / "sub") == []
    with atomic_paths(a, b) as (ta, tb):
        assert ta.name.startswith(".a.txt.trav-") and ta.suffix == ".txt"
        ta.write_text("new a")
        tb.write_text("new b")
    assert (a.read_text(), b.read_text()) == ("new a", "new b")
    assert _names(tmp_path) == ["a.txt", "sub"]  # no journal, no temporary file left


def test_a_group_with_a_folder_in_the_way_moves_nothing(tmp_path):
    (tmp_path / "b.png").mkdir()
    (tmp_path / "a.npz").write_text("old")
    with pytest.raises(IsADirectoryError), atomic_paths(tmp_path / "a.npz", tmp_path / "b.png") as tmps:
        for t in tmps:
            t.write_text("new")
    assert (tmp_path / "a.npz").read_text() == "old"


def test_the_same_file_twice_is_refused(tmp_path):
    with (
        pytest.raises(ValueError, match="same file twice"),
        atomic_paths(tmp_path / "a", tmp_path / "x" / ".." / "a"),
    ):
        pass


def test_staged_outputs_bring_the_files_writers_add(tmp_path):
    with atomic_outputs() as stage:
        y = stage(tmp_path / "maps" / "m.yaml")
        y.write_text("image: m.pgm\n")
        y.with_suffix(".pgm").write_bytes(b"P5")  # written beside it, as save_ros_map does
        stage(tmp_path / "g.npz").write_bytes(b"grid")
    assert _names(tmp_path / "maps") == ["m.pgm", "m.yaml"] and _names(tmp_path) == ["g.npz", "maps"]
    with pytest.raises(KeyError), atomic_outputs() as stage:
        stage(tmp_path / "g.npz").write_bytes(b"new grid")
        raise KeyError("fail")
    assert (tmp_path / "g.npz").read_bytes() == b"grid" and _names(tmp_path) == ["g.npz", "maps"]


def test_results_get_the_mode_open_would_give(tmp_path):
    with atomic_path(tmp_path / "f") as t:
        t.write_text("x")
    mask = os.umask(0)
    os.umask(mask)
    assert (tmp_path / "f").stat().st_mode & 0o777 == 0o666 & ~mask


def _dead_pid() -> int:
    proc = subprocess.run(
        [sys.executable, "-c", "import os; print(os.getpid())"], capture_output=True, text=True
    )
    return int(proc.stdout)


def test_leftovers_of_dead_processes_are_removed_by_the_next_write(tmp_path):
    dead, alive = _dead_pid(), os.getppid()
    stale = tmp_path / f".g.npz.trav-{dead}-0123456789ab.tmp.npz"
    stale_dir = tmp_path / f".sim.trav-{dead}-0123456789ab.tmpdir"
    other = tmp_path / f".g.npz.trav-{alive}-0123456789ab.tmp.npz"  # another live writer's
    foreign = tmp_path / ".g.npz.x1y2z3.tmp.npz"  # not ours: left alone
    for p in (stale, other, foreign):
        p.write_text("half")
    stale_dir.mkdir()
    (stale_dir / "scan.npz").write_text("half")
    with atomic_path(tmp_path / "new.txt") as t:
        t.write_text("x")
    assert _names(tmp_path) == sorted([other.name, foreign.name, "new.txt"])


_KILL_MIDWAY = """
import os, signal, sys
from pathlib import Path
import perception._atomic as atomic
calls = []
real = os.replace
def replace(a, b):
    if Path(b).name in KILL_AT:
        os.kill(os.getpid(), signal.SIGKILL)
    real(a, b)
atomic.os.replace = replace
d = Path(sys.argv[1])
"""


def _run_killed(script: str, folder: Path) -> None:
    proc = subprocess.run([sys.executable, "-c", textwrap.dedent(script), str(folder)], capture_output=True)
    assert proc.returncode == -9, proc.stderr.decode()


def test_a_group_killed_between_its_renames_is_finished_by_the_next_write(tmp_path):
    for name in ("grid.npz", "grid.png"):
        (tmp_path / name).write_text(f"old {name}")
    script = _KILL_MIDWAY.replace("KILL_AT", "{'grid.png'}") + textwrap.dedent("""
        with atomic.atomic_paths(d / "grid.npz", d / "grid.png") as (a, b):
            a.write_text("new grid.npz")
            b.write_text("new grid.png")
    """)
    _run_killed(script, tmp_path)
    assert (tmp_path / "grid.npz").read_text() == "new grid.npz"  # the kill left a mixed pair ...
    assert (tmp_path / "grid.png").read_text() == "old grid.png"
    assert any(n.startswith(".trav-commit-") for n in _names(tmp_path))  # ... and its journal
    remove_stale(tmp_path)  # what the next write to the folder does first
    assert (tmp_path / "grid.png").read_text() == "new grid.png"
    assert _names(tmp_path) == ["grid.npz", "grid.png"]


def test_a_folder_swap_killed_midway_is_finished_by_the_next_write(tmp_path):
    out = tmp_path / "sim"
    out.mkdir()
    (out / "old.txt").write_text("old")
    script = _KILL_MIDWAY.replace("KILL_AT", "{'sim'}") + textwrap.dedent("""
        with atomic.atomic_dir(d / "sim") as new:
            (new / "new.txt").write_text("new")
    """)
    _run_killed(script, tmp_path)
    assert not out.exists()  # the old folder was moved aside, the new one not yet in place
    remove_stale(tmp_path)
    assert _names(out) == ["new.txt"] and _names(tmp_path) == ["sim"]


def test_a_folder_swap_replaces_everything(tmp_path):
    out = tmp_path / "sim"
    (out / "scans").mkdir(parents=True)
    (out / "scans" / "stale.npz").write_text("another scenario's")
    with atomic_dir(out) as new:
        (new / "meta.json").write_text("{}")
    assert _names(out) == ["meta.json"] and _names(tmp_path) == ["sim"]
    with pytest.raises(OSError), atomic_dir(out) as new:
        (new / "x").write_text("half")
        raise OSError("disk full")
    assert _names(out) == ["meta.json"] and _names(tmp_path) == ["sim"]


def test_outputs_never_replace_inputs(tmp_path):
    src = tmp_path / "in.npz"
    src.write_text("input")
    (tmp_path / "link.npz").symlink_to(src)
    (tmp_path / "hard.npz").hardlink_to(src)
    (tmp_path / "data").mkdir()
    for out, match in (
        (src, "would replace the input"),
        (tmp_path / "link.npz", "would replace the input"),
        (tmp_path / "hard.npz", "would replace the input"),
        (tmp_path / "x" / ".." / "in.npz", "would replace the input"),
        (tmp_path / "data" / "o.npz", "lies inside the input folder"),
    ):
        with pytest.raises(InputError, match=match):
            check_outputs([out], [src, tmp_path / "data"])
    with pytest.raises(InputError, match="holds the input"):
        check_outputs([tmp_path], [src])
    with pytest.raises(InputError, match="given twice"):
        check_outputs([tmp_path / "a", tmp_path / "a"], [])
    check_outputs([tmp_path / "out.npz", None], [src, None])


@pytest.mark.skipif(not Path("/proc/self").exists(), reason="needs /proc (a folder no file can be made in)")
def test_an_os_refusal_names_the_output_not_its_temporary_file():
    with pytest.raises(InputError, match=r"^output /proc/p\.json: cannot be written there \(") as info:
        with atomic_paths("/proc/p.json"):
            pass
    assert ".trav-" not in str(info.value)
    with pytest.raises(InputError, match=r"^output /proc/nosuch/p\.json: cannot make its folder"):
        with atomic_paths("/proc/nosuch/p.json"):
            pass
