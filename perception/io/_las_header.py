"""The LAS/LAZ public header block, checked before laspy reads the file.

laspy trusts the header: garbage after the ``LASF`` signature can make it loop over billions of
variable-length records, a huge point count allocates before it finds the data missing, a version
it does not know raises ``struct.error``, and a scale of 0 or NaN gives points that are all 0 or all
NaN without a word. The fields that decide how much is read and what the coordinates mean are read
here with :mod:`struct` (ASPRS LAS 1.0-1.4) and checked against the file's size and sane ranges.
"""

from __future__ import annotations

import math
import struct
from dataclasses import dataclass
from pathlib import Path

from .._errors import InputError
from .._limits import MAX_POINTS, check_count

__all__ = ["LasHeader", "check_las_header"]

#: Smallest point record length of each point data format (LAS 1.4 R15, Table 7 onwards), bytes.
_MIN_RECORD = {0: 20, 1: 28, 2: 26, 3: 34, 4: 57, 5: 63, 6: 30, 7: 36, 8: 38, 9: 59, 10: 67}
_MIN_HEADER = {0: 227, 1: 227, 2: 227, 3: 235, 4: 375}  # by minor version
_VLR_HEADER = 54  # bytes of a variable-length record's header
_LAZ_RATIO = 100  # LAZ packs points ~5-15 x; a header promising more per byte is corrupt


@dataclass(frozen=True)
class LasHeader:
    """What :func:`check_las_header` read: version, point format and count, scales and offsets."""

    version: tuple[int, int]
    point_format: int
    compressed: bool
    record_length: int
    point_count: int
    scales: tuple[float, float, float]
    offsets: tuple[float, float, float]


def check_las_header(path: Path) -> LasHeader:
    """Read and check the public header block of a LAS or LAZ file.

    Raises
    ------
    InputError
        ``"cloud {path}: ..."`` naming the header field: no ``LASF`` signature, an unknown version or
        point format, sizes and offsets beyond the file, more points than the data can hold or than
        :data:`perception.MAX_POINTS`, a scale that is 0, negative or not finite.
    """
    where = f"cloud {path}"
    size = path.stat().st_size
    with open(path, "rb") as fh:
        head = fh.read(375)
    if len(head) < 4 or head[:4] != b"LASF":
        raise InputError(f"{where}: not a LAS/LAZ file (no 'LASF' signature)")
    if len(head) < 227:
        raise InputError(f"{where}: truncated LAS/LAZ header ({len(head)} of at least 227 bytes)")
    major, minor = head[24], head[25]
    if major != 1 or minor not in _MIN_HEADER:
        raise InputError(
            f"{where}: LAS version {major}.{minor} is not one of 1.0-1.4 (header field 'version')"
        )
    header_size, point_offset, n_vlr = struct.unpack_from("<HII", head, 94)
    fmt_byte, record_length, legacy_count = struct.unpack_from("<BHI", head, 104)
    if not _MIN_HEADER[minor] <= header_size <= size:
        raise InputError(
            f"{where}: header field 'header_size' is {header_size}; LAS 1.{minor} needs at least "
            f"{_MIN_HEADER[minor]} and the file has {size} bytes"
        )
    if not header_size <= point_offset <= size:
        raise InputError(
            f"{where}: header field 'offset_to_point_data' is {point_offset}, outside the header size "
            f"{header_size} .. file size {size}"
        )
    if n_vlr * _VLR_HEADER > point_offset - header_size:
        raise InputError(
            f"{where}: header field 'number_of_vlrs' is {n_vlr}, more than the {point_offset - header_size} "
            "bytes before the points can hold"
        )
    compressed = bool(fmt_byte & 0x80)
    point_format = fmt_byte & 0x3F
    if point_format not in _MIN_RECORD:
        raise InputError(f"{where}: header field 'point_format' is {point_format}, not one of 0-10")
    if record_length < _MIN_RECORD[point_format]:
        raise InputError(
            f"{where}: header field 'point_data_record_length' is {record_length}, less than the "
            f"{_MIN_RECORD[point_format]} bytes of point format {point_format}"
        )
    count = legacy_count
    if minor >= 4 and len(head) >= 255:
        (count14,) = struct.unpack_from("<Q", head, 247)
        count = count14 or legacy_count
    check_count(count, MAX_POINTS, "header field 'point_count'", where)
    data = size - point_offset
    if compressed or path.suffix.lower() == ".laz":
        if count * record_length > _LAZ_RATIO * data + 4096:
            raise InputError(
                f"{where}: header field 'point_count' is {count:,} but {data} bytes of compressed data "
                "cannot hold that many (truncated or corrupt?)"
            )
    elif count * record_length > data:
        raise InputError(
            f"{where}: truncated: header field 'point_count' is {count:,} x {record_length} bytes but only "
            f"{data} bytes follow the header"
        )
    scales = struct.unpack_from("<3d", head, 131)
    offsets = struct.unpack_from("<3d", head, 155)
    for axis, s, o in zip("xyz", scales, offsets, strict=True):
        if not (math.isfinite(s) and s > 0):
            raise InputError(f"{where}: header field '{axis}_scale' is {s!r}; it must be a finite number > 0")
        if not math.isfinite(o):
            raise InputError(f"{where}: header field '{axis}_offset' is {o!r}; it must be finite")
    return LasHeader((major, minor), point_format, compressed, record_length, count, scales, offsets)
