from __future__ import annotations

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
