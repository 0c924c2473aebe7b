"""``trav analyse --map`` and ``--params``: a map fused into scan by scan, the same cloud as one run."""

from __future__ import annotations

import numpy as np
import pytest
from analysis_synth import box, surface

from perception import load_analysed
from perception._mapfile import load_map
from scenarios.cli import main


@pytest.fixture()
def scans(tmp_path):
    """Three scans of one scene, each a different part of it (the sensor moves)."""
    scene = np.concatenate(
        [surface(0, 6, 0, 3, 0.0), box(2.0, 2.5, 1.0, 1.5, 0.0, 0.5), box(4, 4.4, 2, 2.4, 0, 0.3)]
    )
    rng = np.random.default_rng(3)
    paths = []
    for k in range(3):
        part = scene[(scene[:, 0] >= 2 * k - 0.5) & (scene[:, 0] < 2 * k + 2.5)]
        path = tmp_path / f"scan{k}.npy"
        np.save(path, part[rng.random(len(part)) < 0.7] + rng.normal(0, 0.003, (1, 3)))
        paths.append(str(path))
    return paths


def test_scans_fused_through_a_map_give_the_cloud_of_one_run(tmp_path, scans, capsys):
    assert main(["analyse", *scans, "--vehicle", "tall", "-o", str(tmp_path / "one.npz")]) == 0
    m = str(tmp_path / "map.npz")
    assert main(["analyse", scans[0], "--vehicle", "tall", "--map", m, "-o", str(tmp_path / "a.npz")]) == 0
    assert load_map(m).analyser._scan == 1
    assert main(["analyse", *scans[1:], "--vehicle", "tall", "--map", m, "-o", str(tmp_path / "b.npz")]) == 0
    assert "map " + m in capsys.readouterr().err
    one, through = load_analysed(tmp_path / "one.npz"), load_analysed(tmp_path / "b.npz")
    assert len(one) > 1000 and np.isfinite(one.traversability).any()
    for name, arr in one.arrays().items():
        assert np.array_equal(arr, through.arrays()[name], equal_nan=True), name
    assert len(load_analysed(tmp_path / "a.npz")) < len(one)


def test_the_map_must_match_the_vehicle_and_parameters(tmp_path, scans, capsys):
    m = str(tmp_path / "map.npz")
    assert main(["analyse", scans[0], "--vehicle", "tall", "--map", m, "-o", str(tmp_path / "a.npz")]) == 0
    before = (tmp_path / "map.npz").read_bytes()
    capsys.readouterr()
    assert main(["analyse", scans[1], "--vehicle", "rover", "--map", m, "-o", str(tmp_path / "b.npz")]) == 2
    assert "made for vehicle 'tall'" in capsys.readouterr().err
    assert (
        main(
            [
                "analyse",
                scans[1],
                "--vehicle",
                "tall",
                "--voxel",
                "0.2",
                "--map",
                m,
                "-o",
                str(tmp_path / "b.npz"),
            ]
        )
        == 2
    )
    assert "voxel_m=0.2" in capsys.readouterr().err
    assert (
        main(
            [
                "analyse",
                scans[1],
                "--vehicle",
                "tall",
                "--map",
                str(tmp_path / "a.npz"),
                "-o",
                str(tmp_path / "a.npz"),
            ]
        )
        == 2
    )
    assert "one file" in capsys.readouterr().err
    assert (tmp_path / "map.npz").read_bytes() == before and not (tmp_path / "b.npz").exists()


@pytest.mark.parametrize("suffix", [".npz", ".ply"])
def test_an_analysed_cloud_given_as_a_scan_is_refused_naming_map(tmp_path, scans, capsys, suffix):
    out = str(tmp_path / f"cloud{suffix}")
    assert main(["analyse", scans[0], "--vehicle", "tall", "-o", out]) == 0
    capsys.readouterr()
    assert main(["analyse", out, scans[1], "--vehicle", "tall", "-o", str(tmp_path / "more.npz")]) == 2
    err = capsys.readouterr().err
    assert "analysed cloud" in err and "--map" in err and not (tmp_path / "more.npz").exists()


def test_a_map_given_as_a_scan_is_refused(tmp_path, scans, capsys):
    m = str(tmp_path / "map.npz")
    assert main(["analyse", scans[0], "--vehicle", "tall", "--map", m, "-o", str(tmp_path / "a.npz")]) == 0
    capsys.readouterr()
    assert main(["analyse", m, "--vehicle", "tall", "-o", str(tmp_path / "b.npz")]) == 2
    assert "is a map" in capsys.readouterr().err


def test_params_file_sets_the_analysis(tmp_path, scans, capsys):
    params = tmp_path / "p.toml"
    params.write_text("[analysis]\nvoxel_m = 0.2\nsupport_min_points = 0\n[costmap]\nmargin_m = 0.5\n")
    out = tmp_path / "p.npz"
    assert main(["analyse", scans[0], "--vehicle", "tall", "--params", str(params), "-o", str(out)]) == 0
    assert load_analysed(out).voxel_m == 0.2
    assert (
        main(
            [
                "analyse",
                scans[0],
                "--vehicle",
                "tall",
                "--params",
                str(params),
                "--voxel",
                "0.3",
                "-o",
                str(out),
            ]
        )
        == 0
    )
    assert load_analysed(out).voxel_m == 0.3  # a flag goes over the file
    params.write_text("[analysis]\nsupport_min_point = 1\n")
    capsys.readouterr()
    assert main(["analyse", scans[0], "--vehicle", "tall", "--params", str(params), "-o", str(out)]) == 2
    assert "unknown key 'analysis.support_min_point'" in capsys.readouterr().err


def test_a_map_keeps_its_local_origin(tmp_path, capsys):
    """Geo-referenced scans (UTM-like): the map records the local origin of its first scan and later
    scans are moved by the same one, so the result is still that of one run."""
    rng = np.random.default_rng(5)
    scene = np.concatenate([surface(0, 4, 0, 3, 0.0), box(2.0, 2.5, 1.0, 1.5, 0.0, 0.5)])
    paths = []
    for k in range(2):
        part = scene[rng.random(len(scene)) < 0.6] + [273_512.0, 5_274_518.0, 312.0]
        paths.append(str(tmp_path / f"utm{k}.npy"))
        np.save(paths[-1], part)
    assert main(["analyse", *paths, "--vehicle", "tall", "-o", str(tmp_path / "one.npz")]) == 0
    m = str(tmp_path / "map.npz")
    assert main(["analyse", paths[0], "--vehicle", "tall", "--map", m, "-o", str(tmp_path / "a.npz")]) == 0
    assert load_map(m).local_origin_m.tolist() == [273_500.0, 5_274_500.0, 0.0]
    assert main(["analyse", paths[1], "--vehicle", "tall", "--map", m, "-o", str(tmp_path / "b.npz")]) == 0
    one, through = load_analysed(tmp_path / "one.npz"), load_analysed(tmp_path / "b.npz")
    assert np.array_equal(one.local_origin_m, through.local_origin_m)
    for name, arr in one.arrays().items():
        assert np.array_equal(arr, through.arrays()[name], equal_nan=True), name
    capsys.readouterr()
    args = ["analyse", paths[1], "--vehicle", "tall", "--map", m, "-o", str(tmp_path / "c.npz")]
    assert main([*args, "--origin", "none"]) == 2
    assert "local origin" in capsys.readouterr().err
