"""Benchmark of a long drive (issue 14: no stage whose time grows with the size of the map).

A sensor drives the whole first pass of a scenario (default ``switchback``: 94 m of track that
winds back past what it mapped) with a scan every ``--step`` m (0.4), each fused with its sensor
origin and true classes, as ``trav run`` fuses them. The map grows to many times the view while
each scan sees about the same amount of new ground, so a stage whose time follows the map instead
of the scan shows up as growth from block to block.

Printed per block of scans (``--blocks``, 8): the map's size at its end, and the medians of points
analysed, new voxels, the update's wall time and each stage's; then the last block against the
second (the first holds the map's start-up) for the total and every stage. Times are medians over
``--repeats`` (>= 3) drives, wall ms; the load average is printed (the machine may be shared).

Usage: ``python bench/perception_drive.py [--scenario switchback] [--step 0.4] [--repeats 3]
[--blocks 8] [--vehicle tall]``
"""

from __future__ import annotations

import argparse
import os
import sys
from itertools import pairwise
from pathlib import Path

# Run as a script, this file's folder comes first on sys.path and its name would hide the package.
sys.path[:] = [p for p in sys.path if Path(p or ".").resolve() != Path(__file__).resolve().parent]

import numpy as np  # noqa: E402

from perception import TraversabilityAnalyser, TravStackError, retain_freed_memory  # noqa: E402


def _frames(name: str, step_m: float) -> list:
    """The scans of the scenario's first pass, one every ``step_m`` along its track."""
    from scenarios import iter_frames, load_scenario

    return list(iter_frames(load_scenario(name).first_pass(spacing_m=step_m), images=False))


def _drive(frames: list, vehicle: str) -> list[dict[str, float]]:
    """One drive into an empty map: per scan the map size after it, its counts and its times."""
    ana = TraversabilityAnalyser(vehicle)
    rows = []
    for fr in frames:
        st = ana.update(
            fr.points, class_ids=fr.class_ids, origin=fr.origin, base_pose=fr.T_world_from_base
        ).stats
        rows.append(dict(st.timings_ms, total=st.total_ms, map=len(ana), analysed=st.analysed, new=st.new))
    return rows


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--scenario", default="switchback")
    ap.add_argument("--step", type=float, default=0.4, help="distance between scans, m (0.4)")
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--blocks", type=int, default=8)
    ap.add_argument("--vehicle", default="tall")
    args = ap.parse_args(argv)
    if args.repeats < 3:
        ap.error("--repeats must be >= 3")
    if args.blocks < 3:
        ap.error("--blocks must be >= 3")
    if args.step <= 0:
        ap.error("--step must be > 0")
    retain_freed_memory()
    try:
        frames = _frames(args.scenario, args.step)
        TraversabilityAnalyser(args.vehicle)
    except TravStackError as e:  # an unknown scenario or vehicle, a broken TOML: the message names it
        ap.error(str(e))
    if len(frames) < 3 * args.blocks:
        ap.error(
            f"{args.scenario} gives {len(frames)} scans at --step {args.step}: too few for {args.blocks} blocks"
        )
    print(f"load average {os.getloadavg()[0]:.2f}; {args.scenario}: {len(frames)} scans {args.step} m apart, "
          f"{np.mean([len(f) for f in frames]):.0f} points each, vehicle {args.vehicle}")  # fmt: skip
    _drive(frames[:3], args.vehicle)  # warm-up (imports, caches)
    drives = [_drive(frames, args.vehicle) for _ in range(args.repeats)]
    stages = [k for k in drives[0][-1] if k not in ("total", "map", "analysed", "new")]
    # per scan, the median over the drives (the counts are the same in every drive)
    per_scan = [
        {k: float(np.median([d[i][k] for d in drives])) for k in drives[0][i]} for i in range(len(frames))
    ]
    edges = np.linspace(0, len(frames), args.blocks + 1).astype(int)
    blocks = []
    head = f"{'scans':>9} {'map':>7} {'analysed':>8} {'new':>5} {'total':>6} | " + " ".join(
        f"{s[:7]:>7}" for s in stages
    )
    print(head)
    for a, b in pairwise(edges):
        part = per_scan[a:b]
        med = {k: float(np.median([r[k] for r in part])) for k in part[0]}
        med["map"] = part[-1]["map"]
        blocks.append(med)
        print(f"{a:4d}-{b - 1:4d} {int(med['map']):7d} {med['analysed']:8.0f} {med['new']:5.0f} {med['total']:6.1f} | "
              + " ".join(f"{med[s]:7.1f}" for s in stages))  # fmt: skip
    first, last = blocks[1], blocks[-1]
    ratios = " ".join(f"{s}={last[s] / first[s]:.2f}" for s in stages if first[s] >= 0.5)
    print(f"last block / second: map {last['map'] / first['map']:.2f}x, analysed {last['analysed'] / first['analysed']:.2f}x, "
          f"total {last['total'] / first['total']:.2f}x; stages {ratios}")  # fmt: skip
    print(f"load average after {os.getloadavg()[0]:.2f}")


if __name__ == "__main__":
    try:
        sys.exit(main())
    except TravStackError as e:  # a bad name, file or value: the message names it, no traceback
        sys.exit(f"{Path(__file__).name}: error: {e}")
