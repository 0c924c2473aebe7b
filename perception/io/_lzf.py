"""LZF decompression (liblzf's format, as PCL's ``binary_compressed`` PCD bodies use it).

No maintained LZF package is a dependency, and Open3D's decoder is reachable only through its PCD
reader, which crashes on several valid layouts (``_plypcd``). The format is a stream of tokens: a
control byte below 32 starts a literal run of ``ctrl + 1`` bytes; any other is a back reference
copying ``(ctrl >> 5) + 2`` bytes (``7`` there: one more length byte follows) from
``((ctrl & 31) << 8) + next_byte + 1`` bytes back in the output, possibly overlapping what it writes.

One Python step per token, each a slice copy: about 0.07 s per MB of output (``bench/io.py``: the
marv scan's 91,900 returns with intensity and a colour word, 1.8 MB, in 131 ms of reading).
"""

from __future__ import annotations

__all__ = ["lzf_decompress"]


def lzf_decompress(src: bytes, size: int) -> bytes:
    """The ``size`` bytes that the LZF stream ``src`` decodes to.

    Parameters
    ----------
    src : bytes
        The compressed stream, nothing before or after it.
    size : int
        The decoded size the container declares; decoding to more or fewer bytes is an error.

    Returns
    -------
    bytes
        Exactly ``size`` bytes.

    Raises
    ------
    ValueError
        Corrupt stream: a run past the end of ``src``, a back reference before the start of the
        output, or a decoded size other than ``size``. The message names which.
    """
    out = bytearray()
    n = len(src)
    i = 0
    try:
        while i < n:
            ctrl = src[i]
            i += 1
            if ctrl < 32:  # literal run
                j = i + ctrl + 1
                if j > n:
                    raise ValueError(f"a literal run at byte {i - 1} goes past the end of the data")
                out += src[i:j]
                i = j
                continue
            length = (ctrl >> 5) + 2
            if length == 9:
                length += src[i]
                i += 1
            o = len(out)
            start = o - ((ctrl & 31) << 8) - src[i] - 1
            i += 1
            if start < 0:
                raise ValueError(f"a back reference at byte {i} points before the start of the output")
            if o + length > size:
                raise ValueError(f"the data decodes to more than the {size:,} bytes declared")
            stop = start + length
            if stop <= o:
                out += out[start:stop]
            else:  # overlaps what it writes: the last (o - start) bytes repeat
                pattern = out[start:o]
                out += (pattern * (length // len(pattern) + 1))[:length]
    except IndexError:  # a back reference's length or offset byte is missing
        raise ValueError("the data ends inside a back reference") from None
    if len(out) != size:
        raise ValueError(f"the data decodes to {len(out):,} bytes, not the {size:,} declared")
    return bytes(out)
