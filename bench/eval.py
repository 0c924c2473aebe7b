"""Perception scores on the built-in scenarios (issue 5), and the noise study.

Run: ``python bench/eval.py [--scenarios small forest_trail ...] [--noise 0 0.01 0.03]
[--outliers 0 0.01] [--json build/bench/eval.json]``.

For every scenario, every vehicle of it, and every (range noise sigma, outlier rate) of the study,
the scenario's scans are simulated with that LiDAR noise, fused by the perception and scored against
the truth (``scenarios.evaluate``). Prints lethal recall, false-lethal rate and T / slope MAE, the
worst vehicle per row, and which rows miss the targets (recall >= 0.98, false lethal <= 0.05). The
scenarios' default sensor is the OS1-64 preset: range noise 0.01 m, no outliers.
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

from perception import write_json_atomic  # noqa: E402
from scenarios import evaluate, load_scenario, scenario_names  # noqa: E402

RECALL_MIN, FALSE_MAX = 0.98, 0.05


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenarios", nargs="*", default=scenario_names())
    ap.add_argument("--noise", nargs="*", type=float, default=[0.0, 0.01, 0.03], help="range noise sigma, m")
    ap.add_argument("--outliers", nargs="*", type=float, default=[0.0, 0.01], help="outlier rates")
    ap.add_argument("--json", type=Path, help="write all scores here")
    args = ap.parse_args()
    print(f"load average at start: {os.getloadavg()[0]:.2f} (1 min)")
    head = f"{'scenario':<16} {'noise':>6} {'outl.':>6} {'vehicle':<9} {'recall':>7} {'false':>7} {'T MAE':>6} {'slope':>6} {'s':>5}"
    print(head)
    rows, failures = [], []
    for name in args.scenarios:
        sc = load_scenario(name)
        for noise in args.noise:
            for rate in args.outliers:
                lidar = replace(sc.rig.lidar, range_noise_m=noise, outlier_rate=rate)
                t0 = time.perf_counter()
                rep = evaluate(sc, lidar=lidar)
                dt = time.perf_counter() - t0
                for r in rep.results:
                    s = r.scores
                    row = {
                        "scenario": name,
                        "range_noise_m": noise,
                        "outlier_rate": rate,
                        "vehicle": r.vehicle,
                        **s.to_dict(),
                    }
                    rows.append(row)
                    ok = not (s.lethal_recall < RECALL_MIN or s.false_lethal_rate > FALSE_MAX)
                    mark = "" if ok else "  <-- misses target"
                    if not ok:
                        failures.append(row)
                    print(
                        f"{name:<16} {noise:>6.3f} {rate:>6.3f} {r.vehicle:<9} {s.lethal_recall:>7.4f} "
                        f"{s.false_lethal_rate:>7.4f} {s.t_mae:>6.3f} {s.slope_mae_deg:>6.2f} {dt:>5.0f}{mark}"
                    )
    print()
    for noise in args.noise:
        for rate in args.outliers:
            sel = [r for r in rows if r["range_noise_m"] == noise and r["outlier_rate"] == rate]
            rec = [r["lethal_recall"] for r in sel if np.isfinite(r["lethal_recall"])]
            fal = [r["false_lethal_rate"] for r in sel if np.isfinite(r["false_lethal_rate"])]
            print(
                f"noise {noise * 100:g} cm, outliers {rate * 100:g} %: worst recall {min(rec):.4f}, "
                f"worst false lethal {max(fal):.4f} over {len(sel)} scenario/vehicle pairs"
            )
    print(
        f"{len(failures)} scenario/vehicle/noise rows miss recall >= {RECALL_MIN} or false lethal <= {FALSE_MAX}"
    )
    print(f"load average at end: {os.getloadavg()[0]:.2f} (1 min)")
    if args.json:
        write_json_atomic(args.json, {"rows": rows})


if __name__ == "__main__":
    main()
