"""``trav analyse``: bad paths, outputs, options, images, calibrations, poses and bags; and the bad
vehicle TOMLs every verb that takes a vehicle refuses."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

import numpy as np
from corpus_build import (
    CASES,
    LONG,
    Case,
    analysed,
    cases,
    cloud,
    good_png,
    loop,
    make_file,
    mkdir,
    png_header,
    under_file,
    vehicle_toml,
    write,
)
from corpus_clouds import _camera, _hardlink, _raw_npz, _tf, analyse

cases(
    "analyse",
    [
        # paths
        ("suffix", r"scan\.obj: unsupported format", analyse(make_file("scan.obj", "v 1 2 3\n"))),
        (
            "missing",
            r"cloud .*none\.npy does not exist",
            lambda d: [str(d / "none.npy"), "--vehicle", "rover", "-o", str(d / "o.npz")],
        ),
        (
            "folder-as-cloud",
            r"cloud .*pics does not exist",
            lambda d: [str(mkdir(d / "pics")), "--vehicle", "rover", "-o", str(d / "o.npz")],
        ),
        (
            "out-in-input-folder",
            r"output .*o\.npz lies inside the input folder",
            lambda d: [str(d), "--vehicle", "rover", "-o", str(d / "o.npz")],
        ),
        (
            "loop-as-cloud",
            r"does not exist|Too many levels",
            lambda d: [loop(d), "--vehicle", "rover", "-o", str(d / "o.npz")],
        ),
        (
            "long-name-cloud",
            r"does not exist|too long",
            lambda d: [str(d / (LONG + ".npy")), "--vehicle", "rover", "-o", str(d / "o.npz")],
        ),
        (
            "under-file-cloud",
            r"does not exist|Not a directory",
            lambda d: [under_file(d, "x.npy"), "--vehicle", "rover", "-o", str(d / "o.npz")],
        ),
        # outputs
        (
            "out-is-input",
            r"output .*cloud\.npz would replace the input",
            lambda d: [analysed(d), "--vehicle", "rover", "-o", str(d / "cloud.npz")],
        ),
        (
            "out-is-input-spelled",
            r"would replace the input",
            lambda d: [_raw_npz(d), "--vehicle", "rover", "-o", str(mkdir(d / "x") / ".." / "s.npz")],
        ),
        (
            "out-is-input-hardlink",
            r"would replace the input",
            lambda d: [_raw_npz(d), "--vehicle", "rover", "-o", _hardlink(d / "s.npz", d / "h.npz")],
        ),
        (
            "stats-is-input",
            r"would replace the input",
            lambda d: [
                cloud(d),
                "--vehicle",
                "rover",
                "-o",
                str(d / "o.npz"),
                "--stats",
                write(d, "p.json", "{}"),
                "--poses",
                str(d / "p.json"),
            ],
        ),
        (
            "stats-suffix",
            r"stats file .*o\.npz: use a \.json suffix",
            lambda d: [cloud(d), "--vehicle", "rover", "-o", str(d / "o.npz"), "--stats", str(d / "o.npz")],
        ),
        (
            "out-suffix",
            r"output .*o\.txt: unsupported suffix",
            lambda d: [cloud(d), "--vehicle", "rover", "-o", str(d / "o.txt")],
        ),
        (
            "out-under-file",
            r"output .*file/o\.npz: a part of its folder is a file",
            lambda d: [cloud(d), "--vehicle", "rover", "-o", under_file(d, "o.npz")],
        ),
        (
            "out-long-name",
            r"File name too long",
            lambda d: [cloud(d), "--vehicle", "rover", "-o", str(d / (LONG + ".npz"))],
        ),
        (
            "out-loop",
            r"output .*x\.npz: a part of its folder is a file, or a link that leads nowhere|Too many levels",
            lambda d: [cloud(d), "--vehicle", "rover", "-o", loop(d)],
        ),
        ("out-missing", r"-o/--output file is required", lambda d: [cloud(d), "--vehicle", "rover"]),
        (
            "out-alias-is-input",
            r"would replace the input",
            lambda d: [_raw_npz(d), "--vehicle", "rover", "--out", str(d / "s.npz")],
        ),
        # options
        ("voxel-huge", r"'voxel_m' must be in \[0\.01, 10\] m, got 1e\+09", analyse(cloud, "--voxel", "1e9")),
        ("voxel-zero", r"'voxel_m' must be in", analyse(cloud, "--voxel", "0")),
        ("voxel-nan", r"'voxel_m' must be a finite number", analyse(cloud, "--voxel", "nan")),
        ("voxel-word", r"argument --voxel: invalid float value", analyse(cloud, "--voxel", "fine")),
        ("threads-0", r"threads must be an integer >= 1", analyse(cloud, "--threads", "0")),
        ("label-width", r"label_width_px must be an integer >= 2", analyse(cloud, "--label-width", "-5")),
        (
            "pose-tolerance-nan",
            r"pose_tolerance_s must be a finite number",
            analyse(cloud, "--pose-tolerance", "nan"),
        ),
        (
            "image-tolerance",
            r"image_tolerance_s must be a finite number >= 0",
            analyse(cloud, "--image-tolerance", "-1"),
        ),
        ("no-clouds", r"give CLOUD files or --bag", lambda d: ["--vehicle", "rover", "-o", str(d / "o.npz")]),
        (
            "bag-and-clouds",
            r"give CLOUD files or --bag|does not go with",
            lambda d: [cloud(d), "--bag", str(d / "b.bag"), "--vehicle", "rover", "-o", str(d / "o.npz")],
        ),
        (
            "poses-with-bag",
            r"--poses does not go with --bag",
            lambda d: [
                "--bag",
                str(d / "b.bag"),
                "--poses",
                "p.csv",
                "--vehicle",
                "rover",
                "-o",
                str(d / "o.npz"),
            ],
        ),
        (
            "model-without-images",
            r"model .* was given but no camera images",
            analyse(cloud, "--model", "m.onnx"),
        ),
        ("stamp-word", r"stamp 'soon' is not a number", analyse(cloud, "--stamp", "soon")),
        # images, cameras, poses
        (
            "image-bomb",
            r"img\.png: .*pixels",
            lambda d: [
                cloud(d),
                "--image",
                write(d, "img.png", png_header(60000, 60000)),
                "--camera",
                _camera(d),
                "--extrinsics",
                _tf(d),
                "--lidar-frame",
                "world",
                "--vehicle",
                "rover",
                "-o",
                str(d / "o.npz"),
            ],
        ),
        (
            "image-garbage",
            r"img\.png: OpenCV cannot decode it",
            lambda d: [
                cloud(d),
                "--image",
                write(d, "img.png", b"\x89PNG garbage"),
                "--camera",
                _camera(d),
                "--extrinsics",
                _tf(d),
                "--lidar-frame",
                "world",
                "--vehicle",
                "rover",
                "-o",
                str(d / "o.npz"),
            ],
        ),
        (
            "image-size",
            r"image is 48 x 32 but camera",
            lambda d: [
                cloud(d),
                "--image",
                good_png(d),
                "--camera",
                _camera(d, w=640, h=480),
                "--extrinsics",
                _tf(d),
                "--lidar-frame",
                "world",
                "--vehicle",
                "rover",
                "-o",
                str(d / "o.npz"),
            ],
        ),
        (
            "camera-garbage",
            r"cam\.yaml: not valid YAML",
            lambda d: [
                cloud(d),
                "--image",
                good_png(d),
                "--camera",
                write(d, "cam.yaml", "{[: no"),
                "--extrinsics",
                _tf(d),
                "--lidar-frame",
                "world",
                "--vehicle",
                "rover",
                "-o",
                str(d / "o.npz"),
            ],
        ),
        (
            "camera-matrix",
            r"camera_matrix",
            lambda d: [
                cloud(d),
                "--image",
                good_png(d),
                "--camera",
                _camera(d, k=[1, 2, 3]),
                "--extrinsics",
                _tf(d),
                "--lidar-frame",
                "world",
                "--vehicle",
                "rover",
                "-o",
                str(d / "o.npz"),
            ],
        ),
        (
            "extrinsics-garbage",
            r"tf\.yaml: not valid YAML",
            lambda d: [
                cloud(d),
                "--image",
                good_png(d),
                "--camera",
                _camera(d),
                "--extrinsics",
                write(d, "tf.yaml", b"\xff\xfe\x00binary"),
                "--lidar-frame",
                "world",
                "--vehicle",
                "rover",
                "-o",
                str(d / "o.npz"),
            ],
        ),
        (
            "poses-garbage",
            r"pose file .*p\.csv, line 2",
            lambda d: [
                cloud(d, "100_0.npy"),
                "--poses",
                write(d, "p.csv", "stamp,a\n1,2,3\n"),
                "--vehicle",
                "rover",
                "-o",
                str(d / "o.npz"),
            ],
        ),
        (
            "poses-nan",
            r"p\.csv: .*(NaN|rigid|finite)",
            lambda d: [
                cloud(d, "100_0.npy"),
                "--poses",
                write(d, "p.csv", "100.0," + ",".join(["nan"] * 12) + "\n"),
                "--vehicle",
                "rover",
                "-o",
                str(d / "o.npz"),
            ],
        ),
        (
            "poses-binary",
            r"pose file .*p\.csv, line \d+: expected stamp \+ 12 values",
            lambda d: [
                cloud(d, "100_0.npy"),
                "--poses",
                write(d, "p.csv", np.random.default_rng(5).bytes(200)),
                "--vehicle",
                "rover",
                "-o",
                str(d / "o.npz"),
            ],
        ),
        (
            "bag-missing",
            r"bag .*b\.bag does not exist",
            lambda d: [
                "--bag",
                str(d / "b.bag"),
                "--cloud-topic",
                "/p",
                "--vehicle",
                "rover",
                "-o",
                str(d / "o.npz"),
            ],
        ),
        (
            "bag-garbage",
            r"bag .*b\.bag: cannot open",
            lambda d: [
                "--bag",
                write(d, "b.bag", np.random.default_rng(6).bytes(500)),
                "--cloud-topic",
                "/p",
                "--vehicle",
                "rover",
                "-o",
                str(d / "o.npz"),
            ],
        ),
        (
            "mcap-garbage",
            r"bag .*b\.mcap: cannot open",
            lambda d: [
                "--bag",
                write(d, "b.mcap", np.random.default_rng(7).bytes(500)),
                "--cloud-topic",
                "/p",
                "--vehicle",
                "rover",
                "-o",
                str(d / "o.npz"),
            ],
        ),
        (
            "db3-garbage",
            r"bag .*b\.db3: cannot open",
            lambda d: [
                "--bag",
                write(d, "b.db3", np.random.default_rng(8).bytes(500)),
                "--cloud-topic",
                "/p",
                "--vehicle",
                "rover",
                "-o",
                str(d / "o.npz"),
            ],
        ),
    ],
)

BAD_VEHICLES = [
    ("height-negative", r"key 'height_min' must be in \(0, 20\], got -1", {"height_min": -1.0}),
    ("theta-400", r"key 'theta_max_deg' must be in \(0, 90\), got 400", {"theta_max_deg": 400.0}),
    ("width-1e6", r"key 'width' must be in \(0, 30\], got 1e\+06", {"width": 1e6}),
    (
        "height-1e9",
        r"key 'height_min' must be in \(0, 20\], got 1e\+09",
        {"height_max": 1e9, "height_min": 1e9},
    ),
    ("h-max-1e9", r"key 'h_max' must be in \(0, 5\], got 1e\+09", {"h_max": 1e9}),
    ("speed-1e9", r"key 'v_max' must be in \(0, 50\], got 1e\+09", {"v_max": 1e9}),
    ("accel-0", r"key 'a_max' must be in \(0, 20\], got 0", {"a_max": 0.0}),
    ("weights", r"key 'w_h' must make w_theta \+ w_h = 1", {"w_h": 0.9}),
    ("weight-2", r"key 'w_theta' must be in \[0, 1\], got 2", {"w_theta": 2.0}),
    (
        "turn-radius",
        r"key 'min_turning_radius' must be in \[0, 100\], got 1000",
        {"min_turning_radius": 1000.0},
    ),
    ("nan", r"key 'length' must be finite|not valid TOML", {"length": "nan"}),
    ("string", r"key 'length' must be a number, got 'long'", {"length": '"long"'}),
    ("unknown-key", r"unknown key 'wheels'", {"wheels": 4}),
    ("missing-key", r"missing required key 'h_max'", {"h_max": None}),
    ("drive", r"key 'drive' must be one of diff, omni, car", {"drive": '"tank"'}),
    ("ground-class", r"key 'ground\.lava' is not a RUGD class", {"lava": 0.5}),
]


def _vehicle_case(verb: str, argv: Callable[[Path, str], list[str]]) -> None:
    for id, match, changes in BAD_VEHICLES:
        if id == "ground-class":

            def make(d: Path, argv=argv) -> list[str]:
                path = vehicle_toml(d)
                with open(path, "a") as fh:
                    fh.write("lava = 0.5\n")  # after [ground]
                return argv(d, path)

        else:

            def make(d: Path, argv=argv, changes=changes) -> list[str]:
                return argv(d, vehicle_toml(d, **changes))

        CASES.append(Case(f"{verb}-vehicle-{id}", verb, make, match))
    CASES.append(
        Case(
            f"{verb}-vehicle-binary",
            verb,
            lambda d: argv(d, write(d, "v.toml", b"\x00\xff\xfe")),
            r"v\.toml: not valid TOML",
        )
    )
    CASES.append(
        Case(
            f"{verb}-vehicle-unknown",
            verb,
            lambda d: argv(d, "hovercraft"),
            r"vehicle 'hovercraft' is neither a preset",
        )
    )


_vehicle_case("analyse", lambda d, v: [cloud(d), "--vehicle", v, "-o", str(d / "o.npz")])


# ---- --params: every length and count bounded, the key and its range named (no hang, no overflow) ----

BAD_PARAMS = [
    # (id, the params file, the message after "p.toml: <table> parameter"): the first four ran for
    # minutes at GBs of memory, ignoring SIGTERM, or failed to allocate "1.42 PiB" without naming the key
    (
        "hole-fill",
        "[analysis]\nhole_fill_m = 200\n",
        r"'hole_fill_m' must be in \[0, 32 voxels\] \(\[0, 3\.2\] m\)",
    ),
    ("hole-fill-1e6", "[analysis]\nhole_fill_m = 1e6\n", r"'hole_fill_m' must be in \[0, 32 voxels\]"),
    ("peak-width", "[analysis]\npeak_width_m = 2000\n", r"'peak_width_m' must be in \[0, 32 voxels\]"),
    ("step-sample", "[analysis]\nstep_sample_m = 2000\n", r"'step_sample_m' must be in \(0, 32 voxels\]"),
    # 0 surface voxels, silently
    (
        "support-points",
        "[analysis]\nsupport_min_points = 100000000000000000000\n",
        r"'support_min_points' must be an integer in \[0, 1000\]",
    ),
    ("drop-range", "[analysis]\ndrop_range_m = 1e6\n", r"'drop_range_m' must be in \[0, 1024 voxels\]"),
    ("clear-misses", "[analysis]\nclear_misses = 1000\n", r"'clear_misses' must be an integer in \[0, 127\]"),
    (
        "min-neighbours",
        "[analysis]\nmin_neighbours = 1000000\n",
        r"'min_neighbours' must be an integer in \[3, ",
    ),
    (
        "change-threshold",
        "[analysis]\nchange_threshold_m = 5\n",
        r"'change_threshold_m' must be in \(0, 2 voxels\]",
    ),
    # every known cell's cost was inf ("overflow encountered in power"), exit 0
    (
        "cost-exponent",
        "[costmap]\ncost_exponent = 1e9\n",
        r"'cost_exponent' must be in \[0\.1, 4\], got 1e\+09",
    ),
    (
        "cost-weight",
        "[costmap]\ncost_weight = 1e300\n",
        r"'cost_weight' must be in \[0\.01, 100\], got 1e\+300",
    ),
    # every cell lethal, "overflow encountered in exp"
    (
        "inflation",
        "[costmap]\ninflation_radius_m = 50\n",
        r"'inflation_radius_m' must be None \(half the vehicle width\) or in \[0, 15\] m",
    ),
    ("decay-rate", "[costmap]\ndecay_rate_per_m = 1e300\n", r"'decay_rate_per_m' must be in \[0, "),
    (
        "unknown-cost",
        "[costmap]\nunknown_cost_per_m = 1e300\n",
        r"'unknown_cost_per_m' must be in \[1, 1e\+06\]",
    ),
    ("margin", "[costmap]\nmargin_m = 1e6\n", r"'margin_m' must be in \[0, 500 cells\] \(\[0, 100\] m\)"),
]


def _params_case(verb: str, argv: Callable[[Path, str], list[str]], table: str) -> None:
    """The ``[table]`` cases of :data:`BAD_PARAMS` through ``verb``; ``argv(folder, params_path)``."""
    for id, text, match in BAD_PARAMS:
        if text.startswith(f"[{table}]"):

            def make(d: Path, text: str = text) -> list[str]:
                return argv(d, write(d, "p.toml", text))

            CASES.append(Case(f"{verb}-params-{id}", verb, make, rf"p\.toml: {table} parameter {match}"))


_params_case(
    "analyse",
    lambda d, p: [cloud(d), "--vehicle", "rover", "-o", str(d / "o.npz"), "--params", p],
    "analysis",
)
