"""Outputs that cannot be written, arguments checked at parse time (seeds, yaws, ROS names), and
the verbs' own names on unknown options: each refused before any work, one line, nothing changed
(earlier outputs beside them included)."""

from __future__ import annotations

import importlib.util
from collections.abc import Callable
from pathlib import Path

from corpus_build import (
    analysed,
    cases,
    cloud,
    good_png,
    grid,
    mkdir,
    scenario_toml,
    under_file,
    write,
)


def _old(d: Path, *names: str) -> None:
    """Outputs of an earlier run: they must survive a refused one."""
    for name in names:
        write(d, name, f"old {name}")


def _made(d: Path, *folders: str, files: tuple[str, ...] = ()) -> list[str]:
    """Make ``folders`` (and ``files``) under ``d``, in the way of an output; no arguments."""
    for name in folders:
        (d / name).mkdir(parents=True)
    for name in files:
        write(d, name, "in the way")
    return []


def _plan(d: Path, *extra: str, start: str = "2,2", out: str = "keep.json") -> list[str]:
    _old(d, "keep.json")
    return [grid(d), "--vehicle", "rover", "--start", start, "--goal", "9,5", "-o", str(d / out), *extra]


cases(
    "plan",
    [
        (
            "png-folder",
            r"output .*dirpng\.png is a folder; give a file name",
            lambda d: _plan(d, "--png", str(mkdir(d / "dirpng.png"))),
        ),
        (
            "png-under-file",
            r"output .*grid\.npz/x\.png: a part of its folder is a file",
            lambda d: _plan(d, "--png", str(d / "grid.npz" / "x.png")),
        ),
        (
            "out-folder",
            r"output .*p\.json is a folder",
            lambda d: _plan(d, out=str(mkdir(d / "p.json"))),
        ),
        (
            "yaw-huge",
            r"argument --start: the yaw must be a finite angle within \+-628\.3 rad \(100 turns\), got 1e\+300",
            lambda d: _plan(d, start="2,2,1e300"),
        ),
        ("yaw-nan", r"argument --start: the yaw must be a finite angle", lambda d: _plan(d, start="2,2,nan")),
        (
            "yaw-inf",
            r"argument --start: the yaw must be a finite angle",
            lambda d: _plan(d, start="2,2,-inf"),
        ),
        (
            "seed-negative",
            r"argument --seed: a planning seed must be an integer in \[1, 4294967295\], got -1",
            lambda d: _plan(d, "--seed", "-1"),
        ),
    ],
)


def _topic(topic: str) -> Callable[[Path], list[str]]:
    return lambda d: [
        analysed(d),
        "--vehicle",
        "rover",
        "-o",
        str(d / "grid.npz"),
        "--grid-map",
        str(d / "bag"),
        f"--grid-map-topic={topic}",
    ]


