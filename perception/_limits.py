"""Size limits of what trav-stack reads, checked before anything is allocated (``docs/errors.md``).

A file that declares more than these (a header's point count, an array's shape, an image's pixel
count) is refused with an :class:`InputError` naming the file, the field and the limit, instead of
running out of memory or decoding for minutes. Each limit is far above real data: a 128-beam
LiDAR's scan is ~0.3 M points, a survey tile ~50 M, a camera frame ~10 M pixels.
"""

from __future__ import annotations

__all__ = ["MAX_ARRAY_BYTES", "MAX_IMAGE_PIXELS", "MAX_POINTS", "check_count"]

#: Points in one cloud file or message (xyz alone is 2.4 GB as float64).
MAX_POINTS = 100_000_000

#: Bytes of one array in an NPY/NPZ file (as its header declares them).
MAX_ARRAY_BYTES = 4 * 1024**3

#: Pixels (width x height) of one image.
MAX_IMAGE_PIXELS = 100_000_000


def check_count(n: int, limit: int, what: str, where: str) -> int:
    """``n`` when it is an integer in [0, limit], else :class:`InputError` ``"{where}: {what} ..."``."""
    from ._errors import InputError

    if isinstance(n, bool) or not isinstance(n, int) or n < 0:
        raise InputError(f"{where}: {what} must be a whole number >= 0, got {n!r}")
    if n > limit:
        raise InputError(f"{where}: {what} is {n:,}, more than the limit of {limit:,}")
    return n
