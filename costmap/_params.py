"""Parameters of the cost grid: one frozen dataclass with units in the names, and its enums."""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, fields, replace
from enum import StrEnum
from typing import Any

from perception import ConfigError, Vehicle
from perception._errors import value_text

from ._grid import RESOLUTION_RANGE_M

__all__ = ["Combine", "CostmapParams", "UnknownPolicy"]


class UnknownPolicy(StrEnum):
    """What the ``cost`` layer holds in an unknown cell (no assessed surface point).

    ``KEEP`` (default) leaves NaN, the file contract's "unknown", so that the consumer (a planner,
    Nav2 through the ROS map's -1) applies its own rule; ``LETHAL`` makes it +inf (bit
    ``LethalReason.UNKNOWN``); ``FIXED`` gives it ``unknown_cost_per_m``; ``FREE`` gives it 1, the
    cost of perfect ground.
    """

    KEEP = "keep"
    LETHAL = "lethal"
    FIXED = "fixed"
    FREE = "free"


class Combine(StrEnum):
    """How a rule's layer is merged into the cost so far (NaN in the rule's layer = no opinion).

    ``MAX``: ``np.fmax(cost, layer)``, so +inf wins and a NaN cost takes the rule's value;
    ``ADD``: ``cost + layer`` where the layer is finite, so unknown (NaN) and lethal (+inf) stay so.
    """

    MAX = "max"
    ADD = "add"


