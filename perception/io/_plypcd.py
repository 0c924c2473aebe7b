"""PLY and PCD readers that check the header against the data before trusting either.

Open3D silently returns empty or partial clouds from truncated or mislabelled files, so the
header is parsed here: the format keyword, the fields (x, y, z present), the point count times the
record size against the bytes that follow. Binary bodies are read as numpy structured arrays
(one view, no loop per point); ASCII bodies with ``np.loadtxt``. Only the LZF decompression of
PCD ``binary_compressed`` is left to Open3D, after the same checks.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .._errors import InputError
from .._limits import MAX_POINTS, check_count
from ._points import xyz_from_columns

__all__ = ["read_pcd_fields", "read_ply_fields"]

_PLY_TYPES = {
    "char": "i1",
    "int8": "i1",
    "uchar": "u1",
    "uint8": "u1",
    "short": "i2",
    "int16": "i2",
    "ushort": "u2",
    "uint16": "u2",
    "int": "i4",
    "int32": "i4",
    "uint": "u4",
    "uint32": "u4",
    "float": "f4",
    "float32": "f4",
    "double": "f8",
    "float64": "f8",
}
_PLY_FORMATS = {"ascii": None, "binary_little_endian": "<", "binary_big_endian": ">"}


def _fail(path: Path, problem: str) -> InputError:
    return InputError(f"cloud {path}: {problem}")


def _header_end(data: bytes, marker: bytes, path: Path, what: str) -> int:
    """Offset of the first byte after the line that starts with ``marker``."""
    pos = data.find(marker)
    if pos < 0:
        raise _fail(path, f"{what} header has no {marker.decode().strip()!r} line (truncated or not {what})")
    nl = data.find(b"\n", pos + len(marker))
    if nl < 0:
        raise _fail(path, f"{what} header ends without a newline after {marker.decode().strip()!r}")
    return nl + 1


def _check_tail(path: Path, data: bytes, end: int, expected_end: int, what: str, *, exact: bool) -> None:
    have = len(data)
    if have < expected_end:
        raise _fail(
            path,
            f"truncated: the {what} needs {expected_end - end} bytes after the header but only "
            f"{have - end} follow",
        )
    if exact and data[expected_end:].strip():
        raise _fail(
            path,
            f"{have - expected_end} unexpected bytes after the {what} (header says fewer points or "
            "another format than the data has: mislabelled?)",
        )


def _xyz_fields(
    columns: dict[str, np.ndarray], path: Path, names: list[str], *, organised: bool = False
) -> dict[str, np.ndarray]:
    missing = [k for k in ("x", "y", "z") if k not in columns]
    if missing:
        raise _fail(path, f"no field(s) {', '.join(missing)} (fields: {', '.join(names) or 'none'})")
    out = {"xyz": xyz_from_columns(columns["x"], columns["y"], columns["z"], organised=organised)}
    out.update({k: np.ascontiguousarray(v) for k, v in columns.items() if k not in ("x", "y", "z")})
    return out


def _ascii_table(lines: list[bytes], n: int, ncols: int, path: Path, what: str) -> np.ndarray:
    body = [ln.decode("ascii", errors="replace") for ln in lines if ln.strip()][:n]
    if len(body) < n:
        raise _fail(path, f"truncated: header says {n} {what} but only {len(body)} lines of data follow")
    if n == 0:
        return np.zeros((0, ncols))
    try:
        table = np.loadtxt(body, dtype=np.float64, ndmin=2)
    except ValueError as exc:
        raise _fail(path, f"ASCII data does not parse as numbers ({str(exc).splitlines()[0]})") from None
    if table.shape[1] != ncols:
        raise _fail(path, f"ASCII data has {table.shape[1]} columns but the header declares {ncols}")
    return table


def _ascii_column(values: np.ndarray, code: str, path: Path, name: str) -> np.ndarray:
    """An ASCII column cast to its declared type; integers that do not fit (300 as uchar) are refused."""
    dtype = np.dtype(code)
    if dtype.kind in "iu":
        info = np.iinfo(dtype)
        bad = ~((values >= info.min) & (values <= info.max) & (np.floor(values) == values))
        if bad.any():
            k = int(np.flatnonzero(bad)[0])
            raise _fail(
                path,
                f"property '{name}' is {dtype} ({info.min}..{info.max}, whole numbers) but point {k} holds "
                f"{values[k]:g}",
            )
    return values.astype(dtype)


@dataclass(frozen=True)
class _PlyElement:
    name: str
    count: int
    props: list[tuple[str, str]]  # (name, numpy type code)
    has_list: bool


def read_ply_fields(path: Path) -> dict[str, np.ndarray]:
    """Fields of the ``vertex`` element of a PLY file: ``xyz`` (N, 3) float64 plus the other properties."""
    data = path.read_bytes()
    if not data.startswith(b"ply"):
        raise _fail(path, "not a PLY file (no 'ply' magic)")
    end = _header_end(data, b"end_header", path, "PLY")
    fmt = None
    elements: list[_PlyElement] = []
    for lineno, raw in enumerate(data[:end].decode("ascii", errors="replace").splitlines()[1:-1], start=2):
        tok = raw.split()
        if not tok or tok[0] in ("comment", "obj_info"):
            continue
        if tok[0] == "format":
            if len(tok) < 2 or tok[1] not in _PLY_FORMATS:
                raise _fail(path, f"unknown PLY format {' '.join(tok[1:])!r} (line {lineno})")
            fmt = tok[1]
        elif tok[0] == "element" and len(tok) == 3 and tok[2].isdigit():
            elements.append(_PlyElement(tok[1], int(tok[2]), [], False))
        elif tok[0] == "property" and elements:
            el = elements[-1]
            if len(tok) == 5 and tok[1] == "list":
                elements[-1] = _PlyElement(el.name, el.count, el.props, True)
            elif len(tok) == 3 and tok[1] in _PLY_TYPES:
                el.props.append((tok[2], _PLY_TYPES[tok[1]]))
            else:
                raise _fail(path, f"bad PLY property line {lineno}: {raw.strip()!r}")
        else:
            raise _fail(path, f"bad PLY header line {lineno}: {raw.strip()!r}")
    if fmt is None:
        raise _fail(path, "PLY header has no 'format' line")
    names = [e.name for e in elements]
    if "vertex" not in names:
        raise _fail(path, f"PLY has no 'vertex' element (elements: {', '.join(names) or 'none'})")
    iv = names.index("vertex")
    vertex = elements[iv]
    for e in elements[: iv + 1]:
        check_count(e.count, MAX_POINTS, f"the {e.name} count", f"cloud {path}")
    if vertex.has_list or any(e.has_list for e in elements[:iv]):
        raise _fail(path, "list properties in or before the vertex element are not supported")
    prop_names = [p for p, _ in vertex.props]
    if len(set(prop_names)) != len(prop_names):
        raise _fail(path, f"repeated vertex properties ({', '.join(prop_names)})")
    if fmt == "ascii":
        lines = data[end:].splitlines()
        skip = sum(e.count for e in elements[:iv])
        table = _ascii_table(lines[skip:], vertex.count, len(vertex.props), path, "vertices")
        cols = {p: _ascii_column(table[:, i], t, path, p) for i, (p, t) in enumerate(vertex.props)}
        return _xyz_fields(cols, path, prop_names)
    order = _PLY_FORMATS[fmt]

    def dtype(el: _PlyElement) -> np.dtype:
        return np.dtype([(p, order + t) for p, t in el.props])

    offset = end + sum(e.count * dtype(e).itemsize for e in elements[:iv])
    vdt = dtype(vertex)
    is_last = iv == len(elements) - 1
    _check_tail(
        path, data, offset, offset + vertex.count * vdt.itemsize, f"{vertex.count} vertices", exact=is_last
    )
    arr = np.frombuffer(data, dtype=vdt, count=vertex.count, offset=offset)
    cols = {p: arr[p].astype(arr[p].dtype.newbyteorder("=")) for p in prop_names}
    return _xyz_fields(cols, path, prop_names)


_PCD_TYPES = {
    ("F", 4): "f4",
    ("F", 8): "f8",
    ("I", 1): "i1",
    ("I", 2): "i2",
    ("I", 4): "i4",
    ("I", 8): "i8",
    ("U", 1): "u1",
    ("U", 2): "u2",
    ("U", 4): "u4",
    ("U", 8): "u8",
}
_PCD_KEYS = ("VERSION", "FIELDS", "SIZE", "TYPE", "COUNT", "WIDTH", "HEIGHT", "VIEWPOINT", "POINTS", "DATA")


def read_pcd_fields(path: Path) -> dict[str, np.ndarray]:
    """Fields of a PCD file (ascii, binary, binary_compressed): ``xyz`` (N, 3) float64 plus the rest.

    In an organised cloud (``HEIGHT`` > 1) all-zero points are "no return" and become NaN.
    """
    data = path.read_bytes()
    end = _header_end(data, b"\nDATA", path, "PCD") if not data.startswith(b"DATA") else data.find(b"\n") + 1
    head: dict[str, list[str]] = {}
    for raw in data[:end].decode("ascii", errors="replace").splitlines():
        tok = raw.split()
        if not tok or tok[0].startswith("#"):
            continue
        key = tok[0].upper()
        if key not in _PCD_KEYS:
            raise _fail(path, f"not a PCD header line: {raw.strip()[:60]!r}")
        head[key] = tok[1:]
    for key in ("FIELDS", "SIZE", "TYPE", "WIDTH", "HEIGHT"):
        if key not in head:
            raise _fail(path, f"PCD header has no {key} line")
    fields, fmt = head["FIELDS"], (head["DATA"] or [""])[0].lower()
    try:
        sizes = [int(v) for v in head["SIZE"]]
        counts = [int(v) for v in head.get("COUNT", ["1"] * len(fields))]
        width, height = int(head["WIDTH"][0]), int(head["HEIGHT"][0])
        n = int(head["POINTS"][0]) if "POINTS" in head else width * height
    except (ValueError, IndexError):
        raise _fail(path, "PCD header SIZE/COUNT/WIDTH/HEIGHT/POINTS must be integers") from None
    types = [t.upper() for t in head["TYPE"]]
    if not (len(fields) == len(sizes) == len(types) == len(counts)):
        raise _fail(
            path,
            f"PCD header declares {len(fields)} FIELDS but {len(sizes)} SIZE, {len(types)} TYPE "
            f"and {len(counts)} COUNT entries",
        )
    if width < 0 or height < 0 or n < 0:
        raise _fail(path, f"PCD header WIDTH {width}, HEIGHT {height}, POINTS {n} must be >= 0")
    if n != width * height:
        raise _fail(path, f"PCD header POINTS {n} != WIDTH x HEIGHT = {width} x {height}")
    check_count(n, MAX_POINTS, "POINTS", f"cloud {path}")
    for f, c in zip(fields, counts, strict=False):
        if c < 1 or (f in ("x", "y", "z") and c != 1):
            raise _fail(path, f"PCD field '{f}' has COUNT {c}; it must be >= 1, and 1 for x, y and z")
    bad = [f"{f}:{t}{s}" for f, t, s in zip(fields, types, sizes, strict=True) if (t, s) not in _PCD_TYPES]
    if bad:
        raise _fail(path, f"PCD field type(s) not understood: {', '.join(bad)}")
    if fmt not in ("ascii", "binary", "binary_compressed"):
        raise _fail(path, f"unknown PCD DATA format {fmt!r} (ascii, binary, binary_compressed)")
    names, formats, offsets, off = [], [], [], 0
    for f, t, s, c in zip(fields, types, sizes, counts, strict=True):
        if f != "_" and f not in names:  # '_' pads in PCL
            names.append(f)
            formats.append(("<" + _PCD_TYPES[(t, s)], (c,)) if c > 1 else "<" + _PCD_TYPES[(t, s)])
            offsets.append(off)
        off += s * c
    rec = np.dtype({"names": names, "formats": formats, "offsets": offsets, "itemsize": off})
    if fmt == "ascii":
        table = _ascii_table(data[end:].splitlines(), n, sum(counts), path, "points")
        cols, start = {}, 0
        for f, t, s, c in zip(fields, types, sizes, counts, strict=True):
            block = table[:, start : start + c].astype(_PCD_TYPES[(t, s)])
            start += c
            if f != "_" and f not in cols:
                cols[f] = block[:, 0] if c == 1 else block
    elif fmt == "binary":
        _check_tail(path, data, end, end + n * rec.itemsize, f"{n} points x {rec.itemsize} bytes", exact=True)
        arr = np.frombuffer(data, dtype=rec, count=n, offset=end)
        cols = {f: np.array(arr[f]) for f in names}
    else:
        cols = _pcd_compressed(path, data, end, n, rec)
    return _xyz_fields(cols, path, names, organised=height > 1)


def _pcd_compressed(path: Path, data: bytes, end: int, n: int, rec: np.dtype) -> dict[str, np.ndarray]:
    if len(data) < end + 8:
        raise _fail(path, "truncated: binary_compressed data has no size header")
    packed, unpacked = np.frombuffer(data, dtype="<u4", count=2, offset=end)
    if int(unpacked) != n * rec.itemsize:
        raise _fail(
            path,
            f"binary_compressed data unpacks to {int(unpacked)} bytes but the header needs "
            f"{n} points x {rec.itemsize} bytes = {n * rec.itemsize}",
        )
    _check_tail(path, data, end, end + 8 + int(packed), "compressed data", exact=True)
    if int(unpacked) > 100 * int(packed) + 64:  # LZF packs at most 264 bytes into 3
        raise _fail(
            path,
            f"binary_compressed data of {int(packed)} bytes cannot unpack to {int(unpacked)} (corrupt?)",
        )
    if n == 0:
        return {f: np.zeros((0, *rec[f].shape), rec[f].base) for f in rec.names}
    import open3d as o3d

    pc = o3d.t.io.read_point_cloud(str(path), remove_nan_points=False, remove_infinite_points=False)
    attrs = {k: pc.point[k].numpy() for k in pc.point}
    got = len(attrs.get("positions", ()))
    if got != n:
        raise _fail(path, f"binary_compressed data decodes to {got} points, header says {n} (corrupt?)")
    return _pcd_fields_from_open3d(path, attrs, rec)


def _pcd_fields_from_open3d(path: Path, attrs: dict[str, np.ndarray], rec: np.dtype) -> dict[str, np.ndarray]:
    """The header's fields, by their own names, dtypes and counts, from Open3D's attributes.

    Open3D renames and repacks: x/y/z -> ``positions``, normal_x/y/z -> ``normals`` (N, 3), the packed
    ``rgb``/``rgba`` word -> ``colors`` (N, 3 or 4) uint8. Undone here, so that a ``binary_compressed``
    file gives exactly the fields its ``binary`` twin gives.
    """
    cols: dict[str, np.ndarray] = {}
    for key, arr in attrs.items():
        arr = arr.reshape(len(arr), -1)
        if key == "positions":
            cols.update(x=arr[:, 0], y=arr[:, 1], z=arr[:, 2])
        elif key == "normals":
            cols.update(normal_x=arr[:, 0], normal_y=arr[:, 1], normal_z=arr[:, 2])
        elif key == "colors":
            c = arr.astype(np.uint32)  # PCL's packing: (a << 24) | (r << 16) | (g << 8) | b
            word = (c[:, 0] << 16) | (c[:, 1] << 8) | c[:, 2]
            cols["rgb"] = word
            if c.shape[1] == 4:
                cols["rgba"] = word | (c[:, 3] << 24)
        else:
            cols[key] = arr[:, 0] if arr.shape[1] == 1 else arr
    out: dict[str, np.ndarray] = {}
    lost = [f for f in rec.names if f not in cols]
    if lost:
        names = ", ".join(lost)
        raise _fail(
            path, f"binary_compressed field(s) {names} could not be decoded; save the cloud as binary PCD"
        )
    for f in rec.names:
        dt, shape = rec[f].base.newbyteorder("="), rec[f].shape
        col = cols[f]
        if f in ("rgb", "rgba") and dt != col.dtype:  # a packed colour stored as float: the same bits
            col = col.astype(np.uint32).view(np.float32) if dt.itemsize == 4 else col.astype(dt)
        out[f] = np.ascontiguousarray(col, dtype=dt).reshape((len(col), *shape))
    return out
