"""The supporting ground under vegetation, and the vegetation on it (beyond the paper).

The paper's max-height image takes the top of every voxel column as the surface the vehicle drives
on. Outdoors that top is often grass, leaf litter or the leaves of a low plant, and the edges and
slopes read off it are those of the vegetation (``docs/method.md``, Section 2a). Here each column's
**support** is the highest surface point that is *solid*: not shown permeable by the scans' rays
(a ray passed below it, ``_rays.py``) or by the camera's class (grass or bush standing on the
column's lowest surface point; that lowest point is the ground the grass grows from). Rigid classes
(rock, log, trunk, wall, fence, vehicle, ...) are solid whatever the rays say. A column whose every surface
point is permeable takes the mean support of the solid columns within ``fill_px`` (the ground seen
beside a tuft), else the lowest within ``low_px``, else none (unknown). Where no ray could show
permeability (near the sensor, rays come down steeply onto the tops), the lowest consistent
returns do: a support narrower than a few columns that stands above the surface around it (a grey
opening removes it) is a tuft of grass or litter, and the opened surface is the ground. The permeable part above the support is the
column's **vegetation height**: it slows the vehicle, and is lethal above the vehicle's
``vegetation_max_m`` (``_assess.py``). Edges, steps and slopes are then measured on the support.
"""

from __future__ import annotations

import cv2
import numpy as np

from ._classes import CLASS_NAMES, NUM_CLASSES

__all__ = ["PERMEABLE_CLASSES", "RIGID_CLASSES", "class_solidity", "support_surface"]

#: RUGD classes a vehicle pushes through (up to its ``vegetation_max_m``): never a support.
PERMEABLE_CLASSES = ("grass", "bush")
#: RUGD classes of rigid bodies: always a support (a step, if they stand up), whatever the rays say.
RIGID_CLASSES = (
    "tree",
    "pole",
    "vehicle",
    "container/generic-object",
    "building",
    "log",
    "bicycle",
    "person",
    "fence",
    "sign",
    "rock",
    "picnic-table",
    "bridge",
)

_TABLE = np.zeros(NUM_CLASSES + 1, dtype=np.int8)  # class id + 1 -> -1 permeable, 1 rigid, 0 neither
for _name in PERMEABLE_CLASSES:
    _TABLE[CLASS_NAMES.index(_name) + 1] = -1
for _name in RIGID_CLASSES:
    _TABLE[CLASS_NAMES.index(_name) + 1] = 1


def class_solidity(class_id: np.ndarray) -> np.ndarray:
    """-1 for permeable classes, 1 for rigid ones, 0 otherwise (and unknown, -1); (N,) int -> (N,) int8."""
    ids = np.asarray(class_id, dtype=np.int64)
    ids = np.where((ids >= 0) & (ids < NUM_CLASSES), ids, -1)
    return _TABLE[ids + 1]


def _box_mean(img: np.ndarray, mask: np.ndarray, r: int) -> np.ndarray:
    """Mean of ``img`` over the ``mask`` pixels of each (2r + 1)^2 square; NaN where it holds none."""
    k = (2 * r + 1, 2 * r + 1)
    num = cv2.boxFilter(
        np.where(mask, img, 0).astype(np.float32), -1, k, normalize=False, borderType=cv2.BORDER_CONSTANT
    )
    den = cv2.boxFilter(mask.astype(np.float32), -1, k, normalize=False, borderType=cv2.BORDER_CONSTANT)
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where(den > 0, num / np.maximum(den, 1), np.nan).astype(np.float32)


def _opening(img: np.ndarray, r: int) -> np.ndarray:
    """Grey opening of an image with NaN holes (ignored) by a (2r + 1)^2 square; NaN stays NaN."""
    known = np.isfinite(img)
    k = np.ones((2 * r + 1, 2 * r + 1), np.uint8)
    ero = cv2.erode(
        np.where(known, img, np.inf).astype(np.float32), k, borderType=cv2.BORDER_CONSTANT, borderValue=np.inf
    )
    ero = np.where(known, ero, -np.inf).astype(np.float32)
    out = cv2.dilate(ero, k, borderType=cv2.BORDER_CONSTANT, borderValue=-np.inf)
    return np.where(known, out, np.nan).astype(np.float32)


