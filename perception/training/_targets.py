"""Training targets across label sets, and the six coarse classes the real frames are scored on.

The model's head has RUGD's 25 classes. A label set with coarser classes (YCOR: "high vegetation",
"trail", "obstacle") supervises the *group* of RUGD classes its class stands for: the loss of such a
pixel is ``-log(sum of the softmax over the group)``, so the model is free to say tree or bush for
high vegetation but not grass. A training label is a *target id*:

- ``0 .. 24``: one RUGD class (RUGD frames, simulator renders, and YCOR classes with one meaning);
- ``25 ..``: a group of RUGD classes (:data:`TARGET_GROUPS`), ids in that order;
- ``-1``: ignored.

The six coarse classes (:data:`COARSE_NAMES`) are what every label set can say: sky, trail ground,
grass, vegetation, water, obstacle. Each RUGD class and each target maps onto one of them (``void``
onto none); :func:`coarse_of_prediction` and :func:`coarse_of_target` do the mapping for scores.
"""

from __future__ import annotations

from types import MappingProxyType

import numpy as np

from .._classes import CLASS_NAMES, NUM_CLASSES, UNKNOWN_CLASS

__all__ = [
    "COARSE_MEMBERS",
    "COARSE_NAMES",
    "NUM_TARGETS",
    "TARGET_GROUPS",
    "TARGET_NAMES",
    "YCOR_CLASSES",
    "YCOR_TARGETS",
    "coarse_of_prediction",
    "coarse_of_target",
    "group_matrix",
    "ycor_lut",
]

#: The coarse classes, in id order (0-5).
COARSE_NAMES = ("sky", "trail ground", "grass", "vegetation", "water", "obstacle")

#: RUGD classes of each coarse class; ``void`` is in none (a void prediction is always wrong).
COARSE_MEMBERS = MappingProxyType(
    {
        "sky": ("sky",),
        "trail ground": ("dirt", "sand", "asphalt", "gravel", "mulch", "rock-bed", "bridge", "concrete"),
        "grass": ("grass",),
        "vegetation": ("tree", "bush"),
        "water": ("water",),
        "obstacle": (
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
        ),
    }
)

#: Groups of RUGD classes that a coarser label supervises, by name; target id = 25 + position.
#: Where a coarse label's meaning is ambiguous (a trail may be dirt, gravel, mulch or paved; an
#: obstacle anything solid) it supervises the whole coarse class.
TARGET_GROUPS = MappingProxyType(
    {
        "trail ground": COARSE_MEMBERS["trail ground"],
        "vegetation": COARSE_MEMBERS["vegetation"],
        "obstacle": COARSE_MEMBERS["obstacle"],
    }
)
TARGET_NAMES = (*CLASS_NAMES, *TARGET_GROUPS)
NUM_TARGETS = len(TARGET_NAMES)

#: YCOR's label ids (palette PNG values) and names.
YCOR_CLASSES = (
    "void",
    "sky",
    "rough trail",
    "smooth trail",
    "traversable grass",
    "high vegetation",
    "non-traversable low vegetation",
    "puddle",
    "obstacle",
)
#: Target of each YCOR class: void (incl. the ego hood) is ignored; high vegetation is tree or bush,
#: low vegetation bush, a puddle water, both trails trail ground, an obstacle any solid object.
YCOR_TARGETS = MappingProxyType(
    {
        "void": "ignore",
        "sky": "sky",
        "rough trail": "trail ground",
        "smooth trail": "trail ground",
        "traversable grass": "grass",
        "high vegetation": "vegetation",
        "non-traversable low vegetation": "bush",
        "puddle": "water",
        "obstacle": "obstacle",
    }
)


def group_matrix() -> np.ndarray:
    """Which RUGD classes each target stands for.

    Returns
    -------
    (NUM_TARGETS, 25) bool ndarray
        Row t: the classes whose summed probability target t supervises (one class for t < 25).
    """
    g = np.zeros((NUM_TARGETS, NUM_CLASSES), dtype=bool)
    g[np.arange(NUM_CLASSES), np.arange(NUM_CLASSES)] = True
    for i, members in enumerate(TARGET_GROUPS.values()):
        g[NUM_CLASSES + i, [CLASS_NAMES.index(m) for m in members]] = True
    return g


def ycor_lut() -> np.ndarray:
    """(256,) int16 lookup: YCOR label value -> target id (-1 for void and unknown values)."""
    lut = np.full(256, UNKNOWN_CLASS, dtype=np.int16)
    for i, name in enumerate(YCOR_CLASSES):
        target = YCOR_TARGETS[name]
        if target != "ignore":
            lut[i] = TARGET_NAMES.index(target)
    return lut


def _coarse_lut(names: tuple[str, ...]) -> np.ndarray:
    lut = np.full(len(names), UNKNOWN_CLASS, dtype=np.int16)
    for c, (coarse, members) in enumerate(COARSE_MEMBERS.items()):
        for i, name in enumerate(names):
            if name in members or name == coarse:
                lut[i] = c
    return lut


_PRED_LUT = _coarse_lut(CLASS_NAMES)
_TARGET_LUT = _coarse_lut(TARGET_NAMES)


def coarse_of_prediction(class_id: np.ndarray) -> np.ndarray:
    """Coarse class (0-5) of predicted RUGD ids; -1 for ``void`` and for no class (-1)."""
    c = np.asarray(class_id)
    ok = (c >= 0) & (c < NUM_CLASSES)
    return np.where(ok, _PRED_LUT[np.where(ok, c, 0)], UNKNOWN_CLASS).astype(np.int16)


def coarse_of_target(target: np.ndarray) -> np.ndarray:
    """Coarse class (0-5) of target ids; -1 for ignored pixels and RUGD's ``void``."""
    t = np.asarray(target)
    ok = (t >= 0) & (t < NUM_TARGETS)
    return np.where(ok, _TARGET_LUT[np.where(ok, t, 0)], UNKNOWN_CLASS).astype(np.int16)
