"""Synthetic cost grids for tests, benchmarks and demos: smooth random terrain with obstacles."""

from __future__ import annotations

import numpy as np

from costmap import CostGrid
from perception import InputError

__all__ = ["random_cost_grid"]


def _unit_field(rng: np.random.Generator, shape: tuple[int, int], sigma: float) -> np.ndarray:
    from scipy.ndimage import gaussian_filter  # here: importing planner does not load scipy.ndimage

    f = gaussian_filter(rng.standard_normal(shape), sigma, mode="wrap")
    return (f - f.min()) / max(float(f.max() - f.min()), 1e-12)


def random_cost_grid(
    shape: tuple[int, int] = (400, 400),
    *,
    seed: int = 0,
    resolution_m: float = 0.2,
    smoothness_cells: float = 20.0,
    obstacle_fraction: float = 0.15,
    obstacle_size_cells: float = 8.0,
    t_min: float = 0.1,
    cost_max: float = 5.0,
    slope_max_deg: float = 20.0,
) -> CostGrid:
    """A grid with smooth random traversability, the cost it implies, a slope layer and obstacles.

    ``T`` is a Gaussian-smoothed random field scaled to ``[t_min, 1]``; ``cost = 1 + (cost_max - 1)
    (1 - T)`` per metre (the best cell costs exactly 1); the highest ``obstacle_fraction`` of a second
    smoothed field (blobs about ``obstacle_size_cells`` wide) is lethal (``T = 0``, cost ``inf``);
    ``slope_deg`` is a third field scaled to ``[0, slope_max_deg]``.

    Parameters
    ----------
    shape : (H, W)
    seed : int
    resolution_m : float, m
    smoothness_cells : float
        Gaussian sigma of the terrain field, cells.
    obstacle_fraction : float in [0, 1)
    obstacle_size_cells : float
    t_min : float in (0, 1)
    cost_max : float >= 1
    slope_max_deg : float >= 0

    Returns
    -------
    CostGrid
        Layers ``cost``, ``traversability``, ``slope_deg`` (float32), origin (0, 0).
    """
    h, w = (int(v) for v in shape)
    if h < 2 or w < 2:
        raise InputError(f"shape must be at least (2, 2), got {shape!r}")
    if not 0 <= obstacle_fraction < 1:
        raise InputError(f"obstacle_fraction must be in [0, 1), got {obstacle_fraction!r}")
    if not 0 < t_min < 1 or cost_max < 1:
        raise InputError(f"need 0 < t_min < 1 and cost_max >= 1, got {t_min!r}, {cost_max!r}")
    rng = np.random.default_rng(seed)
    t = t_min + (1.0 - t_min) * _unit_field(rng, (h, w), smoothness_cells)
    cost = 1.0 + (cost_max - 1.0) * (1.0 - t)
    blobs = _unit_field(rng, (h, w), obstacle_size_cells)
    if obstacle_fraction > 0:
        lethal = blobs > np.quantile(blobs, 1.0 - obstacle_fraction)
        cost[lethal] = np.inf
        t[lethal] = 0.0
    slope = slope_max_deg * _unit_field(rng, (h, w), smoothness_cells)
    return CostGrid(
        np.zeros(2),
        resolution_m,
        {
            "cost": cost.astype(np.float32),
            "traversability": t.astype(np.float32),
            "slope_deg": slope.astype(np.float32),
        },
        vehicle="",
        cost_rule=f"synthetic: 1 + {cost_max - 1:g} (1 - T), lethal blobs",
    )
