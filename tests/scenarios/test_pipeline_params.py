"""One frame type and every parameter settable: the simulator's frames, ``[analysis]`` / ``[costmap]`` in a
scenario TOML, ``--params`` on run, eval, study and costmap."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from costmap import load_grid, param_tables
from perception import (
    AnalysisParams,
    ConfigError,
    InputError,
    TraversabilityAnalyser,
    fuse_frames,
    load_analysed,
)
from perception.io import CameraImage, Frame
from scenarios import RunParams, iter_frames, load_scenario, run_scenario
from scenarios.cli import main
from scenarios.sim._scenario import scenario_from_text

TEXT = """
[scenario]
name = "p"
vehicles = ["rover"]

[world]
size_m = [8.0, 6.0]

[trajectory]
waypoints_m = [[1.0, 3.0], [7.0, 3.0]]
"""


def test_the_simulator_makes_the_frames_the_readers_make():
    frames = list(iter_frames("small", images=True))
    fr = frames[0]
    assert isinstance(fr, Frame) and fr.frame_id == "world" and fr.source == "sim:small#0"
    assert (
        fr.points.shape[1] == 3 and fr.class_ids.shape == (len(fr),) and fr.fields["ring"].shape == (len(fr),)
    )
    assert np.array_equal(fr.origin, fr.T_world_from_sensor[:3, 3]) and fr.T_world_from_base.shape == (4, 4)
    assert fr.footprint_m == (1.0, 0.8) and [f.pass_index for f in frames] == [0] * len(frames)
    assert np.all(np.diff([f.stamp_ns for f in frames]) > 0) and [f.index for f in frames] == list(
        range(len(frames))
    )
    shot = fr.images[0]
    assert isinstance(shot, CameraImage) and shot.mask.shape == shot.image.shape[:2]
    assert shot.source.startswith("sim:camera")


def test_the_loop_refuses_what_it_cannot_label():
    fr = next(iter_frames("small", images=True))
    ana = TraversabilityAnalyser("rover")
    with pytest.raises(InputError, match="no segmenter"):
        list(fuse_frames(ana, [fr], classes="camera"))
    with pytest.raises(InputError, match="classes must be one of"):
        list(fuse_frames(ana, [fr], classes="model"))
    bare = Frame(0, 0, fr.points, "world", "lidar", fr.T_world_from_sensor, source="x")
    with pytest.raises(InputError, match="true class"):
        list(fuse_frames(ana, [bare], classes="truth"))
    with pytest.raises(InputError, match="frame 'odom' but the map is in 'world'"):
        list(
            fuse_frames(ana, [Frame(0, 0, fr.points, "odom", "l", fr.T_world_from_sensor)], frame_id="world")
        )
    (_, report), *_ = fuse_frames(ana, [fr], classes="none")  # the images are ignored
    assert report.images == () and report.stats.points_in == len(fr)


def test_true_masks_label_only_what_the_cameras_see():
    """``classes="masks"``: the images' true masks through the camera projection, a perfect camera
    classifier; the truth's classes where a camera saw a point, no class where none did."""
    frames = list(iter_frames("small", images=True))
    seen, truth = TraversabilityAnalyser("rover"), TraversabilityAnalyser("rover")
    reports = [r for _, r in fuse_frames(seen, frames, classes="masks", label_width_px=200)]  # masks resized
    list(fuse_frames(truth, frames, classes="truth"))
    assert all(r.images for r in reports) and sum(r.relabelled for r in reports) > 0
    assert np.array_equal(seen.cloud.xyz, truth.cloud.xyz)  # classes do not change the geometry
    mine, true = seen.cloud.class_id, truth.cloud.class_id
    labelled = mine >= 0
    assert 0.2 < labelled.mean() < 0.9  # the camera looks ahead; the scans see all around
    assert (mine[labelled] == true[labelled]).mean() > 0.95  # boundaries and occlusion edges differ


def test_masks_need_a_mask_on_every_image():
    fr = next(iter_frames("small", images=True))
    bare = replace(fr, images=tuple(replace(ci, mask=None) for ci in fr.images))
    with pytest.raises(InputError, match="classes 'masks' needs the true mask"):
        list(fuse_frames(TraversabilityAnalyser("rover"), [bare], classes="masks"))


def test_every_label_source_is_a_choice_of_the_verbs():
    from scenarios import LABEL_SOURCES
    from scenarios.cli import build_parser

    parser = build_parser()
    for argv in (["run", "small"], ["study", "--scenarios", "small"], ["regress"]):
        assert parser.parse_args([*argv, "--labels", "masks"]).labels == "masks"
    assert LABEL_SOURCES == ("model", "masks", "truth", "none")


def test_a_scenario_sets_the_analysis_and_the_cost_grid():
    sc = scenario_from_text(
        TEXT + "[analysis]\nsupport_min_points = 0\n[costmap]\nresolution_m = 0.4\n[eval]\nvoxel_m = 0.2\n",
        source="scenario p.toml",
    )
    stack = sc.stack_params()
    assert stack.analysis == AnalysisParams(voxel_m=0.2, support_min_points=0)
    assert stack.costmap.resolution_m == 0.4
    over = param_tables({"analysis": {"voxel_m": 0.1}, "costmap": {"margin_m": 0.0}}, source="params x")
    stack = sc.stack_params(over)
    assert stack.analysis.voxel_m == 0.1 and stack.analysis.support_min_points == 0
    assert stack.costmap.margin_m == 0.0 and stack.costmap.resolution_m == 0.4
    assert load_scenario("small").stack_params().analysis == AnalysisParams()


