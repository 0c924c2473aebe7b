"""Point cloud files: PLY, PCD, LAS/LAZ, XYZ/TXT/PTS, NPY, NPZ (monoforce's structured clouds), KITTI .bin
(nuScenes' ``.pcd.bin``).

:func:`read_cloud` returns the points, (N, 3) float64 in the file's frame; :func:`read_cloud_fields`
returns them with every per-point field the format carries (intensity, ring, t, rgb, ...).
"No return" markers become NaN rows, so that the analysis drops and counts them with NaN and inf
rows: in organised clouds (structured NPY/NPZ as monoforce's Ouster scans, PCD with ``HEIGHT`` > 1)
a point at exactly (0, 0, 0) or with a NaN coordinate. Unorganised files keep (0, 0, 0) as a point.
"""

from __future__ import annotations

import warnings
from pathlib import Path

import numpy as np

from .._errors import InputError
from .._limits import MAX_ARRAY_BYTES, MAX_POINTS, check_count
from ._las import read_las_fields
from ._npy import read_npy, read_npz
from ._plypcd import read_pcd_fields, read_ply_fields
from ._points import require_file, xyz_from_columns

__all__ = ["CLOUD_SUFFIXES", "read_cloud", "read_cloud_fields"]

#: File suffixes :func:`read_cloud` understands (case-insensitive).
CLOUD_SUFFIXES = (
    ".bin",
    ".las",
    ".laz",
    ".npy",
    ".npz",
    ".pcd",
    ".ply",
    ".pts",
    ".txt",
    ".xyz",
    ".xyzn",
    ".xyzrgb",
)

#: A plain array with at most this many rows and more columns than that is a transposed cloud.
_MAX_COLUMNS = 16
#: Farthest coordinate of a ``.bin`` scan (sensor frame), m; beyond it the file is another layout.
_BIN_REACH_M = 10_000.0

#: Names of the extra columns of plain-text formats, after x y z.
_TEXT_EXTRA = {".xyzn": "normal", ".xyzrgb": "rgb"}


def read_cloud(path: str | Path) -> np.ndarray:
    """Read the points of a cloud file.

    Parameters
    ----------
    path : str or Path
        A file with one of :data:`CLOUD_SUFFIXES`.

    Returns
    -------
    (N, 3) float64 ndarray, m
        Points in the file's frame; rows marked "no return" by the format are NaN.

    Raises
    ------
    InputError
        Missing file, unknown suffix, truncated or mislabelled content, no x/y/z, wrong shape;
        the message names the file and the problem.
    """
    return read_cloud_fields(path)["xyz"]


def read_cloud_fields(path: str | Path) -> dict[str, np.ndarray]:
    """Read a cloud file with its per-point fields.

    Parameters
    ----------
    path : str or Path
        A file with one of :data:`CLOUD_SUFFIXES`.

    Returns
    -------
    dict of str to ndarray
        ``"xyz"``: (N, 3) float64, m, as :func:`read_cloud`; then each other field of the file by
        its own name and dtype, (N,) or (N, k): ``intensity``, ``ring``, ``t``, ``rgb``, ... For
        KITTI ``.bin`` the fourth column is ``intensity`` (nuScenes' ``.pcd.bin``: and the fifth ``ring``); for numeric tables with more than three
        columns the rest are ``extra`` (N, k - 3) (``normal``/``rgb`` for ``.xyzn``/``.xyzrgb``).

    Raises
    ------
    InputError
        As :func:`read_cloud`.
    """
    path = Path(path)
    require_file(path, "cloud")
    suffix = path.suffix.lower()
    if suffix not in CLOUD_SUFFIXES:
        raise InputError(
            f"cloud {path}: unsupported format {path.suffix!r} (supported: {', '.join(CLOUD_SUFFIXES)})"
        )
    if suffix == ".ply":
        return read_ply_fields(path)
    if suffix == ".pcd":
        return read_pcd_fields(path)
    if suffix in (".las", ".laz"):
        return read_las_fields(path)
    if suffix == ".npy":
        return _from_array(_load_npy(path), path)
    if suffix == ".npz":
        return _read_npz(path)
    if suffix == ".bin":
        return _read_kitti(path)
    return _read_text(path, _TEXT_EXTRA.get(suffix, "extra"))


def _numeric(dtype: np.dtype) -> bool:
    return dtype.kind in "iuf" and dtype.shape == ()


