"""Benchmark: how soon ``planner.plan`` has a first valid path on 400 x 400 grids, and its whole time.

The 5 synthetic grids and far queries of ``bench/planner_grids.py`` (400 x 400 cells of 0.2 m), each
planned cold (``planner.clear_caches()`` first: the footprint masks and the grid reference are built
anew) with the default settings (BIT* with a 1 s limit, stopped at its first path) for the centre
point and for the rover's body, and once more warm (the masks memoised, as a runner's second plan on
a grid). Reports ``statistics["first_path_time_s"]`` (from the call to the grid optimum's polyline
checked valid: a valid path), its CPU time ``first_path_cpu_s`` (the process's, less sensitive to a
loaded machine) and ``total_time_s`` (the whole call, without the speed profile); every returned path
is checked exactly. Target (issue 14): the first valid path <= 0.2 s.

    python bench/planner_first.py [--grids 5] [--seeds 3]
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

from perception import TravStackError, load_vehicle  # noqa: E402
from planner import (  # noqa: E402
    CellCosts,
    Footprint,
    clear_caches,
    footprint_masks,
    grid_optimum,
    obstacle_cells,
    plan,
    random_cost_grid,
)

VEHICLE = "rover"


def _query(grid, seed: int, body: Footprint) -> tuple[np.ndarray, np.ndarray]:
    """As bench/planner_grids.py: two free cell centres >= 250 cells apart, connected (here for the
    body too: where it fits at some heading)."""
    rng = np.random.default_rng(1000 + seed)
    masks = footprint_masks(obstacle_cells(grid), body, grid.resolution_m)
    sub = masks.subcells
    fits = masks.grid()[sub // 2 :: sub, sub // 2 :: sub] != masks.full  # at the cell centres
    free = np.argwhere(np.isfinite(grid.cost) & fits)
    while True:
        a, b = free[rng.integers(len(free))], free[rng.integers(len(free))]
        if np.hypot(*(a - b)) > 250:
            s, g = grid.index_to_world([a[0], b[0]], [a[1], b[1]])
            if grid_optimum(grid, s, g, connectivity=8, footprint=masks).found:
                return s, g


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--grids", type=int, default=5)
    ap.add_argument("--seeds", type=int, default=3)
    args = ap.parse_args()
    runs: dict[str, list[tuple[float, ...]]] = {"point": [], "body, cold": [], "body, warm": []}
    body = Footprint.of(load_vehicle(VEHICLE))
    for gi in range(args.grids):
        grid = random_cost_grid((400, 400), seed=gi)
        s, g = _query(grid, gi, body)
        for seed in range(1, args.seeds + 1):
            for case in runs:
                clear_caches()  # cold: the masks and the grid reference are built in the call
                if case == "body, warm":  # ... except the masks
                    footprint_masks(obstacle_cells(grid), body, grid.resolution_m)
                fp = "point" if case == "point" else "vehicle"
                p = plan(grid, s, g, vehicle=VEHICLE, seed=seed, with_profile=False, footprint=fp)
                assert p.ok, p.reason
                masks = None
                if fp == "vehicle":
                    masks = footprint_masks(obstacle_cells(grid), body, grid.resolution_m)
                uv = grid.world_to_units(p.poses[:, :2])
                assert CellCosts(grid.cost, footprint=masks).polyline(uv)[1], (
                    "the plan breaks the exact checks"
                )
                st = p.statistics
                # the masks' build in this call (warm: memoised, their build_time_s is the earlier build's)
                build = st["footprint"]["build_time_s"] if case == "body, cold" else 0.0
                runs[case].append(
                    (st["first_path_time_s"], st["total_time_s"], build, st["first_path_cpu_s"])
                )
                print(
                    f"grid {gi} seed {seed} {case:10s}: first path {st['first_path_time_s']:.3f} s "
                    f"(CPU {st['first_path_cpu_s']:.3f}) "
                    f"(masks {build:.3f}, grid optimum {st['bound_time_s']:.3f}, its post-processing "
                    f"{st['reference_time_s']:.3f}), whole plan {st['total_time_s']:.3f} s, from {st['source']}",
                    flush=True,
                )
    med = statistics.median
    print()
    for case, rows in runs.items():
        print(
            f"{case:10s}: first valid path median {med(r[0] for r in rows):.3f} s (max {max(r[0] for r in rows):.3f};"
            f" target <= 0.2; CPU {med(r[3] for r in rows):.3f} s), whole plan median {med(r[1] for r in rows):.3f} s,"
            f" masks {med(r[2] for r in rows):.3f} s"
        )
    print(f"load average: {' '.join(f'{v:.2f}' for v in os.getloadavg())}")


if __name__ == "__main__":
    try:
        sys.exit(main())
    except TravStackError as e:  # a bad name, file or value: the message names it, no traceback
        sys.exit(f"{Path(__file__).name}: error: {e}")
