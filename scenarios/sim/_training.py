"""Random worlds and camera views for training the segmentation model.

Each world (a 40 m square at 0.1 m) gets a random base ground, ragged patches of other ground types,
roads, water in basins, hills, rubble and potholes, and trees, bushes, rocks, logs, fences, walls,
containers and parked vehicles; colours vary a little per world (see ``Palette``) and the light per
view. Cameras stand 0.4-2.5 m above the ground and look 0-30 deg down, with a random field of view.
"""

from __future__ import annotations

import numpy as np

from perception import CameraModel, InputError

from ._camera_sim import RenderStyle, render_view
from ._objects import BoxObject, Bush, Fence, Log, Pole, Rock, Tree, Vehicle, Wall
from ._objects import Branch as _Branch
from ._rig import BODY_FROM_OPTICAL, camera_in_world
from ._terrain import Hills, Mound, Patch, Pothole, Road, Rubble, Water
from ._textures import Palette
from ._trajectory import mount_transform
from ._world import World, WorldSpec, build_world

__all__ = ["GROUND_CLASSES", "random_world", "render_training_views"]

#: Ground classes the random worlds use for the base and the patches.
GROUND_CLASSES = ("grass", "dirt", "gravel", "asphalt", "sand", "mulch", "concrete", "rock-bed")
_SIZE = 40.0
_VIEWS_PER_WORLD = 8


def _xy(rng: np.random.Generator, margin: float = 2.0) -> tuple[float, float]:
    return (float(rng.uniform(margin, _SIZE - margin)), float(rng.uniform(margin, _SIZE - margin)))


def _polyline(rng: np.random.Generator, n: int, step: float) -> tuple[tuple[float, float], ...]:
    p = np.array(_xy(rng))
    heading = rng.uniform(0, 2 * np.pi)
    pts = [tuple(p)]
    for _ in range(n - 1):
        heading += rng.normal(0, 0.5)
        p = np.clip(p + step * np.array([np.cos(heading), np.sin(heading)]), 0.5, _SIZE - 0.5)
        pts.append(tuple(p))
    return tuple((float(x), float(y)) for x, y in pts)


def random_world(rng: np.random.Generator, *, resolution_m: float = 0.1) -> World:
    """A random 40 m x 40 m world drawn from ``rng``."""
    base = str(rng.choice(GROUND_CLASSES))
    terrain: list[object] = [Hills(float(rng.uniform(0.1, 0.9)), float(rng.uniform(5, 15)))]
    for _ in range(rng.integers(4, 10)):
        label = str(rng.choice(GROUND_CLASSES))
        if rng.random() < 0.5:
            terrain.append(
                Patch(label, center_m=_xy(rng, 0), radius_m=float(rng.uniform(2, 8)), irregular_m=1.0)
            )
        else:
            size = (float(rng.uniform(3, 14)), float(rng.uniform(3, 14)))
            yaw = float(rng.uniform(0, 180))
            terrain.append(Patch(label, center_m=_xy(rng, 0), size_m=size, yaw_deg=yaw, irregular_m=0.8))
    for _ in range(rng.integers(0, 3)):
        label = str(rng.choice(("gravel", "asphalt", "dirt", "concrete")))
        terrain.append(Road(_polyline(rng, 5, 6.0), float(rng.uniform(2, 4)), label=label))
    if rng.random() < 0.5:
        c = _xy(rng, 6)
        depth = float(rng.uniform(0.4, 1.0))
        terrain.append(Mound(c, float(rng.uniform(4, 8)), -depth, profile="cosine", label="dirt"))
        terrain.append(Water(-depth * 0.4, center_m=c, radius_m=9.0))
    if rng.random() < 0.4:
        terrain.append(
            Rubble(float(rng.uniform(0.1, 0.3)), 0.4, center_m=_xy(rng), radius_m=float(rng.uniform(2, 5)))
        )
    for _ in range(rng.integers(0, 3)):
        terrain.append(Pothole(_xy(rng), float(rng.uniform(0.3, 1.0)), float(rng.uniform(0.1, 0.3))))

    objects: list[object] = []
    for _ in range(rng.integers(3, 16)):
        h = float(rng.uniform(4, 12))
        branches = tuple(
            _Branch(float(rng.uniform(1.0, 3.0)), float(rng.uniform(1, 3)), float(rng.uniform(0, 360)))
            for _ in range(rng.integers(0, 3))
        )
        objects.append(
            Tree(_xy(rng), h, float(rng.uniform(0.1, 0.35)), float(rng.uniform(1.5, 4)), h * 0.4, branches)
        )
    for _ in range(rng.integers(3, 16)):
        objects.append(Bush(_xy(rng), float(rng.uniform(0.4, 1.5)), float(rng.uniform(0.4, 1.8))))
    for _ in range(rng.integers(0, 8)):
        objects.append(
            Rock(
                _xy(rng),
                float(rng.uniform(0.2, 1.0)),
                float(rng.uniform(0.15, 0.9)),
                float(rng.uniform(0, 180)),
            )
        )
    for _ in range(rng.integers(0, 4)):
        objects.append(
            Log(
                _xy(rng), float(rng.uniform(1.5, 5)), float(rng.uniform(0.1, 0.3)), float(rng.uniform(0, 180))
            )
        )
    if rng.random() < 0.5:
        objects.append(Fence(_polyline(rng, 4, 5.0)))
    if rng.random() < 0.4:
        objects.append(Wall(_polyline(rng, 3, 6.0), float(rng.uniform(2, 5))))
    for _ in range(rng.integers(0, 3)):
        size = (float(rng.uniform(1, 6)), float(rng.uniform(1, 3)), float(rng.uniform(0.8, 2.6)))
        objects.append(BoxObject(_xy(rng), size, float(rng.uniform(0, 180))))
    for _ in range(rng.integers(0, 3)):
        objects.append(Vehicle(_xy(rng), float(rng.uniform(0, 360))))
    for _ in range(rng.integers(0, 3)):
        objects.append(Pole(_xy(rng), height_m=float(rng.uniform(2, 6))))
    spec = WorldSpec(
        (_SIZE, _SIZE), resolution_m=resolution_m, label=base, terrain=tuple(terrain), objects=tuple(objects)
    )
    return build_world(spec, seed=int(rng.integers(0, 2**31)))


