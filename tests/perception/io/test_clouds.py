"""Cloud readers: every format round-trips with its fields; broken files give one clear InputError."""

from __future__ import annotations

import numpy as np
import pytest

from perception import InputError
from perception.io import CLOUD_SUFFIXES, read_cloud, read_cloud_fields

RNG = np.random.default_rng(7)
PTS = RNG.normal(scale=5.0, size=(200, 3))
INTENSITY = RNG.uniform(0, 100, 200).astype(np.float32)
RING = RNG.integers(0, 128, 200).astype(np.uint16)


def _ply(path, fmt, dtype=np.float32, *, extra_element=False):
    """A PLY with x y z intensity ring (and optionally a face element after the vertices)."""
    order = {"binary_little_endian": "<", "binary_big_endian": ">"}.get(fmt, "<")
    ptype = {np.float32: "float", np.float64: "double"}[dtype]
    rec = np.zeros(
        len(PTS),
        dtype=[
            ("x", order + np.dtype(dtype).str[1:]),
            ("y", order + np.dtype(dtype).str[1:]),
            ("z", order + np.dtype(dtype).str[1:]),
            ("intensity", order + "f4"),
            ("ring", order + "u2"),
        ],
    )
    rec["x"], rec["y"], rec["z"], rec["intensity"], rec["ring"] = *PTS.T, INTENSITY, RING
    head = (
        f"ply\nformat {fmt} 1.0\ncomment test\nelement vertex {len(PTS)}\n"
        f"property {ptype} x\nproperty {ptype} y\nproperty {ptype} z\nproperty float intensity\n"
        "property ushort ring\n"
        + ("element face 1\nproperty list uchar int vertex_indices\n" if extra_element else "")
    ) + "end_header\n"
    if fmt == "ascii":
        body = "".join(
            f"{r['x']:.17g} {r['y']:.17g} {r['z']:.17g} {r['intensity']:.9g} {r['ring']}\n" for r in rec
        )
        body = body.encode() + (b"3 0 1 2\n" if extra_element else b"")
    else:
        body = rec.tobytes() + (
            np.array([3], "u1").tobytes() + np.array([0, 1, 2], order + "i4").tobytes()
            if extra_element
            else b""
        )
    path.write_bytes(head.encode() + body)
    return path


@pytest.mark.parametrize("fmt", ["ascii", "binary_little_endian", "binary_big_endian"])
@pytest.mark.parametrize("dtype", [np.float32, np.float64])
def test_ply_formats_and_fields(tmp_path, fmt, dtype):
    for extra in (False, True):
        f = read_cloud_fields(_ply(tmp_path / f"c{extra}.ply", fmt, dtype, extra_element=extra))
        assert f["xyz"].dtype == np.float64 and f["xyz"].shape == (200, 3)
        np.testing.assert_allclose(f["xyz"], PTS.astype(dtype), rtol=1e-6)
        np.testing.assert_array_equal(f["ring"], RING)
        assert f["ring"].dtype == np.uint16 and f["intensity"].dtype == np.float32
        np.testing.assert_allclose(f["intensity"], INTENSITY, rtol=1e-6)


def _o3d_cloud():
    import open3d as o3d

    pc = o3d.t.geometry.PointCloud(o3d.core.Tensor(PTS.astype(np.float32)))
    pc.point.intensity = o3d.core.Tensor(INTENSITY.reshape(-1, 1))
    pc.point.ring = o3d.core.Tensor(RING.reshape(-1, 1))
    return pc


@pytest.mark.parametrize("mode", ["ascii", "binary", "binary_compressed"])
def test_pcd_formats_and_fields(tmp_path, mode):
    import open3d as o3d

    p = tmp_path / "c.pcd"
    o3d.t.io.write_point_cloud(
        str(p), _o3d_cloud(), write_ascii=mode == "ascii", compressed=mode.endswith("ed")
    )
    assert f"DATA {mode}".encode() in p.read_bytes()[:400]
    f = read_cloud_fields(p)
    np.testing.assert_allclose(f["xyz"], PTS.astype(np.float32), rtol=1e-6)
    np.testing.assert_array_equal(f["ring"], RING)
    np.testing.assert_allclose(f["intensity"], INTENSITY, rtol=1e-6)


