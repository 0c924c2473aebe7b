"""Cost grids from analysed clouds: multi-layer, continuous cost, height-gap limits."""

from ._grid import LAYERS, LETHAL, CostGrid, load_grid, save_grid

__all__ = ["LAYERS", "LETHAL", "CostGrid", "load_grid", "save_grid"]
