"""Scan-to-map registration: refine a scan's given pose against the database before it is fused.

Poses from odometry, GNSS or a recording's ground truth are good to a few centimetres and a few
tenths of a degree, and a sweep taken while driving is not de-skewed. Fused as given, two scans of
the same ground become two surfaces a few centimetres apart, and the max-height image turns them into
rises between columns (SemanticKITTI seq00: frames 0 and 2 disagree by 3.3 cm median on the ground,
32 % of the shared 0.5 m cells by more than 5 cm; `docs/real-data.md`). Elevation mappers fuse such
heights with their variance; this stack fuses voxels, so it corrects the pose instead, as LiDAR
odometry does (point-to-plane ICP, Chen and Medioni 1992; open3d's implementation).

:func:`register_scan` aligns the scan, voxel-downsampled, to the database's points within
``range_m`` of the sensor (normals from their neighbourhoods) starting from the given pose. The
correction is kept only when it is trustworthy, else the given pose stands and the reason is
reported:

- enough of the scan matches the map (``fitness >= min_fitness``);
- the correction is small (``<= max_translation_m`` and ``max_rotation_deg``): a large one means a
  wrong match, not a pose error;
- the geometry constrains every direction: the matched points' normals span 3-D (the smallest
  eigenvalue of their scatter over the largest >= ``min_constraint``). On a bare plane ICP slides
  freely along it, so such a correction is refused.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ._errors import ConfigError, InputError
from ._scan_inputs import finite_rows

__all__ = ["Registration", "RegistrationParams", "register_scan"]


@dataclass(frozen=True)
class RegistrationParams:
    """How a scan is aligned to the map (:func:`register_scan`).

    Attributes
    ----------
    voxel_m : float
        Both clouds are downsampled to this voxel before matching, m.
    max_distance_m : float
        Largest distance of a matched pair, m (bounds the pose error that can be found).
    range_m : float
        Map points farther than this from the sensor are left out, m.
    max_iterations : int
        ICP iterations.
    min_fitness : float
        Share of the scan's downsampled points that must find a map point within
        ``max_distance_m`` after alignment.
    max_translation_m, max_rotation_deg : float
        Largest correction kept: how far it moves the sensor, m, and its angle, degrees.
    min_constraint : float
        Smallest eigenvalue over the largest of the matched normals' scatter matrix: below it the
        geometry leaves a direction unconstrained (a bare plane: 0).
    """

    voxel_m: float = 0.2
    max_distance_m: float = 0.5
    range_m: float = 40.0
    max_iterations: int = 30
    min_fitness: float = 0.5
    max_translation_m: float = 1.0
    max_rotation_deg: float = 3.0
    min_constraint: float = 0.02

    def validate(self) -> RegistrationParams:
        """Check every field and return ``self``; :class:`ConfigError` names a bad one."""
        for name in ("voxel_m", "max_distance_m", "range_m", "max_translation_m", "max_rotation_deg"):
            v = getattr(self, name)
            if not (isinstance(v, int | float) and math.isfinite(v) and v > 0):
                raise ConfigError(f"RegistrationParams.{name} must be a finite number > 0, got {v!r}")
        if (
            not isinstance(self.max_iterations, int)
            or isinstance(self.max_iterations, bool)
            or self.max_iterations < 1
        ):
            raise ConfigError(
                f"RegistrationParams.max_iterations must be an integer >= 1, got {self.max_iterations!r}"
            )
        for name in ("min_fitness", "min_constraint"):
            v = getattr(self, name)
            if not (isinstance(v, int | float) and 0 <= v <= 1):
                raise ConfigError(f"RegistrationParams.{name} must be in [0, 1], got {v!r}")
        return self


@dataclass(frozen=True)
class Registration:
    """The outcome of aligning one scan to the map.

    Attributes
    ----------
    correction : (4, 4) float64 ndarray
        World -> world transform applied to the scan (its points, sensor and base poses, cameras);
        the identity when not ``accepted``.
    accepted : bool
    reason : str
        Why the correction was refused ("" when accepted).
    fitness : float
        Share of the scan's downsampled points matched after alignment.
    rmse_m : float
        RMS distance of the matched pairs, m.
    translation_m, rotation_deg : float
        Size of the correction ICP found (kept or not): how far it moves the sensor, m, and its
        rotation angle, degrees.
    constraint : float
        Smallest over largest eigenvalue of the matched normals' scatter.
    """

    correction: np.ndarray
    accepted: bool
    reason: str
    fitness: float
    rmse_m: float
    translation_m: float
    rotation_deg: float
    constraint: float

    def to_dict(self) -> dict[str, object]:
        """JSON-ready summary (the correction's size, not its matrix)."""
        return {
            "accepted": self.accepted,
            "reason": self.reason,
            "fitness": round(self.fitness, 4),
            "rmse_m": round(self.rmse_m, 4),
            "translation_m": round(self.translation_m, 4),
            "rotation_deg": round(self.rotation_deg, 4),
            "constraint": round(self.constraint, 4),
        }


def _cloud(points: np.ndarray, voxel_m: float):
    import open3d as o3d

    pc = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(np.asarray(points, dtype=np.float64)))
    return pc.voxel_down_sample(voxel_m)


