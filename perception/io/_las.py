"""LAS and LAZ point clouds through laspy (LAZ decompressed by its lazrs backend).

Coordinates come out scaled and offset (``X * scale + offset``), in the file's CRS units (m for
every survey we know of). Per-point dimensions are returned by their laspy names, in their own
dtypes: ``intensity``, ``return_number``, ``classification``, ``gps_time``, ``red``/``green``/``blue``.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from .._errors import InputError
from ._las_header import check_las_header
from ._points import _one_line

__all__ = ["read_las_fields"]

_SKIP = {"X", "Y", "Z"}  # raw integer coordinates; the scaled ones are in xyz


def read_las_fields(path: Path) -> dict[str, np.ndarray]:
    """Read a LAS/LAZ file: ``xyz`` (N, 3) float64 (scaled) plus every other point dimension, (N,)."""
    import struct

    import laspy

    check_las_header(path)
    try:
        las = laspy.read(path)
    except laspy.errors.LaspyException as exc:
        raise InputError(f"cloud {path}: unreadable LAS/LAZ ({_one_line(exc)})") from None
    except (
        OSError,
        ValueError,
        EOFError,
        struct.error,
        IndexError,
        RuntimeError,
    ) as exc:  # lazrs: RuntimeError
        raise InputError(
            f"cloud {path}: unreadable LAS/LAZ ({type(exc).__name__}: {_one_line(exc)})"
        ) from None
    n = int(las.header.point_count)
    if len(las.points) != n:
        raise InputError(f"cloud {path}: header says {n} points but {len(las.points)} were read (truncated?)")
    out = {
        "xyz": np.stack([np.asarray(las.x), np.asarray(las.y), np.asarray(las.z)], axis=1).astype(np.float64)
    }
    for name in las.point_format.dimension_names:
        if name not in _SKIP:
            out[name] = np.asarray(las[name]).copy()
    return out
