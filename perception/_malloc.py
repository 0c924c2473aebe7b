"""Keep freed memory in the process instead of handing it back to the kernel (glibc's malloc).

An update frees tens of MB of numpy temporaries between its stages (the ray evidence about 33 MB,
the region images and slope tables about 18 MB). glibc returns freed memory at the top of its heap
to the kernel once more than ``M_TRIM_THRESHOLD`` is free there, and serves large blocks with their
own ``mmap``; both thresholds adapt to the sizes freed so far, up to 32 MB. The next stage then
takes the memory again page by page: a few thousand page faults per update, a quarter of a full
marv analysis' CPU on this machine. Raising both thresholds keeps that memory mapped; the peak
resident memory stays the same (the heap is never larger than the largest update needs), only its
return to the kernel waits until more than ``limit_mb`` is free.

It is a process-wide setting of the C library, so the library never applies it by itself: the
``trav`` command does (``scenarios/cli.py``), as do the perception benchmarks; a program that runs
the analyser calls ``perception.retain_freed_memory()`` once for the same speed (about a fifth less
CPU per full scan of a 131k-point Ouster, ``docs/bench_perception.md``). glibc only; other
platforms and allocators are left alone.
"""

from __future__ import annotations

import ctypes
import sys

__all__ = ["retain_freed_memory"]

_M_TRIM_THRESHOLD = -1  # glibc's malloc.h
_M_MMAP_THRESHOLD = -3
_applied: int | None = None


def retain_freed_memory(limit_mb: int = 256) -> bool:
    """Raise glibc's trim and mmap thresholds to ``limit_mb`` (once per process); True if set."""
    global _applied
    if _applied is not None:
        return True
    if not sys.platform.startswith("linux"):
        return False
    try:
        # the process's own symbols hold the C library's: no ctypes.util.find_library, whose import
        # (tempfile, shutil, ...) and search cost every trav command ~15 ms of start-up
        mallopt = ctypes.CDLL(None).mallopt
    except (OSError, AttributeError):  # no glibc (musl has no mallopt)
        return False
    size = int(limit_mb) << 20
    if mallopt(_M_TRIM_THRESHOLD, size) != 1 or mallopt(_M_MMAP_THRESHOLD, size) != 1:
        return False
    _applied = size
    return True
