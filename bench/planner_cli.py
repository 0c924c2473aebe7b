"""Benchmark: ``trav plan --time 1`` end to end (process start to exit) for paths of about 100 m.

The street maps of ../shared/data/movingai (Berlin_0_256, Boston_0_256: 256 x 256 cells of 1 m,
blocked cells lethal) are written as cost grids (``costmap.save_grid``) into ``--work``; the queries
are the scenario lines whose optimal length is closest to ``--length`` m (``--per-map`` of them per
map). Each query runs ``--repeats`` times as a fresh ``trav plan`` process (the rover, its body
checked, seed 1). Prints per run the wall time and the plan's own timings (PLAN.json statistics),
then the medians: wall, plan() total, the speed profile per 100 m of path, the time before plan()
starts (process start, imports, reading the grid) and the machine load. Targets (issue 14): wall <=
1.5 s, profile <= 0.3 s per 100 m.

    python bench/planner_cli.py [--repeats 3] [--per-map 3] [--length 100] [--work build/bench_cli]
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import time
from pathlib import Path

# bench/ holds scripts named like packages (bench/perception.py): keep them from shadowing the packages
sys.path[:] = [p for p in sys.path if os.path.abspath(p or ".") != os.path.dirname(os.path.abspath(__file__))]

import numpy as np  # noqa: E402

from costmap import save_grid  # noqa: E402
from perception import TravStackError  # noqa: E402
from planner import read_movingai_map, read_movingai_scenarios  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
MAPS = ("Berlin_0_256", "Boston_0_256")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--per-map", type=int, default=3)
    ap.add_argument("--length", type=float, default=100.0)
    ap.add_argument("--time", type=float, default=1.0)
    ap.add_argument("--data", type=Path, default=ROOT.parent / "shared" / "data")
    ap.add_argument("--work", type=Path, default=ROOT / "build" / "bench_cli")
    args = ap.parse_args()
    args.work.mkdir(parents=True, exist_ok=True)
    trav = Path(sys.executable).with_name("trav")
    rows = []
    for name in MAPS:
        path = args.data / "movingai" / f"{name}.map"
        grid_file = save_grid(args.work / f"{name}.npz", read_movingai_map(path))
        queries = read_movingai_scenarios(path.with_name(path.name + ".scen"))
        lengths = np.array([q.optimal_length_m for q in queries])
        for i in np.argsort(np.abs(lengths - args.length), kind="stable")[: args.per_map]:
            q = queries[int(i)]
            out = args.work / f"{name}_{i}.json"
            cmd = [
                str(trav),
                "plan",
                str(grid_file),
                "--vehicle",
                "rover",
                "--time",
                str(args.time),
                "--seed",
                "1",
                "-o",
                str(out),
                "--start=" + ",".join(f"{v:g}" for v in q.start_xy_m),
                "--goal=" + ",".join(f"{v:g}" for v in q.goal_xy_m),
            ]
            for _ in range(args.repeats):
                tick = time.perf_counter()
                proc = subprocess.run(cmd, capture_output=True, text=True, check=False)
                wall = time.perf_counter() - tick
                if proc.returncode != 0:
                    print(f"{name} #{i}: exit {proc.returncode}: {proc.stdout.strip()} {proc.stderr.strip()}")
                    continue
                d = json.loads(out.read_text())
                st = d["statistics"]
                per100 = st["profile_time_s"] / (d["length_m"] / 100.0)
                rows.append((wall, st["total_time_s"], per100, wall - st["total_time_s"]))
                print(
                    f"{name} #{i:4d} ({q.optimal_length_m:6.1f} m optimal 8-connected): wall {wall:.2f} s, "
                    f"plan() {st['total_time_s']:.2f} s (masks {st['footprint']['build_time_s']:.2f}, "
                    f"reference {st['bound_time_s'] + st.get('reference_time_s', 0.0):.2f}, "
                    f"OMPL {st['solve_time_s']:.2f}, OMPL's path post-processed {st.get('simplify_time_s', 0.0):.2f}, "
                    f"profile {st['profile_time_s']:.2f}: {per100:.2f} per 100 m), {d['length_m']:.1f} m, "
                    f"from {st['source']}",
                    flush=True,
                )
    med = statistics.median
    print(
        f"\nmedians over {len(rows)} runs: wall {med(r[0] for r in rows):.2f} s (target <= 1.5), "
        f"plan() {med(r[1] for r in rows):.2f} s, profile {med(r[2] for r in rows):.3f} s per 100 m "
        f"(target <= 0.3), outside plan() (process start, imports, grid, PLAN.json) {med(r[3] for r in rows):.2f} s"
    )
    print(f"load average: {' '.join(f'{v:.2f}' for v in os.getloadavg())}")


if __name__ == "__main__":
    try:
        sys.exit(main())
    except TravStackError as e:  # a bad name, file or value: the message names it, no traceback
        sys.exit(f"{Path(__file__).name}: error: {e}")
