"""RUGD's 25-class ontology: ids 0-24, names and colours.

Read once from the copy of ``RUGD_annotation-colormap.txt`` shipped in ``perception/data`` (lines of
``id name R G B``). The simulator, the segmentation model and the vehicles' ``[ground]`` tables all use
these names. ``-1`` is the id of an unlabelled point (``UNKNOWN_CLASS``).
"""

from __future__ import annotations

from functools import lru_cache
from importlib import resources
from pathlib import Path

import numpy as np

from ._errors import InputError

__all__ = [
    "CLASS_COLORS",
    "CLASS_NAMES",
    "NUM_CLASSES",
    "UNKNOWN_CLASS",
    "class_id",
    "colors_to_ids",
    "ids_to_colors",
    "read_colormap",
]

UNKNOWN_CLASS = -1


def read_colormap(path: str | Path) -> tuple[tuple[str, ...], np.ndarray]:
    """Read a RUGD colour map file.

    Parameters
    ----------
    path : str or Path
        A text file with one ``id name R G B`` line per class, ids 0..K-1 in order.

    Returns
    -------
    names : tuple of str
        Class names by id.
    colors : (K, 3) uint8 ndarray
        RGB colour of each class.
    """
    names: list[str] = []
    colors: list[tuple[int, int, int]] = []
    for lineno, line in enumerate(Path(path).read_text().splitlines(), 1):
        if not line.strip():
            continue
        parts = line.split()
        if len(parts) != 5 or not parts[0].isdigit() or int(parts[0]) != len(names):
            raise InputError(f"{path}:{lineno}: expected 'id name R G B' with id {len(names)}, got {line!r}")
        rgb = tuple(int(v) for v in parts[2:])
        if not all(0 <= v <= 255 for v in rgb):
            raise InputError(f"{path}:{lineno}: colour values must be 0-255, got {rgb}")
        names.append(parts[1])
        colors.append(rgb)  # type: ignore[arg-type]
    return tuple(names), np.asarray(colors, dtype=np.uint8)


def _shipped() -> tuple[tuple[str, ...], np.ndarray]:
    ref = resources.files("perception") / "data" / "rugd_colormap.txt"
    with resources.as_file(ref) as p:
        return read_colormap(p)


CLASS_NAMES, CLASS_COLORS = _shipped()
CLASS_COLORS.setflags(write=False)
NUM_CLASSES = len(CLASS_NAMES)


def class_id(name: str) -> int:
    """Id of the RUGD class ``name`` (``'unknown'`` gives ``UNKNOWN_CLASS``)."""
    if name == "unknown":
        return UNKNOWN_CLASS
    try:
        return CLASS_NAMES.index(name)
    except ValueError:
        raise InputError(f"unknown RUGD class {name!r}; known: {', '.join(CLASS_NAMES)}") from None


@lru_cache(maxsize=1)
def _color_lut() -> np.ndarray:
    lut = np.full(1 << 24, -1, dtype=np.int16)
    keys = (CLASS_COLORS[:, 0].astype(np.int64) << 16) | (CLASS_COLORS[:, 1].astype(np.int64) << 8)
    keys |= CLASS_COLORS[:, 2]
    lut[keys] = np.arange(NUM_CLASSES, dtype=np.int16)
    return lut


def colors_to_ids(mask_rgb: np.ndarray) -> np.ndarray:
    """Turn a colour-coded RUGD mask into class ids.

    Parameters
    ----------
    mask_rgb : (H, W, 3) uint8 ndarray
        Colour mask in RUGD's palette.

    Returns
    -------
    (H, W) int16 ndarray
        Class id per pixel; colours outside the palette give ``UNKNOWN_CLASS``.
    """
    m = np.asarray(mask_rgb)
    if m.ndim != 3 or m.shape[2] < 3:
        raise InputError(f"mask must be (H, W, 3) RGB, got shape {m.shape}")
    m = m[..., :3].astype(np.int64)
    return _color_lut()[(m[..., 0] << 16) | (m[..., 1] << 8) | m[..., 2]]


def ids_to_colors(ids: np.ndarray) -> np.ndarray:
    """Colour class ids with RUGD's palette; ``UNKNOWN_CLASS`` (and any id out of range) is black.

    Parameters
    ----------
    ids : (...,) integer ndarray

    Returns
    -------
    (..., 3) uint8 ndarray
    """
    ids = np.asarray(ids)
    ok = (ids >= 0) & (ids < NUM_CLASSES)
    out = np.zeros((*ids.shape, 3), dtype=np.uint8)
    out[ok] = CLASS_COLORS[ids[ok]]
    return out
