"""``trav segment``, ``simulate``, ``eval``, ``run``, ``study``, ``regress`` and ``train-segmentation``."""

from __future__ import annotations

import json
from collections.abc import Callable
from pathlib import Path

from corpus_analyse import _vehicle_case
from corpus_build import (
    LONG,
    cases,
    good_png,
    make_file,
    mkdir,
    png_header,
    scenario_toml,
    under_file,
    write,
)
from corpus_outputs import _torch

# ---- trav segment ------------------------------------------------------------------------------------


def segment(make: Callable[[Path], str], out: str = "mask.png", *extra: str) -> Callable[[Path], list[str]]:
    return lambda d: [make(d), "-o", str(d / out), *extra]


cases(
    "segment",
    [
        ("missing", r"image .*none\.png does not exist", segment(lambda d: str(d / "none.png"))),
        (
            "garbage",
            r"cannot read image .*img\.png",
            segment(make_file("img.png", b"\x89PNG\r\n\x1a\n garbage")),
        ),
        ("text", r"cannot read image .*img\.jpg", segment(make_file("img.jpg", "a text file"))),
        ("bomb", r"img\.png: .*pixels", segment(make_file("img.png", lambda: png_header(60000, 60000)))),
        (
            "bomb-moderate",
            r"img\.png: 12000 x 12000 = 144,000,000 pixels, more than the limit",
            segment(make_file("img.png", lambda: png_header(12000, 12000))),
        ),
        ("folder", r"image .*pics is a folder, not a file", segment(lambda d: str(mkdir(d / "pics")))),
        (
            "out-suffix",
            r"mask output must be a \.png file",
            lambda d: [good_png(d), "-o", str(d / "mask.jpg")],
        ),
        (
            "out-is-input",
            r"output .*img\.png would replace the input",
            lambda d: [good_png(d), "-o", str(d / "img.png")],
        ),
        (
            "overlay-is-input",
            r"output .*m_overlay\.png would replace the input",
            lambda d: [good_png(d, "m_overlay.png"), "-o", str(d / "m.png")],
        ),
        (
            "alpha",
            r"alpha must be in \[0, 1\], got 2",
            segment(lambda d: good_png(d), "mask.png", "--alpha", "2"),
        ),
        (
            "alpha-nan",
            r"alpha must be in \[0, 1\], got nan",
            segment(lambda d: good_png(d), "mask.png", "--alpha", "nan"),
        ),
        (
            "model-missing",
            r"segmentation model not found: none\.onnx",
            segment(lambda d: good_png(d), "mask.png", "--model", "none.onnx"),
        ),
        (
            "model-garbage",
            r"m\.onnx: not a loadable ONNX model",
            lambda d: [good_png(d), "-o", str(d / "mask.png"), "--model", write(d, "m.onnx", b"not a model")],
        ),
        (
            "out-under-file",
            r"a part of its folder is a file",
            lambda d: [good_png(d), "-o", under_file(d, "mask.png")],
        ),
        ("out-long", r"File name too long", lambda d: [good_png(d), "-o", str(d / (LONG + ".png"))]),
    ],
)


# ---- trav simulate -----------------------------------------------------------------------------------


def _foreign(d: Path) -> str:
    out = d / "sim"
    out.mkdir()
    (out / "notes.txt").write_text("my own notes")
    return str(out)


def _other_scenario(d: Path) -> str:
    out = d / "sim"
    (out / "scans").mkdir(parents=True)
    (out / "meta.json").write_text(json.dumps({"scenario": "rubble_field"}))
    (out / "scans" / "000001_000000000.npz").write_bytes(b"old scan")
    return str(out)


