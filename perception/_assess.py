"""The final assessment (the paper's Section 3.5, Eq. 2 as corrected in ``docs/method.md``).

The printed Eq. 2, ``T = 1 - (1 - g)(w_theta theta/theta_max + w_h h/h_max)``, gives T = 1 on the worst
ground (g = 1) whatever the slope and step, the opposite of the text ("1 = bad ground"). We implement
the text's intent::

    T = (1 - g) (1 - w_theta theta/theta_max - w_h h/h_max),   T = 0 if theta > theta_max or h > h_max,

clipped to [0, 1]: perfect ground, flat and without a step, gives 1; bad ground (g = 1) gives 0.

Unknown inputs stay unknown: a NaN slope (no plane at any radius, ``_slope.py``) or step gives T
NaN, never traversable evidence, unless another input alone is lethal.

One addition to Eq. 2 (``docs/method.md``, "Vegetation"): slope and step are measured on the
supporting ground, and the permeable vegetation standing on it (height v, m) slows the vehicle by a
third factor, ``(1 - w_vegetation v / vegetation_max_m)``, and is lethal above
``vegetation_max_m``: grass the vehicle pushes through is no wall, a thicket taller than it can push
through is.
"""

from __future__ import annotations

import numpy as np

from ._errors import InputError
from ._vehicle import Vehicle

__all__ = ["assess"]


def _optional(values: np.ndarray | None, name: str, shape: tuple[int, ...]) -> np.ndarray | None:
    """An optional per-point input as float64, checked against the inputs' shape."""
    if values is None:
        return None
    if np.shape(values) != shape:
        raise InputError(f"assess: {name} {np.shape(values)} must have the shape {shape} of the inputs")
    return np.asarray(values, dtype=np.float64)


def assess(
    slope_deg: np.ndarray,
    step_m: np.ndarray,
    g: np.ndarray,
    vehicle: Vehicle,
    *,
    roughness_m: np.ndarray | None = None,
    drop_m: np.ndarray | None = None,
    vegetation_m: np.ndarray | None = None,
) -> np.ndarray:
    """Traversability T of each point.

    Parameters
    ----------
    slope_deg : (N,) float ndarray, degrees
        Surface slope theta; NaN = unknown.
    step_m : (N,) float ndarray, m
        Step height h (0 where no edge); NaN = unknown.
    g : (N,) float ndarray or scalar
        Ground factor in [0, 1] (1 bad ground, 0 perfect), e.g. ``vehicle.ground_factor(class_id)``.
    vehicle : Vehicle
        Supplies theta_max_deg, h_max, w_theta and w_h.
    roughness_m : (N,) float ndarray, m, optional
        RMS distance of the slope neighbourhood to its best plane; used only where the slope is NaN
        (no plane): ``2 * roughness_m > h_max`` is lethal. NaN or omitted: no such rule.
    vegetation_m : (N,) float ndarray, m, optional
        Height of the permeable vegetation above the supporting ground: T times
        ``1 - w_vegetation v / vegetation_max_m``, 0 above ``vegetation_max_m``. NaN or omitted: none.
    drop_m : (N,) float ndarray, m, optional
        Fall proven beyond the point towards unseen ground, steeper than theta_max (``_drops.py``):
        finite is lethal. NaN or omitted: none.

    Returns
    -------
    (N,) float32 ndarray
        T in [0, 1]; 0 where the slope exceeds theta_max_deg, the step exceeds h_max or a slope-less
        neighbourhood is rougher than h_max / 2 or a steep drop is proven beyond the point (even if
        the other input is unknown); NaN where a
        needed input is unknown.

    Raises
    ------
    InputError
        When the arrays do not broadcast to one shape or g is outside [0, 1].

    Examples
    --------
    >>> from perception import load_vehicle
    >>> tall = load_vehicle("tall")  # theta_max 30 deg, h_max 0.25 m, w_theta = w_h = 0.5
    >>> assess(np.array([0.0, 15.0, 31.0]), np.array([0.0, 0.125, 0.0]), 0.0, tall).tolist()
    [1.0, 0.5, 0.0]
    >>> nan = float("nan")  # no plane: unknown, unless its roughness is a step above h_max / 2
    >>> assess(np.array([nan, nan]), np.zeros(2), 0.0, tall, roughness_m=np.array([0.05, 0.2])).tolist()
    [nan, 0.0]
    """
    try:
        theta, h, gg = np.broadcast_arrays(
            np.asarray(slope_deg, dtype=np.float64),
            np.asarray(step_m, dtype=np.float64),
            np.asarray(g, dtype=np.float64),
        )
    except ValueError:
        raise InputError(
            f"assess: slope_deg {np.shape(slope_deg)}, step_m {np.shape(step_m)} and g {np.shape(g)} "
            "do not broadcast to one shape"
        ) from None
    if np.any((gg < 0) | (gg > 1)):
        raise InputError("assess: g must be in [0, 1]")
    rough = _optional(roughness_m, "roughness_m", theta.shape)
    drop = _optional(drop_m, "drop_m", theta.shape)
    veg = _optional(vegetation_m, "vegetation_m", theta.shape)
    with np.errstate(invalid="ignore"):
        t = (1.0 - gg) * (
            1.0 - vehicle.w_theta * theta / vehicle.theta_max_deg - vehicle.w_h * h / vehicle.h_max
        )
        lethal = (theta > vehicle.theta_max_deg) | (h > vehicle.h_max)
        if veg is not None:
            v = np.nan_to_num(np.maximum(veg, 0.0), nan=0.0)
            if vehicle.vegetation_max_m > 0:
                t = t * (1.0 - vehicle.w_vegetation * np.minimum(v / vehicle.vegetation_max_m, 1.0))
            lethal |= v > vehicle.vegetation_max_m
        t = np.clip(t, 0.0, 1.0)  # keeps NaN
        if rough is not None:
            lethal |= np.isnan(theta) & (2.0 * rough > vehicle.h_max)
        if drop is not None:
            lethal |= np.isfinite(drop)
    t = np.where(lethal, 0.0, t)
    return t.astype(np.float32)
