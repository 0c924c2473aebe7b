"""Vehicle specifications: the vehicle-specific thresholds of the paper plus footprint and motion limits.

A vehicle is a TOML file or the name of a built-in preset (``perception/vehicles/*.toml``)::

    name = "tall"
    height_min = 2.0      # z_min of Eq. 1, m: the lowest height the vehicle can take
    height_max = 2.0      # z_max of Eq. 1, m: the highest point of the vehicle
    theta_max_deg = 30.0  # steepest slope it can drive, degrees
    h_max = 0.25          # highest step it can climb, m
    w_theta = 0.5         # weights of slope and step in T; they must sum to 1
    w_h = 0.5
    vegetation_max_m = 0.6  # tallest permeable vegetation it pushes through, m (default 0.3)
    [ground]              # RUGD class name -> g in [0, 1] (1 bad ground, 0 perfect)
    unknown = 0.1         # g of unlabelled points and unlisted classes (presets: their typical ground)

Every other key has a default (see :class:`Vehicle`). Loading rejects unknown keys, wrong types and
values out of range (:data:`LIMITS`) with a :class:`ConfigError` naming the key and the value; so does
constructing a :class:`Vehicle` directly (``Vehicle(..., height_min=-1)``).
"""

from __future__ import annotations

import math
import tomllib
from collections.abc import Mapping
from dataclasses import dataclass, field, fields
from importlib import resources
from pathlib import Path
from types import MappingProxyType
from typing import Any

import numpy as np

from ._classes import CLASS_NAMES, NUM_CLASSES
from ._errors import ConfigError, value_text

__all__ = [
    "ANALYSIS_FIELDS",
    "DRIVES",
    "LIMITS",
    "Vehicle",
    "analysis_differences",
    "load_vehicle",
    "preset_names",
    "vehicle_from_mapping",
]

#: The vehicle's fields the traversability analysis reads (Eq. 1 and 2, vegetation, the body whose
#: own returns a scan drops); the others (motion limits, clearance, drive) only the cost grid and the
#: planner. An analysed cloud records these (:meth:`Vehicle.analysis_params`).
ANALYSIS_FIELDS = (
    "height_min",
    "height_max",
    "theta_max_deg",
    "h_max",
    "w_theta",
    "w_h",
    "ground",
    "vegetation_max_m",
    "w_vegetation",
    "length",
    "width",
)

#: Drive kinematics: ``diff`` (skid-steer/differential, turns on the spot), ``omni`` (holonomic),
#: ``car`` (Ackermann; needs ``min_turning_radius`` > 0; ``reverse`` picks Reeds-Shepp over Dubins).
DRIVES = ("diff", "omni", "car")


