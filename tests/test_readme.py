"""The README's Python example runs as written, from the checkout, on the real scan it names."""

from __future__ import annotations

import re
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
README = ROOT / "README.md"


def _python_block(section: str) -> str:
    text = README.read_text()
    start = text.index(f"## {section}")
    end = text.find("\n## ", start + 1)
    blocks = re.findall(r"```python\n(.*?)```", text[start : end if end > 0 else None], flags=re.S)
    assert len(blocks) == 1, f"README section {section!r} should hold one python block, has {len(blocks)}"
    return blocks[0]


def test_readme_python_example_runs_as_written():
    code = _python_block("Python in a few lines")
    data = re.findall(r'"(\.\./shared/data/[^"]+)"', code)
    assert data, "the example should read a real scan from ../shared/data"
    if not all((ROOT / p).is_file() for p in data):
        pytest.skip(f"shared data not found beside the checkout ({', '.join(data)})")
    done = subprocess.run(
        [sys.executable, "-W", "error", "-c", code], cwd=ROOT, capture_output=True, text=True, timeout=300
    )
    assert done.returncode == 0, done.stderr[-3000:]
    found = re.fullmatch(r"ok ([\d.]+) m in ([\d.]+) s\n", done.stdout)
    assert found, done.stdout
    assert 4.0 <= float(found[1]) <= 6.0 and float(found[2]) > 0, done.stdout
