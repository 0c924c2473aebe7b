"""Benchmark: plan length / the file's optimal 8-connected length on the MovingAI maps.

Maps in ../shared/data/movingai (blocked cells lethal, free cells cost 1, 1 m cells); scenario
queries spread evenly over each file (all buckets), BIT* with a 1 s budget, the centre point
planned (footprint="point": the file's optimum is a point's). Target: median ratio
<= 1.0 over >= 50 queries, and no plan crosses a blocked cell -- checked exactly (cell traversal)
and independently on 1 cm samples.

    python bench/planner_movingai.py [--time 1.0] [--per-map 20] [--data ../shared/data]
"""

from __future__ import annotations

import argparse
import os
import statistics
import sys
from pathlib import Path

# bench/ holds scripts named like packages (bench/perception.py): keep them from shadowing the packages
sys.path[:] = [p for p in sys.path if os.path.abspath(p or ".") != os.path.dirname(os.path.abspath(__file__))]

import numpy as np  # noqa: E402

from perception import TravStackError  # noqa: E402
from planner import CellCosts, plan, read_movingai_map, read_movingai_scenarios  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]


def _crosses_blocked(costs: CellCosts, xy: np.ndarray) -> bool:
    if not costs.polyline(xy)[1]:
        return True
    d = np.diff(xy, axis=0)
    n = np.maximum(2, np.ceil(np.hypot(*d.T) / 0.01).astype(int))
    return any(
        not costs.point_valid(a + np.linspace(0, 1, k)[:, None] * step).all()
        for a, step, k in zip(xy[:-1], d, n, strict=True)
    )


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--time", type=float, default=1.0)
    ap.add_argument("--per-map", type=int, default=20)
    ap.add_argument("--data", type=Path, default=ROOT.parent / "shared" / "data")
    args = ap.parse_args()
    folder = args.data / "movingai"
    ratios, crossings, failures = [], 0, 0
    for map_path in sorted(folder.glob("*.map")):
        grid = read_movingai_map(map_path)
        costs = CellCosts(grid.cost)
        queries = read_movingai_scenarios(map_path.with_name(map_path.name + ".scen"))
        picks = np.linspace(0, len(queries) - 1, args.per_map).round().astype(int)
        for i in picks:
            q = queries[i]
            p = plan(
                grid,
                q.start_xy_m,
                q.goal_xy_m,
                vehicle="rover",
                time_limit_s=args.time,
                seed=1 + int(i),
                with_profile=False,
                footprint="point",  # the reference optimum is a point's: compare like with like
            )
            if not p.ok:
                failures += 1
                ratios.append(float("inf"))
                print(f"{map_path.name} #{i} bucket {q.bucket}: {p.status.value} ({p.reason})")
                continue
            bad = _crosses_blocked(costs, p.poses[:, :2])
            crossings += bad
            ratios.append(p.length_m / q.optimal_length_m)
            print(
                f"{map_path.name:18s} #{i:4d} bucket {q.bucket:3d}: length {p.length_m:8.2f}  "
                f"optimal8 {q.optimal_length_m:8.2f}  ratio {ratios[-1]:.4f}{'  CROSSES A BLOCKED CELL' if bad else ''}",
                flush=True,
            )
    print(f"\nqueries: {len(ratios)}   no path: {failures}   crossing a blocked cell: {crossings}")
    print(f"median length / optimal 8-connected: {statistics.median(ratios):.4f}  (target <= 1.0)")
    finite = [r for r in ratios if np.isfinite(r)]
    print(
        f"mean {np.mean(finite):.4f}, max {max(finite):.4f}, share <= 1.0: {np.mean(np.array(finite) <= 1.0):.2f}"
    )
    print(f"load average: {' '.join(f'{v:.2f}' for v in os.getloadavg())}")


if __name__ == "__main__":
    try:
        sys.exit(main())
    except TravStackError as e:  # a bad name, file or value: the message names it, no traceback
        sys.exit(f"{Path(__file__).name}: error: {e}")
