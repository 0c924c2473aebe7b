"""Every package's __all__ is sorted and names only what exists."""

from __future__ import annotations

import importlib

import pytest


@pytest.mark.parametrize("package", ["perception", "perception.io", "costmap", "planner", "scenarios"])
def test_all_sorted_and_real(package):
    mod = importlib.import_module(package)
    names = list(mod.__all__)
    # isort style, as ruff's RUF022 keeps it: CONSTANTS, then Classes, then functions
    assert names == sorted(names, key=lambda n: (0 if n.isupper() else 1 if n[0].isupper() else 2, n))
    for name in names:
        assert hasattr(mod, name), name


def test_imports_point_down_the_stack():
    """perception imports nothing above it, costmap not planner/scenarios, planner not scenarios."""
    import ast
    from pathlib import Path

    root = Path(__file__).resolve().parents[1]
    order = ["perception", "costmap", "planner", "scenarios"]
    for level, pkg in enumerate(order):
        forbidden = set(order[level + 1 :])
        for path in (root / pkg).rglob("*.py"):
            tree = ast.parse(path.read_text())
            for node in ast.walk(tree):
                if isinstance(node, ast.Import):
                    mods = [a.name for a in node.names]
                elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
                    mods = [node.module]
                else:
                    continue
                for m in mods:
                    assert m.split(".")[0] not in forbidden, f"{path.relative_to(root)} imports {m}"
