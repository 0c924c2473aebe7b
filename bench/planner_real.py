"""Benchmark: plans on cost grids of real scans, against the exact 8- and 32-connected grid optima.

The grids are those of ``bench/real_demos.py`` (``trav analyse`` + ``trav costmap`` of each monoforce
scan, rover, 0.2 m cells; made first when missing). Single scans leave most cells unknown, so every
plan crosses unknown cells at ``--unknown-cost`` per metre. Queries per grid (fixed seed): two known,
traversable cells where the rover's body fits, 10-40 m apart, connected for the body; a query
*passes a narrow gap* when the body-aware 8-connected optimum, recomputed with the body grown by
0.3 m all round, costs >= 3 % more (or finds nothing): the optimum squeezes through a passage the
wider body cannot take. Each grid gives up to ``--narrow`` such queries and ``--open`` others.

Every plan has the rover's body (``footprint="vehicle"``) and is checked exactly (cells, the body
along every segment and at every turn); its cost is compared with the body-aware 8- and 32-connected
optima (``planner.grid_optimum(..., footprint=...)``, the same rule). Targets (issue 14): median
cost / 32-connected optimum <= 1.02, and no plan more than 1 % above the 8-connected optimum.

    python bench/planner_real.py [--time 1.0] [--planner bitstar] [--narrow 2] [--open 2]
                                 [--unknown-cost 3.0] [--grids build/real] [--seed 0]
"""

from __future__ import annotations

import argparse
import os
import statistics
import subprocess
import sys
import time
from pathlib import Path

# bench/ holds scripts named like packages (bench/perception.py): keep them from shadowing the packages
sys.path[:] = [p for p in sys.path if os.path.abspath(p or ".") != os.path.dirname(os.path.abspath(__file__))]

import numpy as np  # noqa: E402

from costmap import load_grid  # noqa: E402
from perception import TravStackError, load_vehicle  # noqa: E402
from planner import (  # noqa: E402
    CellCosts,
    Footprint,
    SmoothParams,
    footprint_masks,
    grid_optimum,
    obstacle_cells,
    plan,
)

ROOT = Path(__file__).resolve().parents[1]
ROBOTS = ("husky", "husky_oru", "marv", "tradr", "tradr_2022")
GROWTH_M = 0.3  # the wider body of the narrow-gap test, m all round
NARROW_RATIO = 1.03


def _grid(folder: Path, robot: str):
    path = folder / robot / "grid.npz"
    if not path.is_file():  # the real-data demo makes it: trav analyse + trav costmap
        cmd = [
            sys.executable,
            str(ROOT / "bench" / "real_demos.py"),
            "--out",
            str(folder),
            "--figures",
            str(folder / "figures"),
            "--only",
            robot,
        ]
        print("making the grid:", " ".join(cmd), flush=True)
        subprocess.run(cmd, check=True, stdout=subprocess.DEVNULL)
    return load_grid(path)


