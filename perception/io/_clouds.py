"""Point cloud readers: PLY, PCD, XYZ/TXT, NPY, NPZ (including monoforce's structured clouds), KITTI .bin.

Every reader returns raw points as (N, 3) float64 in the file's frame. "No return" markers of a
format (all-zero rows of an organised Ouster cloud) become NaN rows, so that the analysis drops
and counts them together with NaN and inf rows.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from .._errors import InputError

__all__ = ["CLOUD_SUFFIXES", "read_cloud"]

CLOUD_SUFFIXES = (".ply", ".pcd", ".xyz", ".xyzn", ".xyzrgb", ".pts", ".txt", ".npy", ".npz", ".bin")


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
        Missing file, unknown suffix, unreadable or malformed content, wrong array shape.
    """
    path = Path(path)
    if not path.is_file():
        raise InputError(f"cloud {path} does not exist")
    suffix = path.suffix.lower()
    if suffix not in CLOUD_SUFFIXES:
        raise InputError(
            f"cloud {path}: unsupported format {path.suffix!r} (supported: {', '.join(CLOUD_SUFFIXES)})"
        )
    if suffix == ".npy":
        return _from_array(_load_npy(path), path)
    if suffix == ".npz":
        return _read_npz(path)
    if suffix == ".bin":
        return _read_kitti(path)
    if suffix == ".txt":
        return _read_text(path)
    return _read_open3d(path)


def _from_array(arr: np.ndarray, path: Path) -> np.ndarray:
    if arr.dtype.names:
        missing = [k for k in ("x", "y", "z") if k not in arr.dtype.names]
        if missing:
            raise InputError(f"cloud {path}: structured array has no field(s) {', '.join(missing)}")
        xyz = np.stack([arr["x"].ravel(), arr["y"].ravel(), arr["z"].ravel()], axis=1).astype(np.float64)
        no_return = np.all(xyz == 0.0, axis=1)
        xyz[no_return] = np.nan
        return xyz
    if arr.ndim != 2 or arr.shape[1] < 3:
        raise InputError(
            f"cloud {path}: array must be (N, 3) or (N, >3) with x, y, z first, got shape {arr.shape}"
        )
    if not np.issubdtype(arr.dtype, np.number):
        raise InputError(f"cloud {path}: array must be numeric, got dtype {arr.dtype}")
    return np.ascontiguousarray(arr[:, :3], dtype=np.float64)


def _load_npy(path: Path) -> np.ndarray:
    try:
        return np.load(path, allow_pickle=False)
    except (ValueError, OSError, EOFError) as exc:
        raise InputError(f"cloud {path}: unreadable NPY ({exc})") from None


def _read_npz(path: Path) -> np.ndarray:
    try:
        with np.load(path, allow_pickle=False) as z:
            for key in ("cloud", "xyz", "points", "positions"):
                if key in z.files:
                    return _from_array(z[key], path)
            if len(z.files) == 1:
                return _from_array(z[z.files[0]], path)
            raise InputError(
                f"cloud {path}: NPZ has no 'cloud', 'xyz' or 'points' array (has {', '.join(z.files)})"
            )
    except InputError:
        raise
    except (ValueError, OSError, EOFError) as exc:
        raise InputError(f"cloud {path}: unreadable NPZ ({exc})") from None


def _read_kitti(path: Path) -> np.ndarray:
    size = path.stat().st_size
    if size % 16:
        raise InputError(
            f"cloud {path}: KITTI .bin must hold float32 x 4 per point; {size} bytes is not a multiple of 16"
        )
    return np.fromfile(path, dtype="<f4").reshape(-1, 4)[:, :3].astype(np.float64)


def _read_text(path: Path) -> np.ndarray:
    import warnings

    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # empty file warning: an empty scan is valid
            arr = np.loadtxt(path, ndmin=2, comments=("#", "//"), delimiter=None)
    except ValueError as exc:
        raise InputError(f"cloud {path}: not a whitespace-separated numeric table ({exc})") from None
    if arr.size == 0:
        return np.zeros((0, 3))
    return _from_array(arr, path)


def _read_open3d(path: Path) -> np.ndarray:
    import open3d as o3d

    head = path.read_bytes()[:16]
    if path.suffix.lower() == ".ply" and not head.startswith(b"ply"):
        raise InputError(f"cloud {path}: not a PLY file (no 'ply' magic)")
    pc = o3d.t.io.read_point_cloud(str(path))
    if "positions" not in pc.point:
        if path.stat().st_size > 0 and path.suffix.lower() in (".ply", ".pcd"):
            raise InputError(f"cloud {path}: Open3D could not read any points (broken or truncated file?)")
        return np.zeros((0, 3))
    return pc.point.positions.numpy().astype(np.float64)
