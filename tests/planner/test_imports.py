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


def test_trav_plan_imports_only_what_it_uses(tmp_path):
    """``trav plan`` (issue 14: <= 1.5 s from process start to exit) loads neither perception's analysis
    (open3d, onnxruntime, scipy.spatial) nor what it does not draw or read (matplotlib, rerun, torch,
    scipy.ndimage): the packages' names load on first use."""
    import numpy as np

    from costmap import CostGrid, save_grid

    grid = save_grid(tmp_path / "g.npz", CostGrid([0.0, 0.0], 0.5, {"cost": np.ones((20, 20), np.float32)}))
    code = (
        "import sys\n"
        "from scenarios.cli import main\n"
        f"code = main(['plan', {str(grid)!r}, '--vehicle', 'rover', '--start', '2,2', '--goal', '8,7',"
        f" '-o', {str(tmp_path / 'p.json')!r}, '--seed', '1', '-q'])\n"
        "heavy = ('open3d', 'onnxruntime', 'matplotlib', 'rerun', 'torch', 'scipy.ndimage', 'scipy.spatial')\n"
        "print(code, ','.join(m for m in heavy if m in sys.modules))\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "0"
