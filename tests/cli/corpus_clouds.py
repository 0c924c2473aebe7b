"""The corpus: ``trav analyse`` on broken cloud files of every format (NPY, NPZ, PLY, PCD, LAS/LAZ,
KITTI, text)."""

from __future__ import annotations

import json
import struct
from collections.abc import Callable
from pathlib import Path

import numpy as np
from corpus_build import (
    POINTS,
    XYZ,
    cases,
    las,
    make_file,
    npy_bytes,
    npy_header,
    pcd,
    ply,
    write,
    zip_bytes,
)

# ---- trav analyse ------------------------------------------------------------------------------------


def analyse(make_cloud: Callable[[Path], str], *extra: str) -> Callable[[Path], list[str]]:
    return lambda d: [make_cloud(d), "--vehicle", "rover", "-o", str(d / "out.npz"), *extra]


nan3 = np.full((50, 3), np.nan)
struct_str = np.zeros(5, dtype=[("x", "U4"), ("y", "<f4"), ("z", "<f4")])
struct_sub = np.zeros(5, dtype=[("x", "<f4", (2,)), ("y", "<f4"), ("z", "<f4")])
struct_noz = np.zeros(5, dtype=[("x", "<f4"), ("y", "<f4")])
cases(
    "analyse",
    [
        # NPY
        (
            "npy-truncated",
            r"scan\.npy: truncated",
            analyse(make_file("scan.npy", lambda: npy_bytes(POINTS)[:-100])),
        ),
        ("npy-bad-magic", r"scan\.npy: unreadable NPY", analyse(make_file("scan.npy", b"\x93NUMPY garbage"))),
        (
            "npy-broken-header",
            r"scan\.npy: unreadable NPY",
            analyse(make_file("scan.npy", b"\x93NUMPY\x01\x00\x10\x00{'descr': '<f8'  \n")),
        ),
        (
            "npy-header-tokens",
            r"scan\.npy: unreadable NPY",
            analyse(make_file("scan.npy", b"\x93NUMPY\x01\x00\x20\x00{'descr': '<f8', 'shape': (((  \n")),
        ),
        (
            "npy-huge-shape",
            r"scan\.npy: .*limit",
            analyse(make_file("scan.npy", lambda: npy_header("<f8", (10**12, 3)))),
        ),
        (
            "npy-shape-beyond-data",
            r"scan\.npy: truncated",
            analyse(make_file("scan.npy", lambda: npy_header("<f8", (1000, 3)) + b"\0" * 80)),
        ),
        (
            "npy-object",
            r"scan\.npy: holds Python objects",
            analyse(make_file("scan.npy", lambda: npy_header("|O", (3, 3)) + b"\0" * 72)),
        ),
        (
            "npy-two-columns",
            r"scan\.npy: array must be \(N, 3\)",
            analyse(make_file("scan.npy", lambda: npy_bytes(np.zeros((5, 2))))),
        ),
        (
            "npy-1d",
            r"scan\.npy: array must be \(N, 3\)",
            analyse(make_file("scan.npy", lambda: npy_bytes(np.zeros(9)))),
        ),
        (
            "npy-strings",
            r"scan\.npy: array must be integers or floats",
            analyse(make_file("scan.npy", lambda: npy_bytes(np.full((4, 3), "a")))),
        ),
        (
            "npy-complex",
            r"scan\.npy: array must be integers or floats",
            analyse(make_file("scan.npy", lambda: npy_bytes(np.zeros((4, 3), complex)))),
        ),
        (
            "npy-bool",
            r"scan\.npy: array must be integers or floats",
            analyse(make_file("scan.npy", lambda: npy_bytes(np.zeros((4, 3), bool)))),
        ),
        (
            "npy-struct-string-x",
            r"scan\.npy: field 'x' must be one number",
            analyse(make_file("scan.npy", lambda: npy_bytes(struct_str))),
        ),
        (
            "npy-struct-subarray-x",
            r"scan\.npy: field 'x' must be one number",
            analyse(make_file("scan.npy", lambda: npy_bytes(struct_sub))),
        ),
        (
            "npy-struct-no-z",
            r"scan\.npy: structured array has no field\(s\) z",
            analyse(make_file("scan.npy", lambda: npy_bytes(struct_noz))),
        ),
        (
            "npy-all-nan",
            r"scan\.npy: no finite points",
            analyse(make_file("scan.npy", lambda: npy_bytes(nan3))),
        ),
        (
            "npy-all-inf",
            r"scan\.npy: no finite points",
            analyse(make_file("scan.npy", lambda: npy_bytes(np.full((9, 3), np.inf)))),
        ),
        (
            "npy-empty",
            r"scan\.npy: no finite points",
            analyse(make_file("scan.npy", lambda: npy_bytes(np.zeros((0, 3))))),
        ),
        ("npy-empty-file", r"scan\.npy: unreadable NPY", analyse(make_file("scan.npy", b""))),
        # NPZ
        (
            "npz-not-zip",
            r"scan\.npz: unreadable NPZ",
            analyse(make_file("scan.npz", b"PK\x03\x04 not really")),
        ),
        (
            "npz-truncated",
            r"scan\.npz: unreadable NPZ",
            analyse(make_file("scan.npz", lambda: zip_bytes({"xyz.npy": npy_bytes(POINTS)})[:-60])),
        ),
        (
            "npz-member-not-npy",
            r"scan\.npz: member 'xyz\.txt' is not an NPY array|no 'cloud'",
            analyse(make_file("scan.npz", lambda: zip_bytes({"xyz.txt": b"1 2 3"}))),
        ),
        (
            "npz-member-text-as-npy",
            r"scan\.npz, member 'xyz': unreadable NPY",
            analyse(make_file("scan.npz", lambda: zip_bytes({"xyz.npy": b"1 2 3\n"}))),
        ),
        (
            "npz-member-pickle",
            r"scan\.npz, member 'xyz': holds Python objects",
            analyse(
                make_file("scan.npz", lambda: zip_bytes({"xyz.npy": npy_header("|O", (2,)) + b"\0" * 16}))
            ),
        ),
        (
            "npz-member-huge",
            r"scan\.npz, member 'xyz': .*limit",
            analyse(make_file("scan.npz", lambda: zip_bytes({"xyz.npy": npy_header("<f8", (10**11, 3))}))),
        ),
        (
            "npz-corrupt-deflate",
            r"scan\.npz, member 'xyz': corrupt",
            analyse(make_file("scan.npz", lambda: _corrupt_zip())),
        ),
        (
            "npz-two-unknown",
            r"scan\.npz: NPZ has no 'cloud'",
            analyse(
                make_file(
                    "scan.npz", lambda: zip_bytes({"a.npy": npy_bytes(POINTS), "b.npy": npy_bytes(POINTS)})
                )
            ),
        ),
        (
            "npz-empty-zip",
            r"scan\.npz: NPZ has no 'cloud'",
            analyse(make_file("scan.npz", lambda: zip_bytes({}))),
        ),
        (
            "npz-all-nan",
            r"scan\.npz: no finite points",
            analyse(make_file("scan.npz", lambda: zip_bytes({"xyz.npy": npy_bytes(nan3)}))),
        ),
        # PLY
        (
            "ply-truncated",
            r"scan\.ply: truncated",
            analyse(make_file("scan.ply", lambda: ply(XYZ, POINTS, fmt="binary_little_endian")[:-50])),
        ),
        (
            "ply-count-beyond-data",
            r"scan\.ply: truncated",
            analyse(make_file("scan.ply", lambda: ply(XYZ, POINTS, fmt="binary_little_endian", count=5000))),
        ),
        (
            "ply-huge-count",
            r"scan\.ply: the vertex count is .*limit",
            analyse(
                make_file("scan.ply", lambda: ply(XYZ, POINTS[:3], fmt="binary_little_endian", count=10**12))
            ),
        ),
        (
            "ply-uchar-300",
            r"scan\.ply: property 'red' is uint8 .* holds 300",
            analyse(
                make_file(
                    "scan.ply",
                    lambda: ply([*XYZ, ("red", "uchar")], np.column_stack([POINTS[:4], [1, 300, 2, 3]])),
                )
            ),
        ),
        (
            "ply-uchar-fraction",
            r"scan\.ply: property 'red' is uint8 .* holds 1\.5",
            analyse(
                make_file(
                    "scan.ply",
                    lambda: ply([*XYZ, ("red", "uchar")], np.column_stack([POINTS[:4], [1, 1.5, 2, 3]])),
                )
            ),
        ),
        (
            "ply-ascii-words",
            r"scan\.ply: ASCII data does not parse",
            analyse(make_file("scan.ply", lambda: ply(XYZ, POINTS[:2]).replace(b"0 0 0", b"a b c"))),
        ),
        (
            "ply-format",
            r"scan\.ply: unknown PLY format",
            analyse(make_file("scan.ply", lambda: ply(XYZ, POINTS).replace(b"ascii", b"ebcdic"))),
        ),
        (
            "ply-no-end",
            r"scan\.ply: PLY header has no 'end_header'",
            analyse(make_file("scan.ply", b"ply\nformat ascii 1.0\nelement vertex 3\n")),
        ),
        (
            "ply-no-z",
            r"scan\.ply: no field\(s\) z",
            analyse(
                make_file("scan.ply", lambda: ply([("x", "float"), ("y", "float"), ("w", "float")], POINTS))
            ),
        ),
        (
            "ply-negative-count",
            r"scan\.ply: bad PLY header line",
            analyse(make_file("scan.ply", lambda: ply(XYZ, POINTS).replace(b"vertex 900", b"vertex -5"))),
        ),
        (
            "ply-list",
            r"scan\.ply: list properties",
            analyse(
                make_file(
                    "scan.ply",
                    lambda: ply(XYZ, POINTS).replace(
                        b"end_header", b"property list uchar int idx\nend_header"
                    ),
                )
            ),
        ),
        (
            "ply-magic",
            r"scan\.ply: not a PLY file",
            analyse(make_file("scan.ply", b"PCD\nformat ascii 1.0\n")),
        ),
        (
            "ply-all-nan",
            r"scan\.ply: no finite points",
            analyse(make_file("scan.ply", lambda: ply(XYZ, nan3, fmt="binary_little_endian"))),
        ),
        # PCD
        (
            "pcd-count-0",
            r"scan\.pcd: PCD field 'x' has COUNT 0",
            analyse(make_file("scan.pcd", lambda: pcd(count="0 1 1"))),
        ),
        (
            "pcd-count-2-x",
            r"scan\.pcd: PCD field 'x' has COUNT 2",
            analyse(make_file("scan.pcd", lambda: pcd(count="2 1 1"))),
        ),
        (
            "pcd-negative-width",
            r"scan\.pcd: PCD header WIDTH -900",
            analyse(make_file("scan.pcd", lambda: pcd(width=-900, height=-1, points=900))),
        ),
        (
            "pcd-negative-height",
            r"scan\.pcd: PCD header WIDTH .* must be >= 0",
            analyse(make_file("scan.pcd", lambda: pcd(width=900, height=-1, points=-900))),
        ),
        (
            "pcd-points-mismatch",
            r"scan\.pcd: PCD header POINTS 5 != WIDTH x HEIGHT",
            analyse(make_file("scan.pcd", lambda: pcd(points=5))),
        ),
        (
            "pcd-huge",
            r"scan\.pcd: POINTS is .*limit",
            analyse(make_file("scan.pcd", lambda: pcd(width=10**6, height=10**6))),
        ),
        (
            "pcd-binary-truncated",
            r"scan\.pcd: truncated",
            analyse(
                make_file("scan.pcd", lambda: pcd(data="binary", body=POINTS.astype("<f4").tobytes()[:-40]))
            ),
        ),
        (
            "pcd-compressed-bomb",
            r"scan\.pcd: .*(cannot unpack|unpacks to)",
            analyse(
                make_file(
                    "scan.pcd",
                    lambda: pcd(
                        data="binary_compressed",
                        width=10**7,
                        body=struct.pack("<II", 4, 12 * 10**7) + b"\0" * 4,
                    ),
                )
            ),
        ),
        (
            "pcd-compressed-short",
            r"scan\.pcd: truncated: binary_compressed",
            analyse(make_file("scan.pcd", lambda: pcd(data="binary_compressed", body=b"\1\0"))),
        ),
        (
            "pcd-data-kind",
            r"scan\.pcd: unknown PCD DATA format",
            analyse(make_file("scan.pcd", lambda: pcd(data="zstd"))),
        ),
        (
            "pcd-no-fields",
            r"scan\.pcd: PCD header has no FIELDS",
            analyse(
                make_file("scan.pcd", b"VERSION 0.7\nSIZE 4\nTYPE F\nWIDTH 1\nHEIGHT 1\nDATA ascii\n0\n")
            ),
        ),
        (
            "pcd-type",
            r"scan\.pcd: PCD field type\(s\) not understood: x:X4",
            analyse(make_file("scan.pcd", lambda: pcd(type_="X F F"))),
        ),
        (
            "pcd-size-3",
            r"scan\.pcd: PCD field type\(s\) not understood: x:F3",
            analyse(make_file("scan.pcd", lambda: pcd(size="3 4 4"))),
        ),
        (
            "pcd-lengths",
            r"scan\.pcd: PCD header declares 3 FIELDS but 2 SIZE",
            analyse(make_file("scan.pcd", lambda: pcd(size="4 4"))),
        ),
        (
            "pcd-ints",
            r"scan\.pcd: PCD header .* must be integers",
            analyse(make_file("scan.pcd", lambda: pcd().replace(b"WIDTH 900", b"WIDTH many"))),
        ),
        (
            "pcd-garbage-line",
            r"scan\.pcd: not a PCD header line",
            analyse(make_file("scan.pcd", lambda: b"HELLO world\n" + pcd())),
        ),
        (
            "pcd-all-nan",
            r"scan\.pcd: no finite points",
            analyse(make_file("scan.pcd", lambda: pcd(width=3, body=b"nan nan nan\n" * 3))),
        ),
        # LAS / LAZ
        (
            "las-garbage-after-signature",
            r"scan\.las: LAS version \d+\.\d+ is not one of 1\.0-1\.4",
            analyse(make_file("scan.las", lambda: b"LASF" + np.random.default_rng(1).bytes(5000))),
        ),
        (
            "laz-random-bytes",
            r"scan\.laz: not a LAS/LAZ file",
            analyse(make_file("scan.laz", lambda: np.random.default_rng(2).bytes(20000))),
        ),
        (
            "laz-garbage-after-header",
            r"scan\.laz: unreadable LAS/LAZ",
            analyse(
                make_file(
                    "scan.laz", lambda: las(point_format=0x80, data=np.random.default_rng(3).bytes(3000))
                )
            ),
        ),
        (
            "las-version-2",
            r"scan\.las: LAS version 2\.0",
            analyse(make_file("scan.las", lambda: las(version=(2, 0)))),
        ),
        (
            "las-version-1-9",
            r"scan\.las: LAS version 1\.9",
            analyse(make_file("scan.las", lambda: las(version=(1, 9)))),
        ),
        (
            "las-huge-count",
            r"scan\.las: header field 'point_count' is .*limit",
            analyse(make_file("scan.las", lambda: las(count=2**32 - 1, data=b""))),
        ),
        (
            "las-count-beyond-data",
            r"scan\.las: truncated: header field 'point_count'",
            analyse(make_file("scan.las", lambda: las(count=900, data=b"\0" * 200))),
        ),
        (
            "las-scale-0",
            r"scan\.las: header field 'x_scale' is 0\.0",
            analyse(make_file("scan.las", lambda: las(scales=(0.0, 0.001, 0.001)))),
        ),
        (
            "las-scale-nan",
            r"scan\.las: header field 'y_scale' is nan",
            analyse(make_file("scan.las", lambda: las(scales=(0.001, float("nan"), 0.001)))),
        ),
        (
            "las-scale-negative",
            r"scan\.las: header field 'z_scale' is -0\.001",
            analyse(make_file("scan.las", lambda: las(scales=(0.001, 0.001, -0.001)))),
        ),
        (
            "las-offset-inf",
            r"scan\.las: header field 'x_offset' is inf",
            analyse(make_file("scan.las", lambda: las(offsets=(float("inf"), 0, 0)))),
        ),
        (
            "las-format-99",
            r"scan\.las: header field 'point_format' is 35",
            analyse(make_file("scan.las", lambda: las(point_format=35))),
        ),
        (
            "las-record-short",
            r"scan\.las: header field 'point_data_record_length' is 4",
            analyse(make_file("scan.las", lambda: las(record_length=4))),
        ),
        (
            "las-vlrs",
            r"scan\.las: header field 'number_of_vlrs' is 4000000000",
            analyse(make_file("scan.las", lambda: las(n_vlr=4_000_000_000))),
        ),
        (
            "las-short-header",
            r"scan\.las: truncated LAS/LAZ header",
            analyse(make_file("scan.las", b"LASF" + b"\0" * 100)),
        ),
        (
            "las-header-size",
            r"scan\.las: header field 'header_size' is 100",
            analyse(make_file("scan.las", lambda: _las_header_size(100))),
        ),
        # KITTI .bin, text
        (
            "bin-size",
            r"scan\.bin: KITTI \.bin must hold float32 x 4",
            analyse(make_file("scan.bin", b"\0" * 30)),
        ),
        (
            "bin-nan",
            r"scan\.bin: no finite points",
            analyse(make_file("scan.bin", lambda: np.full((10, 4), np.nan, "<f4").tobytes())),
        ),
        ("bin-empty", r"scan\.bin: no finite points", analyse(make_file("scan.bin", b""))),
        (
            "xyz-words",
            r"scan\.xyz: not a whitespace-separated numeric table",
            analyse(make_file("scan.xyz", "1 2 3\nfour five six\n")),
        ),
        (
            "xyz-ragged",
            r"scan\.xyz: not a whitespace-separated numeric table",
            analyse(make_file("scan.xyz", "1 2 3\n4 5\n")),
        ),
        (
            "xyz-two-columns",
            r"scan\.xyz: array must be \(N, 3\)",
            analyse(make_file("scan.xyz", "1 2\n3 4\n")),
        ),
        ("txt-empty", r"scan\.txt: no finite points", analyse(make_file("scan.txt", ""))),
        ("txt-nan", r"scan\.txt: no finite points", analyse(make_file("scan.txt", "nan nan nan\n"))),
        (
            "txt-binary",
            r"scan\.txt: not a whitespace-separated",
            analyse(make_file("scan.txt", lambda: np.random.default_rng(4).bytes(300))),
        ),
    ],
)


