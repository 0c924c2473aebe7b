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


# ---- binary_compressed layouts Open3D's decoder crashes on: decoded here, as their binary twin ------


def _lzf_literals(raw: bytes) -> bytes:
    """An LZF stream of literal runs only: valid for any decoder (the layout is what is tested)."""
    return b"".join(bytes([len(raw[i : i + 32]) - 1]) + raw[i : i + 32] for i in range(0, len(raw), 32))


def _pcd_twins(tmp_path, cols, *, store_pad=True, header=lambda h: h):
    """The same columns [(field, (N,) or (N, k) array)] as binary and binary_compressed PCD files.

    The compressed body is PCL's: field by field (all points' first field, then the second, ...);
    ``store_pad=False`` leaves the ``_`` fields out of it, as PCL's writer does.
    """
    n = len(cols[0][1])
    cols = [(f, np.asarray(a).reshape(n, -1)) for f, a in cols]
    kind = {"f": "F", "i": "I", "u": "U"}
    head = (
        "VERSION 0.7\nFIELDS " + " ".join(f for f, _ in cols)
        + "\nSIZE " + " ".join(str(a.dtype.itemsize) for _, a in cols)
        + "\nTYPE " + " ".join(kind[a.dtype.kind] for _, a in cols)
        + "\nCOUNT " + " ".join(str(a.shape[1]) for _, a in cols)
        + f"\nWIDTH {n}\nHEIGHT 1\nVIEWPOINT 0 0 0 1 0 0 0\nPOINTS {n}\n"
    )  # fmt: skip
    rec = np.zeros(n, [(f"f{j}", a.dtype.newbyteorder("<"), (a.shape[1],)) for j, (_, a) in enumerate(cols)])
    for j, (_, a) in enumerate(cols):
        rec[f"f{j}"] = a
    soa = b"".join(a.astype(a.dtype.newbyteorder("<")).tobytes() for f, a in cols if store_pad or f != "_")
    packed = _lzf_literals(soa)
    binary, compressed = tmp_path / "b.pcd", tmp_path / "c.pcd"
    binary.write_bytes(header(head + "DATA binary\n").encode() + rec.tobytes())
    size = np.array([len(packed), len(soa)], "<u4").tobytes()
    compressed.write_bytes(header(head + "DATA binary_compressed\n").encode() + size + packed)
    return binary, compressed


def _assert_same_fields(a, b):
    assert list(a) == list(b)
    for name in a:
        assert a[name].dtype == b[name].dtype and a[name].shape == b[name].shape, name
        np.testing.assert_array_equal(a[name].view(np.uint8), b[name].view(np.uint8), err_msg=name)


_N = 300
_F4 = RNG.normal(size=(_N, 40)).astype(np.float32)
_XYZ = [("x", _F4[:, 0]), ("y", _F4[:, 1]), ("z", _F4[:, 2])]
_PAD = np.zeros((_N, 4), np.uint8)
_WORDS = RNG.integers(0, 2**24, _N).astype(np.uint32) | np.uint32(0xFF000000)  # opaque: NaN as floats
_LAYOUTS = {
    "count3": [*_XYZ, ("desc", _F4[:, 3:6])],
    "fpfh33": [*_XYZ, ("fpfh", _F4[:, 3:36]), ("intensity", _F4[:, 36])],
    "padding": [*_XYZ, ("_", _PAD), ("intensity", _F4[:, 3]), ("_", np.zeros((_N, 12), np.uint8))],
    "repeated_name": [*_XYZ, ("intensity", _F4[:, 3]), ("intensity", _F4[:, 4])],
    "normal_x_alone": [*_XYZ, ("normal_x", _F4[:, 3])],
    "normals_of_another_type": [
        *((k, v.astype(np.float64)) for k, v in _XYZ),
        *((f"normal_{a}", _F4[:, 3 + i]) for i, a in enumerate("xyz")),
    ],
    "positions_name": [*_XYZ, ("positions", _F4[:, 3])],
    "normals_and_colors_names": [*_XYZ, ("normals", _F4[:, 3]), ("colors", _F4[:, 4])],
    "rgb_float_opaque": [*_XYZ, ("rgb", _WORDS.view(np.float32))],
    "rgba_word": [*_XYZ, ("rgba", _WORDS), ("ring", RNG.integers(0, 128, _N).astype(np.uint16))],
    "open3d_safe_xyz_last": [
        ("ring", RNG.integers(0, 128, _N).astype(np.uint16)),
        ("t", RNG.integers(-(2**62), 2**62, _N)),
        ("label", RNG.integers(0, 255, _N).astype(np.uint8)),
        *_XYZ,
    ],
}


