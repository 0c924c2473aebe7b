from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from perception import FIELDS, AnalysedCloud, InputError, load_analysed, save_analysed


def _cloud(n=50, seed=0):
    rng = np.random.default_rng(seed)
    return AnalysedCloud(
        xyz=rng.normal(size=(n, 3)) * 10,
        traversability=rng.random(n).astype(np.float32),
        slope_deg=rng.random(n) * 30,
        roughness=rng.random(n) * 0.01,
        step_m=rng.random(n) * 0.2,
        layer=np.ones(n, np.int8),
        surface=rng.random(n) > 0.2,
        gap_m=np.where(rng.random(n) > 0.5, np.nan, 2.5),
        class_id=rng.integers(-1, 25, n),
        updated=rng.random(n) > 0.5,
        last_seen=rng.integers(0, 10, n),
        voxel_m=0.1,
        vehicle="rover",
    )


@pytest.mark.parametrize("suffix", [".npz", ".ply"])
def test_round_trip(tmp_path, suffix):
    c = _cloud()
    p = save_analysed(tmp_path / f"out{suffix}", c)
    back = load_analysed(p)
    for k, (dtype, _) in FIELDS.items():
        got = getattr(back, k)
        assert got.dtype == dtype, k
        np.testing.assert_array_equal(got, getattr(c, k), err_msg=k)
    assert back.vehicle == "rover" and back.voxel_m == 0.1


def test_npz_contract_names(tmp_path):
    p = save_analysed(tmp_path / "out.npz", _cloud())
    with np.load(p) as z:
        assert set(FIELDS) <= set(z.files)
        assert z["xyz"].shape == (50, 3)


def test_shape_mismatch_is_clear():
    c = _cloud()
    with pytest.raises(InputError, match="'traversability' has 3 rows"):
        AnalysedCloud(**{**c.arrays(), "traversability": np.zeros(3)})


def test_failed_write_keeps_old_file(tmp_path):
    p = save_analysed(tmp_path / "out.npz", _cloud(seed=1))
    before = p.read_bytes()
    with pytest.raises(InputError):
        save_analysed(tmp_path / "out.xyz", _cloud())
    assert p.read_bytes() == before
    assert sorted(x.name for x in tmp_path.iterdir()) == ["out.npz"]


def test_broken_files(tmp_path):
    bad = tmp_path / "bad.npz"
    bad.write_bytes(b"not a zip")
    with pytest.raises(InputError, match="unreadable"):
        load_analysed(bad)
    with pytest.raises(InputError, match="does not exist"):
        load_analysed(tmp_path / "none.ply")
    other = tmp_path / "other.npz"
    np.savez(other, xyz=np.zeros((3, 3)))
    with pytest.raises(InputError, match="missing field"):
        load_analysed(other)


def test_atomic_write_uses_umask_mode(tmp_path):
    import os

    from perception import write_text_atomic

    old = os.umask(0o022)
    try:
        p = tmp_path / "a.txt"
        write_text_atomic(p, "x")
        assert (p.stat().st_mode & 0o777) == 0o644
    finally:
        os.umask(old)


@pytest.mark.parametrize("suffix", [".npz", ".ply"])
def test_local_origin_round_trips_exactly(tmp_path, suffix):
    origin = np.array([273_500.0, 5_274_500.0, 312.25])
    c = replace(_cloud(), local_origin_m=origin + 1e-7)  # not representable as a short decimal
    back = load_analysed(save_analysed(tmp_path / f"o{suffix}", c))
    np.testing.assert_array_equal(back.local_origin_m, origin + 1e-7)
    assert back.select(np.arange(3)).local_origin_m.tolist() == (origin + 1e-7).tolist()
    with pytest.raises(InputError, match="local_origin_m"):
        replace(c, local_origin_m=[1.0, np.nan, 0.0])


def test_ply_is_coloured_by_traversability_and_by_class(tmp_path):
    """Open3D's legacy reader (what most viewers do) sees red lethal, green perfect, grey unknown."""
    import open3d as o3d

    from perception import CLASS_COLORS

    c = _cloud()
    t = c.traversability.copy()
    t[:3] = [0.0, 1.0, np.nan]
    ids = c.class_id.copy()
    ids[:2] = [-1, 3]
    c = replace(c, traversability=t, class_id=ids)
    p = save_analysed(tmp_path / "c.ply", c)
    legacy = o3d.io.read_point_cloud(str(p))
    rgb = np.rint(np.asarray(legacy.colors) * 255).astype(int)
    assert len(rgb) == len(c)
    r, g, b = rgb[0]
    assert r > 150 and g < 80 and b < 80  # T = 0: red
    r, g, b = rgb[1]
    assert g > 90 and r < 60  # T = 1: green
    np.testing.assert_array_equal(rgb[2], [128, 128, 128])  # not assessed: grey
    head = p.read_bytes()[:2000].decode("latin-1")
    assert "property uchar red" in head and "property uchar class_red" in head
    cls = o3d.t.io.read_point_cloud(str(p)).point
    class_rgb = np.concatenate([cls[k].numpy() for k in ("class_red", "class_green", "class_blue")], axis=1)
    np.testing.assert_array_equal(class_rgb[1], CLASS_COLORS[3])
    np.testing.assert_array_equal(class_rgb[0], [128, 128, 128])
    unclassified = replace(c, class_id=np.full(len(c), -1, np.int16))
    head = save_analysed(tmp_path / "u.ply", unclassified).read_bytes()[:2000]
    assert b"class_red" not in head and b"property uchar red" in head
