"""Benchmark: voting one scan's camera classes into a map as the map grows (issue 14).

``perception.apply_camera_labels`` segments a scan's images and projects the map's points into
them. Here the map is a ground patch in front of one camera (8 x 6 m, 4,800 voxels of 0.1 m) plus
``--far`` copies of it laid out 100 m apart, beyond the camera's reach: the votes are the same at
every size, so any growth of the time is the cost of the map's size. The images' classes come from
a fixed stand-in (the segmenter's own time, ``bench/segmentation.py``, does not depend on the map).
Medians of ``--repeats`` calls, wall ms; the load average is printed.

Usage: ``python bench/camera_labels.py [--far 0 10 40 160] [--repeats 15]``
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

sys.path[:] = [p for p in sys.path if Path(p or ".").resolve() != Path(__file__).resolve().parent]

import numpy as np  # noqa: E402

from perception import (  # noqa: E402
    CameraModel,
    Segmentation,
    TraversabilityAnalyser,
    TravStackError,
    apply_camera_labels,
)


class _Fixed:
    """A stand-in segmenter: half grass, half sand, confidence 0.8."""

    def predict(self, images, *, confidence=True):
        out = []
        for im in images:
            c = np.full(im.shape[:2], 3, np.int16)
            c[:, im.shape[1] // 2 :] = 2
            out.append(Segmentation(class_id=c, confidence=np.full(im.shape[:2], 0.8, np.float32)))
        return out


def _camera() -> CameraModel:
    R = np.array([[0.0, -1.0, 0.0], [0.0, 0.0, -1.0], [1.0, 0.0, 0.0]])  # looking along world +x
    T = np.eye(4)
    T[:3, :3] = R
    T[:3, 3] = -R @ np.array([0.0, 0.0, 1.0])
    K = [[300.0, 0, 343.5], [0, 300.0, 274.5], [0, 0, 1]]
    return CameraModel(width=688, height=550, K=K, T_cam_from_ref=T)


def bench(n_far: int, repeats: int) -> tuple[int, float, int]:
    xy = np.stack(np.meshgrid(np.arange(0, 8, 0.05), np.arange(-3, 3, 0.05)), -1).reshape(-1, 2)
    xy = xy + np.array([0.5, 0.0])
    patches = [
        np.c_[xy + np.array([200.0 + 100.0 * (k // 8), 100.0 * (k % 8)]), np.zeros(len(xy))]
        for k in range(n_far)
    ]
    ana = TraversabilityAnalyser("rover")
    ana.update(np.concatenate([np.c_[xy, np.zeros(len(xy))], *patches]))
    cam, img = _camera(), np.zeros((550, 688, 3), np.uint8)
    changed = len(apply_camera_labels(ana, [img], [cam], segmenter=_Fixed()))  # the first: classes set
    times = []
    for _ in range(repeats):  # the same votes again: the sums grow, no class changes
        t0 = time.perf_counter()
        apply_camera_labels(ana, [img], [cam], segmenter=_Fixed())
        times.append((time.perf_counter() - t0) * 1e3)
    return len(ana), float(np.median(times)), changed


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--far", type=int, nargs="+", default=[0, 10, 40, 160])
    ap.add_argument("--repeats", type=int, default=15)
    args = ap.parse_args(argv)
    print(f"load average {os.getloadavg()[0]:.2f} on {os.cpu_count()} cores")
    base = None
    for n in args.far:
        voxels, ms, changed = bench(n, args.repeats)
        base = base or ms
        print(
            f"  map {voxels:>9,} voxels: apply_camera_labels {ms:7.2f} ms ({ms / base:.2f}x the smallest map); {changed} points took a class"
        )
    print(f"load average {os.getloadavg()[0]:.2f}")


if __name__ == "__main__":
    try:
        sys.exit(main())
    except TravStackError as e:  # a bad name, file or value: the message names it, no traceback
        sys.exit(f"{Path(__file__).name}: error: {e}")
