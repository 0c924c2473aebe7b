"""Bit-for-bit check of the traversability analysis: a fixed set of updates on real scans, every
field of the analysed cloud after each, saved once and compared with a later run.

Use it around an optimisation that must not change results: run ``--save ref.npz`` on the code
before, ``--compare ref.npz`` on the code after (or check the old commit out into another folder
and run both from there). Every :class:`perception.AnalysedCloud` field and the rows each update
analysed must be equal (``np.array_equal``, NaN equal to NaN); the script prints the largest
difference of each field that is not and exits with status 1.

The updates (vehicle ``tall``, default ``AnalysisParams``):

- each of the five monoforce scans (lidar frame, origin 0): the scan into an empty database, then
  twice again shifted by seeded Gaussian jitter of 2 cm and a drift of 0.3 m along x (re-scans that
  re-analyse parts of the map), each with its sensor origin;
- the SemanticKITTI frames: ``spvnas_000000`` alone, and frames 0-2 of ``seq00`` fused in turn at
  their ground-truth poses (world frame, origin the lidar's position);
- ``--sim N`` (default 6): the first N scans of the ``forest_trail`` scenario's first pass with its
  class ids (class votes, permeable vegetation, the ray evidence of a moving sensor).

Usage: ``python bench/perception_equal.py --save ref.npz`` / ``--compare ref.npz``
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

# Run as a script, this file's folder comes first on sys.path and its name would hide the package.
sys.path[:] = [p for p in sys.path if Path(p or ".").resolve() != Path(__file__).resolve().parent]

import numpy as np  # noqa: E402

from perception import FIELDS, AnalysisParams, TraversabilityAnalyser, TravStackError  # noqa: E402
from perception.io import read_cloud  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
DATA = Path(os.environ.get("TRAV_SHARED_DATA", ROOT.parent / "shared" / "data"))


def _runs(sim_scans: int):
    """(name, [(points, origin, class_ids or None), ...]) of every sequence."""
    rng = np.random.default_rng(0)
    for path in sorted((DATA / "monoforce").glob("*/clouds/*.npz")):
        pts = read_cloud(path)
        seq = [(pts, np.zeros(3), None)]
        for k in (1, 2):
            shift = rng.normal(0.0, 0.02, 3) + np.array([0.3 * (k - 1), 0.0, 0.0])
            seq.append((pts + shift, shift, None))
        yield path.parts[-3], seq
    from scenarios import read_semantickitti, read_semantickitti_poses

    kitti = DATA / "semantickitti"
    pts, _ = read_semantickitti(kitti / "spvnas_000000" / "000000.bin")
    yield "kitti_spvnas", [(pts, np.zeros(3), None)]
    poses = read_semantickitti_poses(kitti / "seq00")
    seq = []
    for i, scan in enumerate(sorted((kitti / "seq00" / "velodyne").glob("*.bin"))):
        pts, _ = read_semantickitti(scan)
        t = poses[i]
        seq.append((pts @ t[:3, :3].T + t[:3, 3], t[:3, 3].copy(), None))
    yield "kitti_seq00", seq
    if sim_scans > 0:
        from scenarios import iter_frames, load_scenario

        frames = []
        for fr in iter_frames(load_scenario("forest_trail"), images=False):
            frames.append((fr.points, fr.origin, fr.class_ids))
            if len(frames) == sim_scans:
                break
        yield "forest_trail", frames


def collect(sim_scans: int) -> dict[str, np.ndarray]:
    """Every field after every update, keyed ``run/update/field``."""
    out: dict[str, np.ndarray] = {}
    for name, seq in _runs(sim_scans):
        ana = TraversabilityAnalyser("tall", AnalysisParams(voxel_m=0.1))
        t0 = time.perf_counter()
        for u, (pts, origin, ids) in enumerate(seq):
            res = ana.update(pts, origin=origin, class_ids=ids)
            cloud = ana.cloud
            for field in FIELDS:
                out[f"{name}/{u}/{field}"] = getattr(cloud, field)
            out[f"{name}/{u}/analysed"] = res.analysed
        print(f"  {name}: {len(seq)} updates, {len(ana)} voxels, {(time.perf_counter() - t0) * 1e3:.0f} ms")
    return out


def _max_diff(a: np.ndarray, b: np.ndarray) -> str:
    if a.shape != b.shape:
        return f"shape {a.shape} vs {b.shape}"
    if a.dtype.kind == "f":
        nan_diff = int(np.count_nonzero(np.isnan(a) != np.isnan(b)))
        both = np.isfinite(a) & np.isfinite(b)
        d = float(np.max(np.abs(a[both].astype(np.float64) - b[both]))) if both.any() else 0.0
        differ = int(np.count_nonzero(both & (a != b)))  # NaN against NaN is equal here
        return f"max |diff| {d:.3g}, {nan_diff} NaN mismatches, {differ} finite values differ"
    return f"{int(np.count_nonzero(a != b))} of {a.size} differ"


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    group = ap.add_mutually_exclusive_group(required=True)
    group.add_argument("--save", type=Path, help="write the reference NPZ")
    group.add_argument("--compare", type=Path, help="compare with a reference NPZ")
    ap.add_argument("--sim", type=int, default=6, help="forest_trail scans (0: none)")
    args = ap.parse_args(argv)
    got = collect(args.sim)
    if args.save:
        np.savez_compressed(args.save, **{k.replace("/", "|"): v for k, v in got.items()})
        print(f"saved {len(got)} arrays to {args.save}")
        return 0
    with np.load(args.compare) as f:
        ref = {k.replace("|", "/"): f[k] for k in f.files}
    bad = sorted(set(ref) ^ set(got))
    for k in bad:
        print(f"  {k}: only in {'the reference' if k in ref else 'this run'}")
    n_equal = 0
    for k in sorted(set(ref) & set(got)):
        if np.array_equal(ref[k], got[k], equal_nan=ref[k].dtype.kind == "f"):
            n_equal += 1
        else:
            bad.append(k)
            print(f"  {k}: {_max_diff(got[k], ref[k])}")
    print(f"{n_equal} of {len(ref)} arrays equal" + ("" if bad else ": bit for bit"))
    return 1 if bad else 0


if __name__ == "__main__":
    try:
        sys.exit(main())
    except TravStackError as e:  # a bad name, file or value: the message names it, no traceback
        sys.exit(f"{Path(__file__).name}: error: {e}")