cases(
    "simulate",
    [
        ("unknown", r"no_such_world", lambda d: ["no_such_world", "-o", str(d / "sim")]),
        (
            "toml-garbage",
            r"sc\.toml: not valid TOML",
            lambda d: [write(d, "sc.toml", "[[[ not toml"), "-o", str(d / "sim")],
        ),
        (
            "toml-binary",
            r"sc\.toml: cannot read",
            lambda d: [write(d, "sc.toml", b"\xff\xfe\x00\x01"), "-o", str(d / "sim")],
        ),
        (
            "spacing-tiny",
            r"spacing_m.*gives .* scans .*at most 10000",
            lambda d: [scenario_toml(d, a=("spacing_m = ", "spacing_m = 1e-6 #")), "-o", str(d / "sim")],
        ),
        (
            "resolution-tiny",
            r"resolution_m",
            lambda d: [
                scenario_toml(d, a=("resolution_m = 0.05", "resolution_m = 0.001")),
                "-o",
                str(d / "sim"),
            ],
        ),
        (
            "size-huge",
            r"size_m|resolution_m",
            lambda d: [
                scenario_toml(d, a=("size_m = [14.0, 10.0]", "size_m = [1e6, 1e6]")),
                "-o",
                str(d / "sim"),
            ],
        ),
        ("out-file", r"output folder .*sim is a file", lambda d: ["small", "-o", write(d, "sim", "a file")]),
        (
            "out-foreign",
            r"output folder .*sim holds 1 entry that is no simulation; .*--force",
            lambda d: ["small", "-o", _foreign(d)],
        ),
        (
            "out-other-scenario",
            r"output folder .*sim holds a simulation of 'rubble_field'",
            lambda d: ["small", "-o", _other_scenario(d)],
        ),
        (
            "out-holds-scenario",
            r"holds the (input|scenario)",
            lambda d: [scenario_toml(d / "sim"), "-o", str(d / "sim")],
        ),
        (
            "out-under-file",
            r"a part of its folder is a file",
            lambda d: ["small", "-o", under_file(d, "sim")],
        ),
        (
            "format",
            r"argument --format: invalid choice",
            lambda d: ["small", "-o", str(d / "sim"), "--format", "las"],
        ),
    ],
)


# ---- trav eval, run, study, regress, train-segmentation ------------------------------------------------

cases(
    "eval",
    [
        ("unknown", r"no_such_world", lambda d: ["no_such_world", "-o", str(d / "e.json")]),
        (
            "vehicle-name",
            r"hovercraft",
            lambda d: ["small", "--vehicle", "hovercraft", "-o", str(d / "e.json")],
        ),
        (
            "noise",
            r"--range-noise must be in \[0, 1\] m",
            lambda d: ["small", "--range-noise", "5", "-o", str(d / "e.json")],
        ),
        (
            "outliers",
            r"--outliers .* \[0, 1\)",
            lambda d: ["small", "--outliers", "1", "-o", str(d / "e.json")],
        ),
        (
            "noise-nan",
            r"--range-noise must be in",
            lambda d: ["small", "--range-noise", "nan", "-o", str(d / "e.json")],
        ),
        (
            "out-is-scenario",
            r"would replace the input",
            lambda d: [scenario_toml(d, "sc.json"), "-o", str(d / "sc.json")],
        ),
        (
            "toml-garbage",
            r"sc\.toml: not valid TOML",
            lambda d: [write(d, "sc.toml", "= = ="), "-o", str(d / "e.json")],
        ),
    ],
)
_vehicle_case("eval", lambda d, v: ["small", "--vehicle", v, "-o", str(d / "e.json")])
cases(
    "run",
    [
        ("unknown", r"no_such_world", lambda d: ["no_such_world", "-o", str(d / "r")]),
        ("vehicle-name", r"hovercraft", lambda d: ["small", "--vehicle", "hovercraft", "-o", str(d / "r")]),
        (
            "labels",
            r"argument --labels: invalid choice",
            lambda d: ["small", "--labels", "psychic", "-o", str(d / "r")],
        ),
        (
            "attempts",
            r"argument --attempts: invalid int value",
            lambda d: ["small", "--attempts", "many", "-o", str(d / "r")],
        ),
    ],
)
_vehicle_case("run", lambda d, v: ["small", "--vehicle", v, "-o", str(d / "r")])
cases(
    "study",
    [
        (
            "ray-unreachable",
            r"ray: cannot reach the cluster at 127\.0\.0\.1:9 within 5 s",
            lambda d: [
                "--scenarios",
                "small",
                "--backend",
                "ray",
                "--ray-address",
                "127.0.0.1:9",
                "-o",
                str(d / "s"),
            ],
        ),
        (
            "ray-bad-address",
            r"ray: ",
            lambda d: [
                "--scenarios",
                "small",
                "--backend",
                "ray",
                "--ray-address",
                "unreachable",
                "-o",
                str(d / "s"),
            ],
        ),
        (
            "ray-no-host",
            r"ray: cannot reach the cluster at no-such-host\.invalid:6379",
            lambda d: [
                "--scenarios",
                "small",
                "--backend",
                "ray",
                "--ray-address",
                "no-such-host.invalid:6379",
                "-o",
                str(d / "s"),
            ],
        ),
        (
            "address-local",
            r"ray_address needs backend 'ray'",
            lambda d: ["--scenarios", "small", "--ray-address", "auto", "-o", str(d / "s")],
        ),
        ("unknown", r"no_such_world", lambda d: ["--scenarios", "no_such_world", "-o", str(d / "s")]),
        (
            "vehicle-name",
            r"hovercraft",
            lambda d: ["--scenarios", "small", "--vehicles", "hovercraft", "-o", str(d / "s")],
        ),
        (
            "backend",
            r"argument --backend: invalid choice",
            lambda d: ["--scenarios", "small", "--backend", "slurm", "-o", str(d / "s")],
        ),
    ],
)
_vehicle_case("study", lambda d, v: ["--scenarios", "small", "--vehicles", v, "-o", str(d / "s")])


