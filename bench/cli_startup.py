"""Start-up time of the ``trav`` command (issue 17: ``trav --help`` <= 0.5 s).

Run: ``python bench/cli_startup.py [--repeats 9]``. Each command runs as a fresh process (``python -m
scenarios ...``, the same code as the ``trav`` script), and the median wall time over the repeats is
printed with the load average before and after (the machine is shared: quote both).

Besides ``trav --help``, ``--version`` and two verbs' ``--help``, the import of the whole stack (what
every ``trav`` invocation paid before the CLI's imports were made lazy, and what a verb still pays
when it runs) is timed for reference, and the import of ``scenarios.cli`` alone.
"""

from __future__ import annotations

import argparse
import os
import statistics
import subprocess
import sys
import time

COMMANDS = {
    "trav --help": ["-m", "scenarios", "--help"],
    "trav --version": ["-m", "scenarios", "--version"],
    "trav plan --help": ["-m", "scenarios", "plan", "--help"],
    "trav analyse --help": ["-m", "scenarios", "analyse", "--help"],
    "import scenarios.cli": ["-c", "import scenarios.cli"],
    "import the stack (reference)": [
        "-c",
        "import perception, costmap, planner, scenarios.sim, scenarios._run",
    ],
}


def _wall_s(args: list[str]) -> float:
    t = time.perf_counter()
    subprocess.run([sys.executable, *args], check=True, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    return time.perf_counter() - t


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=9)
    args = ap.parse_args()
    load0 = os.getloadavg()
    results = {}
    for name, cmd in COMMANDS.items():
        _wall_s(cmd)  # warm the file cache
        results[name] = [_wall_s(cmd) for _ in range(args.repeats)]
    load1 = os.getloadavg()
    print(f"load average {load0[0]:.2f} / {load0[1]:.2f} / {load0[2]:.2f} before, {load1[0]:.2f} after")
    print(
        f"{'command':32s} {'median s':>9s} {'min s':>7s} {'max s':>7s}   ({args.repeats} fresh processes each)"
    )
    for name, times in results.items():
        print(f"{name:32s} {statistics.median(times):9.3f} {min(times):7.3f} {max(times):7.3f}")
    ratio = statistics.median(results["import the stack (reference)"]) / statistics.median(
        results["trav --help"]
    )
    print(f"trav --help is {ratio:.1f} x faster than importing the stack")


if __name__ == "__main__":
    main()
