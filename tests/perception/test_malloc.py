"""glibc's malloc thresholds: set once per process on request, never an error elsewhere."""

from __future__ import annotations

import sys

import perception
from perception import _malloc


def test_retain_freed_memory_is_idempotent():
    first = perception.retain_freed_memory()
    assert first is perception.retain_freed_memory()  # once per process: the same answer again
    if sys.platform.startswith("linux") and first:
        assert _malloc._applied == 256 << 20
