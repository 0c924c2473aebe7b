"""A map that persists (issue 15): save / load time and size of a map, and the check that fusing
through a saved map gives the cloud of one run.

Run: ``python bench/mapfile.py [--scenario forest_trail] [--vehicle rover] [--repeats 5]``.

The scenario's scans (all passes, the simulator's classes) are fused in one run; then the first half
is fused, the map saved and loaded, and the second half fused into the loaded map. Prints the map's
rows and size, the median save and load times (and their ratio to the median time of one scan's
update), whether the two clouds are bit for bit the same, and the load average.
"""

from __future__ import annotations

import argparse
import os
import statistics
import sys
import tempfile
import time
from pathlib import Path

# Run as a script, this file's folder comes first on sys.path and its name would hide the package.
sys.path[:] = [p for p in sys.path if Path(p or ".").resolve() != Path(__file__).resolve().parent]

import numpy as np  # noqa: E402

from perception import TraversabilityAnalyser, TravStackError, fuse_frames  # noqa: E402
from scenarios import iter_frames, load_scenario  # noqa: E402


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenario", default="forest_trail")
    ap.add_argument("--vehicle", help="default: the scenario's first")
    ap.add_argument("--repeats", type=int, default=5)
    args = ap.parse_args()
    print(f"load average at start: {os.getloadavg()[0]:.2f} (1 min)")
    sc = load_scenario(args.scenario)
    veh = sc.vehicle(args.vehicle)
    params = sc.stack_params().analysis
    frames = list(iter_frames(sc, images=False))
    half = len(frames) // 2

    one = TraversabilityAnalyser(veh, params)
    update_ms = [r.stats.total_ms for _, r in fuse_frames(one, frames, classes="truth")]
    first = TraversabilityAnalyser(veh, params)
    for _ in fuse_frames(first, frames[:half], classes="truth"):
        pass
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "map.npz"
        save_ms, load_ms = [], []
        for _ in range(args.repeats):
            t = time.perf_counter()
            first.save(path)
            save_ms.append((time.perf_counter() - t) * 1e3)
            t = time.perf_counter()
            loaded = TraversabilityAnalyser.load(path)
            load_ms.append((time.perf_counter() - t) * 1e3)
        size = path.stat().st_size
    for _ in fuse_frames(loaded, frames[half:], classes="truth"):
        pass
    a, b = one.cloud.arrays(), loaded.cloud.arrays()
    same = all(np.array_equal(a[k], b[k], equal_nan=True) for k in a)
    upd = statistics.median(update_ms)
    print(
        f"{sc.name}/{veh.name}: {len(frames)} scans; map after {half}: {len(first)} rows, {size / 1e6:.1f} MB; "
        f"save {statistics.median(save_ms):.0f} ms, load {statistics.median(load_ms):.0f} ms (medians of "
        f"{args.repeats}; one scan's update: median {upd:.0f} ms, save/update {statistics.median(save_ms) / upd:.2f})"
    )
    print(f"fused through the saved map == one run, bit for bit: {same} ({len(one)} rows)")
    print(f"load average at end: {os.getloadavg()[0]:.2f} (1 min)")


if __name__ == "__main__":
    try:
        sys.exit(main())
    except TravStackError as e:  # a bad name, file or value: the message names it, no traceback
        sys.exit(f"{Path(__file__).name}: error: {e}")
