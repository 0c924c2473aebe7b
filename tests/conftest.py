"""Shared fixtures: paths to the real public data beside the checkout (``../shared/data``), and Ctrl-C
for the tests that send it."""

from __future__ import annotations

import os
import signal
from collections.abc import Iterator
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
SHARED_DATA = Path(os.environ.get("TRAV_SHARED_DATA", ROOT.parent / "shared" / "data"))


@pytest.fixture(scope="session")
def shared_data() -> Path:
    """The folder of real public data (monoforce, rugd, movingai, ethz_traversability)."""
    if not SHARED_DATA.is_dir():
        pytest.skip(f"shared data not found at {SHARED_DATA} (set TRAV_SHARED_DATA)")
    return SHARED_DATA


@pytest.fixture
def ctrl_c() -> Iterator[None]:
    """Ctrl-C delivered as a terminal delivers it, here and in the processes started from here.

    A test run started in the background (``cmd &``, ``nohup``) inherits SIGINT ignored, and so do the
    processes it starts: a Ctrl-C sent to them would then do nothing, which is right for such a
    program but not what these tests ask about. Python's own handler for the test's duration, reset
    to the default in a child at ``exec``.
    """
    before = signal.signal(signal.SIGINT, signal.default_int_handler)
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, before)
