"""A camera by ray casting: an RGB image (textured, Lambert-shaded with sun shadows, sky, haze, sensor
noise) and the RUGD class of every pixel. Vegetation is seen as the LiDAR sees it (a pixel shows the
leaf or blade where its ray's drawn optical depth runs out, or the ground through a gap), with its
class in the mask; sunlight passes through it the same way.

Pixel rays come from :meth:`perception.CameraModel.pixel_rays` (the same distortion model as
``project``), so a world point rendered at pixel (u, v) projects back onto (u, v).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from perception import NUM_CLASSES, CameraModel, class_id

from ._shapes import Ellipsoid
from ._textures import Palette, shade_texture
from ._world import World

__all__ = ["SKY_CLASS", "RenderStyle", "render_view"]

SKY_CLASS = class_id("sky")
_TREE = class_id("tree")
_TINTED = (class_id("vehicle"), class_id("container/generic-object"))


@dataclass(frozen=True)
class RenderStyle:
    """Lighting and sensor look.

    Attributes
    ----------
    sun_azimuth_deg, sun_elevation_deg : float
        Direction to the sun, degrees (azimuth from +x towards +y).
    ambient : float
        Light from the sky on every surface, share of full sun.
    haze_m : float
        Distance at which haze hides 63 % of a surface, m.
    exposure : float
        Brightness factor.
    noise : float
        Sigma of the Gaussian pixel noise, in units of the 0-255 range.
    shadows : bool
        Cast shadow rays towards the sun.
    """

    sun_azimuth_deg: float = 135.0
    sun_elevation_deg: float = 50.0
    ambient: float = 0.35
    haze_m: float = 250.0
    exposure: float = 1.0
    noise: float = 2.0
    shadows: bool = True

    @classmethod
    def random(cls, rng: np.random.Generator) -> RenderStyle:
        """A random daylight style (for training views)."""
        return cls(
            sun_azimuth_deg=float(rng.uniform(0, 360)),
            sun_elevation_deg=float(rng.uniform(20, 75)),
            ambient=float(rng.uniform(0.25, 0.5)),
            haze_m=float(rng.uniform(120, 500)),
            exposure=float(rng.uniform(0.8, 1.2)),
            noise=float(rng.uniform(1.0, 4.0)),
        )

    @property
    def sun(self) -> np.ndarray:
        """Unit vector towards the sun, world frame."""
        az, el = np.radians(self.sun_azimuth_deg), np.radians(self.sun_elevation_deg)
        return np.array([np.cos(el) * np.cos(az), np.cos(el) * np.sin(az), np.sin(el)])


_RAY_CACHE: dict[bytes, np.ndarray] = {}


def _camera_rays(camera: CameraModel) -> np.ndarray:
    """Unit pixel rays in the optical frame, (H, W, 3), cached per intrinsic calibration."""
    key = np.concatenate([[camera.width, camera.height], camera.K.ravel(), camera.dist]).tobytes()
    rays = _RAY_CACHE.get(key)
    if rays is None:
        _, rays = camera.with_extrinsic(np.eye(4)).pixel_rays()
        rays.setflags(write=False)
        if len(_RAY_CACHE) > 16:
            _RAY_CACHE.clear()
        _RAY_CACHE[key] = rays
    return rays


def _sky(dirs: np.ndarray, sun: np.ndarray, palette: Palette) -> np.ndarray:
    """Sky colour of view directions (N, 3): a horizon-to-zenith gradient and a sun glow."""
    up = np.clip(dirs[:, 2], -0.2, 1.0)
    horizon = np.array([0.75, 0.80, 0.85])
    zenith = np.array([0.25, 0.45, 0.80]) * palette.gain[SKY_CLASS]
    w = np.sqrt(np.clip(up, 0.0, 1.0))[:, None]
    col = horizon * (1 - w) + zenith * w
    glow = np.clip(dirs @ sun, 0.0, 1.0) ** 32
    return np.clip(col + 0.5 * glow[:, None], 0.0, 1.0)


def render_view(
    world: World,
    camera: CameraModel,
    *,
    style: RenderStyle | None = None,
    palette: Palette | None = None,
    rng: np.random.Generator | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """Render one image of the world.

    Parameters
    ----------
    world : World
    camera : CameraModel
        ``T_cam_from_ref`` maps world points into the optical frame.
    style : RenderStyle, optional
    palette : Palette, optional
        Colour variation of the classes (default: none, tiles seeded by the world's seed).
    rng : numpy Generator, optional
        Draws the pixel noise (default: seeded by the world's seed).

    Returns
    -------
    rgb : (H, W, 3) uint8 ndarray
    mask : (H, W) int16 ndarray
        RUGD class id per pixel (``sky`` where no surface is hit).
    """
    style = style or RenderStyle()
    palette = palette or Palette.neutral(world.seed)
    rng = rng if rng is not None else np.random.default_rng([world.seed, 404])
    h, w = camera.height, camera.width
    R = camera.T_cam_from_ref[:3, :3]
    rays = _camera_rays(camera).reshape(-1, 3)
    dirs = rays[:, :1] * R[0] + rays[:, 1:2] * R[1] + rays[:, 2:] * R[2]  # rays @ R, without BLAS threads
    dirs /= np.linalg.norm(dirs, axis=1, keepdims=True)
    origin = camera.position
    # vegetation is permeable as for the LiDAR: each pixel's ray draws its optical depth (only where
    # there is vegetation, so other worlds keep their images bit for bit)
    veg = world.has_vegetation
    hits = world.cast(origin, dirs, depth=rng.standard_exponential(len(dirs)) if veg else None)
    hit = hits.hit
    mask = np.where(hit, hits.labels, SKY_CLASS).astype(np.int16)

    sun = style.sun
    rgb = _sky(dirs, sun, palette)
    if np.any(hit):
        t = hits.t[hit]
        d = dirs[hit]
        p = origin + d * t[:, None]
        n = hits.normals[hit]
        n = np.where((np.sum(n * d, axis=1) > 0)[:, None], -n, n)  # face the camera
        labels = hits.labels[hit].astype(np.int64)
        parts = hits.parts[hit]
        materials = labels.copy()
        foliage = np.zeros(len(world.primitives) + 1, dtype=bool)
        foliage[1:] = [isinstance(pr, Ellipsoid) and pr.label == _TREE for pr in world.primitives]
        materials[foliage[parts]] = NUM_CLASSES
        tint_rng = np.random.default_rng([palette.seed, 505])
        tints = tint_rng.uniform(0.35, 1.6, size=(len(world.primitives) + 1, 3))
        object_tint = np.where(np.isin(labels, _TINTED)[:, None], tints[parts], 1.0)
        albedo, gloss = shade_texture(p, n, materials, palette, object_tint=object_tint)
        lambert = np.clip(n @ sun, 0.0, 1.0)
        if style.shadows:
            depth = rng.standard_exponential(len(p)) if veg else None
            lit = np.isinf(world.cast(p + 0.03 * n, np.broadcast_to(sun, p.shape), depth=depth).t)
            lambert = lambert * lit
        light = style.ambient * (0.6 + 0.4 * np.clip(n[:, 2], 0.0, 1.0)) + (1 - style.ambient) * lambert
        col = albedo * light[:, None]
        refl = d - 2 * np.sum(d * n, axis=1, keepdims=True) * n
        col = col * (1 - gloss[:, None]) + _sky(refl, sun, palette) * gloss[:, None] * light[:, None].clip(
            0.5
        )
        fog = 1.0 - np.exp(-t / style.haze_m)
        col = col * (1 - fog[:, None]) + np.array([0.75, 0.80, 0.85]) * fog[:, None]
        rgb[hit] = col
    rgb = np.clip(rgb * style.exposure, 0.0, 1.0) ** (1 / 2.2)  # linear -> display
    img = rgb.reshape(h, w, 3) * 255.0 + rng.standard_normal((h, w, 3)) * style.noise
    return np.clip(np.rint(img), 0, 255).astype(np.uint8), mask.reshape(h, w)