cases(
    "costmap",
    [
        (
            "topic-double-slash",
            r"argument --grid-map-topic: .*'/a//b' must not contain '//'",
            _topic("/a//b"),
        ),
        ("topic-digit", r"'/1abc' must not have a name token that starts with a digit", _topic("/1abc")),
        ("topic-digit-inner", r"'/a/2b' must not have a name token that starts", _topic("/a/2b")),
        ("topic-relative", r"'grid_map' must be absolute", _topic("grid_map")),
        ("topic-trailing", r"'/grid_map/' must not end with '/'", _topic("/grid_map/")),
        ("topic-root", r"'/' must not end with '/'", _topic("/")),
        ("topic-empty", r"'' must not be empty", _topic("")),
        (
            "grid-map-under-file",
            r"output .*file/bag: a part of its folder is a file",
            lambda d: [
                analysed(d),
                "--vehicle",
                "rover",
                "-o",
                str(d / "grid.npz"),
                "--grid-map",
                under_file(d, "bag"),
            ],
        ),
        ("topic-dash", r"may hold only letters, digits, '_' and '/', not '-'", _topic("/grid-map")),
        ("topic-tilde", r"'/a~b' may hold only letters, digits, '_' and '/', not '~'", _topic("/a~b")),
        ("topic-long", r"must be at most 247 characters long, got 301", _topic("/" + "a" * 300)),
        (
            "png-folder",
            r"output .*g\.png is a folder",
            lambda d: [
                analysed(d),
                "--vehicle",
                "rover",
                "-o",
                str(d / "grid.npz"),
                "--png",
                str(mkdir(d / "g.png")),
            ],
        ),
        (
            "ros-map-pgm-folder",
            r"output .*map\.pgm is a folder",
            lambda d: [
                analysed(d),
                "--vehicle",
                "rover",
                "-o",
                str(d / "grid.npz"),
                "--ros-map",
                str(d / "map.yaml"),
                *_made(d, "map.pgm"),
            ],
        ),
        (
            "grid-map-is-file",
            r"grid_map bag .*bag: exists and is not a ROS 2 bag folder",
            lambda d: [
                analysed(d),
                "--vehicle",
                "rover",
                "-o",
                str(d / "grid.npz"),
                "--grid-map",
                write(d, "bag", "a file"),
            ],
        ),
    ],
)

cases(
    "analyse",
    [
        (
            "stats-folder",
            r"output .*stats\.json is a folder",
            lambda d: [
                cloud(d),
                "--vehicle",
                "rover",
                "-o",
                str(d / "a.npz"),
                "--stats",
                str(mkdir(d / "stats.json")),
            ],
        ),
        (
            "map-under-file",
            r"output .*file/m\.npz: a part of its folder is a file",
            lambda d: [
                cloud(d),
                "--vehicle",
                "rover",
                "-o",
                str(d / "a.npz"),
                "--map",
                under_file(d, "m.npz"),
            ],
        ),
    ],
)

cases(
    "segment",
    [
        (
            "out-folder",
            r"output .*m\.png is a folder",
            lambda d: [good_png(d), "-o", str(mkdir(d / "m.png"))],
        ),
        (
            "overlay-folder",
            r"output .*m_overlay\.png is a folder",
            lambda d: [good_png(d), "-o", str(d / "m.png"), *_made(d, "m_overlay.png")],
        ),
    ],
)

_SEED = ("seed = 1\n", "seed = 99999999999999999999\n")
_EDGE = ("seed = 1\n", "seed = 4294967294\n")

cases(
    "simulate",
    [
        (
            "seed-huge",
            r"sc\.toml: key 'scenario\.seed' must be at most 4294967294 \(the first planning seed, the "
            r"scenario seed \+ 1, must be at most 4294967295\), got 99999999999999999999",
            lambda d: [scenario_toml(d, a=_SEED), "-o", str(d / "sim")],
        ),
        (
            "seed-negative",
            r"sc\.toml: key 'scenario\.seed' must be >= 0, got -1",
            lambda d: [scenario_toml(d, a=("seed = 1\n", "seed = -1\n")), "-o", str(d / "sim")],
        ),
        (
            "plan-yaw-huge",
            r"sc\.toml: key 'plan\.start' must have a yaw within \+-36000 degrees",
            lambda d: [
                scenario_toml(d, a=("start = [2.0, 5.0, 0.0]", "start = [2.0, 5.0, 1e300]")),
                "-o",
                str(d / "sim"),
            ],
        ),
    ],
)

cases(
    "eval",
    [
        (
            "out-under-file",
            r"output .*grid\.npz/e\.json: a part of its folder is a file",
            lambda d: ["small", "-o", str(Path(grid(d)) / "e.json")],
        ),
        ("out-folder", r"output .*e\.json is a folder", lambda d: ["small", "-o", str(mkdir(d / "e.json"))]),
        (
            "out-suffix",
            r"scores output .*e\.txt: use the \.json suffix",
            lambda d: ["small", "-o", str(d / "e.txt")],
        ),
        (
            "seed-huge",
            r"key 'scenario\.seed' must be at most 4294967294",
            lambda d: [scenario_toml(d, a=_SEED), "-o", str(d / "e.json")],
        ),
    ],
)