def _from_array(arr: np.ndarray, path: Path, extra: str = "extra") -> dict[str, np.ndarray]:
    if arr.dtype.names:
        missing = [k for k in ("x", "y", "z") if k not in arr.dtype.names]
        if missing:
            raise InputError(
                f"cloud {path}: structured array has no field(s) {', '.join(missing)} "
                f"(fields: {', '.join(arr.dtype.names)})"
            )
        for k in ("x", "y", "z"):
            if not _numeric(arr.dtype.fields[k][0]):
                raise InputError(
                    f"cloud {path}: field '{k}' must be one number per point, got dtype {arr.dtype.fields[k][0]}"
                )
        flat = arr.reshape(-1)
        check_count(len(flat), MAX_POINTS, "the number of points", f"cloud {path}")
        xyz = xyz_from_columns(flat["x"], flat["y"], flat["z"], organised=True)
        out = {"xyz": xyz}
        out.update({k: np.array(flat[k]) for k in arr.dtype.names if k not in ("x", "y", "z")})
        return out
    if arr.ndim != 2 or arr.shape[1] < 3:
        raise InputError(
            f"cloud {path}: array must be (N, 3) or (N, >3) with x, y, z first, got shape {arr.shape}"
        )
    if not _numeric(arr.dtype):
        raise InputError(f"cloud {path}: array must be integers or floats, got dtype {arr.dtype}")
    if arr.shape[0] <= _MAX_COLUMNS < arr.shape[1]:
        raise InputError(
            f"cloud {path}: array of shape {arr.shape} looks transposed: a cloud is (N, 3) or (N, >3), "
            f"a point per row with x, y, z first (save the array's transpose, arr.T)"
        )
    check_count(len(arr), MAX_POINTS, "the number of points", f"cloud {path}")
    out = {"xyz": np.ascontiguousarray(arr[:, :3], dtype=np.float64)}
    if arr.shape[1] > 3:
        out[extra] = np.ascontiguousarray(arr[:, 3:])
    return out


def _load_npy(path: Path) -> np.ndarray:
    return read_npy(path, what="cloud")


def _read_npz(path: Path) -> dict[str, np.ndarray]:
    keys = ("cloud", "xyz", "points", "positions")
    names, _ = read_npz(path, what="cloud", members=())
    for key in keys:
        if key in names:
            return _from_array(read_npz(path, what="cloud", members=[key])[1][key], path)
    if len(names) == 1:
        return _from_array(read_npz(path, what="cloud")[1][names[0]], path)
    raise InputError(
        f"cloud {path}: NPZ has no 'cloud', 'xyz' or 'points' array (has {', '.join(names) or 'nothing'})"
    )


def _read_kitti(path: Path) -> dict[str, np.ndarray]:
    """KITTI's ``.bin`` (float32 x, y, z, intensity) or nuScenes' ``.pcd.bin`` (and the ring index)."""
    size = path.stat().st_size
    nuscenes = path.name.lower().endswith(".pcd.bin")
    layout, columns = ("nuScenes .pcd.bin", 5) if nuscenes else ("KITTI .bin", 4)
    width = 4 * columns
    if size % width:
        raise InputError(
            f"cloud {path}: {layout} must hold float32 x {columns} per point; {size} bytes is not a "
            f"multiple of {width}"
        )
    check_count(size // width, MAX_POINTS, "the number of points", f"cloud {path}")
    arr = np.fromfile(path, dtype="<f4").reshape(-1, columns)
    xyz = arr[:, :3].astype(np.float64)
    with np.errstate(invalid="ignore"):
        reach = float(np.nanmax(np.abs(xyz))) if len(xyz) and not np.isnan(xyz).all() else 0.0
    if reach > _BIN_REACH_M:
        # a scan in the sensor frame reaches a few hundred metres; this is another layout read as float32
        raise InputError(
            f"cloud {path}: coordinates up to {reach:.3g} m: not {layout}'s float32 x {columns} layout "
            f"(x, y, z, intensity{', ring' if nuscenes else ''} in the sensor frame); convert it to PLY, PCD or NPY"
        )
    out = {"xyz": xyz, "intensity": arr[:, 3].copy()}
    if nuscenes:
        out["ring"] = arr[:, 4].copy()
    return out


def _read_text(path: Path, extra: str) -> dict[str, np.ndarray]:
    if path.stat().st_size > MAX_ARRAY_BYTES:
        raise InputError(
            f"cloud {path}: a text cloud of {path.stat().st_size / 2**30:.3g} GiB is more than the limit of "
            f"{MAX_ARRAY_BYTES / 2**30:.3g} GiB (convert it to a binary format)"
        )
    lines = path.read_text(errors="replace").splitlines()
    # .pts (and some .xyz writers) start with a line holding only the point count
    first = next((i for i, ln in enumerate(lines) if ln.strip()), None)
    if first is not None and path.suffix.lower() == ".pts" and lines[first].strip().isdigit():
        lines = lines[first + 1 :]
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # "empty input" warning: an empty scan is valid
            arr = np.loadtxt(lines, ndmin=2, comments=("#", "//"), delimiter=None)
    except ValueError as exc:
        raise InputError(
            f"cloud {path}: not a whitespace-separated numeric table ({str(exc).splitlines()[0]})"
        ) from None
    if arr.size == 0:
        return {"xyz": np.zeros((0, 3))}
    return _from_array(arr, path, extra)
