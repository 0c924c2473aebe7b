"""Benchmark: the oriented footprint's masks (K, S, bounds, memory, build time) and plan time with
``footprint="vehicle"`` against ``footprint="point"``.

Masks: the four presets on 400 x 400 synthetic grids (``planner.random_cost_grid``, 8 % obstacle
blobs about 1.2 m wide, like the 6-9 % obstacle cells of the real-data grids) at 0.2 m and 0.1 m
cells; each build is timed afresh (no memoisation), cars with the curve sagitta as ``plan()`` builds
them; medians of ``--runs`` builds.

Plans: ``--grids`` 400 x 400 grids at 0.2 m, one far start/goal pair per grid where the body can
stand at every heading and the goal is not walled off for it; rover and tall (BIT*, ``--time``) and
forklift (BIT*, 3 x ``--time``), ``--seeds`` seeds each, both footprints. The masks are built once
per grid and vehicle (memoised), so the plan times exclude the build (reported above); medians over
the runs, the cost ratio over the runs where both footprints found a path.

    python bench/planner_footprint.py [--runs 5] [--grids 3] [--seeds 5] [--time 1.0] [--no-plans]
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
from scipy import ndimage  # noqa: E402

from perception import TravStackError, load_vehicle  # noqa: E402
from planner import (  # noqa: E402
    Footprint,
    FootprintMasks,
    clear_caches,
    footprint_masks,
    obstacle_cells,
    plan,
    random_cost_grid,
)
from planner._ompl import CURVE_SAGITTA  # noqa: E402

PRESETS = ("rover", "tall", "tractor", "forklift")
OBSTACLES = 0.08  # share of obstacle cells
BLOB_M = 1.2  # obstacle blob size, m


def _grid(res: float, seed: int):
    return random_cost_grid(
        (400, 400), seed=seed, resolution_m=res, obstacle_fraction=OBSTACLES, obstacle_size_cells=BLOB_M / res
    )


def bench_masks(runs: int) -> None:
    print(
        "masks: preset, cell m, K, bin deg, e m, S, res/S m, memory MB (flat + planes), build s (median of runs,"
        " min-max; CPU s median)"
    )
    for res in (0.2, 0.1):
        obs = obstacle_cells(_grid(res, 0))
        for name in PRESETS:
            veh = load_vehicle(name)
            extra = CURVE_SAGITTA if veh.drive == "car" else 0.0
            times, cpu = [], []
            for _ in range(runs):
                tick, tock = time.perf_counter(), time.process_time()
                m = FootprintMasks(obs, Footprint.of(veh), res, extra_cells=extra)
                times.append(time.perf_counter() - tick)
                cpu.append(time.process_time() - tock)
            print(
                f"| {name} | {res:g} | {m.headings} | {np.degrees(m.bin_rad):.2f} | {m.sweep_error_m:.3f} "
                f"| {m.subcells} | {m.position_error_m:.3f} | {(m.flat.nbytes + m.planes.nbytes) / 1e6:.1f} "
                f"| {statistics.median(times):.2f} ({min(times):.2f}-{max(times):.2f}) "
                f"| {statistics.median(cpu):.2f} |",
                flush=True,
            )


def _query(grid, masks: FootprintMasks, seed: int) -> tuple[np.ndarray, np.ndarray] | None:
    """Two cell centres >= 200 cells apart where the body stands at every heading, connected for it."""
    rng = np.random.default_rng(2000 + seed)
    free = np.isfinite(grid.cost)
    labels, _ = ndimage.label(free & masks.some_heading_free(), structure=np.ones((3, 3), bool))
    cand = np.argwhere(free)
    for _ in range(20000):
        a, b = cand[rng.integers(len(cand))], cand[rng.integers(len(cand))]
        if np.hypot(*(a - b)) < 200 or labels[tuple(a)] == 0 or labels[tuple(a)] != labels[tuple(b)]:
            continue
        if all(masks.point_turn_free(c[1] + 0.5, c[0] + 0.5, every=True) for c in (a, b)):
            return grid.index_to_world([a[0], b[0]], [a[1], b[1]])
    return None


def bench_plans(grids: int, seeds: int, budget: float) -> None:
    print("\nplans: vehicle, footprint, runs ok / runs, median total s, bound s, solve s, post s; cost ratio")
    for name, scale in (("rover", 1.0), ("tall", 1.0), ("forklift", 3.0)):
        veh = load_vehicle(name)
        rows: dict[str, list[dict]] = {"point": [], "vehicle": []}
        costs: dict[str, list[float]] = {"point": [], "vehicle": []}
        for gi in range(grids):
            grid = _grid(0.2, 10 + gi)
            extra = CURVE_SAGITTA if veh.drive == "car" else 0.0
            masks = footprint_masks(obstacle_cells(grid), Footprint.of(veh), 0.2, extra_cells=extra)
            q = _query(grid, masks, gi)
            if q is None:
                print(f"  {name} grid {gi}: no query found")
                continue
            s, g = q
            for seed in range(1, seeds + 1):
                for fp in ("point", "vehicle"):
                    clear_caches(masks=False)  # the masks stay built; the grid optimum is planned anew
                    p = plan(
                        grid, s, g, vehicle=veh, time_limit_s=budget * scale, seed=seed, footprint=fp,
                        with_profile=False,
                    )  # fmt: skip
                    st = p.statistics
                    rows[fp].append({"ok": p.ok, "total": st.get("total_time_s", np.nan), **st})
                    costs[fp].append(p.cost if p.ok else np.nan)
        med = statistics.median
        for fp in ("point", "vehicle"):
            r = [x for x in rows[fp] if x["ok"]]
            if not r:
                print(f"| {name} | {fp} | 0 / {len(rows[fp])} | | | | |")
                continue
            print(
                f"| {name} | {fp} | {len(r)} / {len(rows[fp])} | {med(x['total'] for x in r):.2f} "
                f"| {med(x.get('bound_time_s', 0.0) for x in r):.2f} | {med(x['solve_time_s'] for x in r):.2f} "
                f"| {med(x['simplify_time_s'] for x in r):.2f} |",
                flush=True,
            )
        both = [v / p for p, v in zip(costs["point"], costs["vehicle"], strict=True) if np.isfinite(p + v)]
        if both:
            print(
                f"  {name}: cost vehicle / point, median {med(both):.3f}, max {max(both):.3f} ({len(both)} pairs)"
            )


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=5)
    ap.add_argument("--grids", type=int, default=3)
    ap.add_argument("--seeds", type=int, default=5)
    ap.add_argument("--time", type=float, default=1.0)
    ap.add_argument("--no-plans", action="store_true")
    args = ap.parse_args()
    bench_masks(args.runs)
    if not args.no_plans:
        bench_plans(args.grids, args.seeds, args.time)
    print(f"load average: {' '.join(f'{v:.2f}' for v in os.getloadavg())}")


if __name__ == "__main__":
    try:
        sys.exit(main())
    except TravStackError as e:  # a bad name, file or value: the message names it, no traceback
        sys.exit(f"{Path(__file__).name}: error: {e}")
