"""Benchmark: plan cost / exact 32-connected grid optimum on 400 x 400 synthetic cost grids.

5 grids (planner.random_cost_grid, seeds 0-4, 0.2 m cells) x 5 OMPL seeds, BIT* with a 1 s budget;
one far start/goal pair per grid, the centre point planned (footprint="point": the optimum is a
point's). Target: median ratio <= 1.05. Every plan is checked exactly for validity.
Prints one line per run, then the medians and the machine load.

    python bench/planner_grids.py [--time 1.0] [--planner bitstar] [--grids 5] [--seeds 5]
"""

from __future__ import annotations

import argparse
import os
import statistics
import sys
import time
from pathlib import Path

# bench/ holds scripts named like packages (bench/perception.py): keep them from shadowing the packages
sys.path[:] = [p for p in sys.path if os.path.abspath(p or ".") != os.path.dirname(os.path.abspath(__file__))]

import numpy as np  # noqa: E402

from perception import TravStackError  # noqa: E402
from planner import CellCosts, clear_caches, grid_optimum, plan, random_cost_grid  # noqa: E402


def _query(grid, seed: int) -> tuple[np.ndarray, np.ndarray]:
    """Two free cell centres at least 250 cells apart, connected on the grid."""
    rng = np.random.default_rng(1000 + seed)
    free = np.argwhere(np.isfinite(grid.cost))
    while True:
        a, b = free[rng.integers(len(free))], free[rng.integers(len(free))]
        if np.hypot(*(a - b)) > 250:
            s, g = grid.index_to_world([a[0], b[0]], [a[1], b[1]])
            ref = grid_optimum(grid, s, g, connectivity=8)
            if ref.found:
                return s, g


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--time", type=float, default=1.0)
    ap.add_argument("--planner", default="bitstar")
    ap.add_argument("--grids", type=int, default=5)
    ap.add_argument("--seeds", type=int, default=5)
    args = ap.parse_args()
    ratios, totals, solves, simplify, bounds, raw = [], [], [], [], [], []
    for gi in range(args.grids):
        grid = random_cost_grid((400, 400), seed=gi)
        s, g = _query(grid, gi)
        tick = time.perf_counter()
        ref = grid_optimum(grid, s, g, connectivity=32)
        ref_s = time.perf_counter() - tick
        costs = CellCosts(grid.cost)
        for seed in range(1, args.seeds + 1):
            clear_caches()  # each seed plans cold (the grid optimum is memoised per query)
            p = plan(
                grid,
                s,
                g,
                vehicle="rover",
                time_limit_s=args.time,
                planner=args.planner,
                seed=seed,
                with_profile=False,
                footprint="point",  # the reference optimum is a point's: compare like with like
            )
            if not p.ok:
                print(f"grid {gi} seed {seed}: {p.status.value} ({p.reason})")
                ratios.append(float("inf"))
                continue
            uv = grid.world_to_units(p.poses[:, :2])
            exact_cost, valid = costs.polyline(uv)
            assert valid, "plan crosses an invalid cell"
            assert abs(exact_cost * grid.resolution_m - p.cost) <= 1e-6 * p.cost
            st = p.statistics
            ratios.append(p.cost / ref.cost)
            raw.append(st["raw_cost"] / ref.cost)
            totals.append(st["total_time_s"])
            solves.append(st["solve_time_s"])
            simplify.append(st["simplify_time_s"])
            bounds.append(st.get("bound_time_s", 0.0))
            print(
                f"grid {gi} seed {seed}: cost {p.cost:8.2f}  optimum32 {ref.cost:8.2f}  ratio {ratios[-1]:.4f}"
                f"  (BIT* alone {raw[-1]:.4f})  total {st['total_time_s']:.2f} s  [ref {ref_s:.2f} s]",
                flush=True,
            )
    med = statistics.median
    print(f"\nmedian ratio plan / 32-connected optimum: {med(ratios):.4f}  (target <= 1.05)")
    print(f"median ratio before post-processing:      {med(raw):.4f}")
    print(f"max ratio: {max(ratios):.4f}   runs: {len(ratios)}")
    print(
        f"median times: bound {med(bounds):.3f} s, OMPL {med(solves):.3f} s, "
        f"post-processing {med(simplify):.3f} s, total {med(totals):.3f} s"
    )
    print(f"load average: {' '.join(f'{v:.2f}' for v in os.getloadavg())}")


if __name__ == "__main__":
    try:
        sys.exit(main())
    except TravStackError as e:  # a bad name, file or value: the message names it, no traceback
        sys.exit(f"{Path(__file__).name}: error: {e}")
