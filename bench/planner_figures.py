"""Figures of docs/planner.md: a 2-D and a Reeds-Shepp plan over a synthetic cost grid, and a speed
profile (limit, Ruckig, CasADi optima).

    python bench/planner_figures.py [--out docs]
"""

from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path

# bench/ holds scripts named like packages (bench/perception.py): keep them from shadowing the packages
sys.path[:] = [p for p in sys.path if os.path.abspath(p or ".") != os.path.dirname(os.path.abspath(__file__))]

import matplotlib  # noqa: E402

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from perception import TravStackError, load_vehicle  # noqa: E402
from planner import (  # noqa: E402
    ProfileCase,
    grid_optimum,
    jerk_limited_optimum,
    plan,
    random_cost_grid,
    speed_limits,
    time_optimal_profile,
)

ROOT = Path(__file__).resolve().parents[1]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=Path, default=ROOT / "docs")
    args = ap.parse_args()
    grid = random_cost_grid((200, 200), seed=7, obstacle_fraction=0.1, obstacle_size_cells=6.0)
    start, goal = np.array([2.0, 3.0]), np.array([37.0, 36.0])
    rover = plan(grid, start, goal, vehicle="rover", time_limit_s=2.0, seed=1)
    tractor = plan(  # the centre line: the 4.2 x 2.2 m body does not fit at this goal's yaw
        grid,
        (*start, 0.0),
        (*goal, np.pi / 2),
        vehicle="tractor",
        time_limit_s=5.0,
        seed=1,
        footprint="point",
    )
    ref = grid_optimum(grid, start, goal, connectivity=32)

    fig, ax = plt.subplots(figsize=(7, 6.2))
    x0, x1, y0, y1 = grid.extent_m
    cost = np.asarray(grid.cost, dtype=float)
    im = ax.imshow(
        np.where(np.isfinite(cost), cost, np.nan), origin="lower", extent=(x0, x1, y0, y1), cmap="YlOrBr"
    )
    ax.imshow(
        np.where(np.isinf(cost), 1.0, np.nan), origin="lower", extent=(x0, x1, y0, y1), cmap="gray_r", vmin=0
    )
    fig.colorbar(im, ax=ax, label="cost per metre (black: lethal)")
    ax.plot(*ref.xy.T, "k--", lw=1, label=f"32-connected optimum ({ref.cost:.1f})")
    if rover.ok:
        ax.plot(
            *rover.poses[:, :2].T,
            "b-",
            lw=2,
            label=f"rover, post-processed, from {rover.statistics['source'].replace('_', ' ')} ({rover.cost:.1f})",
        )
    if tractor.ok:
        ax.plot(
            *tractor.poses[:, :2].T,
            "m-",
            lw=1.5,
            label=f"tractor's centre line, Reeds-Shepp R 4.5 m ({tractor.cost:.1f})",
        )
    ax.plot(*start, "go")
    ax.plot(*goal, "r*", ms=12)
    ax.set(
        xlabel="x (m)", ylabel="y (m)", title="Plans over a synthetic cost grid (cost integral in brackets)"
    )
    ax.legend(loc="lower right", fontsize=8)
    fig.tight_layout()
    fig.savefig(args.out / "planner_plan.png", dpi=110)
    plt.close(fig)

    veh = load_vehicle("rover")
    lim = speed_limits(grid, rover.poses, veh)
    case = ProfileCase(lim.boundaries_m, lim.limit_mps, veh.a_max, veh.j_max)
    lp = time_optimal_profile(case)
    nlp = jerk_limited_optimum(case, warm=lp)
    prof = rover.profile
    fig, ax = plt.subplots(figsize=(9, 4))
    ax.stairs(lim.limit_mps, lim.boundaries_m, color="0.6", lw=1, label="v_limit (terrain, curvature, slope)")
    ax.plot(lp.s_m, lp.v_mps, "c-", lw=1, label=f"CasADi LP, no jerk limit ({lp.time_s:.1f} s)")
    ax.plot(nlp.s_m, nlp.v_mps, "g-", lw=1.5, label=f"CasADi jerk-limited optimum ({nlp.time_s:.1f} s)")
    ax.plot(prof.s, prof.v, "b--", lw=1.2, label=f"Ruckig online loop ({prof.traversal_time_s:.1f} s)")
    ax.set(xlabel="arc length s (m)", ylabel="speed (m/s)", title="Rover speed profile along the plan")
    ax.legend(fontsize=8, loc="lower center")
    fig.tight_layout()
    fig.savefig(args.out / "planner_profile.png", dpi=110)
    plt.close(fig)
    print(f"wrote {args.out / 'planner_plan.png'} and {args.out / 'planner_profile.png'}")
    print(
        f"rover: {rover.cost:.2f} vs 32-connected {ref.cost:.2f}; tractor: {tractor.status.value} {tractor.cost:.2f}"
    )


if __name__ == "__main__":
    try:
        sys.exit(main())
    except TravStackError as e:  # a bad name, file or value: the message names it, no traceback
        sys.exit(f"{Path(__file__).name}: error: {e}")
