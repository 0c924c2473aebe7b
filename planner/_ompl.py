"""The planners and state spaces of :func:`planner.plan`, and the entry to OMPL (:func:`solve_ompl`).

The OMPL side (spaces, objective, motion validator, the solve) lives in :mod:`planner._ompl_core`,
the only module that imports ompl; :func:`solve_ompl` imports it on its first call, so that importing
planner (and ``trav --help``) does not load OMPL.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from ._traverse import CellCosts

__all__ = [
    "CURVE_SAGITTA",
    "CURVE_STEP",
    "EXCLUDED_PLANNERS",
    "MAX_EXTENT",
    "PLANNERS",
    "SPACES",
    "OmplResult",
    "solve_ompl",
]

#: Planner name (as given to :func:`planner.plan`) -> OMPL geometric planner class.
PLANNERS = {
    "bitstar": "BITstar",
    "bfmt": "BFMT",
    "bkpiece": "BKPIECE1",
    "fmt": "FMT",
    "informedrrtstar": "InformedRRTstar",
    "kpiece": "KPIECE1",
    "lbkpiece": "LBKPIECE1",
    "rrt": "RRT",
    "rrtconnect": "RRTConnect",
    "rrtstar": "RRTstar",
    "sorrtstar": "SORRTstar",
}

#: Planners of OMPL 2.0.1's bindings that are refused, with the reason.
EXCLUDED_PLANNERS = {
    "prm": "PRM deadlocks with Python validity callbacks (its roadmap grows in a second thread)",
    "prmstar": "PRM* deadlocks with Python validity callbacks (its roadmap grows in a second thread)",
    "aorrtc": "AORRTC crashes on spaces wider than ~200 units and ignores a custom cost",
}

#: State spaces.
SPACES = ("2d", "turn_move_turn", "reeds_shepp", "dubins")

#: Largest width of the planning space, planning units (cell units are scaled down beyond it).
MAX_EXTENT = 400.0

#: Longest chord, cell units, on which curved motions are checked and costed (shorter for tight
#: turning radii R, so that the chord's sagitta ``step**2 / (8 R)`` stays below 0.01 cell).
CURVE_STEP = 1.0

#: Largest distance, cell units, between a curve and the chords it is checked on.
CURVE_SAGITTA = 0.01


@dataclass(frozen=True, kw_only=True)
class OmplResult:
    """What OMPL returned.

    Attributes
    ----------
    solved : bool
        An exact solution was found.
    vertices : (K, 3) float64 ndarray, cell units (u, v, yaw rad)
        The planner's path vertices (yaw 0 in the 2-D space); empty when not solved.
    cost : float
        The path's cost integral, cost x cell units (inf when not solved).
    status : str
        OMPL's ``PlannerStatus`` text.
    statistics : dict
        Planner name, time, seed, motion checks, iterations, first-solution time and cost, ...
    """

    solved: bool
    vertices: np.ndarray
    cost: float
    status: str
    statistics: dict[str, Any] = field(default_factory=dict)


def solve_ompl(
    costs: CellCosts, start: tuple[float, float, float], goal: tuple[float, float, float], **kw: Any
) -> tuple[OmplResult, Any]:
    """Plan from ``start`` to ``goal`` (cell units u, v and yaw rad) with one OMPL planner; the options
    are those of :func:`planner._ompl_core.solve` (OMPL is imported on the first call).

    Returns
    -------
    OmplResult
    problem : the query's space and exact motion costs (used by the post-processing of curves).
    """
    from ._ompl_core import solve

    return solve(costs, start, goal, **kw)
