"""The conventions every ``trav`` verb follows: --version, -q, examples in --help, stderr for
summaries (stdout left for data), -o/--output, one-line usage errors, lazy imports, and a vehicle
given as a TOML file path."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import corpus_build as cb
import numpy as np
import pytest

from perception import load_vehicle
from scenarios.cli import build_parser, main

VERBS = [
    "analyse",
    "costmap",
    "eval",
    "plan",
    "regress",
    "run",
    "segment",
    "simulate",
    "study",
    "train-segmentation",
]


def _sub_parsers():
    parser = build_parser()
    action = next(a for a in parser._actions if a.dest == "verb")
    return action.choices


def test_every_verb_is_there_with_quiet_output_and_examples():
    subs = _sub_parsers()
    assert sorted(subs) == sorted(VERBS)
    for name, p in subs.items():
        opts = {s for a in p._actions for s in a.option_strings}
        assert {"-q", "--quiet"} <= opts, name
        assert {"-o", "--output"} <= opts, name
        assert p.epilog.startswith("examples:\n") and f"trav {name}" in p.epilog, name
        assert len(p.epilog.splitlines()) >= 3, name


def test_help_shows_the_examples(capsys):
    with pytest.raises(SystemExit) as exc:
        main(["costmap", "--help"])
    assert exc.value.code == 0
    out = capsys.readouterr().out
    assert "examples:" in out and "trav costmap cloud.npz --vehicle rover -o grid.npz" in out


def test_version(capsys):
    with pytest.raises(SystemExit) as exc:
        main(["--version"])
    assert exc.value.code == 0
    assert capsys.readouterr().out.startswith("trav-stack ")


def test_usage_errors_are_one_line(capsys):
    for argv in (
        [],
        ["fly"],
        ["plan", "g.npz"],
        ["costmap", "c.npz", "--vehicle", "rover", "-o", "g.npz", "--resolution", "x"],
    ):
        with pytest.raises(SystemExit) as exc:
            main(argv)
        assert exc.value.code == 2
        err = capsys.readouterr().err.strip()
        assert len(err.splitlines()) == 1 and err.startswith("trav") and ": error: " in err, err


def test_summaries_go_to_stderr_and_quiet_silences_them(tmp_path, capsys):
    src = cb.cloud(tmp_path)
    assert main(["analyse", src, "--vehicle", "rover", "-o", str(tmp_path / "a.npz")]) == 0
    out, err = capsys.readouterr()
    assert out == "" and "1 scan(s)" in err
    assert (
        main(["costmap", str(tmp_path / "a.npz"), "--vehicle", "rover", "-o", str(tmp_path / "g.npz"), "-q"])
        == 0
    )
    assert capsys.readouterr() == ("", "")


def test_out_is_a_hidden_alias_of_output(tmp_path, capsys):
    src = cb.cloud(tmp_path)
    assert main(["analyse", src, "--vehicle", "rover", "--out", str(tmp_path / "a.npz"), "-q"]) == 0
    assert (tmp_path / "a.npz").is_file()
    with pytest.raises(SystemExit):
        main(["analyse", "--help"])
    assert "--out " not in capsys.readouterr().out


def test_the_cli_module_imports_nothing_heavy():
    """``trav --help`` must not pay for numpy, open3d or the planner (docs: bench/cli_startup.py)."""
    code = (
        "import sys, scenarios.cli as c; c.build_parser();"
        "heavy = [m for m in ('numpy', 'open3d', 'perception', 'costmap', 'planner', 'rich', 'cv2') if m in sys.modules];"
        "print(heavy)"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    assert out.strip() == "[]"


def test_scenarios_lazy_names_are_all_there():
    import scenarios

    assert set(scenarios._WHERE) == set(scenarios.__all__)
    assert scenarios.load_scenario is scenarios.sim.load_scenario


# ---- a vehicle given as a TOML file path, in every verb that takes one ----------------------------


@pytest.fixture()
def mule(tmp_path) -> Path:
    """The rover under another name, as a TOML file: its name is no preset."""
    path = tmp_path / "mule.toml"
    path.write_text(load_vehicle("rover").to_toml().replace('name = "rover"', 'name = "mule"'))
    return path


def test_vehicle_file_in_analyse_costmap_and_plan(tmp_path, mule, capsys):
    xy = np.stack(np.meshgrid(np.arange(0, 4, 0.03), np.arange(0, 4, 0.03)), -1).reshape(-1, 2)
    src = cb.write(tmp_path, "dense.npy", cb.npy_bytes(np.column_stack([xy, np.zeros(len(xy))])))
    cloud, grid, plan = tmp_path / "a.npz", tmp_path / "g.npz", tmp_path / "p.json"
    assert main(["analyse", src, "--vehicle", str(mule), "-o", str(cloud), "-q"]) == 0
    assert main(["costmap", str(cloud), "--vehicle", str(mule), "-o", str(grid), "-q"]) == 0
    argv = [
        "plan",
        str(grid),
        "--vehicle",
        str(mule),
        "--start",
        "0.5,0.5",
        "--goal",
        "2.2,2.2",
        "-o",
        str(plan),
    ]
    assert main([*argv, "--time", "0.2", "--planner", "rrtconnect", "--seed", "3", "-q"]) == 0
    assert json.loads(plan.read_text())["vehicle"] == "mule"
    # the grid records the vehicle: the preset with the same keys plans on it, another is refused
    same = [argv[0], argv[1], "--vehicle", "rover", *argv[4:]]
    assert main([*same, "--time", "0.2", "--planner", "rrtconnect", "--seed", "3", "-q"]) == 0
    assert main([argv[0], argv[1], "--vehicle", "tall", *argv[4:], "-q"]) == 2
    assert "grid was built for vehicle 'mule', not for 'tall'" in capsys.readouterr().err


def test_vehicle_file_in_eval(tmp_path, mule):
    out = tmp_path / "e.json"
    assert main(["eval", "small", "--vehicle", str(mule), "--classes", "none", "-o", str(out), "-q"]) in (
        0,
        1,
    )
    assert set(json.loads(out.read_text())["vehicles"]) == {"mule"}


def test_vehicle_file_in_run(tmp_path, mule):
    argv = [
        "run",
        "small",
        "--vehicle",
        str(mule),
        "-o",
        str(tmp_path / "r"),
        "--labels",
        "none",
        "--attempts",
        "1",
    ]
    assert main([*argv, "-q"]) in (0, 1)
    assert json.loads((tmp_path / "r" / "metrics.json").read_text())["vehicle"] == "mule"


def test_vehicle_file_in_study(tmp_path, mule):
    argv = [
        "study",
        "--scenarios",
        "small",
        "--vehicles",
        str(mule),
        "-o",
        str(tmp_path / "s"),
        "--workers",
        "1",
    ]
    assert main([*argv, "--labels", "none", "--attempts", "1", "-q"]) == 0
    rows = json.loads((tmp_path / "s" / "results.json").read_text())["rows"]
    assert {r["vehicle"] for r in rows if r["terrain"] == "all"} == {"mule"}  # one run, its terrain rows


def test_a_grid_without_its_vehicle_record_still_plans(tmp_path):
    """Grids written before the record (or by other tools) carry the vehicle's name only."""
    g = cb.grid(tmp_path, vehicle_toml=np.str_(""))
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
    assert main([*argv, "--time", "0.2", "--planner", "rrtconnect", "--seed", "1", "-q"]) == 0


