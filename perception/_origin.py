"""A local origin for geo-referenced input: UTM clouds analysed near zero, the shift recorded.

A LAS tile in UTM has x ~ 273,500 m and y ~ 5,274,500 m: beyond the voxel keys' range and where a
float32 keeps only half a metre. The readers give float64 points; :func:`shift_frame` subtracts one
origin from every frame in float64 (points, sensor pose and camera extrinsics together), and the
origin is recorded in every output (``AnalysedCloud.local_origin_m``, ``CostGrid.local_origin_m``,
PLAN.json), so that ``input = output + local_origin_m`` maps results back without loss.

:func:`resolve_origin` picks it: ``"auto"`` (default) shifts each axis whose median over the first
scan lies more than :data:`AUTO_ORIGIN_REACH_M` from zero by that median rounded to
:data:`AUTO_ORIGIN_STEP_M` (a local frame -- odometry, map, base_link -- stays as it is; a UTM tile is
moved to its own neighbourhood, elevations stay elevations); ``"none"`` keeps the input's frame; three
numbers are the origin itself.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import replace
from typing import TYPE_CHECKING

import numpy as np

from ._errors import InputError

if TYPE_CHECKING:
    from .io import Frame

__all__ = ["AUTO_ORIGIN_REACH_M", "AUTO_ORIGIN_STEP_M", "parse_origin", "resolve_origin", "shift_frame"]

#: ``auto`` leaves an axis alone when the first scan's median lies within this distance of zero, m.
AUTO_ORIGIN_REACH_M = 1000.0

#: ``auto`` rounds the origin to multiples of this, m (a multiple of every usual voxel edge, so the
#: perception's world-aligned voxel lattice stays where it was).
AUTO_ORIGIN_STEP_M = 100.0


def parse_origin(text: str) -> str | tuple[float, float, float]:
    """Read ``--origin``: ``auto``, ``none`` or ``X,Y,Z`` (m).

    Raises
    ------
    InputError
        Anything else, naming the option.
    """
    t = text.strip().lower()
    if t in ("auto", "none"):
        return t
    try:
        values = tuple(float(v) for v in t.split(","))
    except ValueError:
        values = ()
    if len(values) != 3 or not all(math.isfinite(v) for v in values):
        raise InputError(f"--origin must be auto, none or X,Y,Z in metres, got {text!r}")
    return values  # type: ignore[return-value]


def resolve_origin(spec: str | Sequence[float] | None, points: np.ndarray) -> np.ndarray:
    """The origin to subtract, from ``spec`` and the first scan's points.

    Parameters
    ----------
    spec : "auto", "none", None (= "none") or (3,) floats, m
    points : (N, 3) float64 ndarray, m
        The first scan in the world frame (NaN rows are ignored).

    Returns
    -------
    (3,) float64 ndarray, m
    """
    if isinstance(spec, str):
        spec = parse_origin(spec)
    if spec is None or (isinstance(spec, str) and spec == "none"):
        return np.zeros(3)
    if isinstance(spec, str):  # auto
        p = np.asarray(points, dtype=np.float64).reshape(-1, 3)
        p = p[np.isfinite(p).all(axis=1)]
        if not len(p):
            return np.zeros(3)
        median = np.median(p, axis=0)
        far = np.abs(median) > AUTO_ORIGIN_REACH_M
        return np.where(far, np.round(median / AUTO_ORIGIN_STEP_M) * AUTO_ORIGIN_STEP_M, 0.0)
    origin = np.asarray(spec, dtype=np.float64).reshape(-1)
    if origin.shape != (3,) or not np.all(np.isfinite(origin)):
        raise InputError(f"origin must be three finite numbers (x, y, z), got {spec!r}")
    return origin


def shift_frame(frame: Frame, origin: np.ndarray) -> Frame:
    """``frame`` in the frame moved by ``-origin``: points, sensor and vehicle poses and camera extrinsics
    (float64).

    Parameters
    ----------
    frame : perception.io.Frame
    origin : (3,) float64 ndarray, m

    Returns
    -------
    perception.io.Frame
        The same frame when ``origin`` is zero.
    """
    origin = np.asarray(origin, dtype=np.float64)
    if not origin.any():
        return frame
    pose = np.array(frame.T_world_from_sensor, dtype=np.float64)
    pose[:3, 3] -= origin
    world_from_local = np.eye(4)
    world_from_local[:3, 3] = origin  # local = world - origin
    images = tuple(
        replace(ci, camera=ci.camera.with_extrinsic(ci.camera.T_cam_from_ref @ world_from_local))
        for ci in frame.images
    )
    points = np.asarray(frame.points, dtype=np.float64) - origin
    base = None
    if frame.T_world_from_base is not None:
        base = np.array(frame.T_world_from_base, dtype=np.float64)
        base[:3, 3] -= origin
    return replace(frame, points=points, T_world_from_sensor=pose, images=images, T_world_from_base=base)