@pytest.mark.parametrize("layout", sorted(_LAYOUTS))
def test_pcd_binary_compressed_layouts_open3d_crashes_on(tmp_path, layout):
    """COUNT 3 / 33, '_' padding, a repeated name, a lone normal_x, Open3D's own attribute names, the
    colour word: each crashed or traced in Open3D's decoder; each now gives its binary twin's fields."""
    binary, compressed = _pcd_twins(tmp_path, _LAYOUTS[layout])
    got = read_cloud_fields(compressed)
    _assert_same_fields(read_cloud_fields(binary), got)
    np.testing.assert_allclose(got["xyz"], _F4[:, :3], rtol=1e-6)
    if layout == "repeated_name":  # the first of two is the field, as in the binary reader
        np.testing.assert_array_equal(got["intensity"], _F4[:, 3])
    word = {"rgb_float_opaque": "rgb", "rgba_word": "rgba"}.get(layout)
    if word:  # the whole packed word, alpha included
        assert (got[word].view(np.uint32) == _WORDS).all()


def test_pcd_binary_compressed_padding_as_pcl_writes_it(tmp_path):
    """PCL's writer keeps '_' out of the compressed data (its reader gives '_' no block): read too."""
    cols = _LAYOUTS["padding"]
    binary, compressed = _pcd_twins(tmp_path, cols, store_pad=False)
    _assert_same_fields(read_cloud_fields(binary), read_cloud_fields(compressed))
    bad = tmp_path / "bad.pcd"
    data = compressed.read_bytes()
    end = data.index(b"binary_compressed\n") + len(b"binary_compressed\n")
    bad.write_bytes(data[:end] + np.array([len(data) - end - 8, 5000], "<u4").tobytes() + data[end + 8 :])
    _expect(bad, r"unpacks to 5000 bytes but the header needs 300 points x 32 bytes = 9600 \(or 4800 without")


def _size_line_first(head):
    lines = head.splitlines(keepends=True)
    return "".join([lines[2], *lines[:2], *lines[3:]])


@pytest.mark.parametrize(
    "edit",
    [
        lambda h: h.replace("SIZE", "size").replace("TYPE", "type"),  # Open3D: all SIZE 4, garbage
        lambda h: h.replace("TYPE F F F U", "TYPE f f f u"),  # not the spelling Open3D parses
        lambda h: h.replace("DATA binary", "DATA BINARY"),  # Open3D: read as ASCII, NaN
        _size_line_first,  # Open3D: "unable to parse header"
    ],
    ids=["lower_keys", "lower_types", "upper_data", "size_before_fields"],
)
def test_pcd_binary_compressed_header_open3d_would_misparse(tmp_path, edit):
    """Headers we read as PCD but Open3D parses otherwise (wrong sizes, garbage, no points)."""
    cols = [*_XYZ, ("label", RNG.integers(0, 255, _N).astype(np.uint8))]
    binary, compressed = _pcd_twins(tmp_path, cols, header=edit)
    _assert_same_fields(read_cloud_fields(binary), read_cloud_fields(compressed))
    _, no_x = _pcd_twins(tmp_path, [("a", _F4[:, 0]), *_XYZ[1:]])
    _expect(no_x, r"no field\(s\) x \(fields: a, y, z\)")


