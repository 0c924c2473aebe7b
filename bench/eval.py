"""The noise study (issue 5): perception scores on the built-in scenarios, robustness stage off and on.

Run: ``python bench/eval.py [--scenarios small forest_trail ...] [--noise 0 0.01 0.03]
[--outliers 0 0.001 0.01] [--params FILE.toml] [--set support_min_points=4 ...]
[--json build/bench/eval.json]``.

For every scenario and every (range noise sigma, outlier rate) cell, the scenario's scans are
simulated once with that LiDAR noise; every vehicle of the scenario then fuses them twice, with the
robustness stage off (``support_min_points = 0``: the analysis as in issue 2) and on (the
scenario's parameters, changed by ``--params`` and then by ``--set``), exactly as ``trav eval``
does (:func:`scenarios.evaluate_vehicle`: the scan loop with each scan's sensor origin and base
pose, the simulator's classes as a perfect segmentation, the cost grid on the world's grid, scored
after every pass against that pass's truth; the final pass counts). The truth is computed once per
vehicle and pass. Prints per row lethal recall, false-lethal rate and T
MAE before -> after, the worst vehicle per cell and which cells miss the targets (recall >= 0.98,
false lethal <= 0.05). The scenarios' default sensor is the OS1-64: range noise 0.01 m, no outliers.
"""

from __future__ import annotations

import argparse
import os
import sys
from dataclasses import replace
from pathlib import Path

# Run as a script, this file's folder comes first on sys.path and its name would hide the package.
sys.path[:] = [p for p in sys.path if Path(p or ".").resolve() != Path(__file__).resolve().parent]

import tomllib  # noqa: E402

import numpy as np  # noqa: E402

from costmap import ParamTables, load_params, param_tables  # noqa: E402
from perception import TravStackError, write_json_atomic  # noqa: E402
from scenarios import compute_truth, evaluate_vehicle, iter_frames, load_scenario, scenario_names  # noqa: E402

RECALL_MIN, FALSE_MAX = 0.98, 0.05
VARIANTS = ("off", "on")


def _tables(params_file: Path | None, pairs: list[str]) -> ParamTables | None:
    """The ``--params`` file's tables with the ``--set name=value`` pairs (TOML values) over them."""
    tables = load_params(params_file) if params_file is not None else None
    if not pairs:
        return tables
    analysis = {}
    for pair in pairs:
        name, _, value = pair.partition("=")
        try:
            analysis[name.strip()] = tomllib.loads(f"v = {value}")["v"]
        except tomllib.TOMLDecodeError:
            raise SystemExit(f"--set {pair}: the value must be a TOML number, boolean or string") from None
    given = param_tables({"analysis": analysis}, source="--set")
    return given if tables is None else tables.then(given)


class _Scenario:
    """One scenario's grid geometry and truths (per vehicle and pass, computed on first use)."""

    def __init__(self, name: str) -> None:
        self.sc = sc = load_scenario(name)
        self.res = sc.truth.resolution_m
        self.origin, self.shape = sc.grid_geometry(self.res)
        self._truth: dict = {}
        self._worlds: dict = {}

    def truth(self, vehicle, p: int):
        key = (vehicle.name, p)
        if key not in self._truth:
            if p not in self._worlds:
                self._worlds[p] = self.sc.build_world(p)
            self._truth[key] = compute_truth(
                self._worlds[p],
                vehicle,
                origin_xy_m=self.origin,
                resolution_m=self.res,
                shape=self.shape,
                params=self.sc.truth,
                use_classes=self.sc.eval.classes == "truth",
            )
        return self._truth[key]

    def score(self, vehicle, frames, tables: ParamTables | None):
        """Final-pass Scores of one vehicle, its final cloud and ms per scan."""
        sc = self.sc
        r = evaluate_vehicle(
            sc,
            vehicle,
            frames,
            classes=sc.eval.classes,
            tolerance_m=sc.eval.tolerance_m,
            params=sc.stack_params(tables),
            truths=[self.truth(vehicle, p) for p in range(len(sc.passes))],
        )
        return r.scores, r.cloud, r.analysis_ms / max(len(frames), 1)


