"""Parameters of the cost grid: one frozen dataclass with units in the names, and its enums."""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, fields, replace
from enum import StrEnum
from typing import Any

from perception import VEHICLE_LIMITS, ConfigError, Vehicle
from perception._errors import value_text

from ._grid import RESOLUTION_RANGE_M

__all__ = ["Combine", "CostmapParams", "UnknownPolicy"]

# Bounds of CostmapParams (docs/costmap.md, "Parameters"): no valid value overflows float32 or
# makes a grid whose costs no longer tell ground apart.
_MAX_MARGIN_CELLS = 500  # margins of 2 x 500 cells leave most of a grid's MAX_CELLS (4000^2) to the cloud
_MAX_GROW_STEP_CELLS = 1024
_COST_WEIGHT_RANGE = (0.01, 100.0)
_COST_EXPONENT_RANGE = (0.1, 4.0)
_MAX_UNKNOWN_COST_PER_M = 1e6  # what T = 1e-6, the dearest finite ground, costs by the default rule
_MAX_INFLATION_RADIUS_M = 0.5 * VEHICLE_LIMITS["width"][1]  # half the widest vehicle: 15 m
_MAX_DECAY_COST_PER_M = 100.0
_MAX_DECAY_RATE_PER_M = 100.0  # beyond, the decay is gone within a cell or two: no gradient at all
_DECAY_EXPONENT_MAX = 80.0  # rate * radius: 100 * e^80 = 5.5e36 < float32's 3.4e38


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

    :meth:`validate` bounds every number (``docs/costmap.md``, "Parameters"), so that no valid value
    overflows the float32 costs or makes a grid that no longer tells ground apart.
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
        res = self.resolution_m
        need(lo <= res <= hi, "resolution_m", f"must be in [{lo:g}, {hi:g}] m")
        most = _MAX_MARGIN_CELLS * res
        need(
            0 <= self.margin_m <= most,
            "margin_m",
            f"must be in [0, {_MAX_MARGIN_CELLS} cells] ([0, {most:g}] m)",
        )
        need(
            isinstance(self.grow_step_cells, int)
            and not isinstance(self.grow_step_cells, bool)
            and 1 <= self.grow_step_cells <= _MAX_GROW_STEP_CELLS,
            "grow_step_cells",
            f"must be an integer in [1, {_MAX_GROW_STEP_CELLS}]",
        )
        need(0 <= self.lethal_traversability < 1, "lethal_traversability", "must be in [0, 1)")
        (w_lo, w_hi), (p_lo, p_hi) = _COST_WEIGHT_RANGE, _COST_EXPONENT_RANGE
        # the dearest finite cost, at T = 1e-6 (the rule's floor): 1 + 100 * (1e6**4 - 1) ~ 1e26 per m,
        # far inside float32 (3.4e38) even summed over every cell of a grid; below the lower ends the
        # costs barely rise above 1 (the grid no longer tells ground apart)
        need(w_lo <= self.cost_weight <= w_hi, "cost_weight", f"must be in [{w_lo:g}, {w_hi:g}]")
        need(p_lo <= self.cost_exponent <= p_hi, "cost_exponent", f"must be in [{p_lo:g}, {p_hi:g}]")
        need(
            isinstance(self.unknown_policy, UnknownPolicy),
            "unknown_policy",
            f"must be one of {', '.join(p.value for p in UnknownPolicy)}",
        )
        need(
            1 <= self.unknown_cost_per_m <= _MAX_UNKNOWN_COST_PER_M,
            "unknown_cost_per_m",
            f"must be in [1, {_MAX_UNKNOWN_COST_PER_M:g}] (the cheapest cell costs 1; dearer: use 'lethal')",
        )
        need(0 <= self.fill_unseen_m <= 10, "fill_unseen_m", "must be in [0, 10] m")
        r = self.inflation_radius_m
        need(
            r is None
            or (
                isinstance(r, (int, float))
                and not isinstance(r, bool)
                and math.isfinite(r)
                and 0 <= r <= _MAX_INFLATION_RADIUS_M
            ),
            "inflation_radius_m",
            f"must be None (half the vehicle width) or in [0, {_MAX_INFLATION_RADIUS_M:g}] m "
            "(half the widest vehicle)",
        )
        need(isinstance(self.inflate_unknown, bool), "inflate_unknown", "must be true or false")
        need(
            0 <= self.decay_radius_m <= _MAX_INFLATION_RADIUS_M,
            "decay_radius_m",
            f"must be in [0, {_MAX_INFLATION_RADIUS_M:g}] m",
        )
        need(
            0 <= self.decay_cost_per_m <= _MAX_DECAY_COST_PER_M,
            "decay_cost_per_m",
            f"must be in [0, {_MAX_DECAY_COST_PER_M:g}]",
        )
        # with the decay on, exp(-rate (d - r)) is evaluated on every cell, d = 0 at an obstacle: rate * r
        # must stay within float32's exp (e^88), times the decay cost
        reach = _MAX_INFLATION_RADIUS_M if r is None else float(r)
        rate_max = _MAX_DECAY_RATE_PER_M
        if reach > 0 and self.decay_radius_m > 0 and self.decay_cost_per_m > 0:
            rate_max = min(rate_max, _DECAY_EXPONENT_MAX / reach)
        need(
            0 <= self.decay_rate_per_m <= rate_max,
            "decay_rate_per_m",
            f"must be in [0, {rate_max:g}] per m (at most {_MAX_DECAY_RATE_PER_M:g}; with the decay on, "
            f"times the inflation radius ({'up to ' if r is None else ''}{reach:g} m) at most "
            f"{_DECAY_EXPONENT_MAX:g}"
            + (": give inflation_radius_m for a steeper decay)" if r is None else ")"),
        )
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
