"""Packaging: every package is typed (py.typed shipped), and what is declared is what is imported."""

from __future__ import annotations

import ast
import subprocess
import sys
import tomllib
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ("perception", "costmap", "planner", "scenarios")

# distribution name -> the module it is imported as (where the two differ)
_IMPORT_NAMES = {
    "open3d-cpu": "open3d",
    "opencv-python-headless": "cv2",
    "rerun-sdk": "rerun",
    "pillow": "PIL",
    "pyyaml": "yaml",
    "laspy[lazrs]": "laspy",
}


def _project() -> dict:
    return tomllib.loads((ROOT / "pyproject.toml").read_text())


def _imports(paths) -> set[str]:
    """Top-level module names imported anywhere in ``paths`` (.py files)."""
    names: set[str] = set()
    for path in paths:
        for node in ast.walk(ast.parse(path.read_text(), filename=str(path))):
            if isinstance(node, ast.Import):
                names.update(a.name.split(".")[0] for a in node.names)
            elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
                names.add(node.module.split(".")[0])
    return names


def _requirement_names(reqs: list[str]) -> list[str]:
    out = []
    for r in reqs:
        name = r.split(";")[0].strip()
        for sep in ("==", ">=", "<=", "~=", "<", ">"):
            name = name.split(sep)[0]
        out.append(name.strip().lower())
    return out


def test_every_package_ships_py_typed():
    data = _project()["tool"]["setuptools"]["package-data"]
    for pkg in PACKAGES:
        assert (ROOT / pkg / "py.typed").is_file(), pkg
        assert "py.typed" in data.get(pkg, []), f"{pkg}: py.typed missing from [tool.setuptools.package-data]"


def test_every_runtime_dependency_is_imported_by_the_packages():
    used = _imports(p for pkg in PACKAGES for p in (ROOT / pkg).rglob("*.py"))
    for name in _requirement_names(_project()["project"]["dependencies"]):
        module = _IMPORT_NAMES.get(name, name)
        assert module in used, f"dependency {name} ({module}) is declared but no package imports it"


def test_training_only_packages_stay_out_of_the_runtime():
    deps = _requirement_names(_project()["project"]["dependencies"])
    extras = _project()["project"]["optional-dependencies"]
    assert "onnx" not in deps and "scikit-image" not in deps
    assert "onnx" in _requirement_names(extras["train"]) and "onnx" in _requirement_names(extras["test"])
    runtime = _imports(p for pkg in PACKAGES for p in (ROOT / pkg).rglob("*.py") if "training" not in p.parts)
    assert "onnx" not in runtime and "skimage" not in runtime and "torch" not in runtime
    # segmenting an image with the shipped model imports neither onnx nor torch
    code = (
        "import sys, numpy as np\n"
        "import perception, costmap, planner, scenarios.cli\n"
        "from perception import Segmenter\n"
        "Segmenter().predict([np.zeros((64, 80, 3), np.uint8)])\n"
        "bad = [m for m in ('onnx', 'torch', 'skimage') if m in sys.modules]\n"
        "assert not bad, bad\n"
    )
    done = subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr[-2000:]