def _ok(s) -> bool:
    return not (s.lethal_recall < RECALL_MIN or s.false_lethal_rate > FALSE_MAX)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenarios", nargs="*", default=scenario_names())
    ap.add_argument("--noise", nargs="*", type=float, default=[0.0, 0.01, 0.03], help="range noise sigma, m")
    ap.add_argument("--outliers", nargs="*", type=float, default=[0.0, 0.001, 0.01], help="outlier rates")
    ap.add_argument(
        "--params", type=Path, metavar="FILE.toml", help="[analysis] and [costmap] tables of 'on'"
    )
    ap.add_argument("--set", nargs="*", default=[], metavar="FIELD=VALUE", help="AnalysisParams of 'on'")
    ap.add_argument("--json", type=Path, help="write all scores here")
    args = ap.parse_args()
    on = _tables(args.params, args.set)
    off = param_tables({"analysis": {"support_min_points": 0}}, source="stage off")
    variants = {"off": (on or ParamTables()).then(off), "on": on}
    print(f"load average at start: {os.getloadavg()[0]:.2f} (1 min); 'on' = the scenario's parameters + {on}")
    print(
        f"{'scenario':<16} {'noise':>5} {'outl.':>6} {'vehicle':<9} {'recall off->on':>15} "
        f"{'false off->on':>15} {'T MAE off->on':>14} {'held':>6} {'ms/scan':>11}"
    )
    rows = []
    for name in args.scenarios:
        scn = _Scenario(name)
        for noise in args.noise:
            for rate in args.outliers:
                lidar = replace(scn.sc.rig.lidar, range_noise_m=noise, outlier_rate=rate)
                frames = list(iter_frames(scn.sc, lidar=lidar, images=False))
                for vehicle in scn.sc.vehicles:
                    res = {v: scn.score(vehicle, frames, params) for v, params in variants.items()}
                    (s0, _, ms0), (s1, cloud, ms1) = res["off"], res["on"]
                    held = int(np.count_nonzero(cloud.layer == 0))
                    rows.append(
                        {
                            "scenario": name,
                            "range_noise_m": noise,
                            "outlier_rate": rate,
                            "vehicle": vehicle.name,
                            "held": held,
                            "voxels": len(cloud),
                            **{
                                f"{v}_{k}": val
                                for v, (s, _, ms) in res.items()
                                for k, val in (*s.to_dict().items(), ("ms_per_scan", ms))
                            },
                        }
                    )
                    marks = "".join(m for m, s in (("  off misses", s0), ("  ON MISSES", s1)) if not _ok(s))
                    print(
                        f"{name:<16} {noise:>5.3f} {rate:>6.3f} {vehicle.name:<9} "
                        f"{s0.lethal_recall:>6.4f}->{s1.lethal_recall:.4f} "
                        f"{s0.false_lethal_rate:>6.4f}->{s1.false_lethal_rate:.4f} "
                        f"{s0.t_mae:>6.3f}->{s1.t_mae:.3f} {held:>6d} {ms0:>5.0f}->{ms1:<5.0f}{marks}",
                        flush=True,
                    )
    print("\nworst over the vehicles of each scenario: recall / false lethal, off -> on")
    cells = [(n, r) for n in args.noise for r in args.outliers]
    print(f"{'scenario':<16} " + " ".join(f"{f'{n * 100:g} cm/{r * 100:g} %':>23}" for n, r in cells))
    for name in args.scenarios:
        line = []
        for noise, rate in cells:
            sel = [
                r
                for r in rows
                if r["scenario"] == name and r["range_noise_m"] == noise and r["outlier_rate"] == rate
            ]
            w = {
                v: (min(r[f"{v}_lethal_recall"] for r in sel), max(r[f"{v}_false_lethal_rate"] for r in sel))
                for v in VARIANTS
            }
            line.append(
                f"{w['off'][0]:.3f}/{w['off'][1]:.3f}->{w['on'][0]:.3f}/{w['on'][1]:.3f}"
                + ("*" if w["on"][0] < RECALL_MIN or w["on"][1] > FALSE_MAX else " ")
            )
        print(f"{name:<16} " + " ".join(f"{c:>23}" for c in line))
    print("* : stage on misses recall >= 0.98 or false lethal <= 0.05 for some vehicle")
    for v in VARIANTS:
        bad = [
            r for r in rows if r[f"{v}_lethal_recall"] < RECALL_MIN or r[f"{v}_false_lethal_rate"] > FALSE_MAX
        ]
        print(f"stage {v}: {len(bad)} of {len(rows)} scenario/vehicle/noise rows miss a target")
    print(f"load average at end: {os.getloadavg()[0]:.2f} (1 min)")
    if args.json:
        write_json_atomic(args.json, {"on": repr(on), "rows": rows})


if __name__ == "__main__":
    try:
        sys.exit(main())
    except TravStackError as e:  # a bad name, file or value: the message names it, no traceback
        sys.exit(f"{Path(__file__).name}: error: {e}")
