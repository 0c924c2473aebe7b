"""The bad-input corpus (``corpus.py``) through every verb: one line, exit 2, nothing changed.

In-process calls of ``scenarios.cli.main`` (no subprocess: the whole corpus runs in seconds). Each
case runs in its own folder, which is also the working directory (verbs with default outputs write
there), and the folder is compared entry by entry before and after: no output, no temporary file,
no earlier output touched.
"""

from __future__ import annotations

import hashlib
import os
import re
from collections import Counter
from pathlib import Path

import pytest
from corpus import CASES

from scenarios.cli import main


def snapshot(root: Path) -> dict[str, tuple]:
    """Every entry under ``root`` (symlinks not followed): kind, size, mtime and content hash."""
    out: dict[str, tuple] = {}
    for dirpath, dirnames, filenames in os.walk(root):
        for name in [*dirnames, *filenames]:
            p = Path(dirpath) / name
            st = p.lstat()
            if p.is_symlink():
                out[str(p.relative_to(root))] = ("link", os.readlink(p))
            elif p.is_dir():
                out[str(p.relative_to(root))] = ("dir",)
            else:
                digest = hashlib.blake2b(p.read_bytes(), digest_size=16).hexdigest()
                out[str(p.relative_to(root))] = ("file", st.st_size, st.st_mtime_ns, digest)
    return out


def run(argv: list[str]) -> int:
    try:
        return main(argv)
    except SystemExit as exc:  # argparse's usage errors
        return int(exc.code)


@pytest.mark.parametrize("case", CASES, ids=[c.id for c in CASES])
def test_bad_input_is_one_line_and_changes_nothing(case, tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    argv = case.make(tmp_path)
    before = snapshot(tmp_path)
    code = run([case.verb, *argv])
    out, err = capsys.readouterr()
    lines = err.strip().splitlines()
    assert code == case.code, err
    assert len(lines) == 1, err
    assert lines[0].startswith(f"trav {case.verb}: error: "), err
    assert re.search(case.match, lines[0]), lines[0]
    assert "Traceback" not in err and "Warning" not in err
    assert out == ""
    assert snapshot(tmp_path) == before


def test_the_corpus_covers_every_verb_and_format():
    verbs = Counter(c.verb for c in CASES)
    assert len(CASES) >= 150
    assert set(verbs) == {
        "analyse",
        "costmap",
        "plan",
        "segment",
        "simulate",
        "eval",
        "run",
        "study",
        "regress",
        "train-segmentation",
    }
    ids = {c.id for c in CASES}
    assert len(ids) == len(CASES)
    for fmt in ("npy", "npz", "ply", "pcd", "las", "laz", "bin", "xyz", "txt", "bag", "mcap", "db3", "image"):
        assert any(i.startswith(f"analyse-{fmt}") for i in ids), fmt


def test_controls_pass(tmp_path, monkeypatch, capsys):
    """The corpus' builders make valid files when nothing is broken: the cases fail for their flaw."""
    import corpus_build as corpus
    import numpy as np

    monkeypatch.chdir(tmp_path)
    good_cloud = corpus.cloud(tmp_path)
    assert run(["analyse", good_cloud, "--vehicle", "rover", "-o", str(tmp_path / "a.npz"), "-q"]) == 0
    for name, data in (
        ("g.ply", corpus.ply(corpus.XYZ, corpus.POINTS, fmt="binary_little_endian")),
        ("g.pcd", corpus.pcd()),
        ("g.las", corpus.las()),
    ):
        src = corpus.write(tmp_path, name, data)
        assert run(["analyse", src, "--vehicle", "rover", "-o", str(tmp_path / f"{name}.npz"), "-q"]) == 0, (
            name
        )
    src = corpus.analysed(tmp_path)
    assert run(["costmap", src, "--vehicle", "rover", "-o", str(tmp_path / "g.npz"), "-q"]) == 0
    g = corpus.grid(tmp_path)
    argv = [
        "plan",
        g,
        "--vehicle",
        "rover",
        "--start",
        "2,2",
        "--goal",
        "9,5",
        "-o",
        str(tmp_path / "p.json"),
    ]
    assert run([*argv, "--time", "0.2", "--planner", "rrtconnect", "--seed", "1", "-q"]) == 0
    assert (
        run(
            [
                "analyse",
                corpus.write(tmp_path, "n.npy", corpus.npy_bytes(np.full((9, 3), np.nan))),
                "--vehicle",
                "rover",
                "-o",
                str(tmp_path / "n.npz"),
                "--allow-empty",
                "-q",
            ]
        )
        == 0
    )
    assert capsys.readouterr().err == ""


def test_non_finite_rows_are_dropped_without_a_warning(tmp_path, monkeypatch, capsys):
    """A text cloud with inf rows (once "warning: invalid value encountered in matmul") analyses like
    one with NaN rows: the rows dropped and counted, the summary the only line on stderr."""
    import json

    import corpus_build as corpus

    monkeypatch.chdir(tmp_path)
    rows = "".join(f"{x:g} {y:g} {z:g}\n" for x, y, z in corpus.POINTS) + "inf 1 0\n1 -inf 0\nnan 0 0\n"
    src = corpus.write(tmp_path, "scan.xyz", rows)
    stats = tmp_path / "s.json"
    assert (
        run(["analyse", src, "--vehicle", "rover", "-o", str(tmp_path / "a.npz"), "--stats", str(stats)]) == 0
    )
    out, err = capsys.readouterr()
    assert out == "" and len(err.strip().splitlines()) == 1 and "warning" not in err, err
    (scan,) = json.loads(stats.read_text())
    assert scan["points_in"] == len(corpus.POINTS) + 3 and scan["points_dropped"] == 3
