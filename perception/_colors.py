"""Colours for viewers: T from red (lethal) through yellow to green (perfect), RUGD classes, grey unknown.

One place for the colour schemes every output shares: the PLY files (:func:`perception.save_analysed`),
the rerun recording and the report's pictures.
"""

from __future__ import annotations

import numpy as np

from ._classes import NUM_CLASSES, ids_to_colors

__all__ = ["UNKNOWN_COLOR", "class_colors", "traversability_colors"]

#: RGB of a point without a value (T not assessed, class unknown): mid grey.
UNKNOWN_COLOR = (128, 128, 128)


def traversability_colors(t: np.ndarray) -> np.ndarray:
    """Colour T for a viewer: matplotlib's ``RdYlGn`` (red 0 = lethal, yellow 0.5, green 1 = perfect).

    Parameters
    ----------
    t : (N,) float ndarray
        T in [0, 1]; NaN (not assessed) is :data:`UNKNOWN_COLOR`.

    Returns
    -------
    (N, 3) uint8 ndarray, RGB
    """
    from matplotlib import colormaps

    t = np.asarray(t, dtype=np.float64).reshape(-1)
    rgb = (colormaps["RdYlGn"](np.clip(np.nan_to_num(t, nan=0.0), 0.0, 1.0))[:, :3] * 255).astype(np.uint8)
    rgb[~np.isfinite(t)] = UNKNOWN_COLOR
    return rgb


def class_colors(class_id: np.ndarray) -> np.ndarray:
    """Colour RUGD class ids with RUGD's palette; unknown (-1, or out of range) is :data:`UNKNOWN_COLOR`.

    Parameters
    ----------
    class_id : (N,) integer ndarray

    Returns
    -------
    (N, 3) uint8 ndarray, RGB
    """
    ids = np.asarray(class_id).reshape(-1)
    rgb = ids_to_colors(ids)
    rgb[(ids < 0) | (ids >= NUM_CLASSES)] = UNKNOWN_COLOR
    return rgb
