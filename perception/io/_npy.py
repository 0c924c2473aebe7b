"""NPY and NPZ files read with their headers checked before any array is allocated.

``numpy.load`` trusts the header: a shape of 10^12 elements allocates before it finds the data
missing, a broken header raises ``SyntaxError`` or ``tokenize.TokenError``, a truncated archive
``zipfile.BadZipFile``. Here the header is parsed first, the array's size checked against the
bytes that are really there and against :data:`perception.MAX_ARRAY_BYTES`, object arrays are
refused, and every failure is an :class:`InputError` naming the file (and the member).
"""

from __future__ import annotations

import math
import tokenize
import zipfile
import zlib
from collections.abc import Iterable
from pathlib import Path
from typing import BinaryIO

import numpy as np

from .._errors import InputError
from .._limits import MAX_ARRAY_BYTES
from ._points import _one_line

__all__ = ["read_npy", "read_npz"]

_HEADER_ERRORS = (ValueError, SyntaxError, TypeError, tokenize.TokenError, EOFError, OverflowError)


def _read_array(fh: BinaryIO, available: int, where: str, limit: int = MAX_ARRAY_BYTES) -> np.ndarray:
    """One NPY stream whose body may hold at most ``available`` bytes, and at most ``limit``."""
    fmt = np.lib.format
    try:
        version = fmt.read_magic(fh)
        if version == (1, 0):
            shape, fortran, dtype = fmt.read_array_header_1_0(fh, max_header_size=100_000)
        elif version in ((2, 0), (3, 0)):
            shape, fortran, dtype = fmt.read_array_header_2_0(fh, max_header_size=100_000)
        else:
            raise ValueError(f"NPY version {version} is not supported")
    except _HEADER_ERRORS as exc:
        raise InputError(
            f"{where}: unreadable NPY, bad header ({_one_line(exc) or type(exc).__name__})"
        ) from None
    if dtype.hasobject:
        raise InputError(f"{where}: holds Python objects (dtype {dtype}); only plain arrays are read")
    if not all(isinstance(s, int) and s >= 0 for s in shape):
        raise InputError(f"{where}: bad array shape {shape!r} in the header")
    nbytes = math.prod(shape) * dtype.itemsize
    if nbytes > limit:
        raise InputError(
            f"{where}: the header declares a {' x '.join(map(str, shape))} {dtype} array "
            f"({nbytes / 2**30:.3g} GiB), more than the limit of {limit / 2**30:.3g} GiB"
        )
    if nbytes > available:
        raise InputError(
            f"{where}: truncated: the header declares {nbytes} bytes of data but at most {available} follow"
        )
    buf = bytearray(nbytes)
    try:
        got = fh.readinto(buf) if nbytes else 0
        fh.read(1)  # the end of a zip member: checks its CRC
    except (zipfile.BadZipFile, zlib.error, EOFError) as exc:
        raise InputError(f"{where}: corrupt data ({_one_line(exc)})") from None
    if got != nbytes:
        raise InputError(f"{where}: truncated: {got} of the {nbytes} data bytes the header declares")
    arr = np.frombuffer(buf, dtype=dtype)
    return arr.reshape(shape[::-1]).T if fortran else arr.reshape(shape)


def read_npy(path: str | Path, *, what: str = "file") -> np.ndarray:
    """The array of an NPY file.

    Raises
    ------
    InputError
        ``"{what} {path}: ..."``: not NPY, a broken header, object dtype, too large, truncated.
    """
    path = Path(path)
    where = f"{what} {path}"
    with open(path, "rb") as fh:
        size = path.stat().st_size
        return _read_array(fh, size, where)


def read_npz(
    path: str | Path,
    *,
    what: str = "file",
    members: Iterable[str] | None = None,
    max_bytes: int = MAX_ARRAY_BYTES,
) -> tuple[list[str], dict[str, np.ndarray]]:
    """The arrays of an NPZ archive.

    Parameters
    ----------
    path : path
    what : str
        What the file is, for messages (``"cloud"``, ``"grid"``).
    members : iterable of str, optional
        Read only these names (those present); default all.
    max_bytes : int
        Largest array to read, bytes (checked on its header, before it is read).

    Returns
    -------
    names : list of str
        Every array name in the archive (without ``.npy``).
    arrays : dict of str to ndarray
        The arrays read.

    Raises
    ------
    InputError
        ``"{what} {path}: ..."``: not a zip archive, truncated or corrupt, a member that is no NPY
        array, object arrays, arrays larger than the limit or than their member.
    """
    path = Path(path)
    where = f"{what} {path}"
    try:
        zf = zipfile.ZipFile(path)
    except (zipfile.BadZipFile, zipfile.LargeZipFile, EOFError, ValueError) as exc:
        raise InputError(f"{where}: unreadable NPZ, not a zip archive ({_one_line(exc)})") from None
    with zf:
        infos = [i for i in zf.infolist() if not i.is_dir()]
        names = [i.filename[:-4] if i.filename.endswith(".npy") else i.filename for i in infos]
        wanted = None if members is None else set(members)
        out: dict[str, np.ndarray] = {}
        for info, name in zip(infos, names, strict=True):
            if wanted is not None and name not in wanted:
                continue
            if not info.filename.endswith(".npy"):
                raise InputError(f"{where}: member {info.filename!r} is not an NPY array")
            if info.file_size > max_bytes + 100_000:
                raise InputError(
                    f"{where}: member {name!r} unpacks to {info.file_size / 2**30:.3g} GiB, more than the "
                    f"limit of {max_bytes / 2**30:.3g} GiB"
                )
            try:
                with zf.open(info) as fh:
                    out[name] = _read_array(fh, info.file_size, f"{where}, member {name!r}", max_bytes)
            except (zipfile.BadZipFile, zlib.error, NotImplementedError, EOFError, OSError) as exc:
                raise InputError(f"{where}, member {name!r}: corrupt archive ({_one_line(exc)})") from None
    return names, out