def _run(d: Path, *extra: str, scenario: str = "small") -> list[str]:
    return [scenario, "-o", str(d / "r"), "--labels", "none", *extra]


cases(
    "run",
    [
        (
            "seed-huge",
            r"argument --seed: a planning seed must be an integer in \[1, 4294967295\], got 4294967296",
            lambda d: _run(d, "--seed", "4294967296"),
        ),
        ("seed-zero", r"argument --seed: a planning seed must be", lambda d: _run(d, "--seed", "0")),
        (
            "seed-attempts",
            r"--seed 4294967295: 4 planning attempt\(s\) use the seeds 4294967295 to 4294967298, above the "
            r"largest planning seed 4294967295",
            lambda d: _run(d, "--seed", "4294967295"),
        ),
        (
            "toml-seed-huge",
            r"sc\.toml: key 'scenario\.seed' must be at most 4294967294",
            lambda d: _run(d, scenario=scenario_toml(d, a=_SEED)),
        ),
        (
            "toml-seed-attempts",
            r"sc\.toml: key 'scenario\.seed' = 4294967294 \(planning from seed \+ 1\): 2 planning "
            r"attempt\(s\) use the seeds 4294967295 to 4294967296",
            lambda d: _run(d, "--attempts", "2", scenario=scenario_toml(d, a=_EDGE)),
        ),
        (
            "attempts-zero",
            r"argument --attempts: the number must be an integer >= 1, got 0",
            lambda d: _run(d, "--attempts", "0"),
        ),
        ("out-file", r"output folder .*r is a file", lambda d: [*_run(d)[:1], "-o", write(d, "r", "a file")]),
        ("out-under-file", r"a part of its folder is a file", lambda d: ["small", "-o", under_file(d, "r")]),
        (
            "out-file-is-folder",
            r"output .*r/cost\.png is a folder",
            lambda d: [*_run(d), *_made(d, "r/cost.png")],
        ),
        (
            "out-holds-scenario",
            r"output folder .*r holds the input",
            lambda d: [scenario_toml(d / "r"), "-o", str(d / "r")],
        ),
    ],
)


def _study(d: Path, *extra: str) -> list[str]:
    return ["--scenarios", "small", "--labels", "none", *extra]


cases(
    "study",
    [
        (
            "resume-missing",
            r"--resume .*nosuch: does not exist, there is no study to continue",
            lambda d: _study(d, "--resume", str(d / "nosuch")),
        ),
        (
            "resume-file",
            r"--resume .*afile: is a file",
            lambda d: _study(d, "--resume", write(d, "afile", "x")),
        ),
        (
            "seeds-huge",
            r"argument --seeds: a scenario seed must be an integer in \[0, 4294967294\] \(its first planning "
            r"seed, the scenario seed \+ 1, must be at most 4294967295\), got 4294967295",
            lambda d: _study(d, "--seeds", "4294967295", "-o", str(d / "s")),
        ),
        (
            "seeds-negative",
            r"argument --seeds: a scenario seed must be an integer in \[0, 4294967294\]",
            lambda d: _study(d, "--seeds", "-1", "-o", str(d / "s")),
        ),
        (
            "seeds-attempts",
            r"scenario small seed 4294967294 \(planning from seed \+ 1\): 4 planning attempt\(s\) use the "
            r"seeds 4294967295 to 4294967298",
            lambda d: _study(d, "--seeds", "4294967294", "-o", str(d / "s")),
        ),
        (
            "repeats-beyond",
            r"scenario small seed 4294967295 \(its seed 4294967292 and the repeats after it\) is above 4294967294",
            lambda d: [
                "--scenarios",
                scenario_toml(d, a=("seed = 1\n", "seed = 4294967292\n")),
                "--repeats",
                "4",
                "--attempts",
                "1",
                "-o",
                str(d / "s"),
            ],
        ),
        (
            "repeats-zero",
            r"argument --repeats: the number must be an integer >= 1",
            lambda d: _study(d, "--repeats", "0", "-o", str(d / "s")),
        ),
        (
            "workers-zero",
            r"argument --workers: the number must be",
            lambda d: _study(d, "--workers", "0", "-o", str(d / "s")),
        ),
        ("out-file", r"output folder .*s is a file", lambda d: _study(d, "-o", write(d, "s", "a file"))),
        (
            "results-folder",
            r"study output .*s/results\.csv is a folder",
            lambda d: _study(d, "-o", str(d / "s"), *_made(d, "s/results.csv")),
        ),
        (
            "pairs-file",
            r"study folder .*s/pairs is a file",
            lambda d: _study(d, "-o", str(d / "s"), *_made(d, files=("s/pairs",))),
        ),
    ],
)