@pytest.mark.parametrize(
    ("extra", "message"),
    [
        ("[analysis]\nvoxel = 0.1\n", "unknown key 'analysis.voxel'"),
        ("[analysis]\nclear_misses = 1.5\n", "key 'analysis.clear_misses' must be an integer"),
        ("[analysis]\nray_reach_m = -1\n", r"'ray_reach_m' must be in \[0, 100 voxels\]"),
        ('[costmap]\nunknown_policy = "ok"\n', "key 'costmap.unknown_policy' must be one of"),
        ("[analysis]\nvoxel_m = 0.2\n[eval]\nvoxel_m = 0.1\n", "'analysis.voxel_m' .* 'eval.voxel_m'"),
    ],
)
def test_bad_tables_in_a_scenario_name_the_key(extra, message):
    with pytest.raises(ConfigError, match=f"scenario p.toml: .*{message}"):
        scenario_from_text(TEXT + extra, source="scenario p.toml")


def test_run_takes_the_grid_and_analysis_from_the_params():
    tables = param_tables(
        {"analysis": {"voxel_m": 0.2}, "costmap": {"resolution_m": 0.4}}, source="params t.toml"
    )
    r = run_scenario("small", params=RunParams(labels="none", attempts=1, param_tables=tables))
    assert r.grid.resolution_m == 0.4 and r.metrics["params"]["resolution_m"] == 0.4
    assert r.cloud.voxel_m == 0.2
    # an explicit RunParams.resolution_m goes over the tables
    r = run_scenario(
        "small", params=RunParams(labels="none", attempts=1, resolution_m=0.5, param_tables=tables)
    )
    assert r.grid.resolution_m == 0.5
    with pytest.raises(ConfigError, match="param_tables"):
        RunParams(param_tables={"analysis": {}}).validate()


@pytest.mark.parametrize("verb", ["run", "eval", "study", "costmap"])
def test_every_verb_reads_a_params_file_and_names_a_bad_key(tmp_path, capsys, verb):
    bad = tmp_path / "bad.toml"
    bad.write_text("[costmap]\nresolution = 0.1\n")
    args = {
        "run": ["run", "small", "-o", str(tmp_path / "r")],
        "eval": ["eval", "small", "-o", str(tmp_path / "e.json")],
        "study": ["study", "--scenarios", "small", "-o", str(tmp_path / "s")],
        "costmap": ["costmap", str(tmp_path / "c.npz"), "--vehicle", "rover", "-o", str(tmp_path / "g.npz")],
    }[verb]
    assert main([*args, "--params", str(bad)]) == 2
    assert "bad.toml: unknown key 'costmap.resolution'" in capsys.readouterr().err
    assert not any((tmp_path / n).exists() for n in ("r", "e.json", "s", "g.npz"))


def test_trav_costmap_params_and_flags(tmp_path):
    pts = np.c_[np.random.default_rng(0).random((4000, 2)) * 3, np.zeros(4000)]
    np.save(tmp_path / "scan.npy", pts)
    cloud = tmp_path / "c.npz"
    assert main(["analyse", str(tmp_path / "scan.npy"), "--vehicle", "rover", "-o", str(cloud)]) == 0
    assert len(load_analysed(cloud)) > 100
    params = tmp_path / "p.toml"
    params.write_text('[costmap]\nresolution_m = 0.5\nunknown_policy = "lethal"\nmargin_m = 2.0\n')
    grid = tmp_path / "g.npz"
    assert main(["costmap", str(cloud), "--vehicle", "rover", "-o", str(grid), "--params", str(params)]) == 0
    g = load_grid(grid)
    assert g.resolution_m == 0.5 and np.isposinf(g.cost).any()  # the unknown margin is lethal
    flags = ["--resolution", "0.25", "--unknown", "keep"]  # the flags go over the file
    assert (
        main(["costmap", str(cloud), "--vehicle", "rover", "-o", str(grid), "--params", str(params), *flags])
        == 0
    )
    g = load_grid(grid)
    assert g.resolution_m == 0.25 and np.isnan(g.cost).any()


def test_a_study_tells_runs_with_other_params_apart():
    """The resume key of a study's run covers the --params tables (a changed file is a new run)."""
    from scenarios._study_tasks import study_tasks, task_key

    tables = param_tables({"analysis": {"clear_misses": 6}}, source="params t.toml")
    plain = study_tasks(["small"], ["rover"], params=RunParams(labels="none"))
    tuned = study_tasks(["small"], ["rover"], params=RunParams(labels="none", param_tables=tables))
    again = study_tasks(["small"], ["rover"], params=RunParams(labels="none", param_tables=tables))
    assert task_key(plain[0]) != task_key(tuned[0]) == task_key(again[0])


def test_the_scanning_footprint_comes_from_the_frames_unless_given():
    """fuse_frames takes each frame's footprint_m (the rig's, from the simulator) unless one is given for
    every frame (trav run gives the analysed vehicle's own)."""
    frames = list(iter_frames("small", images=False))
    clouds = {}
    for name, fp in (("frames", None), ("same", frames[0].footprint_m), ("tall", (3.0, 1.6))):
        ana = TraversabilityAnalyser("rover")
        for _ in fuse_frames(ana, frames, classes="truth", footprint_m=fp):
            pass
        clouds[name] = ana.cloud
    same = [
        np.array_equal(a, b, equal_nan=True)
        for a, b in zip(*(clouds[k].arrays().values() for k in ("frames", "same")), strict=True)
    ]
    assert all(same)
    assert len(clouds["tall"]) != len(clouds["frames"]) or not np.array_equal(
        clouds["tall"].xyz, clouds["frames"].xyz
    )
