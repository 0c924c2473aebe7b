"""Image files and buffers checked before they are decoded: format, size and pixel count.

Decoders allocate what the header promises: a 100 kB PNG can declare 50,000 x 50,000 pixels (7.5 GB
of RGB). PIL raises ``DecompressionBombError`` past twice its own limit (and warns below that);
OpenCV asserts past 2^30 pixels. Here the header alone is read (PIL opens lazily) and the pixel
count compared with :data:`perception.MAX_IMAGE_PIXELS` before anything is decoded.
"""

from __future__ import annotations

import io
import warnings
from pathlib import Path

from .._errors import InputError
from .._limits import MAX_IMAGE_PIXELS

__all__ = ["check_image"]


def check_image(source: str | Path | bytes, *, where: str) -> tuple[int, int] | None:
    """Width and height of an image file or encoded buffer, read from its header only.

    Returns
    -------
    (width, height) or None
        None when PIL cannot read the header (an unknown format or a broken file: the decoder says
        which; OpenCV decodes under its own limit of 2^30 pixels).

    Raises
    ------
    InputError
        ``"{where}: ..."``: more than :data:`MAX_IMAGE_PIXELS` pixels, or none.
    """
    from PIL import Image, UnidentifiedImageError

    stream = io.BytesIO(source) if isinstance(source, bytes | bytearray | memoryview) else source
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", Image.DecompressionBombWarning)
            with Image.open(stream) as im:
                w, h = im.size
    except (UnidentifiedImageError, OSError, ValueError, SyntaxError, EOFError):
        return None  # not a header PIL can read: the decoder reports what is wrong
    except Image.DecompressionBombError:
        raise InputError(
            f"{where}: the image declares more than {2 * Image.MAX_IMAGE_PIXELS:,} pixels (the limit is "
            f"{MAX_IMAGE_PIXELS:,})"
        ) from None
    if w * h > MAX_IMAGE_PIXELS:
        raise InputError(
            f"{where}: {w} x {h} = {w * h:,} pixels, more than the limit of {MAX_IMAGE_PIXELS:,}"
        )
    if w <= 0 or h <= 0:
        raise InputError(f"{where}: empty image ({w} x {h} pixels)")
    return w, h