def _regress(d: Path, *extra: str) -> list[str]:
    _old(d, "keep.json")
    return ["--scenarios", "small", "--attempts", "1", "-o", str(d / "keep.json"), *extra]


cases(
    "regress",
    [
        (
            "junit-json",
            r"--junit .*reg\.json: use the \.xml suffix",
            lambda d: _regress(d, "--junit", str(d / "reg.json")),
        ),
        (
            "junit-folder",
            r"output .*j\.xml is a folder",
            lambda d: _regress(d, "--junit", str(mkdir(d / "j.xml"))),
        ),
        (
            "junit-under-file",
            r"output .*keep\.json/j\.xml: a part of its folder is a file",
            lambda d: _regress(d, "--junit", str(d / "keep.json" / "j.xml")),
        ),
        (
            "out-suffix",
            r"report .*r\.xml: use the \.json suffix",
            lambda d: ["--scenarios", "small", "-o", str(d / "r.xml")],
        ),
        (
            "fast-drops-named",
            r"regress: low_gate is marked slow, and --fast .* leaves out the slow scenarios: drop --fast",
            lambda d: ["--scenarios", "low_gate", "--fast", "-o", str(d / "r.json")],
        ),
        (
            "fast-drops-some",
            r"regress: low_gate is marked slow",
            lambda d: ["--scenarios", "small", "low_gate", "--fast", "-o", str(d / "r.json")],
        ),
        (
            "resume-missing",
            r"regress: nothing to resume in .*nosuch: the folder does not exist",
            lambda d: _regress(d, "--resume", str(d / "nosuch")),
        ),
        (
            "resume-file",
            r"output folder .*afile is a file",
            lambda d: _regress(d, "--resume", write(d, "afile", "x")),
        ),
        (
            "cases-file",
            r"output folder .*keep\.cases is a file",
            lambda d: _regress(d, *_made(d, files=("keep.cases",))),
        ),
        (
            "seed-attempts",
            r"scenario small seed 4294967294 \(planning from seed \+ 1\): 2 planning attempt\(s\)",
            lambda d: [
                "--scenarios",
                scenario_toml(d, a=_EDGE),
                "--attempts",
                "2",
                "-o",
                str(d / "r.json"),
            ],
        ),
        (
            "attempts-zero",
            r"argument --attempts: the number must be an integer >= 1",
            lambda d: _regress(d, "--attempts", "0"),
        ),
    ],
)


def _rugd(d: Path) -> str:
    """A RUGD-layout folder with one frame (its name is all that is read before training)."""
    for sub in ("images", "annotations"):
        (d / "rugd" / sub).mkdir(parents=True)
        good_png(d / "rugd" / sub, "f1.png")
    return str(d / "rugd")


def _torch(match: str) -> str:
    """``match``, or the missing extra's message where torch is not installed (checked after it)."""
    if importlib.util.find_spec("torch") is not None:
        return match
    return r"needs PyTorch: pip install 'trav-stack\[train\]'|No module named 'torch'"