@dataclass(frozen=True)
class CostmapParams:
    """Parameters of :func:`build_costmap` and :class:`CostmapBuilder`.

    Grid
        ``resolution_m`` cell edge, m (a multiple of the perception's voxel keeps each voxel in one
        cell); ``margin_m`` added around the cloud's xy bounds when the extent is automatic;
        ``grow_step_cells`` the least number of cells a side grows by when new points fall outside.
    Cost of a known cell (see :func:`traversability_cost`)
        ``cost = 1 + cost_weight * (T**-cost_exponent - 1)`` per metre; lethal when
        ``T <= lethal_traversability``.
    Unknown cells
        ``unknown_policy`` and, for ``FIXED``, ``unknown_cost_per_m`` (>= 1).
    Unseen gaps (see :func:`fill_unseen`)
        ``fill_unseen_m``: an unseen cell (no point) in a stretch no wider than this between known
        traversable cells takes the lowest T around it (layer ``filled``: the gaps between a LiDAR's
        rings at range); 0 turns it off.
    Inflation (see :func:`inflation_lethal`, :func:`inflation_decay`)
        ``inflation_radius_m``: cells whose centre is within this distance of an obstacle cell's
        centre are lethal; None = the vehicle's half-width. ``inflate_unknown``: with the ``LETHAL``
        policy, unknown cells are obstacles too. Beyond the radius, for ``decay_radius_m`` more,
        ``decay_cost_per_m * exp(-decay_rate_per_m * (d - r))`` is added (Nav2's inflation decay);
        ``decay_radius_m = 0`` turns it off.
    """

    resolution_m: float = 0.2
    margin_m: float = 1.0
    grow_step_cells: int = 32
    lethal_traversability: float = 0.0
    cost_weight: float = 1.0
    cost_exponent: float = 1.0
    unknown_policy: UnknownPolicy = UnknownPolicy.KEEP
    unknown_cost_per_m: float = 3.0
    fill_unseen_m: float = 0.8
    inflation_radius_m: float | None = None
    inflate_unknown: bool = False
    decay_radius_m: float = 1.0
    decay_cost_per_m: float = 1.0
    decay_rate_per_m: float = 3.0

    def __post_init__(self) -> None:
        if isinstance(self.unknown_policy, str) and not isinstance(self.unknown_policy, UnknownPolicy):
            try:
                object.__setattr__(self, "unknown_policy", UnknownPolicy(self.unknown_policy))
            except ValueError:
                pass  # validate() names it

    def validate(self) -> CostmapParams:
        """Check every field; returns ``self``.

        Raises
        ------
        ConfigError
            Naming the field and its bad value.
        """

        def need(ok: bool, key: str, what: str) -> None:
            if not ok:
                raise ConfigError(f"costmap parameter '{key}' {what}, got {value_text(getattr(self, key))}")

        for f in fields(self):
            v = getattr(self, f.name)
            if f.name in ("unknown_policy", "inflate_unknown", "grow_step_cells", "inflation_radius_m"):
                continue
            need(
                isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v),
                f.name,
                "must be a finite number",
            )
        lo, hi = RESOLUTION_RANGE_M
        need(lo <= self.resolution_m <= hi, "resolution_m", f"must be in [{lo:g}, {hi:g}] m")
        need(self.margin_m >= 0, "margin_m", "must be >= 0 m")
        need(
            isinstance(self.grow_step_cells, int) and not isinstance(self.grow_step_cells, bool),
            "grow_step_cells",
            "must be an integer",
        )
        need(self.grow_step_cells >= 1, "grow_step_cells", "must be >= 1")
        need(0 <= self.lethal_traversability < 1, "lethal_traversability", "must be in [0, 1)")
        need(self.cost_weight > 0, "cost_weight", "must be > 0 (cost must fall as T rises)")
        need(self.cost_exponent > 0, "cost_exponent", "must be > 0")
        need(
            isinstance(self.unknown_policy, UnknownPolicy),
            "unknown_policy",
            f"must be one of {', '.join(p.value for p in UnknownPolicy)}",
        )
        need(self.unknown_cost_per_m >= 1, "unknown_cost_per_m", "must be >= 1 (the cheapest cell costs 1)")
        need(0 <= self.fill_unseen_m <= 10, "fill_unseen_m", "must be in [0, 10] m")
        r = self.inflation_radius_m
        need(
            r is None
            or (isinstance(r, (int, float)) and not isinstance(r, bool) and math.isfinite(r) and r >= 0),
            "inflation_radius_m",
            "must be None (half the vehicle width) or a number >= 0 m",
        )
        need(isinstance(self.inflate_unknown, bool), "inflate_unknown", "must be true or false")
        need(self.decay_radius_m >= 0, "decay_radius_m", "must be >= 0 m")
        need(self.decay_cost_per_m >= 0, "decay_cost_per_m", "must be >= 0")
        need(self.decay_rate_per_m >= 0, "decay_rate_per_m", "must be >= 0 per m")
        return self

    @classmethod
    def from_mapping(cls, data: Mapping[str, Any], *, source: str = "costmap") -> CostmapParams:
        """Parameters from a parsed TOML/YAML table (unknown keys rejected), validated.

        Raises
        ------
        ConfigError
            Naming ``source``, the key and the value.
        """
        known = {f.name for f in fields(cls)}
        for key in data:
            if key not in known:
                raise ConfigError(f"{source}: unknown key '{key}' (known keys: {', '.join(sorted(known))})")
        try:
            return cls(**dict(data)).validate()
        except ConfigError as exc:
            raise ConfigError(f"{source}: {exc}") from None

    @property
    def fill_unseen_cells(self) -> int:
        """Half-width k of the fill's square window, cells: gaps up to 2k cells wide are filled."""
        return math.floor(self.fill_unseen_m / (2 * self.resolution_m) + 1e-9)

    def inflation_radius_for(self, vehicle: Vehicle) -> float:
        """The lethal inflation radius for ``vehicle``, m."""
        return vehicle.half_width if self.inflation_radius_m is None else float(self.inflation_radius_m)

    def with_resolution(self, resolution_m: float) -> CostmapParams:
        """A copy with another resolution (validated)."""
        return replace(self, resolution_m=float(resolution_m)).validate()

    def describe(self, vehicle: Vehicle) -> str:
        """The one-line cost rule stored in grid files (``cost_rule``)."""
        r = self.inflation_radius_for(vehicle)
        unknown = self.unknown_policy.value
        if self.unknown_policy is UnknownPolicy.FIXED:
            unknown += f" {self.unknown_cost_per_m:g}"
        decay = (
            f"+ {self.decay_cost_per_m:g}*exp(-{self.decay_rate_per_m:g}*(d-r)) for r < d <= r+{self.decay_radius_m:g} m"
            if self.decay_radius_m > 0 and self.decay_cost_per_m > 0
            else "no decay"
        )
        return (
            f"cost/m = 1 + {self.cost_weight:g}*(T^-{self.cost_exponent:g} - 1), T = min over surface points; "
            f"lethal: T <= {self.lethal_traversability:g}, gap < {vehicle.height_min:g} m, "
            f"d <= r = {r:g} m; {decay}; unknown: {unknown}"
            + (
                f"; unseen gaps <= {self.fill_unseen_m:g} m: lowest T around"
                if self.fill_unseen_cells
                else ""
            )
        )
