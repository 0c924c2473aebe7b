"""The Nav2 profile: the cost grid as Nav2's costmap_2d values, carried by a map_server occupancy map.

Nav2's costs (``nav2_costmap_2d/cost_values.hpp``): 0 free, 1-252 rising cost, 253 inscribed (the
robot centred here touches an obstacle), 254 lethal, 255 unknown. A map reaches a costmap through
map_server and the static layer, which see an ``OccupancyGrid`` (-1, 0-100): map_server's ``raw``
mode passes pixels 0-100 through and turns every other pixel into -1; the static layer
(``StaticLayer::interpretValue``, with ``trinary_costmap: false``) turns -1 into 255 (with
``track_unknown_space: true``), ``inscribed_obstacle_cost_value`` (99) into 253, values from
``lethal_cost_threshold`` (100) up into 254, and any other value v into ``floor(v / 100 * 254)``.

So the profile is the occupancy, chosen per cell:

=================================================  ===========  =============
cell of the cost grid                              occupancy    Nav2 cost
=================================================  ===========  =============
unknown (cost NaN)                                 -1           255
lethal only by inflation (``lethal`` = INFLATION)  99           253
lethal (T = 0, height gap, unknown policy)         100          254
finite cost c >= 1 per metre                       0-98         0-248
=================================================  ===========  =============

with ``v = min(98, round(100 * (1 - 1/c)))`` on finite cells (``100 * (1 - T)`` under the default
rule ``c = 1/T``), the formula of :func:`occupancy_from_cost`. A graded cell has 99 levels on the
way through the static layer; :func:`nav2_costs` gives the exact value Nav2 then holds.
``inscribed_obstacle_cost_value`` is a parameter since Nav2 Lyrical; before it, 99 loads as 251
(high cost, not inscribed), so on Humble/Jazzy/Kilted keep Nav2's own inflation layer (with the
vehicle's footprint) to mark the inscribed cells again.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ._grid import CostGrid, LethalReason

__all__ = [
    "NAV2_INSCRIBED",
    "NAV2_LETHAL",
    "NAV2_OCCUPANCY_INSCRIBED",
    "NAV2_PARAMETERS",
    "NAV2_UNKNOWN",
    "nav2_costs",
    "nav2_params_text",
    "occupancy_from_cost",
    "static_layer_costs",
]

#: Nav2's INSCRIBED_INFLATED_OBSTACLE, LETHAL_OBSTACLE and NO_INFORMATION costs.
NAV2_INSCRIBED, NAV2_LETHAL, NAV2_UNKNOWN = 253, 254, 255

#: The occupancy that stands for "inscribed" (Nav2's ``inscribed_obstacle_cost_value`` default).
NAV2_OCCUPANCY_INSCRIBED = 99

#: The costmap node's parameters that make a static layer keep the profile (Nav2's names).
NAV2_PARAMETERS: dict[str, object] = {
    "track_unknown_space": True,
    "trinary_costmap": False,
    "lethal_cost_threshold": 100,
    "inscribed_obstacle_cost_value": NAV2_OCCUPANCY_INSCRIBED,
    "unknown_cost_value": NAV2_UNKNOWN,
    "use_maximum": False,
}


def occupancy_from_cost(cost: np.ndarray, lethal: np.ndarray | None = None) -> np.ndarray:
    """The Nav2 profile's occupancy of each cell (the table above).

    Parameters
    ----------
    cost : (H, W) float ndarray, per metre (>= 1, +inf lethal, NaN unknown)
    lethal : (H, W) uint8 ndarray, optional
        The grid's ``lethal`` bits (:class:`LethalReason`); cells lethal only by inflation become
        "inscribed" (99). Without it every lethal cell is 100.

    Returns
    -------
    (H, W) int8 ndarray: 0-98 graded (rising with cost), 99 inscribed, 100 lethal, -1 unknown.
    """
    c = np.asarray(cost, dtype=np.float64)
    occ = np.full(c.shape, -1, dtype=np.int8)
    finite = np.isfinite(c)
    occ[finite] = np.clip(np.rint(100.0 * (1.0 - 1.0 / np.maximum(c[finite], 1.0))), 0, 98)
    lethal_cells = np.isposinf(c)
    occ[lethal_cells] = 100
    if lethal is not None:
        inscribed = lethal_cells & (np.asarray(lethal) == np.uint8(LethalReason.INFLATION))
        occ[inscribed] = NAV2_OCCUPANCY_INSCRIBED
    return occ


def static_layer_costs(
    occupancy: np.ndarray,
    *,
    trinary_costmap: bool = False,
    lethal_cost_threshold: int = 100,
    inscribed_obstacle_cost_value: int | None = NAV2_OCCUPANCY_INSCRIBED,
    unknown_cost_value: int = NAV2_UNKNOWN,
    track_unknown_space: bool = True,
) -> np.ndarray:
    """What Nav2's static layer makes of an occupancy grid (``StaticLayer::interpretValue``).

    Parameters
    ----------
    occupancy : (H, W) int ndarray
        ``OccupancyGrid`` data, -1..100 (read as unsigned bytes, as Nav2 does: -1 is 255).
    trinary_costmap, lethal_cost_threshold, inscribed_obstacle_cost_value, unknown_cost_value, track_unknown_space
        The costmap node's parameters; ``inscribed_obstacle_cost_value=None`` for Nav2 before Lyrical.

    Returns
    -------
    (H, W) uint8 ndarray of Nav2 costs.
    """
    value = np.asarray(occupancy).astype(np.int16) & 0xFF  # int8 -> the unsigned byte Nav2 reads
    unknown_cost_value &= 0xFF  # Nav2 stores the int parameters in unsigned chars (-1 is 255)
    threshold = max(min(int(lethal_cost_threshold), 100), 0)  # Nav2 clamps it to [0, 100]
    scaled = np.floor(value / float(threshold) * NAV2_LETHAL) if threshold else np.zeros(value.shape)
    graded = np.zeros(value.shape) if trinary_costmap else scaled
    out = np.where(value >= threshold, NAV2_LETHAL, graded)
    if inscribed_obstacle_cost_value is not None:
        out = np.where(value == inscribed_obstacle_cost_value & 0xFF, NAV2_INSCRIBED, out)
    out = np.where(value == unknown_cost_value, NAV2_UNKNOWN if track_unknown_space else 0, out)
    return out.astype(np.uint8)


def nav2_costs(grid: CostGrid) -> np.ndarray:
    """The Nav2 costs a static layer holds after loading :func:`costmap.save_ros_map`'s raw map.

    Returns
    -------
    (H, W) uint8 ndarray, row 0 = lowest y (the grid's rows; Nav2's ``costmap_[my * size_x + mx]``)
    """
    lethal = grid.layers.get("lethal")
    return static_layer_costs(occupancy_from_cost(grid.cost, lethal))


def nav2_params_text(map_yaml: Path, grid: CostGrid) -> str:
    """A Nav2 parameter file for ``map_yaml``: map_server and a global costmap whose static layer
    keeps the profile (merge it into your own ``nav2_params.yaml``)."""
    node = "\n".join(f"      {k}: {_yaml(v)}" for k, v in NAV2_PARAMETERS.items())
    x, y, z = (float(v) for v in grid.local_origin_m)
    return (
        f"# Nav2 parameters for {map_yaml.name} (written by trav-stack for vehicle {grid.vehicle or '?'}).\n"
        "# The static layer then holds the map's costs: occupancy 0-98 -> floor(v / 100 * 254),\n"
        "# 99 -> 253 inscribed (Nav2 Lyrical and later; 251 before), 100 -> 254 lethal, -1 -> 255 unknown.\n"
        "# The map is inflated already (by the vehicle's half-width, with a decay): an inflation layer is\n"
        "# needed only for a wider footprint.\n"
        f"# The map frame's zero is at [{x!r}, {y!r}, {z!r}] in the input's coordinates.\n"
        "map_server:\n"
        "  ros__parameters:\n"
        f"    yaml_filename: {map_yaml.name}\n"
        f"    frame_id: {grid.frame_id}\n"
        "global_costmap:\n"
        "  global_costmap:\n"
        "    ros__parameters:\n"
        f"      global_frame: {grid.frame_id}\n"
        f"      resolution: {grid.resolution_m!r}\n"
        f"{node}\n"
        '      plugins: ["static_layer"]\n'
        "      static_layer:\n"
        '        plugin: "nav2_costmap_2d::StaticLayer"\n'
        "        map_subscribe_transient_local: true\n"
        "        footprint_clearing_enabled: false\n"
    )


def _yaml(value: object) -> str:
    return str(value).lower() if isinstance(value, bool) else str(value)
