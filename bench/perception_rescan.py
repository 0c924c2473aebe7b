"""Benchmark of a noisy re-scan (issue 14): a mapped area scanned again from the same poses.

For each scenario (default ``forest_trail``, ``grass_slope``, ``rubble_field``): the first
``--poses`` (6) scans of its first pass are fused in turn, as ``trav run`` fuses them (the true
classes, the sensor origin, the base pose and footprint); that is the map. Then ``--rounds`` (3)
times, the same poses are ray-cast again with fresh noise (the scenario's LiDAR, 1 cm range noise
on its OS1-64; its dropouts and outliers too, all drawn anew) and fused in turn.

Reported per scenario: the very first scan's points analysed and time (the scan into an empty
database), and for the re-scans the medians of new voxels, points analysed and time, as ratios to
that first scan (targets: points analysed <= 0.3, time <= 0.4), plus the first re-scan alone. Times
are wall ms (CPU ms beside), medians over ``--repeats`` (>= 3) runs of the whole sequence; the load
average is printed (the machine may be shared).

Usage: ``python bench/perception_rescan.py [--scenarios forest_trail grass_slope rubble_field]
[--poses 6] [--rounds 3] [--repeats 3] [--tolerance M]`` (``--tolerance`` overrides
``AnalysisParams.noise_tolerance_m``).
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from dataclasses import replace
from pathlib import Path

# Run as a script, this file's folder comes first on sys.path and its name would hide the package.
sys.path[:] = [p for p in sys.path if Path(p or ".").resolve() != Path(__file__).resolve().parent]

import numpy as np  # noqa: E402

from perception import TraversabilityAnalyser, TravStackError, retain_freed_memory  # noqa: E402


def _scans(name: str, poses: int, rounds: int):
    """The scenario and ``rounds + 1`` lists of update arguments (the map, then the re-scans)."""
    from scenarios import iter_frames, load_scenario
    from scenarios.sim import simulate_scan

    sc = load_scenario(name)
    frames = []
    for fr in iter_frames(sc, images=False):
        if fr.pass_index != 0 or len(frames) == poses:
            break
        frames.append(fr)
    world, spec = sc.build_world(0), sc.rig.lidar
    out = [[_args(fr.points, fr.class_ids, fr.origin, fr) for fr in frames]]
    for r in range(rounds):
        row = []
        for i, fr in enumerate(frames):
            rng = np.random.default_rng([sc.seed, 9041, r, i])  # fresh noise, the same pose
            scan = simulate_scan(world, spec, fr.T_world_from_sensor, rng, stamp=fr.stamp_s)
            row.append(_args(scan.points, scan.labels, scan.origin, fr))
        out.append(row)
    return sc, out


def _args(points, labels, origin, fr) -> dict:
    return {
        "points": points,
        "class_ids": labels,
        "origin": origin,
        "base_pose": fr.T_world_from_base,
        "footprint_m": fr.footprint_m,
    }


def bench(name: str, poses: int, rounds: int, repeats: int, tolerance: float | None) -> dict[str, float]:
    sc, seqs = _scans(name, poses, rounds)
    vehicle, params = sc.vehicle(), sc.stack_params().analysis
    params = params if tolerance is None else replace(params, noise_tolerance_m=tolerance)
    n_pts = np.mean([len(a["points"]) for a in seqs[0]])
    print(
        f"{name}: vehicle {vehicle.name}, {len(seqs[0])} poses x (1 + {rounds}) scans, {n_pts:.0f} points each, "
        f"{sc.rig.lidar.name} ({sc.rig.lidar.range_noise_m * 100:.1f} cm range noise); noise_tolerance_m {params.noise_tolerance_m}"
    )
    first_ms, first_cpu, rescan_ms, rescan_cpu, first_rescan_ms = [], [], [], [], []
    for _ in range(repeats):
        ana = TraversabilityAnalyser(vehicle, params)
        stats = []
        for seq in seqs:
            for a in seq:
                c0 = time.process_time()
                res = ana.update(
                    a["points"],
                    class_ids=a["class_ids"],
                    origin=a["origin"],
                    base_pose=a["base_pose"],
                    footprint_m=a["footprint_m"],
                )
                stats.append((res.stats, (time.process_time() - c0) * 1e3))
        first, rest = stats[0], stats[len(seqs[0]) :]
        first_ms.append(first[0].total_ms)
        first_cpu.append(first[1])
        rescan_ms.append(np.median([s.total_ms for s, _ in rest]))
        rescan_cpu.append(np.median([c for _, c in rest]))
        first_rescan_ms.append(rest[0][0].total_ms)
    f = first[0]
    keys = ("new", "changed", "analysed", "voxels", "noise")
    med = {k: float(np.median([getattr(s, k) for s, _ in rest])) for k in keys}
    t1, tr = float(np.median(first_ms)), float(np.median(rescan_ms))
    ra, rt = med["analysed"] / max(f.analysed, 1), tr / t1
    rc = float(np.median(rescan_cpu) / np.median(first_cpu))
    print(
        f"  first scan: {f.voxels} voxels, {f.analysed} analysed, {t1:.1f} ms (cpu {np.median(first_cpu):.1f})"
    )
    print(
        f"  re-scans (median of {len(rest)}): {med['voxels']:.0f} voxels, {med['new']:.0f} new "
        f"({100 * med['new'] / max(med['voxels'], 1):.1f} %), {med['noise']:.0f} left out as noise, {med['changed']:.0f} changed, {med['analysed']:.0f} "
        f"analysed, {tr:.1f} ms (cpu {np.median(rescan_cpu):.1f}); the first re-scan: {rest[0][0].new} new, "
        f"{rest[0][0].analysed} analysed, {np.median(first_rescan_ms):.1f} ms"
    )
    print(
        f"  -> analysed {ra:.3f} of the first scan's (<= 0.3: {'met' if ra <= 0.3 else 'NOT met'}), "
        f"time {rt:.3f} (cpu {rc:.3f}; <= 0.4: {'met' if rt <= 0.4 else 'NOT met'}); database {len(ana)} voxels"
    )
    return {"analysed": ra, "time": rt, "cpu": rc}


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--scenarios", nargs="+", default=["forest_trail", "grass_slope", "rubble_field"])
    ap.add_argument("--poses", type=int, default=6)
    ap.add_argument("--rounds", type=int, default=3, help="re-scans of every pose (3)")
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--tolerance", type=float, help="AnalysisParams.noise_tolerance_m (the scenario's)")
    args = ap.parse_args(argv)
    if args.repeats < 3:
        ap.error("--repeats must be >= 3")
    retain_freed_memory()
    print(f"load average {os.getloadavg()[0]:.2f} on {os.cpu_count()} cores")
    for name in args.scenarios:
        bench(name, args.poses, args.rounds, args.repeats, args.tolerance)
    print(f"load average {os.getloadavg()[0]:.2f}")


if __name__ == "__main__":
    try:
        sys.exit(main())
    except TravStackError as e:  # a bad name, file or value: the message names it, no traceback
        sys.exit(f"{Path(__file__).name}: error: {e}")
