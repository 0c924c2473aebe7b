"""PLY and PCD readers that check the header against the data before trusting either.

Open3D silently returns empty or partial clouds from truncated or mislabelled files, so the
header is parsed here: the format keyword, the fields (x, y, z present), the point count times the
record size (binary) or the line count (ASCII) against the data that follows. Binary bodies are
read as numpy structured arrays (one view, no loop per point); ASCII bodies with ``np.loadtxt``.
PCD ``binary_compressed`` goes to Open3D's decoder only in the layouts it handles safely (unique
names, COUNT 1, no padding, whole normals, no colour word: :func:`_open3d_decodes`); every other
layout is decoded here (:mod:`._lzf`), since Open3D's crashes the process on them (a segfault on a
repeated name or a lone ``normal_x``, a heap abort on ``_`` padding).
"""

from __future__ import annotations

import re
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .._errors import InputError
from .._limits import MAX_POINTS, check_count
from ._lzf import lzf_decompress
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


# The PLY header ends at a line that is exactly ``end_header`` (a comment may contain the words).
_PLY_END = re.compile(rb"^end_header[ \t\r]*$", re.MULTILINE)


def _ply_header_end(data: bytes, path: Path) -> int:
    """Offset of the first byte after the PLY header's ``end_header`` line."""
    m = _PLY_END.search(data)
    if m is None:
        raise _fail(path, "PLY header has no 'end_header' line (truncated or not PLY)")
    nl = data.find(b"\n", m.end())
    if nl < 0:
        raise _fail(path, "PLY header ends without a newline after 'end_header'")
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


def _data_lines(body: bytes, *, comments: bool) -> list[bytes]:
    """The non-blank lines of an ASCII body (and not ``#`` comment lines, if ``comments``)."""
    return [ln for ln in body.splitlines() if ln.strip() and not (comments and ln.lstrip()[:1] == b"#")]


def _ascii_table(
    lines: list[bytes], n: int, ncols: int, path: Path, what: str, *, later: str = "", later_n: int = 0
) -> tuple[np.ndarray, list[str]]:
    """The first ``n`` data lines as an (n, ncols) float64 table, and those lines as text.

    ``lines`` holds exactly what the header declares: ``n`` lines, then ``later_n`` lines of the
    ``later`` elements (a PLY's faces); fewer is a truncated file, more a wrong count, refused (the
    binary reader refuses the same surplus bytes).
    """
    if len(lines) < n:
        raise _fail(path, f"truncated: header says {n} {what} but only {len(lines)} lines of data follow")
    if len(lines) > n + later_n:
        more = f" and {later_n} line{'s' * (later_n != 1)} of {later}" if later else ""
        raise _fail(
            path,
            f"{len(lines)} lines of ASCII data follow but the header says {n} {what}{more} "
            "(a wrong count in the header, or data appended?)",
        )
    body = [ln.decode("ascii", errors="replace") for ln in lines[:n]]
    if n == 0:
        return np.zeros((0, ncols)), body
    try:
        table = np.loadtxt(body, dtype=np.float64, ndmin=2, comments=None)
    except ValueError as exc:
        raise _fail(path, f"ASCII data does not parse as numbers ({str(exc).splitlines()[0]})") from None
    if table.shape[1] != ncols:
        raise _fail(path, f"ASCII data has {table.shape[1]} columns but the header declares {ncols}")
    return table, body


_Exact = Callable[[], np.ndarray] | None


