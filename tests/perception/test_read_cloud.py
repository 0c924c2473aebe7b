from __future__ import annotations

import numpy as np
import pytest

from perception import InputError
from perception.io import read_cloud


def test_monoforce_structured(shared_data):
    xyz = read_cloud(shared_data / "monoforce" / "marv" / "clouds" / "1727353472_601360559.npz")
    assert xyz.shape == (131072, 3) and xyz.dtype == np.float64
    valid = np.isfinite(xyz).all(1)
    assert 10_000 < valid.sum() < 131072  # no-return rows are NaN


@pytest.mark.parametrize("suffix", [".npy", ".bin", ".txt", ".ply", ".pcd", ".xyz"])
def test_formats_round_trip(tmp_path, suffix):
    pts = np.random.default_rng(0).normal(size=(100, 3))
    p = tmp_path / f"c{suffix}"
    if suffix == ".npy":
        np.save(p, np.hstack([pts, np.ones((100, 2))]))
    elif suffix == ".bin":
        np.hstack([pts, np.ones((100, 1))]).astype("<f4").tofile(p)
    elif suffix == ".txt":
        np.savetxt(p, pts)
    else:
        import open3d as o3d

        pc = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(pts))
        o3d.io.write_point_cloud(str(p), pc)
    got = read_cloud(p)
    np.testing.assert_allclose(got, pts, atol=1e-5 if suffix in (".bin", ".xyz", ".pcd") else 1e-9)


def test_bad_inputs(tmp_path):
    with pytest.raises(InputError, match="does not exist"):
        read_cloud(tmp_path / "none.ply")
    bad = tmp_path / "c.npy"
    np.save(bad, np.zeros((10, 2)))
    with pytest.raises(InputError, match=r"\(N, 3\)"):
        read_cloud(bad)
    odd = tmp_path / "c.bin"
    odd.write_bytes(b"x" * 10)
    with pytest.raises(InputError, match="multiple of 16"):
        read_cloud(odd)
    notply = tmp_path / "c.ply"
    notply.write_text("hello")
    with pytest.raises(InputError, match="PLY"):
        read_cloud(notply)
    with pytest.raises(InputError, match="unsupported"):
        read_cloud(tmp_path / "c.abc" if (tmp_path / "c.abc").write_text("x") else None)
