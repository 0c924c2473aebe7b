"""``trav costmap`` and ``trav plan``: broken analysed clouds and grids, outputs, parameters."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

import numpy as np
from corpus_analyse import _params_case, _vehicle_case
from corpus_build import (
    LONG,
    POINTS,
    XYZ,
    _tall_grid,
    analysed,
    cases,
    grid,
    grid_members,
    make_file,
    mkdir,
    npy_bytes,
    npy_header,
    ply,
    under_file,
    write,
    zip_bytes,
)

# ---- trav costmap ------------------------------------------------------------------------------------


def costmap(make: Callable[[Path], str], *extra: str) -> Callable[[Path], list[str]]:
    return lambda d: [make(d), "--vehicle", "rover", "-o", str(d / "grid.npz"), *extra]


def _an(**changes: object) -> Callable[[Path], str]:
    return lambda d: analysed(d, **changes)


def _an_meta(**meta: object) -> Callable[[Path], str]:
    return lambda d: analysed(d, meta=meta)


def _old_outputs(d: Path) -> str:
    """A valid cloud and the outputs of an earlier run beside it (they must survive a failed run)."""
    src = analysed(d)
    for name in ("grid.npz", "grid.png", "map.yaml", "map.pgm"):
        write(d, name, f"old {name}")
    return src


cases(
    "costmap",
    [
        ("missing", r"analysed cloud .*none\.npz does not exist", costmap(lambda d: str(d / "none.npz"))),
        ("not-zip", r"cloud\.npz: unreadable NPZ", costmap(make_file("cloud.npz", b"garbage"))),
        (
            "truncated",
            r"cloud\.npz: unreadable NPZ",
            costmap(lambda d: write(d, "cloud.npz", Path(analysed(d, "c.npz")).read_bytes()[:-100])),
        ),
        ("missing-field", r"not an analysed cloud, missing field\(s\) gap_m", costmap(_an(gap_m=None))),
        (
            "t-above-1",
            r"field 'traversability' must be in \[0, 1\], got 1\.5",
            costmap(_an(traversability=np.float32(1.5))),
        ),
        (
            "t-negative",
            r"field 'traversability' must be in \[0, 1\], got -0\.1",
            costmap(_an(traversability=np.float32(-0.1))),
        ),
        ("gap-negative", r"field 'gap_m' must be in \[0, inf\], got -2", costmap(_an(gap_m=np.float32(-2)))),
        (
            "class-999",
            r"field 'class_id' must be in \[-1, 24\], got 999",
            costmap(_an(class_id=np.int16(999))),
        ),
        ("layer-negative", r"field 'layer' must be in \[0, 127\], got -3", costmap(_an(layer=np.int8(-3)))),
        (
            "slope-200",
            r"field 'slope_deg' must be in \[0, 90\], got 200",
            costmap(_an(slope_deg=np.float32(200))),
        ),
        ("xyz-nan", r"field 'xyz' holds NaN or inf", costmap(_an(xyz=np.full((900, 3), np.nan)))),
        ("xyz-shape", r"field 'xyz' has shape \(900, 2\)", costmap(_an(xyz=np.zeros((900, 2))))),
        ("rows", r"fields of different lengths", costmap(_an(step_m=np.zeros(5, np.float32)))),
        (
            "string-field",
            r"field 'roughness' must be numbers, got dtype <U",
            costmap(_an(roughness=np.full(900, "rough"))),
        ),
        (
            "layer-fraction",
            r"field 'layer' must be whole numbers, got 1\.5",
            costmap(_an(layer=np.full(900, 1.5))),
        ),
        (
            "surface-2",
            r"field 'surface' must be 0 or 1, got 2",
            costmap(_an(surface=np.full(900, 2, np.int32))),
        ),
        (  # a bool array whose bytes are 2 (an NPZ made by hand): True to sum(), and True under ~ too
            "surface-bool-byte-2",
            r"field 'surface' must be 0 or 1, got 2",
            costmap(_an(surface=np.full(900, 2, np.uint8).view(np.bool_))),
        ),
        (
            "updated-bool-byte-255",
            r"field 'updated' must be 0 or 1, got 255",
            costmap(_an(updated=np.full(900, 255, np.uint8).view(np.bool_))),
        ),
        (
            "voxel-huge",
            r"'voxel_m' must be in \[0\.01, 10\] m, got 1e\+09",
            costmap(_an_meta(voxel_m=np.float64(1e9))),
        ),
        ("voxel-array", r"'voxel_m' must be one finite number", costmap(_an_meta(voxel_m=np.ones(3)))),
        ("vehicle-number", r"'vehicle' must be a string", costmap(_an_meta(vehicle=np.float64(3)))),
        (
            "other-vehicle",
            r"made for vehicle 'rover', not 'tall'",
            lambda d: [analysed(d), "--vehicle", "tall", "-o", str(d / "grid.npz")],
        ),
        (
            "ply-truncated",
            r"cloud\.ply: truncated",
            costmap(make_file("cloud.ply", lambda: ply(XYZ, POINTS, fmt="binary_little_endian")[:-20])),
        ),
        (
            "ply-not-analysed",
            r"cloud\.ply: not an analysed cloud",
            costmap(make_file("cloud.ply", lambda: ply(XYZ, POINTS))),
        ),
        ("suffix", r"unsupported suffix '\.xyz'", costmap(make_file("cloud.xyz", "1 2 3\n"))),
        (
            "out-is-input",
            r"output .*cloud\.npz would replace the input",
            lambda d: [analysed(d), "--vehicle", "rover", "-o", str(d / "cloud.npz")],
        ),
        (
            "out-suffix",
            r"grid output .*grid\.tif: use the \.npz suffix",
            lambda d: [analysed(d), "--vehicle", "rover", "-o", str(d / "grid.tif")],
        ),
        (
            "png-suffix",
            r"PNG output .*\.jpg: use the \.png suffix",
            costmap(lambda d: analysed(d), "--png", "g.jpg"),
        ),
        (
            "ros-suffix",
            r"ROS map output .*: use the \.yaml suffix",
            costmap(lambda d: analysed(d), "--ros-map", "g.txt"),
        ),
        (
            "png-layer",
            r"PNG layer 'heat' is not a grid layer",
            lambda d: [
                _old_outputs(d),
                "--vehicle",
                "rover",
                "-o",
                str(d / "grid.npz"),
                "--png",
                str(d / "grid.png"),
                "--png-layer",
                "heat",
            ],
        ),
        (
            "png-under-file",
            r"a part of its folder is a file",
            lambda d: [
                _old_outputs(d),
                "--vehicle",
                "rover",
                "-o",
                str(d / "grid.npz"),
                "--png",
                under_file(d, "g.png"),
            ],
        ),
        (
            "ros-under-file",
            r"a part of its folder is a file",
            lambda d: [
                _old_outputs(d),
                "--vehicle",
                "rover",
                "-o",
                str(d / "grid.npz"),
                "--ros-map",
                under_file(d, "m.yaml"),
            ],
        ),
        (
            "png-is-folder",
            r"Is a directory|is a folder",
            lambda d: [
                _old_outputs(d),
                "--vehicle",
                "rover",
                "-o",
                str(d / "grid.npz"),
                "--png",
                str(mkdir(d / "pic.png")),
            ],
        ),
        (
            "gridmap-under-file",
            r"a part of its folder is a file",
            lambda d: [
                _old_outputs(d),
                "--vehicle",
                "rover",
                "-o",
                str(d / "grid.npz"),
                "--png",
                str(d / "grid.png"),
                "--grid-map",
                under_file(d, "bag"),
            ],
        ),
        (
            "ros-long-name",
            r"File name too long",
            lambda d: [
                _old_outputs(d),
                "--vehicle",
                "rover",
                "-o",
                str(d / "grid.npz"),
                "--ros-map",
                str(d / (LONG + ".yaml")),
            ],
        ),
        (
            "pgm-is-input",
            r"output .*cloud\.pgm would replace the input",
            lambda d: [
                analysed(d, "cloud.pgm"),
                "--vehicle",
                "rover",
                "-o",
                str(d / "g.npz"),
                "--ros-map",
                str(d / "cloud.yaml"),
            ],
        ),
        (
            "resolution-huge",
            r"costmap parameter 'resolution_m' must be in \[0\.01, 10\] m, got 1e\+09",
            costmap(lambda d: analysed(d), "--resolution", "1e9"),
        ),
        (
            "resolution-zero",
            r"'resolution_m' must be in",
            costmap(lambda d: analysed(d), "--resolution", "0"),
        ),
        (
            "resolution-negative",
            r"'resolution_m' must be in",
            costmap(lambda d: analysed(d), "--resolution=-1"),
        ),
        (
            "resolution-nan",
            r"'resolution_m' must be a finite number",
            costmap(lambda d: analysed(d), "--resolution", "nan"),
        ),
        (
            "resolution-tiny-grid",
            r"more than 16000000",
            lambda d: [
                analysed(d, xyz=POINTS * 30),
                "--vehicle",
                "rover",
                "-o",
                str(d / "grid.npz"),
                "--resolution",
                "0.01",
            ],
        ),
        (
            "unknown-policy",
            r"argument --unknown: invalid choice",
            costmap(lambda d: analysed(d), "--unknown", "maybe"),
        ),
    ],
)


_vehicle_case("costmap", lambda d, v: [analysed(d), "--vehicle", v, "-o", str(d / "grid.npz")])
_params_case(
    "costmap",
    lambda d, p: [analysed(d), "--vehicle", "rover", "-o", str(d / "grid.npz"), "--params", p],
    "costmap",
)


# ---- trav plan ---------------------------------------------------------------------------------------


def plan(
    make: Callable[[Path], str], *extra: str, start: str = "2,2", goal: str = "9,5"
) -> Callable[[Path], list[str]]:
    return lambda d: [
        make(d),
        "--vehicle",
        "rover",
        "--start",
        start,
        "--goal",
        goal,
        "-o",
        str(d / "plan.json"),
        *extra,
    ]


def _g(**changes: object) -> Callable[[Path], str]:
    return lambda d: grid(d, **changes)


cases(
    "plan",
    [
        ("missing", r"grid .*none\.npz does not exist", plan(lambda d: str(d / "none.npz"))),
        ("not-zip", r"grid .*grid\.npz: unreadable NPZ", plan(make_file("grid.npz", b"text, not a zip"))),
        (
            "truncated",
            r"grid .*grid\.npz: unreadable NPZ",
            plan(lambda d: write(d, "grid.npz", Path(grid(d, "g0.npz")).read_bytes()[:200])),
        ),
        ("no-cost", r"not a cost grid, missing cost", plan(_g(cost=None))),
        (
            "resolution-array",
            r"'resolution' must be one finite number",
            plan(_g(resolution=np.array([0.2, 0.2]))),
        ),
        (
            "resolution-zero",
            r"'resolution' must be in \[0\.01, 10\] m, got 0",
            plan(_g(resolution=np.float64(0))),
        ),
        (
            "resolution-nan",
            r"'resolution' must be one finite number",
            plan(_g(resolution=np.float64(np.nan))),
        ),
        (
            "resolution-huge",
            r"'resolution' must be in \[0\.01, 10\] m, got 1e\+09",
            plan(_g(resolution=np.float64(1e9))),
        ),
        ("resolution-string", r"'resolution' must be one finite number", plan(_g(resolution=np.str_("0.2")))),
        ("origin-3", r"'origin' must be two finite numbers", plan(_g(origin=np.zeros(3)))),
        ("origin-nan", r"'origin' must be two finite numbers", plan(_g(origin=np.array([np.nan, 0.0])))),
        (
            "cost-strings",
            r"layer 'cost' must hold numbers, got dtype <U",
            plan(_g(cost=np.full((40, 60), "cheap"))),
        ),
        ("cost-ints", r"layer 'cost' must be floats", plan(_g(cost=np.ones((40, 60), np.int32)))),
        ("cost-3d", r"layer 'cost' must be 2-D", plan(_g(cost=np.ones((4, 40, 60), np.float32)))),
        (
            "cost-below-1",
            r"grid 'cost' layer has a traversable cell costing 0\.5 < 1",
            plan(_g(cost=np.full((40, 60), 0.5, np.float32))),
        ),
        ("cost-zero", r"cost.*(< 1|<= 0)", plan(_g(cost=np.zeros((40, 60), np.float32)))),
        (
            "layers-shapes",
            r"layer 'slope_deg' has shape \(3, 3\), other layers \(40, 60\)",
            plan(_g(slope_deg=np.zeros((3, 3), np.float32))),
        ),
        (
            "layer-huge",
            r"grid\.npz, member 'cost': .*limit",
            plan(
                lambda d: write(
                    d,
                    "grid.npz",
                    zip_bytes(
                        {
                            **{k + ".npy": npy_bytes(v) for k, v in grid_members().items()},
                            "cost.npy": npy_header("<f4", (10**6, 10**6)),
                        }
                    ),
                )
            ),
        ),
        (
            "layer-object",
            r"member 'cost': .*(objects|bad header)",
            plan(
                lambda d: write(
                    d,
                    "grid.npz",
                    zip_bytes(
                        {
                            **{k + ".npy": npy_bytes(v) for k, v in grid_members().items()},
                            "cost.npy": npy_header("|O", (2, 2)) + b"\0" * 32,
                        }
                    ),
                )
            ),
        ),
        ("meta-array", r"'vehicle' must be a string", plan(_g(vehicle=np.zeros(2)))),
        (
            "one-cell",
            r"grid is 1 x 1 cells; planning needs at least 2 x 2",
            plan(_g(cost=np.ones((1, 1), np.float32)), start="0.1,0.1", goal="0.15,0.1"),
        ),
        (
            "other-vehicle",
            r"grid was built for vehicle 'rover', not for 'tall'",
            lambda d: [
                grid(d),
                "--vehicle",
                "tall",
                "--start",
                "2,2",
                "--goal",
                "9,5",
                "-o",
                str(d / "plan.json"),
            ],
        ),
        (
            "other-vehicle-by-name",
            r"grid was built for vehicle 'rover', not for 'tall'",
            lambda d: [
                grid(d, vehicle_toml=np.str_("")),
                "--vehicle",
                "tall",
                "--start",
                "2,2",
                "--goal",
                "9,5",
                "-o",
                str(d / "plan.json"),
            ],
        ),
        ("start-is-goal", r"start and goal are the same pose \(2, 2\)", plan(_g(), start="2,2", goal="2,2")),
        ("start-words", r"argument --start: expected X,Y or X,Y,YAW", plan(_g(), start="here")),
        ("start-4", r"argument --start: expected X,Y or X,Y,YAW", plan(_g(), start="1,2,3,4")),
        ("start-nan", r"start must be x, y or x, y, yaw \(finite", plan(_g(), start="nan,2")),
        ("goal-inf", r"goal must be x, y or x, y, yaw \(finite", plan(_g(), goal="inf,2")),
        ("seed-huge", r"seed must be an integer in \[1, 4294967295\]", plan(_g(), "--seed", str(2**64))),
        ("seed-zero", r"seed must be an integer in \[1, 4294967295\]", plan(_g(), "--seed", "0")),
        ("seed-word", r"argument --seed: invalid int value", plan(_g(), "--seed", "lucky")),
        ("time-zero", r"time_limit_s must be a finite number > 0", plan(_g(), "--time", "0")),
        ("time-nan", r"time_limit_s must be a finite number > 0", plan(_g(), "--time", "nan")),
        ("time-inf", r"time_limit_s must be a finite number > 0", plan(_g(), "--time", "inf")),
        ("planner", r"unknown planner 'astar'", plan(_g(), "--planner", "astar")),
        (
            "out-suffix",
            r"plan output .*plan\.txt: use the \.json suffix",
            lambda d: [
                grid(d),
                "--vehicle",
                "rover",
                "--start",
                "2,2",
                "--goal",
                "9,5",
                "-o",
                str(d / "plan.txt"),
            ],
        ),
        (
            "out-is-grid",
            r"output .*g\.json would replace the input",
            lambda d: [
                grid(d, "g.json"),
                "--vehicle",
                "rover",
                "--start",
                "2,2",
                "--goal",
                "9,5",
                "-o",
                str(d / "g.json"),
            ],
        ),
        (
            "out-under-file",
            r"a part of its folder is a file",
            lambda d: [
                grid(d),
                "--vehicle",
                "rover",
                "--start",
                "2,2",
                "--goal",
                "9,5",
                "-o",
                under_file(d, "p.json"),
            ],
        ),
        (
            "body-cells",
            r"body is 300 cells long at 0\.01 m per cell, more than 256",
            lambda d: [
                _tall_grid(d),
                "--vehicle",
                "tall",
                "--start",
                "1,1",
                "--goal",
                "3,3",
                "-o",
                str(d / "p.json"),
            ],
        ),
        (
            "no-start",
            r"the following arguments are required: --start",
            lambda d: [grid(d), "--vehicle", "rover", "--goal", "1,1", "-o", str(d / "p.json")],
        ),
    ],
)
_vehicle_case(
    "plan",
    lambda d, v: [grid(d), "--vehicle", v, "--start", "2,2", "--goal", "9,5", "-o", str(d / "plan.json")],
)
