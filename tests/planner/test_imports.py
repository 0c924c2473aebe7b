"""Importing planner is cheap: OMPL, Ruckig and CasADi load on first use (issue 17: ``trav --help``)."""

from __future__ import annotations

import subprocess
import sys


def test_importing_planner_loads_no_heavy_library():
    code = (
        "import sys, planner\n"
        "heavy = [m for m in ('casadi', 'ompl', 'ruckig') if m in sys.modules]\n"
        "print(','.join(heavy))\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == ""


def test_the_heavy_libraries_load_when_used():
    code = (
        "import sys, planner\n"
        "planner.ruckig_profile(planner.ProfileCase([0.0, 2.0], [1.0], 1.0, 2.0))\n"
        "planner.time_optimal_profile(planner.ProfileCase([0.0, 2.0], [1.0], 1.0, 2.0))\n"
        "print(','.join(m for m in ('casadi', 'ruckig') if m in sys.modules))\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "casadi,ruckig"