@dataclass(frozen=True)
class Vehicle:
    """One vehicle. Lengths in metres, angles in degrees, speeds in m/s, accelerations in m/s^2.

    The first block are the paper's parameters (Eq. 1 and Eq. 2); the rest are used by the cost grid
    (footprint) and the planner (motion limits).
    """

    name: str
    height_min: float  # m, z_min of Eq. 1 (= height_max for a fixed-height vehicle)
    height_max: float  # m, z_max of Eq. 1
    theta_max_deg: float  # deg, steepest drivable slope
    h_max: float  # m, highest climbable step
    w_theta: float  # weight of the slope term of Eq. 2
    w_h: float  # weight of the step term of Eq. 2
    ground: Mapping[str, float] = field(default_factory=lambda: MappingProxyType({"unknown": 0.0}))
    # permeable vegetation (beyond the paper, docs/method.md): the tallest the vehicle pushes through,
    # and how much T it costs at that height (T x (1 - w_vegetation v / vegetation_max_m))
    vegetation_max_m: float = 0.3  # m; taller permeable vegetation is lethal
    w_vegetation: float = 0.5  # T falls by this share at vegetation_max_m
    # footprint
    length: float = 1.0  # m
    width: float = 0.8  # m
    ground_clearance: float = 0.15  # m
    # motion limits
    v_max: float = 1.5  # m/s
    a_max: float = 1.0  # m/s^2, acceleration and braking
    j_max: float = 2.0  # m/s^3
    a_lat_max: float = 1.0  # m/s^2, lateral acceleration in curves
    v_creep: float = 0.2  # m/s, slowest speed on barely traversable ground (T -> 0+)
    min_turning_radius: float = 0.0  # m, 0 for vehicles that turn on the spot
    drive: str = "diff"
    reverse: bool = True  # car drive: may reverse (Reeds-Shepp) or not (Dubins)
    description: str = ""

    def __post_init__(self) -> None:
        """Check every field against its type and :data:`LIMITS` (ConfigError naming the key)."""
        _validate(self)

    @property
    def is_variable_height(self) -> bool:
        """True when the vehicle can lower itself (height_min < height_max), as a forklift's mast."""
        return self.height_min < self.height_max

    @property
    def half_width(self) -> float:
        """Half the vehicle width, m (the lethal inflation radius of the cost grid)."""
        return 0.5 * self.width

    def analysis_params(self) -> str:
        """The fields the analysis reads (:data:`ANALYSIS_FIELDS`) as one line without spaces.

        ``key=value`` items joined by ``;``, the ground table as ``ground.<class>=g`` in its order,
        floats as ``repr`` (read back exactly): what an analysed cloud records of its vehicle, so
        that a cost grid is never built from a cloud analysed for other limits.
        """
        items = []
        for name in ANALYSIS_FIELDS:
            if name == "ground":
                items += [f"ground.{k}={float(g)!r}" for k, g in self.ground.items()]
            else:
                items.append(f"{name}={float(getattr(self, name))!r}")
        return ";".join(items)

    def ground_factor_table(self) -> np.ndarray:
        """g per class as a lookup table.

        Returns
        -------
        (NUM_CLASSES + 1,) float32 ndarray
            Entry ``class_id + 1``; entry 0 is ``unknown`` (class id -1).
        """
        unknown = float(self.ground.get("unknown", 0.0))
        table = np.full(NUM_CLASSES + 1, unknown, dtype=np.float32)
        for name, g in self.ground.items():
            if name != "unknown":
                table[CLASS_NAMES.index(name) + 1] = g
        return table

    def ground_factor(self, class_ids: np.ndarray) -> np.ndarray:
        """g of each point from its class id (-1 unknown); (N,) int -> (N,) float32."""
        ids = np.asarray(class_ids, dtype=np.int64)
        ids = np.where((ids >= 0) & (ids < NUM_CLASSES), ids, -1)
        return self.ground_factor_table()[ids + 1]

    def to_toml(self) -> str:
        """The vehicle as TOML text that :func:`load_vehicle` reads back to an equal vehicle."""
        lines = []
        for f in fields(self):
            if f.name == "ground":
                continue
            lines.append(f"{f.name} = {_toml_value(getattr(self, f.name))}")
        lines.append("")
        lines.append("[ground]")
        for name, g in self.ground.items():
            key = name if name.replace("-", "").replace("_", "").isalnum() else f'"{name}"'
            lines.append(f"{key} = {_toml_value(g)}")
        return "\n".join(lines) + "\n"


def _toml_value(v: Any) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, str):
        return '"' + v.replace("\\", "\\\\").replace('"', '\\"') + '"'
    return repr(float(v)) if isinstance(v, float) else str(v)


_REQUIRED = ("name", "height_min", "height_max", "theta_max_deg", "h_max", "w_theta", "w_h")
_FIELDS = {f.name: f for f in fields(Vehicle)}