def _pcd_header(
    n, data="binary", width=None, height=1, fields="x y z _ t", size="4 4 4 4 4", typ="F F F U U"
):
    width = n if width is None else width
    return (
        f"# .PCD v0.7\nVERSION 0.7\nFIELDS {fields}\nSIZE {size}\nTYPE {typ}\nCOUNT 1 1 1 1 1\n"
        f"WIDTH {width}\nHEIGHT {height}\nVIEWPOINT 0 0 0 1 0 0 0\nPOINTS {n}\nDATA {data}\n"
    ).encode()


def test_pcd_padding_field_and_organised_no_returns(tmp_path):
    """PCL's '_' padding field is skipped; in an organised cloud (HEIGHT > 1) zeros are no returns."""
    rec = np.zeros(6, dtype=[("x", "<f4"), ("y", "<f4"), ("z", "<f4"), ("pad", "<u4"), ("t", "<u4")])
    rec["x"] = [1, 0, 2, 0, 3, 0]
    rec["t"] = np.arange(6)
    p = tmp_path / "o.pcd"
    p.write_bytes(_pcd_header(6, width=3, height=2) + rec.tobytes())
    f = read_cloud_fields(p)
    assert set(f) == {"xyz", "t"}
    assert np.isnan(f["xyz"][[1, 3, 5]]).all() and np.isfinite(f["xyz"][[0, 2, 4]]).all()
    np.testing.assert_array_equal(f["t"], np.arange(6))
    p.write_bytes(_pcd_header(6) + rec.tobytes())  # unorganised: (0, 0, 0) is a point
    assert np.isfinite(read_cloud(p)).all()


def test_las_and_laz(tmp_path):
    import laspy

    header = laspy.LasHeader(point_format=3, version="1.2")
    header.scales = np.array([0.001, 0.001, 0.001])
    header.offsets = np.array([430000.0, 5400000.0, 100.0])
    las = laspy.LasData(header)
    world = PTS + header.offsets
    las.x, las.y, las.z = world.T
    las.intensity = RING
    las.classification = np.full(len(PTS), 2, np.uint8)
    for suffix in (".las", ".laz"):
        p = tmp_path / f"c{suffix}"
        las.write(str(p))
        f = read_cloud_fields(p)
        np.testing.assert_allclose(f["xyz"], world, atol=0.0006)  # scaled integers, 1 mm steps
        np.testing.assert_array_equal(f["intensity"], RING)
        assert (f["classification"] == 2).all() and "gps_time" in f and "X" not in f
    data = (tmp_path / "c.las").read_bytes()
    (tmp_path / "t.las").write_bytes(data[: len(data) - 500])
    with pytest.raises(InputError, match=r"t\.las"):
        read_cloud(tmp_path / "t.las")


def test_kitti_npy_npz_text(tmp_path):
    np.hstack([PTS, INTENSITY[:, None]]).astype("<f4").tofile(tmp_path / "k.bin")
    f = read_cloud_fields(tmp_path / "k.bin")
    np.testing.assert_allclose(f["xyz"], PTS, rtol=1e-6)
    np.testing.assert_allclose(f["intensity"], INTENSITY)
    np.save(tmp_path / "a.npy", np.hstack([PTS, PTS[:, :2]]))
    f = read_cloud_fields(tmp_path / "a.npy")
    assert f["xyz"].tolist() == PTS.tolist() and f["extra"].shape == (200, 2)
    np.savetxt(tmp_path / "n.xyzn", np.hstack([PTS, PTS]))
    assert read_cloud_fields(tmp_path / "n.xyzn")["normal"].shape == (200, 3)
    (tmp_path / "p.pts").write_text(
        f"{len(PTS)}\n" + "\n".join(" ".join(f"{v:.17g}" for v in r) for r in PTS)
    )
    np.testing.assert_allclose(read_cloud(tmp_path / "p.pts"), PTS)
    (tmp_path / "e.txt").write_text("")
    assert read_cloud(tmp_path / "e.txt").shape == (0, 3)


def test_structured_npz_zero_and_nan_rows(tmp_path):
    rec = np.zeros(5, dtype=[("x", "<f4"), ("y", "<f4"), ("z", "<f4"), ("t", "<u4")])
    rec["x"] = [1, 0, np.nan, 4, 5]
    rec["t"] = [9, 8, 7, 6, 5]
    np.savez(tmp_path / "s.npz", cloud=rec)
    f = read_cloud_fields(tmp_path / "s.npz")
    assert np.isnan(f["xyz"][1:3]).all() and np.isfinite(f["xyz"][[0, 3, 4]]).all()
    assert f["t"].tolist() == [9, 8, 7, 6, 5]


