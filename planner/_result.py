"""The result of :func:`planner.plan`: :class:`PlanStatus` and :class:`Plan` (and the empty plan of a
failure)."""

from __future__ import annotations

import enum
import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from types import MappingProxyType
from typing import Any

import numpy as np

from costmap import CostGrid
from perception import Vehicle

from ._profile import SpeedProfile

__all__ = ["Plan", "PlanStatus"]


class PlanStatus(enum.Enum):
    """Outcome of :func:`plan` (an expected failure is a status, never an exception)."""

    OK = "ok"
    NO_PATH = "no_path"
    INVALID_START = "invalid_start"
    INVALID_GOAL = "invalid_goal"


@dataclass(frozen=True, kw_only=True)
class Plan:
    """A planned, speed-limited path.

    Attributes
    ----------
    status : PlanStatus
    poses : (K, 3) float64 ndarray, m, m, rad, grid frame
        x, y, yaw from start to goal (empty unless OK). Yaw is the vehicle's heading: the direction
        of travel for 2-D vehicles, the car's heading (also when reversing) for car-like ones.
    length_m : float
    cost : float
        Cost integral along the path, cost per metre x m (equals the length on the cheapest ground).
    profile : SpeedProfile or None
    traversal_time_s : float
        The profile's time from start to stop at the goal (inf unless OK).
    planner : str
    statistics : mapping
        OMPL's numbers (iterations, motion checks, ...), timings, seed, costs before and after
        post-processing, the grid bound.
    reason : str
        Why the status is not OK ("" when it is).
    start, goal : (3,) float64 ndarray
        As requested (yaw NaN when not given).
    vehicle : str
    frame_id : str
    local_origin_m : (3,) float64 ndarray, m
        The grid's: where the frame's zero lies in the input's coordinates (input = pose + origin).
    """

    status: PlanStatus
    poses: np.ndarray
    length_m: float
    cost: float
    profile: SpeedProfile | None
    traversal_time_s: float
    planner: str
    statistics: Mapping[str, Any] = field(default_factory=dict)
    reason: str = ""
    start: np.ndarray = field(default_factory=lambda: np.full(3, np.nan))
    goal: np.ndarray = field(default_factory=lambda: np.full(3, np.nan))
    vehicle: str = ""
    frame_id: str = "world"
    local_origin_m: np.ndarray = field(default_factory=lambda: np.zeros(3))

    @property
    def ok(self) -> bool:
        """True when a path was found (like OMPL's ``PlannerStatus`` in a boolean context)."""
        return self.status is PlanStatus.OK


def _failed(
    status: PlanStatus,
    reason: str,
    planner: str,
    start: np.ndarray,
    goal: np.ndarray,
    vehicle: Vehicle,
    grid: CostGrid,
    stats: dict[str, Any],
) -> Plan:
    """The plan of a failure: ``status`` and ``reason``, no poses, inf length, cost and time."""
    return Plan(
        status=status,
        poses=np.zeros((0, 3)),
        length_m=math.inf,
        cost=math.inf,
        profile=None,
        traversal_time_s=math.inf,
        planner=planner,
        statistics=MappingProxyType(stats),
        reason=reason,
        start=start,
        goal=goal,
        vehicle=vehicle.name,
        frame_id=grid.frame_id,
        local_origin_m=grid.local_origin_m.copy(),
    )