def register_scan(
    map_points: np.ndarray,
    scan_points: np.ndarray,
    origin: np.ndarray,
    params: RegistrationParams = RegistrationParams(),
) -> Registration:
    """Align a scan, at its given pose, to the map's points by point-to-plane ICP.

    Parameters
    ----------
    map_points : (M, 3) float ndarray, m, world frame
        The database's points (e.g. ``TraversabilityAnalyser.points_near(origin, params.range_m)``;
        farther ones are left out here anyway).
    scan_points : (N, 3) float ndarray, m, world frame
        The scan at its given pose; non-finite rows are ignored.
    origin : (3,) float ndarray, m, world frame
        The sensor's position (the map is cut to ``params.range_m`` around it).
    params : RegistrationParams

    Returns
    -------
    Registration
    """
    import open3d as o3d

    params.validate()
    mp = np.asarray(map_points, dtype=np.float64)
    sp = np.asarray(scan_points, dtype=np.float64)
    o = np.asarray(origin, dtype=np.float64).reshape(-1)
    if mp.ndim != 2 or mp.shape[1] != 3 or sp.ndim != 2 or sp.shape[1] != 3 or o.shape != (3,):
        raise InputError(
            f"need (M, 3) map points, (N, 3) scan points and a 3-vector origin, got {mp.shape}, {sp.shape}, {o.shape}"
        )
    sp = sp[finite_rows(sp)]
    mp = mp[finite_rows(mp)]
    mp = mp[np.einsum("ij,ij->i", mp - o, mp - o) <= params.range_m**2]
    eye = np.eye(4)

    def refused(reason: str, fit=0.0, rmse=0.0, t=0.0, r=0.0, c=0.0) -> Registration:
        return Registration(eye, False, reason, fit, rmse, t, r, c)

    if len(mp) < 50 or len(sp) < 50:
        return refused(f"too few points to match ({len(sp)} in the scan, {len(mp)} in the map within range)")
    target, source = _cloud(mp, params.voxel_m), _cloud(sp, params.voxel_m)
    target.estimate_normals(o3d.geometry.KDTreeSearchParamHybrid(radius=3 * params.voxel_m, max_nn=30))
    reg = o3d.pipelines.registration
    result = reg.registration_icp(
        source,
        target,
        params.max_distance_m,
        eye,
        reg.TransformationEstimationPointToPlane(),
        reg.ICPConvergenceCriteria(max_iteration=params.max_iterations),
    )
    T = np.asarray(result.transformation, dtype=np.float64)
    # the correction's size where the sensor is: a rotation about the world's origin far away moves it
    t = float(np.linalg.norm(T[:3, :3] @ o + T[:3, 3] - o))
    r = float(np.degrees(np.arccos(np.clip((np.trace(T[:3, :3]) - 1) / 2, -1.0, 1.0))))
    fit, rmse = float(result.fitness), float(result.inlier_rmse)
    pairs = np.asarray(result.correspondence_set)
    if len(pairs):
        n = np.asarray(target.normals)[pairs[:, 1]]
        ev = np.linalg.eigvalsh(n.T @ n / len(n))
        c = float(ev[0] / ev[-1]) if ev[-1] > 0 else 0.0
    else:
        c = 0.0
    if fit < params.min_fitness:
        return refused(f"fitness {fit:.2f} < {params.min_fitness:g}", fit, rmse, t, r, c)
    if t > params.max_translation_m or r > params.max_rotation_deg:
        bounds = f"{params.max_translation_m:g} m, {params.max_rotation_deg:g} deg"
        return refused(f"correction {t:.2f} m, {r:.2f} deg beyond {bounds}", fit, rmse, t, r, c)
    if c < params.min_constraint:
        return refused(
            f"geometry leaves a direction unconstrained (normals {c:.3f} < {params.min_constraint:g})",
            fit,
            rmse,
            t,
            r,
            c,
        )
    return Registration(T, True, "", fit, rmse, t, r, c)
