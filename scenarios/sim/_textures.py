"""Procedural surface appearance per RUGD class: a base colour, noise octaves in world coordinates
(triplanar: the plane picked by the surface normal), stripes for planks/bark and speckle for gravel.

Textures depend on world position only, so a surface looks the same from every view. A ``Palette``
holds a small random variation of each class's colour (per world), for varied but class-consistent
training images.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache
from types import MappingProxyType

import numpy as np
from scipy import ndimage

from perception import CLASS_NAMES, NUM_CLASSES

__all__ = ["FOLIAGE", "MATERIALS", "Material", "Palette", "shade_texture"]

TILE = 256


@dataclass(frozen=True)
class Material:
    """Look of one class. Colours are linear RGB in [0, 1]; scales in metres per texture tile."""

    base: tuple[float, float, float]
    tint: tuple[float, float, float] = (0.0, 0.0, 0.0)  # colour added where the coarse noise is high
    octaves: tuple[tuple[float, float], ...] = ((1.0, 0.1),)  # (tile size m, contrast)
    speckle: float = 0.0  # contrast of per-texel speckle
    speckle_m: float = 0.5  # tile size of the speckle, m
    stripes: float = 0.0  # contrast of stripes along the vertical texture axis (bark, planks)
    stripe_m: float = 0.1  # stripe period, m
    gloss: float = 0.0  # share of sky reflection (water, car paint)


_M = Material
#: Class name -> look. Classes not listed are a plain grey.
MATERIALS = MappingProxyType(
    {
        "grass": _M((0.16, 0.33, 0.07), (0.18, 0.12, -0.02), ((3.0, 0.35), (0.6, 0.25)), 0.45, 0.4),
        "dirt": _M((0.36, 0.24, 0.14), (-0.10, -0.07, -0.05), ((2.0, 0.35), (0.4, 0.2)), 0.15, 0.5),
        "sand": _M((0.78, 0.68, 0.50), (0.05, 0.04, 0.0), ((2.5, 0.12), (0.3, 0.06)), 0.06, 0.3, 0.05, 0.35),
        "gravel": _M((0.52, 0.48, 0.43), (0.06, 0.02, -0.03), ((1.5, 0.15),), 0.75, 0.25),
        "asphalt": _M((0.17, 0.17, 0.18), (0.03, 0.03, 0.03), ((4.0, 0.12),), 0.25, 0.3),
        "concrete": _M((0.60, 0.59, 0.55), (0.05, 0.05, 0.04), ((3.0, 0.12), (0.5, 0.05)), 0.12, 0.6),
        "mulch": _M((0.30, 0.16, 0.07), (0.15, 0.08, 0.02), ((1.0, 0.3),), 0.7, 0.35),
        "rock-bed": _M((0.46, 0.44, 0.40), (-0.15, -0.15, -0.14), ((0.4, 0.5), (2.0, 0.2)), 0.3, 0.6),
        "water": _M((0.10, 0.20, 0.25), (0.03, 0.05, 0.05), ((5.0, 0.15), (0.8, 0.1)), 0.05, 0.5, gloss=0.55),
        "tree": _M((0.27, 0.19, 0.12), (-0.06, -0.04, -0.03), ((1.5, 0.2),), 0.2, 0.6, 0.35, 0.06),
        "bush": _M((0.13, 0.27, 0.08), (0.08, 0.10, 0.0), ((0.8, 0.35),), 0.6, 0.3),
        "log": _M((0.33, 0.22, 0.13), (0.08, 0.05, 0.02), ((1.0, 0.2),), 0.2, 0.8, 0.4, 0.04),
        "rock": _M((0.47, 0.46, 0.44), (-0.12, -0.10, -0.08), ((0.6, 0.4), (2.0, 0.2)), 0.15, 0.5),
        "building": _M((0.62, 0.42, 0.34), (0.08, 0.06, 0.05), ((3.0, 0.1),), 0.15, 0.8, 0.25, 0.08),
        "fence": _M((0.42, 0.33, 0.22), (0.05, 0.04, 0.02), ((1.0, 0.15),), 0.1, 0.8, 0.45, 0.12),
        "vehicle": _M((0.55, 0.10, 0.08), (0.0, 0.0, 0.0), ((4.0, 0.05),), 0.02, 1.0, gloss=0.35),
        "container/generic-object": _M(
            (0.15, 0.30, 0.55), (0.05, 0.05, 0.0), ((2.0, 0.1),), 0.1, 0.6, 0.2, 0.3
        ),
        "pole": _M((0.45, 0.45, 0.43), (0.0, 0.0, 0.0), ((2.0, 0.1),), 0.05, 0.5),
        "bridge": _M((0.45, 0.36, 0.26), (0.05, 0.04, 0.02), ((1.0, 0.1),), 0.1, 0.6, 0.35, 0.2),
        "picnic-table": _M((0.45, 0.32, 0.20), (0.0, 0.0, 0.0), ((1.0, 0.1),), 0.1, 0.6, 0.35, 0.12),
        "sign": _M((0.75, 0.75, 0.72), (0.0, 0.0, 0.0), ((2.0, 0.05),), 0.02, 0.6),
    }
)
#: The canopy of trees (class ``tree``): leaves, not bark.
FOLIAGE = _M((0.09, 0.22, 0.06), (0.10, 0.10, 0.0), ((1.2, 0.35), (0.3, 0.2)), 0.6, 0.25)


@lru_cache(maxsize=4)
def _tiles(seed: int) -> np.ndarray:
    """Three wrapping noise tiles (fine, medium, coarse), (3, TILE, TILE) in about [-1, 1]."""
    rng = np.random.default_rng([seed, 303])
    out = []
    for sigma in (1.0, 4.0, 12.0):
        t = ndimage.gaussian_filter(rng.standard_normal((TILE, TILE)), sigma, mode="wrap")
        out.append(t / (3 * t.std()))
    tiles = np.clip(np.stack(out), -1.0, 1.0)
    tiles.setflags(write=False)
    return tiles


def _sample(tile: np.ndarray, u: np.ndarray, v: np.ndarray) -> np.ndarray:
    """Bilinear, wrapping lookup of a (TILE, TILE) tile at texel coordinates."""
    u0, v0 = np.floor(u), np.floor(v)
    fu, fv = u - u0, v - v0
    i0, j0 = v0.astype(np.int64) % TILE, u0.astype(np.int64) % TILE
    i1, j1 = (i0 + 1) % TILE, (j0 + 1) % TILE
    top = tile[i0, j0] * (1 - fu) + tile[i0, j1] * fu
    bot = tile[i1, j0] * (1 - fu) + tile[i1, j1] * fu
    return top * (1 - fv) + bot * fv


@dataclass(frozen=True)
class Palette:
    """Per-world colour variation: a brightness and tint factor per material, and the tile seed."""

    gain: np.ndarray  # (NUM_CLASSES + 1, 3): row NUM_CLASSES is the foliage
    seed: int = 0

    @classmethod
    def random(cls, rng: np.random.Generator, *, amount: float = 0.12) -> Palette:
        """Gains of about 1 +- ``amount`` (brightness) +- amount/2 (per channel)."""
        bright = rng.uniform(1 - amount, 1 + amount, size=(NUM_CLASSES + 1, 1))
        chan = rng.uniform(1 - amount / 2, 1 + amount / 2, size=(NUM_CLASSES + 1, 3))
        return cls(bright * chan, int(rng.integers(0, 2**31)))

    @classmethod
    def neutral(cls, seed: int = 0) -> Palette:
        """No variation."""
        return cls(np.ones((NUM_CLASSES + 1, 3)), seed)


def _material_table() -> list[Material]:
    grey = _M((0.5, 0.5, 0.5))
    return [MATERIALS.get(name, grey) for name in CLASS_NAMES] + [FOLIAGE]


def shade_texture(
    points: np.ndarray,
    normals: np.ndarray,
    materials: np.ndarray,
    palette: Palette,
    *,
    object_tint: np.ndarray | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """Albedo of surface points.

    Parameters
    ----------
    points : (N, 3) float64 ndarray, m, world frame
    normals : (N, 3) float64 ndarray
        Unit surface normals.
    materials : (N,) int ndarray
        RUGD class id, or ``NUM_CLASSES`` for foliage.
    palette : Palette
    object_tint : (N, 3) float ndarray, optional
        Per-object colour factors (parked vehicles, containers).

    Returns
    -------
    albedo : (N, 3) float64 ndarray in [0, 1]
    gloss : (N,) float64 ndarray
        Share of the sky reflection.
    """
    tiles = _tiles(palette.seed)
    an = np.abs(normals)
    axis = np.argmax(an, axis=1)  # triplanar: drop the dominant normal axis
    a = np.where(axis == 0, points[:, 1], points[:, 0])
    b = np.where(axis == 2, points[:, 1], points[:, 2])
    albedo = np.zeros((len(points), 3))
    gloss = np.zeros(len(points))
    table = _material_table()
    for mid in np.unique(materials):
        sel = materials == mid
        m = table[int(mid)]
        ua, ub = a[sel], b[sel]
        col = np.asarray(m.base) * palette.gain[int(mid)]
        val = np.zeros(len(ua))
        tint_w = np.zeros(len(ua))
        for k, (size, contrast) in enumerate(m.octaves):
            n = _sample(tiles[min(k + 1, 2)], ua / size * 64, ub / size * 64)
            val += contrast * n
            if k == 0:
                tint_w = np.clip(n * 1.5, 0.0, 1.0)
        if m.speckle:
            val += m.speckle * _sample(tiles[0], ua / m.speckle_m * TILE, ub / m.speckle_m * TILE)
        if m.stripes:
            wobble = 0.3 * _sample(tiles[1], ua / 2.0 * 64, ub / 2.0 * 64)
            val += m.stripes * np.sin(2 * np.pi * (ua / m.stripe_m + wobble))
        c = col[None, :] * (1 + val[:, None]) + np.asarray(m.tint)[None, :] * tint_w[:, None]
        albedo[sel] = c
        gloss[sel] = m.gloss
    if object_tint is not None:
        albedo *= object_tint
    return np.clip(albedo, 0.0, 1.0), gloss