def support_surface(
    top: np.ndarray,
    solid_top: np.ndarray,
    *,
    fill_px: int,
    low_px: int = 0,
    peak_px: int = 0,
    peak_min_m: float = 0.05,
    peak_max_m: float = np.inf,
    rigid: np.ndarray | None = None,
    upper_bound: np.ndarray | None = None,
    bound_px: int = 0,
) -> tuple[np.ndarray, np.ndarray]:
    """The support and the vegetation height of every column.

    Parameters
    ----------
    top : (A, B) float32 ndarray, m
        Highest surface point of each column; NaN where the column has none.
    solid_top : (A, B) float32 ndarray, m
        Highest solid (not permeable) surface point; NaN where none.
    fill_px : int
        A column with surface points but no solid one takes the mean ``solid_top`` of the columns
        within this many pixels (a square); 0: none.
    low_px : int
        Where that finds none, the lowest ``solid_top`` within this many pixels (a square): the
        deepest the ground under the permeable points can be, so their vegetation height is not
        underestimated (a body floating over ground seen a metre away); 0: none.
    peak_px : int
        The lowest consistent returns: a support narrower than a ``2 peak_px + 1`` square (removed by
        a grey opening with it) that rises more than ``peak_min_m`` above the opened support is a
        tuft, not ground: its rise counts as vegetation (tall, it is lethal all the same); 0: none.
    peak_min_m, peak_max_m : float, m
        The rises a tuft may have: less is noise (and the cut an opening makes on a crest); more is
        a post, a pole, a stem, kept solid (a step).
    rigid : (A, B) bool ndarray, optional
        Columns whose support point is of a rigid class (a narrow rock, a post): never a tuft.
    upper_bound : (A, B) bool ndarray, optional
        Columns whose ``solid_top`` only bounds the ground from above (a bush's lowest return may
        be a leaf mid-plant): their support is the lower of it and the mean ``solid_top`` of the
        other columns within ``bound_px`` that are not ``rigid`` (the ground seen beside the plant;
        the top of a trunk or a log beside it is no ground).
    bound_px : int
        That reach, pixels (a square); 0: none.

    Returns
    -------
    support : (A, B) float32 ndarray, m
        Height of the supporting surface; NaN where no surface point, or no support within reach.
    vegetation : (A, B) float32 ndarray, m
        ``top - support`` (>= 0): the permeable vegetation standing on the support; where it is more
        than ``peak_min_m``, the highest vegetated top of the 3 x 3 columns around less the
        support (a thicket's face is no lower than its top); NaN where the support is unknown.
    """
    support = solid_top.astype(np.float32, copy=True)
    if upper_bound is not None and bound_px > 0 and upper_bound.any():
        ground = np.isfinite(solid_top) & ~upper_bound
        if rigid is not None:
            ground &= ~rigid  # a trunk's or a log's top is no ground
        beside = _box_mean(solid_top, ground, bound_px)
        lower = upper_bound & np.isfinite(beside)
        support[lower] = np.minimum(support[lower], beside[lower])
    missing = np.isfinite(top) & ~np.isfinite(solid_top)
    if fill_px > 0 and missing.any():
        mean = _box_mean(solid_top, np.isfinite(solid_top), fill_px)
        fill = missing & np.isfinite(mean)
        support[fill] = np.minimum(mean[fill], top[fill])
        missing &= ~fill
    if low_px > 0 and missing.any():
        k = np.ones((2 * low_px + 1, 2 * low_px + 1), np.uint8)
        low = cv2.erode(
            np.where(np.isfinite(solid_top), solid_top, np.inf).astype(np.float32),
            k,
            borderType=cv2.BORDER_CONSTANT,
            borderValue=np.inf,
        )
        fill = missing & np.isfinite(low)
        support[fill] = np.minimum(low[fill], top[fill])
    support[~np.isfinite(top)] = np.nan
    if peak_px > 0:
        opened = _opening(support, peak_px)
        with np.errstate(invalid="ignore"):
            rise = support - opened
            peak = (rise > peak_min_m) & (rise <= peak_max_m)
        if rigid is not None:
            peak &= ~rigid
        support[peak] = opened[peak]
    with np.errstate(invalid="ignore"):
        vegetation = np.maximum(top - support, 0.0).astype(np.float32)
        # a column of vegetation is as tall as the vegetation beside it: the face of a thicket is seen
        # lower than its top (the top behind it, in the next column, occludes it)
        vegetated = vegetation > peak_min_m
        canopy = cv2.dilate(
            np.where(vegetated, top, -np.inf).astype(np.float32),
            np.ones((3, 3), np.uint8),
            borderType=cv2.BORDER_CONSTANT,
            borderValue=-np.inf,
        )
        vegetation = np.where(vegetated, np.maximum(vegetation, canopy - support), vegetation).astype(
            np.float32
        )
    return support, vegetation
