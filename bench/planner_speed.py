"""Benchmark: Ruckig's jerk-limited traversal time / CasADi's time optimum, and overspeed, on planned
paths.

Paths planned over 200 x 200 synthetic grids (0.2 m cells; traversability and slope layers set the
limits) for the four presets (rover and tall: 2-D; tractor and forklift: Reeds-Shepp). Targets:
ratio <= 1.05 and max overspeed <= 1e-6 m/s on every profile. The reference is CasADi's
jerk-limited optimum (IPOPT, same speed, acceleration and jerk limits); the ratio to the LP bound
(no jerk limit) is printed too.

    python bench/planner_speed.py [--grids 3]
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
from planner import PlanStatus, SpeedParams, plan, random_cost_grid  # noqa: E402

VEHICLES = {"rover": 1.0, "tall": 1.0, "tractor": 3.0, "forklift": 3.0}  # name -> planning time, s


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--grids", type=int, default=3)
    args = ap.parse_args()
    ratios, lp_ratios, overs, cycle_us, lp_s, nlp_s, profile_s = [], [], [], [], [], [], []
    for gi in range(args.grids):
        grid = random_cost_grid((200, 200), seed=100 + gi, obstacle_fraction=0.08, obstacle_size_cells=6.0)
        free = np.argwhere(np.isfinite(grid.cost))
        rng = np.random.default_rng(gi)
        for name, budget in VEHICLES.items():
            # endpoints far apart where the vehicle's body fits (the planner checks its footprint)
            for _ in range(50):
                a, b = free[rng.integers(len(free))], free[rng.integers(len(free))]
                if np.hypot(*(a - b)) <= 120:
                    continue
                s, g = grid.index_to_world([a[0], b[0]], [a[1], b[1]])
                p = plan(
                    grid,
                    s,
                    g,
                    vehicle=name,
                    time_limit_s=budget,
                    seed=gi + 1,
                    raise_on_invalid=False,
                    speed=SpeedParams(jerk_optimum=True),  # the yardstick: CasADi's jerk-limited optimum
                )
                if p.status not in (PlanStatus.INVALID_START, PlanStatus.INVALID_GOAL):
                    break
            if not p.ok:
                print(f"grid {gi} {name:8s}: {p.status.value} ({p.reason})")
                continue
            prof = p.profile
            st = prof.statistics
            ratios.append(prof.time_ratio)
            lp_ratios.append(prof.traversal_time_s / prof.lp_bound_time_s)
            nlp_s.append(st["nlp_time_s"])
            overs.append(prof.max_overspeed_mps)
            cycle_us.append(st["median_cycle_us"])
            lp_s.append(st["lp_time_s"])
            profile_s.append(p.statistics["profile_time_s"])
            print(
                f"grid {gi} {name:8s}: {p.length_m:6.1f} m  ruckig {prof.traversal_time_s:7.2f} s  "
                f"casadi {prof.optimum_time_s:7.2f} s  ratio {prof.time_ratio:.4f} (LP {lp_ratios[-1]:.4f})  "
                f"overspeed {prof.max_overspeed_mps:.1e} m/s  pieces {st['pieces']}  "
                f"cycle {st['median_cycle_us']:.0f} us  LP {st['lp_time_s'] * 1e3:.1f} ms  NLP {st['nlp_time_s']:.2f} s",
                flush=True,
            )
    med = statistics.median
    print(f"\nprofiles: {len(ratios)}")
    print(
        f"ratio ruckig / casadi jerk-limited optimum: median {med(ratios):.4f}, max {max(ratios):.4f}  (target <= 1.05)"
    )
    print(
        f"ratio ruckig / casadi LP bound (no jerk):   median {med(lp_ratios):.4f}, max {max(lp_ratios):.4f}"
    )
    print(f"max overspeed over all profiles: {max(overs):.2e} m/s  (target <= 1e-6)")
    print(
        f"median per-cycle time {med(cycle_us):.1f} us; median LP {med(lp_s) * 1e3:.1f} ms; "
        f"median profile (limits + loop + LP) {med(profile_s):.2f} s"
    )
    print(f"load average: {' '.join(f'{v:.2f}' for v in os.getloadavg())}")


if __name__ == "__main__":
    try:
        sys.exit(main())
    except TravStackError as e:  # a bad name, file or value: the message names it, no traceback
        sys.exit(f"{Path(__file__).name}: error: {e}")