def _baseline(doc: object) -> Callable[[Path], list[str]]:
    return lambda d: [
        "--scenarios",
        "small",
        "--baseline",
        write(d, "base.json", json.dumps(doc)),
        "-o",
        str(d / "r.json"),
    ]


FMT = "trav-stack/regress"
cases(
    "regress",
    [
        (
            "baseline-missing",
            r"baseline .*none\.json: cannot read",
            lambda d: ["--baseline", str(d / "none.json"), "-o", str(d / "r.json")],
        ),
        (
            "baseline-binary",
            r"baseline .*base\.json: not a text file",
            lambda d: ["--baseline", write(d, "base.json", b"\x89PNG\xff\xfe"), "-o", str(d / "r.json")],
        ),
        (
            "baseline-not-json",
            r"baseline .*: not JSON",
            lambda d: ["--baseline", write(d, "base.json", "{cases: 1"), "-o", str(d / "r.json")],
        ),
        ("baseline-list", r"not a trav-stack/regress report", _baseline([1, 2, 3])),
        ("baseline-format", r"not a trav-stack/regress report", _baseline({"format": "other", "cases": {}})),
        (
            "baseline-cases-list",
            r"key 'cases' must be a table of cases, got list",
            _baseline({"format": FMT, "cases": [1]}),
        ),
        (
            "baseline-case-number",
            r"key 'cases\.small/rover' must be a table, got int",
            _baseline({"format": FMT, "cases": {"small/rover": 3}}),
        ),
        (
            "baseline-checks",
            r"key 'cases\.small/rover\.checks' must map names to true or false",
            _baseline({"format": FMT, "cases": {"small/rover": {"checks": {"a": "yes"}}}}),
        ),
        (
            "baseline-metrics",
            r"key 'cases\.small/rover\.metrics' must map names to numbers",
            _baseline({"format": FMT, "cases": {"small/rover": {"metrics": {"plan.cost": "cheap"}}}}),
        ),
        (
            "baseline-status",
            r"key 'cases\.small/rover\.status' must be a string",
            _baseline({"format": FMT, "cases": {"small/rover": {"status": 1}}}),
        ),
        (
            "baseline-deep",
            r"baseline .*(nested too deeply|not JSON)",
            lambda d: ["--baseline", write(d, "base.json", "[" * 100000), "-o", str(d / "r.json")],
        ),
        (
            "out-is-baseline",
            r"would replace the input",
            lambda d: ["--baseline", write(d, "base.json", "{}"), "-o", str(d / "base.json")],
        ),
        ("unknown", r"no_such_world", lambda d: ["--scenarios", "no_such_world", "-o", str(d / "r.json")]),
    ],
)
cases(
    "train-segmentation",
    [
        (
            "out-in-data",
            r"lies inside the input folder",
            lambda d: ["--rugd", str(mkdir(d / "rugd")), "-o", str(d / "rugd" / "m.onnx")],
        ),
        (
            "sim-negative",
            _torch(r"--sim must be >= 0, got -1"),
            lambda d: ["--rugd", str(mkdir(d / "rugd")), "--sim=-1", "-o", str(d / "m.onnx")],
        ),
        (
            "unknown-encoder",
            _torch(r"encoder must be one of efficientnet-lite0.*got 'resnet50'"),
            lambda d: ["--rugd", str(mkdir(d / "rugd")), "--encoder", "resnet50", "-o", str(d / "m.onnx")],
        ),
    ],
)