def _library_errors():
    import errno
    import struct
    import zipfile
    import zlib

    import cv2
    import laspy
    import yaml
    from PIL import Image

    def cv2_error():
        try:
            cv2.resize(np.zeros((0, 0), np.uint8), (1, 1))
        except cv2.error as exc:
            return exc

    return [
        zipfile.BadZipFile("File is not a zip file"),
        zlib.error("Error -3 while decompressing data"),
        struct.error("unpack requires a buffer of 4 bytes"),
        Image.DecompressionBombError("Image size (2500000000 pixels) exceeds limit"),
        cv2_error(),
        laspy.errors.LaspyException("Invalid file signature"),
        yaml.YAMLError("while parsing"),
        UnicodeDecodeError("utf-8", b"\xff", 0, 1, "invalid start byte"),
        MemoryError(),
        OSError(errno.ENAMETOOLONG, "File name too long", "x" * 300),
        OSError(errno.ELOOP, "Too many levels of symbolic links", "a/x.npz"),
    ]


@pytest.mark.parametrize("exc", _library_errors(), ids=lambda e: type(e).__name__)
def test_library_errors_at_the_edge_are_one_line(exc, monkeypatch, tmp_path, capsys):
    """What reaches the CLI's edge from a format library is one line and exit 2 (the readers turn
    what they know into InputError first; this is the net under them)."""
    import scenarios._verbs.plan as plan_verb

    def boom(args):
        raise exc

    monkeypatch.setattr(plan_verb, "run", boom)
    argv = [
        "plan",
        "g.npz",
        "--vehicle",
        "rover",
        "--start",
        "1,1",
        "--goal",
        "2,2",
        "-o",
        str(tmp_path / "p.json"),
    ]
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert len(err.strip().splitlines()) == 1 and err.startswith("trav plan: error: "), err


def test_a_bug_is_not_hidden_as_a_user_error(monkeypatch, tmp_path):
    import scenarios._verbs.plan as plan_verb

    def bug(args):
        return {}["missing"]

    monkeypatch.setattr(plan_verb, "run", bug)
    with pytest.raises(KeyError):
        main(
            [
                "plan",
                "g.npz",
                "--vehicle",
                "rover",
                "--start",
                "1,1",
                "--goal",
                "2,2",
                "-o",
                str(tmp_path / "p.json"),
            ]
        )
