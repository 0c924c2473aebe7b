"""Byte-reproducible, atomic writers for the simulator's outputs (NPZ, PNG, CSV poses, grids).

``numpy.savez`` stamps every member with the current time, so two runs never give the same bytes;
:func:`write_npz` writes the same format (readable by ``numpy.load``) with a fixed timestamp.
"""

from __future__ import annotations

import zipfile
from collections.abc import Mapping
from pathlib import Path

import numpy as np

from costmap import CostGrid
from perception import atomic_path, write_text_atomic

__all__ = ["read_poses_csv", "write_grid", "write_npz", "write_png", "write_poses_csv"]

_EPOCH = (1980, 1, 1, 0, 0, 0)


def write_npz(path: str | Path, arrays: Mapping[str, np.ndarray], *, compress: bool = True) -> Path:
    """Write arrays as an NPZ archive, atomically and byte-for-byte reproducibly."""
    path = Path(path)
    method = zipfile.ZIP_DEFLATED if compress else zipfile.ZIP_STORED
    with atomic_path(path) as tmp, zipfile.ZipFile(tmp, "w", compression=method) as zf:
        for name, arr in arrays.items():
            info = zipfile.ZipInfo(f"{name}.npy", date_time=_EPOCH)
            info.compress_type = method
            with zf.open(info, "w", force_zip64=True) as fh:
                np.lib.format.write_array(fh, np.asanyarray(arr), allow_pickle=False)
    return path


def write_grid(path: str | Path, grid: CostGrid) -> Path:
    """Write a grid in the :func:`costmap.save_grid` NPZ contract, reproducibly."""
    arrays = {
        "origin": grid.origin_xy_m,
        "resolution": np.float64(grid.resolution_m),
        "vehicle": np.str_(grid.vehicle),
        "cost_rule": np.str_(grid.cost_rule),
        "frame_id": np.str_(grid.frame_id),
        **dict(grid.layers),
    }
    return write_npz(path, arrays)


def write_png(path: str | Path, image: np.ndarray) -> Path:
    """Write an (H, W) or (H, W, 3) RGB uint8 image as PNG, atomically."""
    import cv2

    path = Path(path)
    img = np.ascontiguousarray(image)
    if img.ndim == 3:
        img = img[..., ::-1]  # RGB -> BGR for OpenCV
    with atomic_path(path) as tmp:
        if not cv2.imwrite(str(tmp), img):
            raise OSError(f"could not write {path}")
    return path


def write_poses_csv(path: str | Path, stamps: np.ndarray, poses: np.ndarray) -> Path:
    """Poses as monoforce's ``lidar_poses.csv``: ``stamp,T00,...,T23`` (3 x 4 row-major) per line."""
    head = "stamp," + ",".join(f"T{r}{c}" for r in range(3) for c in range(4))
    rows = [head]
    for t, T in zip(np.asarray(stamps), np.asarray(poses), strict=True):
        rows.append(",".join([repr(float(t))] + [repr(float(v)) for v in T[:3, :4].ravel()]))
    write_text_atomic(path, "\n".join(rows) + "\n")
    return Path(path)


def read_poses_csv(path: str | Path) -> tuple[np.ndarray, np.ndarray]:
    """Read ``stamp,T00..T23`` lines: stamps (K,) s and poses (K, 4, 4)."""
    data = np.loadtxt(path, delimiter=",", skiprows=1, ndmin=2)
    poses = np.tile(np.eye(4), (len(data), 1, 1))
    poses[:, :3, :4] = data[:, 1:13].reshape(-1, 3, 4)
    return data[:, 0], poses