def test_pcd_binary_compressed_own_decoder_matches_open3d(tmp_path, monkeypatch):
    """Real LZF streams (back references, overlapping runs of zeros): our decoder gives Open3D's fields."""
    import open3d as o3d

    from perception.io import _plypcd

    xyz = np.zeros((3000, 3), np.float32)
    xyz[1000:2000] = RNG.normal(size=(1000, 3))
    xyz[2000:] = np.tile(RNG.normal(size=(1, 3)), (1000, 1))
    pc = o3d.t.geometry.PointCloud(o3d.core.Tensor(xyz))
    pc.point.normals = o3d.core.Tensor(np.round(RNG.normal(size=(3000, 3)), 1).astype(np.float32))
    pc.point.t = o3d.core.Tensor(np.linspace(0, 0.1, 3000).reshape(-1, 1))
    pc.point.ring = o3d.core.Tensor((np.arange(3000) % 64).astype(np.uint16).reshape(-1, 1))
    p = tmp_path / "c.pcd"
    o3d.t.io.write_point_cloud(str(p), pc, write_ascii=False, compressed=True)
    by_open3d = read_cloud_fields(p)
    monkeypatch.setattr(_plypcd, "_open3d_decodes", lambda *a: False)
    _assert_same_fields(by_open3d, read_cloud_fields(p))
    data = p.read_bytes()
    end = data.index(b"binary_compressed\n") + len(b"binary_compressed\n")
    (tmp_path / "bad.pcd").write_bytes(data[: end + 8] + b"\x1f" + data[end + 9 :])
    _expect(tmp_path / "bad.pcd", "binary_compressed data is corrupt")


def test_lzf_decompress():
    from perception.io._lzf import lzf_decompress

    assert lzf_decompress(b"\x02abc", 3) == b"abc"
    assert lzf_decompress(b"\x02abc\x20\x02", 6) == b"abcabc"  # 3 bytes from 3 back
    assert lzf_decompress(b"\x00a\xe0\x03\x00", 13) == b"a" * 13  # overlapping: 7 + 3 + 2 from 1 back
    assert lzf_decompress(b"\x01ab\xc0\x01", 10) == b"ab" * 5  # 6 + 2 bytes from 2 back
    assert lzf_decompress(b"", 0) == b""
    for stream, size, problem in [
        (b"\x05abc", 6, "literal run at byte 0 goes past the end"),
        (b"\x00a\x20\x05", 4, "before the start"),
        (b"\x00a\xe0", 20, "ends inside a back reference"),
        (b"\x02abc", 4, "decodes to 3 bytes, not the 4 declared"),
        (b"\x00a\x40\x00", 3, "more than the 3 bytes declared"),
    ]:
        with pytest.raises(ValueError, match=problem):
            lzf_decompress(stream, size)


# ---- ASCII: surplus lines, integer ranges, PCL's colour words; PLY comments ----------------------------


def test_ascii_more_lines_than_the_header_says(tmp_path):
    asc = _ply(tmp_path / "a.ply", "ascii").read_bytes()
    (tmp_path / "more.ply").write_bytes(asc.replace(b"vertex 200", b"vertex 150"))
    _expect(tmp_path / "more.ply", "200 lines of ASCII data follow but the header says 150 vertices")
    faces = _ply(tmp_path / "f.ply", "ascii", extra_element=True).read_bytes()
    assert read_cloud(tmp_path / "f.ply").shape == (200, 3)  # one face line after the vertices: fine
    (tmp_path / "more_f.ply").write_bytes(faces + b"3 2 1 0\n")
    _expect(tmp_path / "more_f.ply", "202 lines .* says 200 vertices and 1 line of face")
    pcd = _pcd_header(3, "ascii", fields="x y z", size="4 4 4", typ="F F F").replace(b"COUNT 1 1 1 1 1", b"")
    (tmp_path / "more.pcd").write_bytes(pcd + b"0 0 0\n1 1 1\n2 2 2\n3 3 3\n\n")
    _expect(tmp_path / "more.pcd", "4 lines of ASCII data follow but the header says 3 points")
    (tmp_path / "ok.pcd").write_bytes(pcd + b"0 0 0\n# a comment\n1 1 1\n\n2 2 2\n")
    assert read_cloud(tmp_path / "ok.pcd").tolist() == [[0, 0, 0], [1, 1, 1], [2, 2, 2]]


