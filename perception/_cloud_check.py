"""The checks of an analysed cloud read from a file: every field's dtype, shape and value range.

A cloud written by :func:`perception.save_analysed` always passes; a hand-made or damaged one with
T outside [0, 1], negative free heights, class id 999 or layer -3 is refused with the field named,
instead of being rasterised into a cost grid that looks plausible.
"""

from __future__ import annotations

import math
from collections.abc import Mapping

import numpy as np

from ._classes import NUM_CLASSES
from ._errors import InputError, value_text
from ._params import VOXEL_RANGE_M

__all__ = ["check_analysed_arrays", "check_voxel"]

# field -> (lowest, highest) allowed value; NaN is allowed in float fields ("not computed")
_RANGES: dict[str, tuple[float, float]] = {
    "traversability": (0.0, 1.0),
    "slope_deg": (0.0, 90.0),
    "roughness": (0.0, math.inf),
    "step_m": (0.0, math.inf),
    "vegetation_m": (0.0, math.inf),
    "slope_radius_m": (0.0, math.inf),
    "gap_m": (0.0, math.inf),
    "class_id": (-1, NUM_CLASSES - 1),
    "layer": (0, 127),
    "last_seen": (-1, 2**31 - 1),
}


def check_analysed_arrays(
    arrays: Mapping[str, np.ndarray], fields: Mapping[str, tuple[np.dtype, str]], where: str
) -> dict[str, np.ndarray]:
    """The arrays of ``fields`` cast to their dtypes, after checking what they hold.

    Parameters
    ----------
    arrays : mapping of str to ndarray
        As read from the file; every key of ``fields`` must be present.
    fields : mapping of str to (dtype, meaning)
        :data:`perception.FIELDS`.
    where : str
        The file, for messages.

    Raises
    ------
    InputError
        ``"{where}: field 'name' ..."``: not numeric, a value that does not fit its dtype, a
        non-finite ``xyz``, a value outside its range (T in [0, 1], class id in [-1, 24], ...).
    """
    out: dict[str, np.ndarray] = {}
    for name, (dtype, _) in fields.items():
        arr = np.asarray(arrays[name])
        if arr.dtype.kind not in "biuf" or arr.dtype.shape != ():
            raise InputError(f"{where}: field '{name}' must be numbers, got dtype {arr.dtype}")
        with np.errstate(invalid="ignore"):
            if dtype.kind in "biu" and arr.dtype.kind == "f":
                bad = ~np.isfinite(arr) | (arr != np.round(arr))
                if bad.any():
                    raise InputError(
                        f"{where}: field '{name}' must be whole numbers, got {value_text(arr[bad].flat[0])}"
                    )
            if dtype.kind == "b":
                # a stored bool is one byte, and numpy takes any byte (an NPZ made by hand): 2 is
                # True to sum() but ~2 is True too, so only the bytes 0 and 1 are read as bool
                raw = arr.view(np.uint8) if arr.dtype.kind == "b" else arr
                bad = (raw != 0) & (raw != 1)
                if bad.any():
                    raise InputError(
                        f"{where}: field '{name}' must be 0 or 1, got {value_text(raw[bad].flat[0])}"
                    )
            if name == "xyz" and arr.size and not np.isfinite(arr).all():
                raise InputError(f"{where}: field 'xyz' holds NaN or inf (an analysed cloud has none)")
            if name in _RANGES and arr.size:
                lo, hi = _RANGES[name]
                bad = (arr < lo) | (arr > hi)
                if arr.dtype.kind == "f" and dtype.kind != "f":
                    bad |= np.isnan(arr)
                if bad.any():
                    raise InputError(
                        f"{where}: field '{name}' must be in [{lo:g}, {hi:g}], got {value_text(arr[bad].flat[0])}"
                    )
        out[name] = arr.astype(dtype, copy=False)
    return out


def check_voxel(value: object, where: str) -> float:
    """The cloud's ``voxel_m`` as a float in :data:`VOXEL_RANGE_M`; InputError otherwise."""
    v = np.asarray(value)
    if v.shape != () or v.dtype.kind not in "iuf" or not math.isfinite(float(v)):
        raise InputError(f"{where}: 'voxel_m' must be one finite number, got {value!r}")
    lo, hi = VOXEL_RANGE_M
    if not lo <= float(v) <= hi:
        raise InputError(f"{where}: 'voxel_m' must be in [{lo:g}, {hi:g}] m, got {float(v):g}")
    return float(v)