#: Physical range of every numeric key: (lowest, highest, lowest allowed, highest allowed). The
#: bounds are far beyond any ground vehicle the method is for (a mining truck is 15 m long, 8 m
#: wide and 8 m tall) but keep absurd values (a 1e6 m wide body, 1e9 m/s) from planning.
LIMITS: dict[str, tuple[float, float, bool, bool]] = {
    "height_min": (0.0, 20.0, False, True),  # m
    "height_max": (0.0, 20.0, False, True),  # m
    "theta_max_deg": (0.0, 90.0, False, False),  # deg
    "h_max": (0.0, 5.0, False, True),  # m
    "w_theta": (0.0, 1.0, True, True),
    "w_h": (0.0, 1.0, True, True),
    "length": (0.0, 30.0, False, True),  # m
    "width": (0.0, 30.0, False, True),  # m
    "ground_clearance": (0.0, 5.0, True, True),  # m
    "v_max": (0.0, 50.0, False, True),  # m/s
    "a_max": (0.0, 20.0, False, True),  # m/s^2
    "j_max": (0.0, 200.0, False, True),  # m/s^3
    "a_lat_max": (0.0, 20.0, True, True),  # m/s^2
    "v_creep": (0.0, 50.0, True, False),  # m/s, and < v_max
    "min_turning_radius": (0.0, 100.0, True, True),  # m
    "vegetation_max_m": (0.0, 20.0, True, True),  # m
    "w_vegetation": (0.0, 1.0, True, True),
}


class _KeyError(ConfigError):
    """A bad vehicle key; ``detail`` is the message without its source."""

    def __init__(self, source: str, detail: str) -> None:
        super().__init__(f"{source}: {detail}")
        self.detail = detail


def _range_text(lo: float, hi: float, lo_in: bool, hi_in: bool) -> str:
    if hi == math.inf:
        return f"must be {'>=' if lo_in else '>'} {lo:g}"
    return f"must be in {'[' if lo_in else '('}{lo:g}, {hi:g}{']' if hi_in else ')'}"


def _validate(v: Vehicle) -> None:
    """The checks of :meth:`Vehicle.__post_init__`; numbers are stored as floats, ``ground`` read-only."""
    src = f"vehicle {v.name!r}" if isinstance(v.name, str) else "vehicle"

    def fail(key: str, what: str, value: Any) -> None:
        raise _KeyError(src, f"key '{key}' {what}, got {value_text(value)}")

    for key in ("name", "drive", "description"):
        if not isinstance(getattr(v, key), str):
            fail(key, "must be a string", getattr(v, key))
    if not v.name.strip():
        fail("name", "must not be empty", v.name)
    if not isinstance(v.reverse, bool | np.bool_):
        fail("reverse", "must be true or false", v.reverse)
    for key, (lo, hi, lo_in, hi_in) in LIMITS.items():
        value = getattr(v, key)
        if isinstance(value, bool | np.bool_) or not isinstance(
            value, int | float | np.integer | np.floating
        ):
            fail(key, "must be a number", value)
        if not math.isfinite(value):
            fail(key, "must be finite", value)
        if not ((lo <= value if lo_in else lo < value) and (value <= hi if hi_in else value < hi)):
            fail(key, _range_text(lo, hi, lo_in, hi_in), value)
        object.__setattr__(v, key, float(value))
    if v.height_min > v.height_max:
        fail("height_min", f"must be <= height_max ({v.height_max})", v.height_min)
    if abs(v.w_theta + v.w_h - 1.0) >= 1e-6:
        fail("w_h", f"must make w_theta + w_h = 1 (w_theta = {v.w_theta})", v.w_h)
    if v.drive not in DRIVES:
        fail("drive", f"must be one of {', '.join(DRIVES)}", v.drive)
    if v.drive == "car" and v.min_turning_radius <= 0:
        fail("min_turning_radius", "must be > 0 for drive = 'car'", v.min_turning_radius)
    if v.v_creep >= v.v_max:
        fail("v_creep", f"must be < v_max ({v.v_max})", v.v_creep)
    if not isinstance(v.ground, Mapping):
        fail("ground", "must be a table of class name -> g", v.ground)
    ground: dict[str, float] = {}
    for name, g in v.ground.items():
        if name != "unknown" and name not in CLASS_NAMES:
            raise _KeyError(
                src, f"key 'ground.{name}' is not a RUGD class (known: unknown, {', '.join(CLASS_NAMES)})"
            )
        if isinstance(g, bool) or not isinstance(g, int | float) or not 0.0 <= g <= 1.0:
            fail(f"ground.{name}", "must be a number in [0, 1]", g)
        ground[str(name)] = float(g)
    ground.setdefault("unknown", 0.0)
    object.__setattr__(v, "ground", MappingProxyType(ground))


