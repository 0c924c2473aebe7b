"""A spinning LiDAR by ray casting: beams over a vertical field of view times azimuth steps over 360 deg,
with Gaussian range noise, dropouts and spurious early returns (outliers).

Noise model, per ray (all draws are made for every ray, so the same seed gives the same scan):
range = true range + N(0, ``range_noise_m``); with probability ``dropout_rate`` no return; with
probability ``outlier_rate`` the range is replaced by a uniform draw in [range_min_m, true range] (dust,
rain, insects: a point in free space in front of the surface). Returns outside [range_min_m,
range_max_m] are dropped. Motion during the sweep is not modelled (the scan is taken at one pose).

Vegetation (grass, litter, undergrowth, hedges; ``_vegetation.py``) is permeable: each ray draws an
optical depth from the unit exponential law and returns inside a vegetation volume where its path
has used it up (the return probability per metre of path is the volume's density), else passes on
to the ground or a solid behind; such returns get the vegetation's class and the same range noise.
"""

from __future__ import annotations

from dataclasses import dataclass, fields
from functools import lru_cache
from types import MappingProxyType

import numpy as np

from ._schema import param
from ._world import World

__all__ = ["LIDAR_PRESETS", "LidarSpec", "Scan", "lidar_directions", "simulate_scan"]


@dataclass(frozen=True)
class LidarSpec:
    """A LiDAR model. Angles in degrees, ranges in metres, rates as fractions of rays."""

    name: str = param("OS1-64")
    beams: int = param(64, ge=1, le=512)
    vfov_min_deg: float = param(-22.5, ge=-90, le=90)
    vfov_max_deg: float = param(22.5, ge=-90, le=90)
    horizontal_samples: int = param(1024, ge=8, le=8192, doc="azimuth steps per revolution")
    range_min_m: float = param(0.3, ge=0)
    range_max_m: float = param(100.0, gt=0)
    range_noise_m: float = param(0.01, ge=0, le=1, doc="sigma of the Gaussian range noise, m")
    dropout_rate: float = param(0.01, ge=0, lt=1)
    outlier_rate: float = param(0.0, ge=0, lt=1)
    rate_hz: float = param(10.0, gt=0, doc="revolutions per second (stamps only)")

    def _check(self) -> list[tuple[str, str]]:
        if self.vfov_max_deg < self.vfov_min_deg:
            return [("vfov_max_deg", f"must be >= vfov_min_deg ({self.vfov_min_deg})")]
        if self.range_max_m <= self.range_min_m:
            return [("range_max_m", f"must be > range_min_m ({self.range_min_m})")]
        return []

    @property
    def rays(self) -> int:
        """Rays per scan (beams x horizontal samples)."""
        return self.beams * self.horizontal_samples


def _preset(**kw: object) -> LidarSpec:
    return LidarSpec(**kw)  # type: ignore[arg-type]


#: Built-in sensors (datasheet-like values; noise sigma from the stated range precision).
LIDAR_PRESETS: MappingProxyType[str, LidarSpec] = MappingProxyType(
    {
        "VLP-16": _preset(
            name="VLP-16",
            beams=16,
            vfov_min_deg=-15.0,
            vfov_max_deg=15.0,
            horizontal_samples=1800,
            range_min_m=0.5,
            range_max_m=100.0,
            range_noise_m=0.015,
            dropout_rate=0.01,
        ),
        "OS1-64": _preset(
            name="OS1-64",
            beams=64,
            vfov_min_deg=-22.5,
            vfov_max_deg=22.5,
            horizontal_samples=1024,
            range_min_m=0.3,
            range_max_m=100.0,
            range_noise_m=0.01,
            dropout_rate=0.01,
        ),
        "OS1-128": _preset(
            name="OS1-128",
            beams=128,
            vfov_min_deg=-22.5,
            vfov_max_deg=22.5,
            horizontal_samples=1024,
            range_min_m=0.3,
            range_max_m=100.0,
            range_noise_m=0.01,
            dropout_rate=0.01,
        ),
    }
)

LIDAR_FIELDS = tuple(f.name for f in fields(LidarSpec))


@dataclass(frozen=True)
class Scan:
    """One simulated scan in the world frame.

    Attributes
    ----------
    points : (N, 3) float32 ndarray, m, world frame
    labels : (N,) int16 ndarray
        True RUGD class of the surface each point came from (simulator truth; -1 for outliers).
    origin : (3,) float64 ndarray, m
        Sensor position, world frame.
    pose : (4, 4) float64 ndarray
        ``world_from_lidar``.
    ring : (N,) int16 ndarray
        Beam index of each point (0 = lowest).
    stamp : float
        Time, s.
    """

    points: np.ndarray
    labels: np.ndarray
    origin: np.ndarray
    pose: np.ndarray
    ring: np.ndarray
    stamp: float = 0.0

    def __len__(self) -> int:
        return len(self.points)


