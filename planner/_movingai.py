"""MovingAI grid benchmarks (Sturtevant): ``.map`` files as cost grids and ``.scen`` scenario queries.

A map is ``type octile`` / ``height H`` / ``width W`` / ``map`` followed by H rows of W characters;
``.``, ``G`` and ``S`` are passable, everything else (``@``, ``O``, ``T``, ``W``) is blocked. As a
:class:`costmap.CostGrid`: 1 m cells, origin (0, 0), passable cells cost 1 per metre, blocked cells
lethal, and map row ``y`` (0 = first text row) is grid row ``y``. A scenario line is
``bucket map width height start_x start_y goal_x goal_y optimal_length`` (x = column, y = row;
the length is the optimal 8-connected one without corner cutting); queries are posed at cell
centres. A line starting with ``/`` ends the scenarios (some files close with a citation block).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from costmap import LETHAL, CostGrid
from perception import InputError

__all__ = ["PASSABLE", "MovingAIQuery", "read_movingai_map", "read_movingai_scenarios"]

#: Passable terrain characters.
PASSABLE = ".GS"


@dataclass(frozen=True, kw_only=True)
class MovingAIQuery:
    """One scenario line.

    Attributes
    ----------
    bucket : int
    map_name : str
    start_xy_m, goal_xy_m : (2,) float64 ndarray, m
        Cell centres of the start and goal.
    optimal_length_m : float
        The file's optimal 8-connected length, m.
    """

    bucket: int
    map_name: str
    start_xy_m: np.ndarray
    goal_xy_m: np.ndarray
    optimal_length_m: float


def read_movingai_map(path: str | Path) -> CostGrid:
    """Read a ``.map`` file as a cost grid (1 m cells, free = 1, blocked = lethal)."""
    path = Path(path)
    try:
        lines = path.read_text().splitlines()
    except OSError as exc:
        raise InputError(f"MovingAI map {path}: cannot read ({exc.strerror})") from None
    header: dict[str, str] = {}
    k = 0
    while k < len(lines) and lines[k].strip().lower() != "map":
        parts = lines[k].split()
        if len(parts) == 2:
            header[parts[0].lower()] = parts[1]
        k += 1
    try:
        h, w = int(header["height"]), int(header["width"])
    except (KeyError, ValueError):
        raise InputError(f"MovingAI map {path}: missing or bad 'height'/'width' header") from None
    rows = lines[k + 1 : k + 1 + h]
    if k >= len(lines) or len(rows) != h or any(len(r) < w for r in rows):
        raise InputError(f"MovingAI map {path}: expected {h} rows of {w} characters after 'map'")
    chars = np.array([list(r[:w]) for r in rows])
    passable = np.isin(chars, list(PASSABLE))
    cost = np.where(passable, 1.0, LETHAL).astype(np.float32)
    return CostGrid(
        np.zeros(2), 1.0, {"cost": cost}, vehicle="", cost_rule="MovingAI: passable 1, blocked lethal"
    )


def read_movingai_scenarios(path: str | Path) -> list[MovingAIQuery]:
    """Read a ``.scen`` file (version 1)."""
    path = Path(path)
    try:
        lines = path.read_text().splitlines()
    except OSError as exc:
        raise InputError(f"MovingAI scenarios {path}: cannot read ({exc.strerror})") from None
    out = []
    for n, line in enumerate(lines, 1):
        parts = line.split()
        if not parts or parts[0].lower() == "version":
            continue
        if line.startswith("/"):
            break  # a trailer (some files end with a citation block between '////' lines)
        if len(parts) != 9:
            raise InputError(f"MovingAI scenarios {path}:{n}: expected 9 columns, got {len(parts)}")
        try:
            sx, sy, gx, gy = (int(v) for v in parts[4:8])
            out.append(
                MovingAIQuery(
                    bucket=int(parts[0]),
                    map_name=parts[1],
                    start_xy_m=np.array([sx + 0.5, sy + 0.5]),
                    goal_xy_m=np.array([gx + 0.5, gy + 0.5]),
                    optimal_length_m=float(parts[8]),
                )
            )
        except ValueError:
            raise InputError(f"MovingAI scenarios {path}:{n}: bad number in {line!r}") from None
    return out
