"""Benchmark of the map's size alone (issue 14: no stage whose time grows with the size of the map).

The same scans of a moving sensor (default ``forest_trail``'s first pass, a scan every 0.2 m) are
fused into maps that already hold N voxels of ground far away (3 km off, flat ground with a gentle
wave, one voxel per column, classed grass, fused by ordinary updates). The scans see none of it, so
every stage does the same work at every N: what still costs more at a larger N follows the size of
the map, not the scan (a copy of a whole array, a pass over every row).

Printed per N: the map's voxels after the scans, and the medians over the scans after the first
``--skip`` (the map's start-up) of the update's wall time and of each stage's, wall ms; then each
N against N = 0 for the total and for every stage that moved by more than 0.3 ms. The sizes are
interleaved within each of ``--repeats`` rounds (the machine's speed drifts), and the medians are
taken over the rounds' per-scan times; the load average is printed (the machine may be shared).

Usage: ``python bench/perception_map_size.py [--sizes 0,500000,1000000,2000000] [--scenario
forest_trail] [--step 0.2] [--scans 30] [--skip 10] [--repeats 3] [--vehicle tall]``
"""

from __future__ import annotations

import argparse
import os
import sys
from itertools import islice
from pathlib import Path

# Run as a script, this file's folder comes first on sys.path and its name would hide the package.
sys.path[:] = [p for p in sys.path if Path(p or ".").resolve() != Path(__file__).resolve().parent]

import numpy as np  # noqa: E402

from perception import TraversabilityAnalyser, TravStackError, retain_freed_memory  # noqa: E402

_GRASS = 3  # RUGD's grass
_FAR_M = 3000.0  # the far ground's corner: no scan of a scenario reaches it
_PIECE = 250_000  # far ground fused per update


def _frames(name: str, step_m: float, n: int) -> list:
    """The first ``n`` scans of the scenario's first pass, one every ``step_m`` along its track."""
    from scenarios import iter_frames, load_scenario

    return list(islice(iter_frames(load_scenario(name).first_pass(spacing_m=step_m), images=False), n))


def far_ground(n: int, voxel_m: float) -> np.ndarray:
    """About ``n`` points of ground far away, one per column of a square; (n, 3) float64 world m."""
    side = max(int(np.sqrt(n)), 1)
    g = (np.arange(side) + 0.5) * voxel_m
    x, y = np.meshgrid(g, g, indexing="ij")
    z = 0.02 * np.sin(x.ravel() / 3.0)
    return np.stack([x.ravel() + _FAR_M, y.ravel() + _FAR_M, z], axis=1)


def _run(frames: list, vehicle: str, size: int) -> tuple[int, list[dict[str, float]]]:
    """Fuse ``size`` voxels of far ground, then the scans; the map's size and per-scan times."""
    ana = TraversabilityAnalyser(vehicle)
    far = far_ground(size, ana.params.voxel_m) if size else np.zeros((0, 3))
    for a in range(0, len(far), _PIECE):
        piece = far[a : a + _PIECE]
        ana.update(piece, class_ids=np.full(len(piece), _GRASS), origin=piece[0] + (0.0, 0.0, 1.5))
    rows = []
    for fr in frames:
        st = ana.update(fr.points, class_ids=fr.class_ids, origin=fr.origin).stats
        rows.append({"total": st.total_ms, **st.timings_ms})
    return len(ana), rows


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument(
        "--sizes", default="0,500000,1000000,2000000", help="voxels of far ground, comma-separated"
    )
    ap.add_argument("--scenario", default="forest_trail")
    ap.add_argument("--step", type=float, default=0.2, help="distance between scans, m (0.2)")
    ap.add_argument("--scans", type=int, default=30)
    ap.add_argument("--skip", type=int, default=10, help="scans left out of the medians (the map's start-up)")
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--vehicle", default="tall")
    args = ap.parse_args(argv)
    try:
        sizes = [int(s) for s in args.sizes.split(",")]
    except ValueError:
        ap.error(f"--sizes must be comma-separated integers, got {args.sizes!r}")
    if not sizes or min(sizes) < 0:
        ap.error("--sizes must name at least one size, each >= 0")
    if 0 not in sizes:
        sizes = [0, *sizes]  # the reference
    if args.repeats < 1 or args.step <= 0 or args.skip < 0 or args.scans <= args.skip:
        ap.error("need --repeats >= 1, --step > 0, --skip >= 0 and --scans > --skip")
    retain_freed_memory()
    try:
        frames = _frames(args.scenario, args.step, args.scans)
        TraversabilityAnalyser(args.vehicle)
    except TravStackError as e:  # an unknown scenario or vehicle, a broken TOML: the message names it
        ap.error(str(e))
    if len(frames) <= args.skip:
        ap.error(f"{args.scenario} gives {len(frames)} scans at --step {args.step}: no more than --skip")
    print(
        f"{args.scenario}: {len(frames)} scans {args.step:g} m apart ({np.mean([len(f) for f in frames]):.0f} "
        f"points each), medians over scans {args.skip + 1}-{len(frames)} of {args.repeats} rounds, "
        f"vehicle {args.vehicle}; load average {os.getloadavg()[0]:.2f}"
    )
    runs: dict[int, list[dict[str, float]]] = {s: [] for s in sizes}
    voxels: dict[int, int] = {}
    for _ in range(args.repeats):
        for size in sizes:
            voxels[size], rows = _run(frames, args.vehicle, size)
            runs[size] += rows[args.skip :]
    keys = list(runs[0][0])  # "total", then the stages in their order
    med = {s: {k: float(np.median([r.get(k, 0.0) for r in runs[s]])) for k in keys} for s in sizes}
    shown = [k for k in keys if max(med[s][k] for s in sizes) >= 0.3]
    print(f"{'far voxels':>10} {'map voxels':>10} " + " ".join(f"{k:>8}" for k in shown))
    for s in sizes:
        print(f"{s:>10,} {voxels[s]:>10,} " + " ".join(f"{med[s][k]:8.2f}" for k in shown))
    base = med[0]
    for s in sizes:
        if s == 0:
            continue
        moved = [k for k in shown if k != "total" and abs(med[s][k] - base[k]) > 0.3]
        parts = (
            ", ".join(f"{k} {base[k]:.2f} -> {med[s][k]:.2f}" for k in moved)
            or "no stage by more than 0.3 ms"
        )
        print(f"  N = {s:,}: total {med[s]['total'] / base['total']:.3f}x ({base['total']:.1f} -> "
              f"{med[s]['total']:.1f} ms); {parts}")  # fmt: skip
    print(f"load average {os.getloadavg()[0]:.2f}")


if __name__ == "__main__":
    main()