@lru_cache(maxsize=8)
def _directions_cached(beams: int, lo: float, hi: float, horizontal: int) -> np.ndarray:
    el = np.radians(np.linspace(lo, hi, beams)) if beams > 1 else np.radians([(lo + hi) / 2])
    az = np.linspace(0.0, 2 * np.pi, horizontal, endpoint=False)
    e, a = np.meshgrid(el, az, indexing="ij")
    d = np.stack([np.cos(e) * np.cos(a), np.cos(e) * np.sin(a), np.sin(e)], axis=-1).reshape(-1, 3)
    d.setflags(write=False)
    return d


@lru_cache(maxsize=8)
def _directions_t_cached(beams: int, lo: float, hi: float, horizontal: int) -> np.ndarray:
    t = np.ascontiguousarray(_directions_cached(beams, lo, hi, horizontal).T)
    t.setflags(write=False)
    return t


def _rotate(dt: np.ndarray, R: np.ndarray) -> np.ndarray:
    """``d @ R.T`` for directions given as ``dt = d.T`` (3, N); returns (N, 3), a transposed view.

    Row by row with in-place ufuncs on the (3, N) layout: about 0.6 ms for 64 x 1024 rays. Both
    alternatives were far slower on a loaded 2-core machine: broadcasting ``d[:, :1] * R[:, 0] + ...``
    (strided (N, 3) temporaries) 7-10 ms, and ``d @ R.T`` (BLAS threads) 0.3 ms alone but 30-60 ms
    spikes next to other processes.
    """
    out = np.empty_like(dt)
    tmp = np.empty_like(dt[0])
    for k in range(3):  # three rows, not a loop over rays
        np.multiply(dt[0], R[k, 0], out=out[k])
        out[k] += np.multiply(dt[1], R[k, 1], out=tmp)
        out[k] += np.multiply(dt[2], R[k, 2], out=tmp)
    return out.T


def lidar_directions(spec: LidarSpec) -> np.ndarray:
    """Unit ray directions in the sensor frame (x forward, z up), (beams * horizontal, 3), beam-major."""
    return _directions_cached(spec.beams, spec.vfov_min_deg, spec.vfov_max_deg, spec.horizontal_samples)


def simulate_scan(
    world: World, spec: LidarSpec, pose: np.ndarray, rng: np.random.Generator, *, stamp: float = 0.0
) -> Scan:
    """Cast one scan.

    Parameters
    ----------
    world : World
    spec : LidarSpec
    pose : (4, 4) float ndarray
        ``world_from_lidar``.
    rng : numpy Generator
        Draws the noise; the same generator state gives the same scan.
    stamp : float, s

    Returns
    -------
    Scan
    """
    pose = np.asarray(pose, dtype=np.float64)
    dirs_t = _directions_t_cached(spec.beams, spec.vfov_min_deg, spec.vfov_max_deg, spec.horizontal_samples)
    dirs = _rotate(dirs_t, pose[:3, :3])
    origin = pose[:3, 3].copy()
    n = len(dirs)
    noise = rng.standard_normal(n, dtype=np.float32)
    u = rng.random((3, n), dtype=np.float32)  # dropout, outlier, outlier range: drawn for every ray
    # optical depth of each ray in vegetation (drawn only where there is some: other worlds keep
    # their scans bit for bit)
    depth = rng.standard_exponential(n, dtype=np.float32) if world.has_vegetation else None
    hits = world.cast(origin, dirs, max_range_m=spec.range_max_m, normals=False, depth=depth)
    idx = np.flatnonzero(hits.t < np.inf)
    t = hits.t[idx]
    r = t + noise[idx] * spec.range_noise_m
    outlier = u[1, idx] < spec.outlier_rate
    r[outlier] = spec.range_min_m + u[2, idx[outlier]] * np.maximum(t[outlier] - spec.range_min_m, 0.0)
    keep = (u[0, idx] >= spec.dropout_rate) & (r >= spec.range_min_m) & (r <= spec.range_max_m)
    idx, r, outlier = idx[keep], r[keep], outlier[keep]
    pts = (origin + np.take(dirs, idx, axis=0) * r[:, None]).astype(np.float32)
    labels = np.where(outlier, -1, hits.labels[idx]).astype(np.int16)
    ring = (idx // spec.horizontal_samples).astype(np.int16)
    return Scan(pts, labels, origin, pose, ring, float(stamp))
