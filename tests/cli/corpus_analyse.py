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
