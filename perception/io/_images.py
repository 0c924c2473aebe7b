"""Image files and buffers checked before they are decoded: format, size and pixel count; 16-bit
pixels brought to 8 bits.

Decoders allocate what the header promises: a 100 kB PNG can declare 50,000 x 50,000 pixels (7.5 GB
of RGB). PIL raises ``DecompressionBombError`` past twice its own limit (and warns below that);
OpenCV asserts past 2^30 pixels. Here the header alone is read (PIL opens lazily) and the pixel
count compared with :data:`perception.MAX_IMAGE_PIXELS` before anything is decoded.
"""

from __future__ import annotations

import io
import warnings
from pathlib import Path

import numpy as np

from .._errors import InputError
from .._limits import MAX_IMAGE_PIXELS

__all__ = ["check_image", "to_8bit"]


def to_8bit(img: np.ndarray) -> np.ndarray:
    """16-bit pixels as 8-bit ones, by the power of two that fits the image's highest value.

    A camera that writes 10 or 12 bits into 16-bit pixels (mono16, 16UC1, 16-bit PNGs) uses the low
    bits: keeping the top 8 of 16 would make its images nearly black (a 12-bit value is at most 15
    there). So the shift is the bits the highest value needs, less 8: a full-range 16-bit image
    keeps its top 8 bits, a 12-bit one its top 8 of 12. Every pixel of one image gets the same shift.

    Parameters
    ----------
    img : ndarray, uint8 or uint16
        Any shape; uint8 is returned as it is.

    Returns
    -------
    ndarray, uint8
    """
    if img.dtype == np.uint8:
        return img
    shift = max(int(img.max(initial=0)).bit_length() - 8, 0)
    return (img >> shift).astype(np.uint8)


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
