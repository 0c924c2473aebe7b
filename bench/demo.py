"""Time the demo command end to end: ``trav run -o build/demo`` as a fresh process, several times.

Usage: ``python bench/demo.py [--repeats 5] [--out build/demo] [--figures docs/figures]``

Each repeat starts ``trav`` anew (imports, model loading, simulation, perception, planning, scoring,
recording and report included), as ``make demo`` does once the checkout is set up. Prints every
wall time, the median, the 1-minute load average before and after, and the exit codes; with
``--figures DIR`` the last run's pictures are copied to ``DIR/demo_cost.png`` (the README's
picture), ``DIR/demo_speed.png`` and ``DIR/demo_traversability.png``.
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import statistics
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--out", default="build/demo")
    parser.add_argument("--figures", help="copy the last run's pictures into this folder as demo_*.png")
    parser.add_argument("--json", help="write the timings as JSON")
    args = parser.parse_args(argv)
    trav = Path(sys.executable).with_name("trav")
    cmd = [str(trav) if trav.exists() else "trav", "run", "-o", args.out]
    walls, codes, loads = [], [], []
    for i in range(args.repeats):
        load0 = os.getloadavg()[0]
        t = time.perf_counter()
        proc = subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True, check=False)
        walls.append(time.perf_counter() - t)
        codes.append(proc.returncode)
        loads.append((load0, os.getloadavg()[0]))
        print(
            f"run {i + 1}: {walls[-1]:.1f} s, exit {proc.returncode}, load {load0:.1f} -> {loads[-1][1]:.1f}",
            flush=True,
        )
        if proc.returncode not in (0, 1):
            print(proc.stderr, file=sys.stderr)
    med = statistics.median(walls)
    print(
        f"`{' '.join(cmd[1:])}`: median {med:.1f} s (min {min(walls):.1f}, max {max(walls):.1f}) over {len(walls)} runs"
    )
    if args.figures:
        for name in ("cost", "speed", "traversability"):
            shutil.copyfile(ROOT / args.out / f"{name}.png", ROOT / args.figures / f"demo_{name}.png")
        print(f"figures: {args.figures}/demo_cost.png, demo_speed.png, demo_traversability.png")
    if args.json:
        Path(args.json).write_text(
            json.dumps(
                {"command": cmd[1:], "wall_s": walls, "median_s": med, "exit": codes, "load": loads}, indent=2
            )
        )
    return 0 if all(c == 0 for c in codes) else 1


if __name__ == "__main__":
    sys.exit(main())