def _raw_npz(d: Path) -> str:
    """A raw scan as NPZ (``s.npz``, an ``xyz`` array): an input with an output's suffix."""
    return write(d, "s.npz", zip_bytes({"xyz.npy": npy_bytes(POINTS)}))


def _hardlink(src: Path, link: Path) -> str:
    link.hardlink_to(src)
    return str(link)


def _corrupt_zip() -> bytes:
    data = bytearray(zip_bytes({"xyz.npy": npy_bytes(np.random.default_rng(9).random((200, 3)))}))
    start = data.find(b"xyz.npy") + len("xyz.npy")  # the member's compressed data follows its name
    for k in range(start + 40, start + 200):
        data[k] ^= 0x5A
    return bytes(data)


def _las_header_size(size: int) -> bytes:
    data = bytearray(las())
    struct.pack_into("<H", data, 94, size)
    return bytes(data)


def _camera(d: Path, *, w: int = 48, h: int = 32, k: list | None = None) -> str:
    import yaml

    info = {
        "image_width": w,
        "image_height": h,
        "camera_name": "cam",
        "camera_matrix": {"rows": 3, "cols": 3, "data": k or [40.0, 0, w / 2, 0, 40.0, h / 2, 0, 0, 1]},
        "distortion_model": "plumb_bob",
        "distortion_coefficients": {"rows": 1, "cols": 5, "data": [0.0] * 5},
    }
    if k is not None:
        info["camera_matrix"].pop("rows")
        info["camera_matrix"].pop("cols")
    return write(d, "cam.yaml", yaml.safe_dump(info))


def _tf(d: Path) -> str:
    eye = {"rows": 4, "cols": 4, "data": [float(v) for v in np.eye(4).ravel()]}
    return write(d, "tf.yaml", json.dumps({"T_world__cam": eye}))


# vehicles: every verb that takes one refuses the same bad TOMLs (named key, one line)