def _train(d: Path, *extra: str) -> list[str]:
    _old(d, "m.onnx")
    return ["--rugd", _rugd(d), *extra]


cases(
    "train-segmentation",
    [
        (
            "seed-negative",
            r"argument --seed: the training seed must be an integer in \[0, 18446744073709551615\] "
            r"\(torch's seed range\), got -1",
            lambda d: _train(d, "--seed", "-1", "-o", str(d / "m.onnx")),
        ),
        (
            "seed-huge",
            r"argument --seed: the training seed must be an integer in \[0, 18446744073709551615\]",
            lambda d: _train(d, "--seed", "99999999999999999999999", "-o", str(d / "m.onnx")),
        ),
        (
            "out-suffix",
            r"model output .*m\.txt: use the \.onnx suffix",
            lambda d: _train(d, "-o", str(d / "m.txt")),
        ),
        (
            "report-suffix",
            r"--report .*r\.xml: use the \.json suffix",
            lambda d: _train(d, "-o", str(d / "m.onnx"), "--report", str(d / "r.xml")),
        ),
        (
            "report-folder",
            r"output .*r\.json is a folder",
            lambda d: _train(d, "-o", str(d / "m.onnx"), "--report", str(mkdir(d / "r.json"))),
        ),
        (
            "cache-file",
            r"output folder .*cache is a file",
            lambda d: _train(d, "-o", str(d / "m.onnx"), "--cache", write(d, "cache", "x")),
        ),
        (
            "hold-out-unknown",
            _torch(r"--hold-out: frames not in .*rugd: nosuch"),
            lambda d: _train(d, "--sim", "2", "--hold-out", "nosuch", "-o", str(d / "m.onnx")),
        ),
        (
            "hold-out-every-frame",
            _torch(r"rugd: every frame is held out for validation by --hold-out; nothing to train on"),
            lambda d: _train(d, "--hold-out", "f1", "-o", str(d / "m.onnx")),
        ),
        (
            "hold-out-default-every-frame",
            _torch(r"rugd: every frame is held out for validation by the default rule"),
            lambda d: _train(d, "--sim", "2", "-o", str(d / "m.onnx")),
        ),
        (
            "hold-out-without-rugd",
            _torch(r"--hold-out names RUGD frames .*; it needs --rugd DIR"),
            lambda d: ["--sim", "2", "--hold-out", "nosuch", "-o", str(d / "m.onnx")],
        ),
        (
            "nothing",
            _torch(r"nothing to train on: give --rugd DIR, --ycor DIR or --sim N"),
            lambda d: ["-o", str(d / "m.onnx")],
        ),
        (
            "ycor-layout",
            _torch(r"YCOR folder .*ycor has no images/ subfolder"),
            lambda d: ["--ycor", str(mkdir(d / "ycor")), "--sim", "2", "-o", str(d / "m.onnx")],
        ),
    ],
)


# ---- an unknown option is said by the verb's own parser, with its name ----------------------------

_MINIMAL = {
    "analyse": ["x.npy", "--vehicle", "rover", "-o", "a.npz"],
    "costmap": ["c.npz", "--vehicle", "rover", "-o", "g.npz"],
    "eval": ["small"],
    "plan": ["g.npz", "--vehicle", "rover", "--start", "1,1", "--goal", "2,2", "-o", "p.json"],
    "regress": [],
    "run": [],
    "segment": ["i.png", "-o", "m.png"],
    "simulate": ["small", "-o", "sim"],
    "study": ["--scenarios", "small", "-o", "s"],
    "train-segmentation": ["-o", "m.onnx"],
}
for _verb, _argv in _MINIMAL.items():
    cases(
        _verb,
        [
            (
                "unknown-option",
                rf"^trav {_verb}: error: unrecognized arguments: --bogus=1 \(see trav {_verb} --help\)$",
                lambda d, a=_argv: [*a, "--bogus=1"],
            )
        ],
    )