@pytest.mark.parametrize(
    ("typ", "size", "value", "problem"),
    [
        ("U", 1, "300", r"'label' is uint8 \(0..255, whole numbers\) but point 1 holds 300"),
        ("U", 1, "-1", "'label' is uint8 .* holds -1"),
        ("I", 2, "40000", "'label' is int16 .* holds 40000"),
        ("U", 2, "1.5", "'label' is uint16 .* holds 1.5"),
        ("U", 8, "18446744073709551616", "'label' is uint64 but holds values that are not whole numbers"),
        ("I", 8, "1.8e19", "'label' is int64 but holds"),
    ],
)
def test_pcd_ascii_integers_that_do_not_fit_are_refused(tmp_path, typ, size, value, problem):
    head = _pcd_header(2, "ascii", fields="x y z label", size=f"4 4 4 {size}", typ=f"F F F {typ}")
    (tmp_path / "i.pcd").write_bytes(
        head.replace(b"COUNT 1 1 1 1 1", b"COUNT 1 1 1 1") + f"0 0 0 1\n1 1 1 {value}\n".encode()
    )
    _expect(tmp_path / "i.pcd", problem)


def test_pcd_ascii_64_bit_integers_are_exact(tmp_path):
    """Nanosecond stamps and uint64 ids beyond 2^53 are not exact as float64: read as integers."""
    head = _pcd_header(2, "ascii", fields="x y z t id", size="4 4 4 8 8", typ="F F F I U")
    t, ident = [1727353472601360559, -5], [3, 2**64 - 1]
    (tmp_path / "t.pcd").write_bytes(head + f"0 0 0 {t[0]} {ident[0]}\n1 1 1 {t[1]} {ident[1]}\n".encode())
    f = read_cloud_fields(tmp_path / "t.pcd")
    assert f["t"].dtype == np.int64 and f["t"].tolist() == t
    assert f["id"].dtype == np.uint64 and f["id"].tolist() == ident


def test_pcd_ascii_rgb_as_pcl_writes_it(tmp_path):
    """PCL's ASCII writer stores a TYPE F rgb as the packed word's uint32 decimal: the same bits back."""
    words = np.array([0xFF8000, 0x00FF00, 0xFFFFFFFF, 0], np.uint32)
    head = _pcd_header(4, "ascii", fields="x y z rgb", size="4 4 4 4", typ="F F F F")
    head = head.replace(b"COUNT 1 1 1 1 1", b"COUNT 1 1 1 1")
    (tmp_path / "pcl.pcd").write_bytes(
        head + b"".join(f"{i} {i} {i} {w}\n".encode() for i, w in enumerate(words))
    )
    (tmp_path / "bin.pcd").write_bytes(
        head.replace(b"DATA ascii", b"DATA binary")
        + np.rec.fromarrays(
            [np.arange(4.0), np.arange(4.0), np.arange(4.0), words], "<f4,<f4,<f4,<u4"
        ).tobytes()
    )
    _assert_same_fields(read_cloud_fields(tmp_path / "bin.pcd"), read_cloud_fields(tmp_path / "pcl.pcd"))
    floats = words[:2].view(np.float32)  # an older writer's float decimals stay floats
    (tmp_path / "old.pcd").write_bytes(
        head.replace(b"POINTS 4", b"POINTS 2").replace(b"WIDTH 4", b"WIDTH 2")
        + b"".join(f"0 0 0 {v:.9g}\n".encode() for v in floats)
    )
    assert read_cloud_fields(tmp_path / "old.pcd")["rgb"].view(np.uint32).tolist() == words[:2].tolist()


@pytest.mark.parametrize("fmt", ["ascii", "binary_little_endian"])
def test_ply_comment_mentioning_end_header(tmp_path, fmt):
    """The header ends only at a line that is exactly 'end_header', not at a comment naming it."""
    good = _ply(tmp_path / "g.ply", fmt).read_bytes()
    p = tmp_path / "c.ply"
    p.write_bytes(good.replace(b"comment test\n", b"comment exported by foo: end_header follows\n"))
    np.testing.assert_allclose(read_cloud(p), PTS.astype(np.float32), rtol=1e-6)