def _random_camera(rng: np.random.Generator, world: World, width: int, height: int) -> CameraModel:
    hfov = np.radians(rng.uniform(55, 100))
    f = width / 2 / np.tan(hfov / 2)
    K = np.array([[f, 0, (width - 1) / 2], [0, f, (height - 1) / 2], [0, 0, 1]])
    dist = (
        np.array([rng.uniform(-0.15, 0.05), rng.uniform(0.0, 0.05), 0, 0, 0])
        if rng.random() < 0.5
        else np.zeros(5)
    )
    cam = CameraModel(width, height, K, dist)
    for _ in range(50):  # not inside (or within 0.3 m of) an object
        xy = np.array(_xy(rng, 6.0))
        z = float(world.heightfield.height_at(xy[None])[0]) + rng.uniform(0.4, 2.5)
        near = (
            np.array([xy[0] + dx for dx in (-0.3, 0, 0.3)] * 3),
            np.repeat([xy[1] - 0.3, xy[1], xy[1] + 0.3], 3),
        )
        if not any(np.any((lo - 0.3 <= z) & (z <= hi + 0.3)) for _, lo, hi, _, _ in world.column(*near)):
            break
    body = mount_transform((xy[0], xy[1], z), (rng.uniform(-3, 3), rng.uniform(0, 30), rng.uniform(0, 360)))
    body[:3, :3] = body[:3, :3] @ BODY_FROM_OPTICAL
    return camera_in_world(cam, body)


def render_training_views(
    n: int, *, seed: int, width: int, height: int
) -> list[tuple[np.ndarray, np.ndarray]]:
    """Render ``n`` random views of random worlds, for training a segmentation model.

    Parameters
    ----------
    n : int
        Number of views (a new world every 8 views).
    seed : int
        Same seed, same views, bit for bit.
    width, height : int
        Image size, pixels.

    Returns
    -------
    list of (rgb, mask)
        ``rgb`` (height, width, 3) uint8; ``mask`` (height, width) int16 RUGD class ids.
    """
    for name, v in (("n", n), ("width", width), ("height", height)):
        if isinstance(v, bool) or not isinstance(v, (int, np.integer)) or v < (0 if name == "n" else 16):
            raise InputError(
                f"render_training_views: '{name}' must be an integer >= {0 if name == 'n' else 16}, got {v!r}"
            )
    rng = np.random.default_rng([seed, 606])
    out: list[tuple[np.ndarray, np.ndarray]] = []
    world = palette = None
    for i in range(n):
        if i % _VIEWS_PER_WORLD == 0:
            world = random_world(rng)
            palette = Palette.random(rng)
        cam = _random_camera(rng, world, int(width), int(height))
        style = RenderStyle.random(rng)
        out.append(render_view(world, cam, style=style, palette=palette, rng=rng))
    return out