def test_monoforce_structured_fields(shared_data):
    f = read_cloud_fields(shared_data / "monoforce" / "husky_oru" / "clouds" / "1714571815_451803923.npz")
    assert f["xyz"].shape == (19092, 3)
    assert {"intensity", "t", "ring", "reflectivity", "ambient", "range"} <= set(f)
    assert f["ring"].dtype == np.uint16 and f["ring"].max() < 128


# ---- broken files: one InputError naming the file and the problem ----------------------------------


def _expect(path, pattern):
    with pytest.raises(InputError, match=pattern) as exc:
        read_cloud(path)
    assert str(path) in str(exc.value)
    assert "\n" not in str(exc.value)


def test_ply_broken(tmp_path):
    good = _ply(tmp_path / "g.ply", "binary_little_endian").read_bytes()
    (tmp_path / "trunc.ply").write_bytes(good[:-100])
    _expect(tmp_path / "trunc.ply", "truncated")
    (tmp_path / "more.ply").write_bytes(good.replace(b"vertex 200", b"vertex 150"))
    _expect(tmp_path / "more.ply", "unexpected bytes")
    (tmp_path / "asc.ply").write_bytes(good.replace(b"binary_little_endian", b"ascii"))
    _expect(tmp_path / "asc.ply", "ASCII|truncated")
    (tmp_path / "fmt.ply").write_bytes(good.replace(b"binary_little_endian", b"binary_middle_endian"))
    _expect(tmp_path / "fmt.ply", "unknown PLY format")
    (tmp_path / "noz.ply").write_bytes(good.replace(b"property float z", b"property float w"))
    _expect(tmp_path / "noz.ply", "no field.* z")
    (tmp_path / "dup.ply").write_bytes(good.replace(b"property float z", b"property float y"))
    _expect(tmp_path / "dup.ply", "repeated vertex properties")
    (tmp_path / "nohead.ply").write_bytes(good[:60])
    _expect(tmp_path / "nohead.ply", "end_header")
    (tmp_path / "magic.ply").write_bytes(b"PCD" + good[3:])
    _expect(tmp_path / "magic.ply", "not a PLY")
    asc = _ply(tmp_path / "a.ply", "ascii").read_bytes()
    (tmp_path / "short.ply").write_bytes(asc[: len(asc) // 2].rsplit(b"\n", 1)[0] + b"\n")
    _expect(tmp_path / "short.ply", "truncated: header says 200 vertices")


def test_pcd_broken(tmp_path):
    import open3d as o3d

    for mode in ("binary", "binary_compressed", "ascii"):
        p = tmp_path / f"{mode}.pcd"
        o3d.t.io.write_point_cloud(
            str(p), _o3d_cloud(), write_ascii=mode == "ascii", compressed=mode.endswith("ed")
        )
        data = p.read_bytes()
        (tmp_path / "t.pcd").write_bytes(data[:-300])
        _expect(tmp_path / "t.pcd", "truncated")
    asc = (tmp_path / "ascii.pcd").read_bytes()
    (tmp_path / "label.pcd").write_bytes(asc.replace(b"DATA ascii", b"DATA binary"))
    _expect(tmp_path / "label.pcd", "mislabelled")
    binary = (tmp_path / "binary.pcd").read_bytes()
    (tmp_path / "label2.pcd").write_bytes(binary.replace(b"DATA binary", b"DATA ascii"))
    _expect(tmp_path / "label2.pcd", "ASCII data|truncated")
    (tmp_path / "pts.pcd").write_bytes(binary.replace(b"POINTS 200", b"POINTS 300"))
    _expect(tmp_path / "pts.pcd", "POINTS 300 != WIDTH")
    (tmp_path / "size.pcd").write_bytes(binary.replace(b"SIZE 4 4 4 2 4", b"SIZE 4 4 4 2"))
    _expect(tmp_path / "size.pcd", "5 FIELDS but 4 SIZE")
    (tmp_path / "noy.pcd").write_bytes(binary.replace(b"FIELDS x y z", b"FIELDS x q z"))
    _expect(tmp_path / "noy.pcd", "no field.* y")
    (tmp_path / "comp.pcd").write_bytes(binary.replace(b"DATA binary", b"DATA lzma"))
    _expect(tmp_path / "comp.pcd", "unknown PCD DATA")
    (tmp_path / "ply.pcd").write_bytes(_ply(tmp_path / "x.ply", "ascii").read_bytes())
    _expect(tmp_path / "ply.pcd", "PCD")


def test_other_bad_inputs(tmp_path):
    _expect(tmp_path / "none.ply", "does not exist")
    np.save(tmp_path / "c.npy", np.zeros((10, 2)))
    _expect(tmp_path / "c.npy", r"\(N, 3\)")
    (tmp_path / "c.bin").write_bytes(b"x" * 10)
    _expect(tmp_path / "c.bin", "multiple of 16")
    (tmp_path / "c.abc").write_text("1 2 3")
    _expect(tmp_path / "c.abc", "unsupported")
    (tmp_path / "c.txt").write_text("1 2 3\n4 five 6\n")
    _expect(tmp_path / "c.txt", "numeric table")
    np.savez(tmp_path / "c.npz", a=np.zeros((3, 3)), b=np.zeros(3))
    _expect(tmp_path / "c.npz", "has a, b")
    (tmp_path / "c.laz").write_bytes(b"LASF" + b"\0" * 50)
    _expect(tmp_path / "c.laz", "LAS/LAZ")
    assert ".laz" in CLOUD_SUFFIXES and list(CLOUD_SUFFIXES) == sorted(CLOUD_SUFFIXES)


@pytest.mark.parametrize("suffix", [".ply", ".pcd", ".xyz", ".xyzn", ".pts"])
@pytest.mark.parametrize("ascii_", [False, True])
def test_open3d_legacy_writer_files(tmp_path, suffix, ascii_):
    import open3d as o3d

    pc = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(PTS))
    pc.normals = o3d.utility.Vector3dVector(np.tile([0.0, 0.0, 1.0], (len(PTS), 1)))
    p = tmp_path / f"c{suffix}"
    assert o3d.io.write_point_cloud(str(p), pc, write_ascii=ascii_)
    np.testing.assert_allclose(read_cloud(p), PTS, rtol=1e-5, atol=1e-5)


def test_monoforce_structured(shared_data):
    xyz = read_cloud(shared_data / "monoforce" / "marv" / "clouds" / "1727353472_601360559.npz")
    assert xyz.shape == (131072, 3) and xyz.dtype == np.float64
    assert np.isfinite(xyz).all(1).sum() == 91900  # the rest are no returns: NaN rows


@pytest.mark.parametrize("rgb_type", ["U", "F"])
def test_pcd_binary_and_binary_compressed_give_the_same_fields(tmp_path, rgb_type):
    """Same names, dtypes, shapes and values: normal_x/y/z and the packed rgb word, as the header says."""
    import open3d as o3d

    pc = _o3d_cloud()
    pc.point.normals = o3d.core.Tensor(RNG.normal(size=(200, 3)).astype(np.float32))
    colors = RNG.integers(0, 256, (200, 3)).astype(np.uint8)
    pc.point.colors = o3d.core.Tensor(colors)
    got = {}
    for mode in ("binary", "binary_compressed"):
        p = tmp_path / f"{mode}.pcd"
        o3d.t.io.write_point_cloud(str(p), pc, write_ascii=False, compressed=mode == "binary_compressed")
        data = p.read_bytes()
        if rgb_type == "F":  # PCL's usual layout: the packed colour word typed as a float
            assert b"TYPE F F F F F F U U F" in data[:400]
            p.write_bytes(data.replace(b"TYPE F F F F F F U U F", b"TYPE F F F F F F F U F", 1))
        got[mode] = read_cloud_fields(p)
    binary, compressed = got["binary"], got["binary_compressed"]
    assert list(binary) == list(compressed)
    assert {"normal_x", "normal_y", "normal_z", "rgb", "ring", "intensity"} <= set(binary)
    for name in binary:
        assert (
            binary[name].dtype == compressed[name].dtype and binary[name].shape == compressed[name].shape
        ), name
        np.testing.assert_array_equal(
            binary[name].view(np.uint8), compressed[name].view(np.uint8), err_msg=name
        )
    word = binary["rgb"].view(np.uint32)
    np.testing.assert_array_equal(np.stack([word >> 16, (word >> 8) & 255, word & 255], axis=1), colors)
