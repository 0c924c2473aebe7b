"""Synthetic scans with known answers for the traversability-analysis tests (dense, noise-free unless asked)."""

from __future__ import annotations

import numpy as np

from perception import Vehicle

SPACING = 0.025  # m, 16 samples per 0.1 m voxel footprint


def surface(x0, x1, y0, y1, z=0.0, *, spacing=SPACING):
    """(N, 3) samples of ``z`` (a number or a function of x, y) over a rectangle, m."""
    xs = np.arange(x0 + spacing / 2, x1, spacing)
    ys = np.arange(y0 + spacing / 2, y1, spacing)
    gx, gy = (a.ravel() for a in np.meshgrid(xs, ys))
    gz = z(gx, gy) if callable(z) else np.full(gx.size, float(z))
    return np.stack([gx, gy, gz], axis=1)


def box(x0, x1, y0, y1, z0, z1, *, spacing=SPACING):
    """Samples of the top and the four sides of a box (what a scanner could see), m."""
    top = surface(x0, x1, y0, y1, z1, spacing=spacing)
    zs = np.arange(z0 + spacing / 2, z1, spacing)
    sides = []
    for x in (x0, x1 - 1e-6):
        ys = np.arange(y0 + spacing / 2, y1, spacing)
        gy, gz = (a.ravel() for a in np.meshgrid(ys, zs))
        sides.append(np.stack([np.full(gy.size, x), gy, gz], axis=1))
    for y in (y0, y1 - 1e-6):
        xs = np.arange(x0 + spacing / 2, x1, spacing)
        gx, gz = (a.ravel() for a in np.meshgrid(xs, zs))
        sides.append(np.stack([gx, np.full(gx.size, y), gz], axis=1))
    return np.concatenate([top, *sides])


def ground_without(x0, x1, y0, y1, holes, z=0.0):
    """A ground rectangle without the footprints ``holes`` (list of (x0, x1, y0, y1))."""
    g = surface(x0, x1, y0, y1, z)
    keep = np.ones(len(g), dtype=bool)
    for hx0, hx1, hy0, hy1 in holes:
        keep &= ~((g[:, 0] >= hx0) & (g[:, 0] < hx1) & (g[:, 1] >= hy0) & (g[:, 1] < hy1))
    return g[keep]


def step_scene(h):
    """Ground at 0 for x < 2 and at ``h`` for x >= 2 (4 m x 4 m), with the riser at x = 2."""
    low = surface(0, 2, 0, 4, 0.0)
    high = surface(2, 4, 0, 4, h)
    ys = np.arange(SPACING / 2, 4, SPACING)
    zs = np.arange(SPACING / 2, h, SPACING)
    gy, gz = (a.ravel() for a in np.meshgrid(ys, zs))
    riser = np.stack([np.full(gy.size, 2.0), gy, gz], axis=1)
    return np.concatenate([low, high, riser])


def forklift(height_min=1.2, height_max=2.5):
    """A variable-height vehicle whose range contains 1.5 m."""
    return Vehicle(
        name="test-forklift",
        height_min=height_min,
        height_max=height_max,
        theta_max_deg=15.0,
        h_max=0.1,
        w_theta=0.5,
        w_h=0.5,
    )


def column_mask(cloud, x0, x1, y0, y1):
    """Points of ``cloud`` whose xy lies in the rectangle."""
    x, y = cloud.xyz[:, 0], cloud.xyz[:, 1]
    return (x >= x0) & (x < x1) & (y >= y0) & (y < y1)