def _ascii_column(
    values: np.ndarray, code: str, path: Path, name: str, what: str = "property", exact: _Exact = None
) -> np.ndarray:
    """An ASCII column (N,) or block (N, k) cast to its declared type.

    Integers that do not fit (300 or -1 as uchar) or are not whole are refused, never wrapped.
    64-bit integers beyond 2**53 are not exact in the float64 table: ``exact()`` re-reads them as
    integers (``np.loadtxt`` with the integer dtype refuses what does not fit).
    """
    dtype = np.dtype(code)
    if dtype.kind not in "iu":
        return values.astype(dtype)
    info = np.iinfo(dtype)
    if dtype.itemsize == 8 and len(values) and np.nanmax(np.abs(values), initial=0) >= 2.0**53:
        try:
            if exact is not None:
                return exact()
        except ValueError:
            pass
        raise _fail(
            path,
            f"{what} '{name}' is {dtype} but holds values that are not whole numbers in "
            f"{info.min}..{info.max} (beyond 2^53 they must be written as plain integers)",
        )
    bad = ~((values >= info.min) & (values <= info.max) & (np.floor(values) == values))
    if bad.any():
        flat = int(np.flatnonzero(bad)[0])
        k = flat // (values.size // len(values))
        raise _fail(
            path,
            f"{what} '{name}' is {dtype} ({info.min}..{info.max}, whole numbers) but point {k} holds "
            f"{values.reshape(-1)[flat]:g}",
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
    end = _ply_header_end(data, path)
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
    if fmt == "ascii":  # one line per element instance, list properties included
        lines = _data_lines(data[end:], comments=False)
        skip = sum(e.count for e in elements[:iv])
        rest = elements[iv + 1 :]
        rest_names, n_rest = ", ".join(e.name for e in rest), sum(e.count for e in rest)
        nv, nprop = vertex.count, len(vertex.props)
        table, _ = _ascii_table(lines[skip:], nv, nprop, path, "vertices", later=rest_names, later_n=n_rest)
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


@dataclass(frozen=True)
class _PcdField:
    name: str
    code: str  # numpy type code, little-endian by the format
    count: int  # elements per point
    nbytes: int  # bytes per point: SIZE x COUNT


def read_pcd_fields(path: Path) -> dict[str, np.ndarray]:
    """Fields of a PCD file (ascii, binary, binary_compressed): ``xyz`` (N, 3) float64 plus the rest.

    In an organised cloud (``HEIGHT`` > 1) all-zero points are "no return" and become NaN. A field
    named twice is read from its first place (``_`` padding is skipped); a ``COUNT`` k > 1 field is
    (N, k).
    """
    data = path.read_bytes()
    end = _header_end(data, b"\nDATA", path, "PCD") if not data.startswith(b"DATA") else data.find(b"\n") + 1
    head: dict[str, list[str]] = {}
    header_text = data[:end].decode("ascii", errors="replace")
    for raw in header_text.splitlines():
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
    fnames, fmt = head["FIELDS"], (head["DATA"] or [""])[0].lower()
    try:
        sizes = [int(v) for v in head["SIZE"]]
        counts = [int(v) for v in head.get("COUNT", ["1"] * len(fnames))]
        width, height = int(head["WIDTH"][0]), int(head["HEIGHT"][0])
        n = int(head["POINTS"][0]) if "POINTS" in head else width * height
    except (ValueError, IndexError):
        raise _fail(path, "PCD header SIZE/COUNT/WIDTH/HEIGHT/POINTS must be integers") from None
    types = [t.upper() for t in head["TYPE"]]
    if not (len(fnames) == len(sizes) == len(types) == len(counts)):
        raise _fail(
            path,
            f"PCD header declares {len(fnames)} FIELDS but {len(sizes)} SIZE, {len(types)} TYPE "
            f"and {len(counts)} COUNT entries",
        )
    if width < 0 or height < 0 or n < 0:
        raise _fail(path, f"PCD header WIDTH {width}, HEIGHT {height}, POINTS {n} must be >= 0")
    if n != width * height:
        raise _fail(path, f"PCD header POINTS {n} != WIDTH x HEIGHT = {width} x {height}")
    check_count(n, MAX_POINTS, "POINTS", f"cloud {path}")
    for f, c in zip(fnames, counts, strict=False):
        if c < 1 or (f in ("x", "y", "z") and c != 1):
            raise _fail(path, f"PCD field '{f}' has COUNT {c}; it must be >= 1, and 1 for x, y and z")
    bad = [f"{f}:{t}{s}" for f, t, s in zip(fnames, types, sizes, strict=True) if (t, s) not in _PCD_TYPES]
    if bad:
        raise _fail(path, f"PCD field type(s) not understood: {', '.join(bad)}")
    if fmt not in ("ascii", "binary", "binary_compressed"):
        raise _fail(path, f"unknown PCD DATA format {fmt!r} (ascii, binary, binary_compressed)")
    fields = [
        _PcdField(f, "<" + _PCD_TYPES[(t, s)], c, s * c)
        for f, t, s, c in zip(fnames, types, sizes, counts, strict=True)
    ]
    names, formats, offsets, off = [], [], [], 0
    for fd in fields:
        if fd.name != "_" and fd.name not in names:  # '_' pads in PCL
            names.append(fd.name)
            formats.append((fd.code, (fd.count,)) if fd.count > 1 else fd.code)
            offsets.append(off)
        off += fd.nbytes
    rec = np.dtype({"names": names, "formats": formats, "offsets": offsets, "itemsize": off})
    if fmt == "ascii":
        cols = _pcd_ascii(path, data[end:], n, fields)
    elif fmt == "binary":
        _check_tail(path, data, end, end + n * rec.itemsize, f"{n} points x {rec.itemsize} bytes", exact=True)
        arr = np.frombuffer(data, dtype=rec, count=n, offset=end)
        cols = {f: np.array(arr[f]) for f in names}
    else:
        cols = _pcd_compressed(path, data, end, n, fields, rec, header_text)
    return _xyz_fields(cols, path, names, organised=height > 1)


def _pcd_ascii(path: Path, body: bytes, n: int, fields: list[_PcdField]) -> dict[str, np.ndarray]:
    """The fields of an ASCII PCD body: one line per point, COUNT numbers per field."""
    ncols = sum(f.count for f in fields)
    table, lines = _ascii_table(_data_lines(body, comments=True), n, ncols, path, "points")
    cols: dict[str, np.ndarray] = {}
    start = 0
    for fd in fields:
        cs = slice(start, start + fd.count)
        start += fd.count
        if fd.name == "_" or fd.name in cols:
            continue
        block = table[:, cs] if fd.count > 1 else table[:, cs.start]
        if fd.name in ("rgb", "rgba") and fd.code == "<f4" and fd.count == 1 and _pcl_ascii_word(block):
            cols[fd.name] = block.astype(np.uint32).view(np.float32)
            continue

        def exact(cs: slice = cs, fd: _PcdField = fd) -> np.ndarray:
            out = np.loadtxt(lines, dtype=fd.code, usecols=range(cs.start, cs.stop), ndmin=2, comments=None)
            return out if fd.count > 1 else out[:, 0]

        cols[fd.name] = _ascii_column(block, fd.code, path, fd.name, "field", exact)
    return cols


def _pcl_ascii_word(values: np.ndarray) -> bool:
    """A TYPE F ``rgb`` column as PCL's ASCII writer stores it: the packed word's uint32 decimal.

    PCL writes the colour word as an integer (several opaque colours are NaN as floats). As a
    float's decimal, a packed colour is tiny (< 1e-37 without alpha), NaN or negative, and a whole
    number >= 1 only for some colours of alpha 63..79: so a column of whole numbers in [0, 2^32),
    not all 0, is taken as the words.
    """
    whole = np.isfinite(values) & (values >= 0) & (values <= 0xFFFFFFFF) & (np.floor(values) == values)
    return bool(len(values) and whole.all() and (values >= 1).any())


# Field names Open3D's PCD reader maps onto its own attributes (or that collide with them).
_OPEN3D_NAMES = {"positions", "normals", "colors", "rgb", "rgba"}
# Header characters beyond what Open3D's tokeniser splits on (" \t\r\n") and prints.
_NOT_OPEN3D_TEXT = re.compile(r"[^\x20-\x7e\t\r]")


def _open3d_decodes(fields: list[_PcdField], header_text: str, unpacked: int) -> bool:
    """Whether Open3D's binary_compressed reader gives this layout's fields exactly, without crashing.

    Its reader (t/io/file_format/FilePCD.cpp) writes every field into the attribute of its name
    with COUNT taken as 1: a repeated name, ``_`` padding, COUNT > 1, normal_x without normal_y and
    normal_z, normals of another type than x (they get x's), a field named positions, normals or
    colors corrupt its heap or segfault; the colour word loses its alpha byte. It parses the header
    itself (case-sensitive keys and types, each line once and in order, a 1 KB line buffer, ASCII
    whitespace) and offsets in a signed int. Anything else is decoded here.
    """
    names = [f.name for f in fields]
    if len(set(names)) != len(names) or "_" in names or _OPEN3D_NAMES & set(names) or unpacked >= 2**31:
        return False
    if any(f.count != 1 for f in fields):
        return False
    by_name = {f.name: f.code for f in fields}
    if not {"x", "y", "z"} <= set(by_name) or not by_name["x"] == by_name["y"] == by_name["z"]:
        return False
    normals = [by_name.get(f"normal_{a}") for a in "xyz"]
    if any(normals) and normals != [by_name["x"]] * 3:
        return False
    head: dict[str, list[str]] = {}
    for line in header_text.split("\n"):
        if len(line) >= 1000 or _NOT_OPEN3D_TEXT.search(line):
            return False
        tok = line.split()
        if tok and not tok[0].startswith("#"):
            if tok[0] not in _PCD_KEYS or tok[0] in head:
                return False
            head[tok[0]] = tok[1:]
    return (
        list(head) == sorted(head, key=_PCD_KEYS.index)
        and set(head["TYPE"]) <= {"F", "I", "U"}
        and head["DATA"][:1] == ["binary_compressed"]
    )


def _pcd_compressed(
    path: Path, data: bytes, end: int, n: int, fields: list[_PcdField], rec: np.dtype, header_text: str
) -> dict[str, np.ndarray]:
    """The fields of a binary_compressed body: LZF-packed, field by field (all x, then all y, ...).

    PCL's writer stores no ``_`` padding (its reader gives ``_`` no block); other writers store
    it: both sizes are accepted.
    """
    if len(data) < end + 8:
        raise _fail(path, "truncated: binary_compressed data has no size header")
    packed, unpacked = (int(v) for v in np.frombuffer(data, dtype="<u4", count=2, offset=end))
    padded = n * sum(f.nbytes for f in fields)
    unpadded = n * sum(f.nbytes for f in fields if f.name != "_")
    if unpacked not in (padded, unpadded):
        raise _fail(
            path,
            f"binary_compressed data unpacks to {unpacked} bytes but the header needs "
            f"{n} points x {rec.itemsize} bytes = {padded}"
            + (f" (or {unpadded} without the '_' padding)" if unpadded != padded else ""),
        )
    _check_tail(path, data, end, end + 8 + packed, "compressed data", exact=True)
    if unpacked > 100 * packed + 64:  # LZF packs at most 264 bytes into 3
        raise _fail(path, f"binary_compressed data of {packed} bytes cannot unpack to {unpacked} (corrupt?)")
    if n == 0:
        return {f: np.zeros((0, *rec[f].shape), rec[f].base) for f in rec.names}
    if unpacked == padded and _open3d_decodes(fields, header_text, unpacked):
        return _pcd_compressed_open3d(path, n, rec)
    try:
        raw = lzf_decompress(data[end + 8 : end + 8 + packed], unpacked)
    except ValueError as exc:
        raise _fail(path, f"binary_compressed data is corrupt: {exc}") from None
    cols: dict[str, np.ndarray] = {}
    off = 0
    for fd in fields:
        if fd.name == "_" and unpacked != padded:
            continue
        if fd.name != "_" and fd.name not in cols:
            col = np.frombuffer(raw, dtype=fd.code, count=n * fd.count, offset=off)
            col = col.astype(col.dtype.newbyteorder("="))
            cols[fd.name] = col.reshape(n, fd.count) if fd.count > 1 else col
        off += n * fd.nbytes
    return cols


def _pcd_compressed_open3d(path: Path, n: int, rec: np.dtype) -> dict[str, np.ndarray]:
    """The header's fields, by their own names, dtypes and shapes, from Open3D's decoder.

    Open3D renames and repacks: x/y/z -> ``positions`` (N, 3), normal_x/y/z -> ``normals`` (N, 3);
    undone here, so that the file gives exactly the fields of its ``binary`` twin.
    """
    import open3d as o3d

    pc = o3d.t.io.read_point_cloud(str(path), remove_nan_points=False, remove_infinite_points=False)
    attrs = {k: pc.point[k].numpy() for k in pc.point}
    got = len(attrs.get("positions", ()))
    if got != n:
        raise _fail(path, f"binary_compressed data decodes to {got} points, header says {n} (corrupt?)")
    cols: dict[str, np.ndarray] = {}
    for key, arr in attrs.items():
        arr = arr.reshape(len(arr), -1)
        if key == "positions":
            cols.update(x=arr[:, 0], y=arr[:, 1], z=arr[:, 2])
        elif key == "normals":
            cols.update(normal_x=arr[:, 0], normal_y=arr[:, 1], normal_z=arr[:, 2])
        else:
            cols[key] = arr[:, 0]
    lost = [f for f in rec.names if f not in cols]
    if lost:
        raise _fail(path, f"binary_compressed field(s) {', '.join(lost)} missing from Open3D's decoding")
    return {f: np.ascontiguousarray(cols[f], dtype=rec[f].base.newbyteorder("=")) for f in rec.names}