def _queries(
    grid, body: Footprint, unknown_cost: float, rng: np.random.Generator, n_narrow: int, n_open: int
):
    """(start, goal, narrow, ref8) tuples: see the module text."""
    # the masks plan() uses with an unknown cost: the space beyond the grid free for the body
    obs, res = obstacle_cells(grid), grid.resolution_m
    masks = footprint_masks(obs, body, res, outside_free=True)
    grown = Footprint(body.length_m, body.width_m, margin_m=GROWTH_M)
    wide = footprint_masks(obs, grown, res, outside_free=True)
    sub = masks.subcells
    centre = masks.grid()[sub // 2 :: sub, sub // 2 :: sub]  # the sub-cell holding each cell's centre
    ok = np.isfinite(grid.cost) & (centre != masks.full)
    cells = np.argwhere(ok)
    found: dict[bool, list] = {True: [], False: []}
    want = {True: n_narrow, False: n_open}
    for _ in range(400):
        if all(len(found[k]) >= want[k] for k in want):
            break
        a, b = cells[rng.integers(len(cells))], cells[rng.integers(len(cells))]
        if not 10.0 <= np.hypot(*(a - b)) * grid.resolution_m <= 40.0:
            continue
        s, g = grid.index_to_world([a[0], b[0]], [a[1], b[1]])
        ref8 = grid_optimum(grid, s, g, connectivity=8, unknown_cost=unknown_cost, footprint=masks)
        if not ref8.found:
            continue
        fat = grid_optimum(grid, s, g, connectivity=8, unknown_cost=unknown_cost, footprint=wide)
        narrow = not fat.found or fat.cost >= NARROW_RATIO * ref8.cost
        if len(found[narrow]) < want[narrow]:
            found[narrow].append((s, g, narrow, ref8, masks))
    return found[True] + found[False]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--time", type=float, default=1.0)
    ap.add_argument("--planner", default="bitstar")
    ap.add_argument("--narrow", type=int, default=2)
    ap.add_argument("--open", type=int, default=2)
    ap.add_argument("--unknown-cost", type=float, default=3.0)
    ap.add_argument("--grids", type=Path, default=ROOT / "build" / "real")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--robots", nargs="*", default=list(ROBOTS))
    ap.add_argument("--stop-ratio", type=float, default=1.05, help="plan(stop_ratio=...); 0: None")
    ap.add_argument("--sweeps", type=int, default=None, help="SmoothParams.max_sweeps (default: its default)")
    args = ap.parse_args()
    smoothing = SmoothParams() if args.sweeps is None else SmoothParams(max_sweeps=args.sweeps)
    stop = args.stop_ratio if args.stop_ratio > 0 else None
    body = Footprint.of(load_vehicle("rover"))
    rows = []
    for ri, robot in enumerate(args.robots):
        grid = _grid(args.grids, robot)
        rng = np.random.default_rng(args.seed * 100 + ri)
        for qi, (s, g, narrow, ref8, masks) in enumerate(
            _queries(grid, body, args.unknown_cost, rng, args.narrow, args.open)
        ):
            ref32 = grid_optimum(grid, s, g, connectivity=32, unknown_cost=args.unknown_cost, footprint=masks)
            tick = time.perf_counter()
            p = plan(
                grid,
                s,
                g,
                vehicle="rover",
                time_limit_s=args.time,
                planner=args.planner,
                seed=1 + qi,
                unknown_cost=args.unknown_cost,
                with_profile=False,
                raise_on_invalid=False,
                stop_ratio=stop,
                smoothing=smoothing,
            )
            wall = time.perf_counter() - tick
            tag = f"{robot:10s} #{qi} {'narrow' if narrow else 'open  '}"
            if not p.ok:
                print(f"{tag}: {p.status.value} ({p.reason})", flush=True)
                rows.append((narrow, np.inf, np.inf, wall))
                continue
            uv = grid.world_to_units(p.poses[:, :2])
            cost, valid = CellCosts(grid.cost, args.unknown_cost, footprint=masks).polyline(uv)
            assert valid, f"{tag}: the plan breaks the exact checks"
            assert abs(cost * grid.resolution_m - p.cost) <= 1e-6 * p.cost
            r8, r32 = p.cost / ref8.cost, p.cost / ref32.cost
            rows.append((narrow, r8, r32, wall))
            st = p.statistics
            print(
                f"{tag}: cost {p.cost:7.2f}  opt8 {ref8.cost:7.2f} ({r8:.4f})  opt32 {ref32.cost:7.2f} ({r32:.4f})"
                f"  from {st.get('source', 'ompl')}  total {st['total_time_s']:.2f} s",
                flush=True,
            )
    med = statistics.median
    for name, sel in (("all", [r for r in rows]), ("narrow", [r for r in rows if r[0]])):
        if not sel:
            continue
        r8, r32 = [r[1] for r in sel], [r[2] for r in sel]
        print(
            f"\n{name}: {len(sel)} queries, cost / 32-connected optimum median {med(r32):.4f} max {max(r32):.4f}"
            f" (target median <= 1.02); / 8-connected optimum median {med(r8):.4f} max {max(r8):.4f},"
            f" {sum(r > 1.01 for r in r8)} above 1.01 (target 0); median plan time {med(r[3] for r in sel):.2f} s"
        )
    print(f"load average: {' '.join(f'{v:.2f}' for v in os.getloadavg())}")


if __name__ == "__main__":
    try:
        sys.exit(main())
    except TravStackError as e:  # a bad name, file or value: the message names it, no traceback
        sys.exit(f"{Path(__file__).name}: error: {e}")