def _number(data: Mapping[str, Any], key: str, src: str) -> float:
    v = data[key]
    if isinstance(v, bool) or not isinstance(v, (int, float)):
        raise ConfigError(f"{src}: key '{key}' must be a number, got {v!r}")
    if not math.isfinite(v):
        raise ConfigError(f"{src}: key '{key}' must be finite, got {v!r}")
    return float(v)


def vehicle_from_mapping(data: Mapping[str, Any], *, source: str = "vehicle") -> Vehicle:
    """Build and validate a :class:`Vehicle` from a parsed TOML table.

    Raises
    ------
    ConfigError
        Naming the key and its bad value (missing, unknown, wrong type or out of range).
    """
    src = source
    unknown = sorted(set(data) - set(_FIELDS))
    if unknown:
        raise ConfigError(f"{src}: unknown key '{unknown[0]}' (known keys: {', '.join(_FIELDS)})")
    for key in _REQUIRED:
        if key not in data:
            raise ConfigError(f"{src}: missing required key '{key}'")
    kw: dict[str, Any] = {}
    for key in _FIELDS:
        if key not in data or key == "ground":
            continue
        if key in ("name", "drive", "description"):
            if not isinstance(data[key], str):
                raise ConfigError(f"{src}: key '{key}' must be a string, got {data[key]!r}")
            kw[key] = data[key]
        elif key == "reverse":
            if not isinstance(data[key], bool):
                raise ConfigError(f"{src}: key 'reverse' must be true or false, got {data[key]!r}")
            kw[key] = data[key]
        else:
            kw[key] = _number(data, key, src)
    ground_raw = data.get("ground", {"unknown": 0.0})
    if not isinstance(ground_raw, Mapping):
        raise ConfigError(f"{src}: key 'ground' must be a table of class name -> g, got {ground_raw!r}")
    kw["ground"] = ground_raw
    try:
        return Vehicle(**kw)
    except _KeyError as exc:
        raise ConfigError(f"{src}: {exc.detail}") from None


def preset_names() -> list[str]:
    """Names of the built-in vehicle presets."""
    root = resources.files("perception") / "vehicles"
    return sorted(p.name[: -len(".toml")] for p in root.iterdir() if p.name.endswith(".toml"))


def load_vehicle(spec: str | Path | Vehicle) -> Vehicle:
    """Load a vehicle from a preset name or a TOML file path (a :class:`Vehicle` passes through).

    Raises
    ------
    ConfigError
        When the name is neither a preset nor a readable TOML file, or a key is bad.
    """
    if isinstance(spec, Vehicle):
        return spec
    text = str(spec)
    path = Path(text)
    if not path.suffix and text in preset_names():
        ref = resources.files("perception") / "vehicles" / f"{text}.toml"
        return vehicle_from_mapping(tomllib.loads(ref.read_text()), source=f"preset '{text}'")
    if not path.exists():
        raise ConfigError(
            f"vehicle {text!r} is neither a preset ({', '.join(preset_names())}) nor an existing TOML file"
        )
    try:
        data = tomllib.loads(path.read_text())
    except (tomllib.TOMLDecodeError, UnicodeDecodeError) as exc:
        raise ConfigError(f"{path}: not valid TOML: {exc}") from None
    except OSError as exc:
        raise ConfigError(f"{path}: cannot read: {exc.strerror}") from None
    return vehicle_from_mapping(data, source=str(path))


def analysis_differences(recorded: str, vehicle: Vehicle) -> list[str]:
    """``key recorded -> vehicle's`` for each analysis field where ``vehicle`` differs from the
    :meth:`Vehicle.analysis_params` line ``recorded`` (empty: the same analysis)."""
    mine = dict(item.partition("=")[::2] for item in vehicle.analysis_params().split(";"))
    theirs = dict(item.partition("=")[::2] for item in recorded.split(";") if item)
    keys = [*theirs, *(k for k in mine if k not in theirs)]
    return [
        f"{k} {theirs.get(k, 'unset')} -> {mine.get(k, 'unset')}"
        for k in keys
        if theirs.get(k) != mine.get(k)
    ]
