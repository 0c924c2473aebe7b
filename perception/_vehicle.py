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
    unknown = 0.0         # g of unlabelled points, and of classes the table does not list

Every other key has a default (see :class:`Vehicle`). Loading rejects unknown keys, wrong types and
values out of range with a :class:`ConfigError` naming the key and the value.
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
from ._errors import ConfigError

__all__ = ["DRIVES", "Vehicle", "load_vehicle", "preset_names", "vehicle_from_mapping"]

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

    @property
    def is_variable_height(self) -> bool:
        """True when the vehicle can lower itself (height_min < height_max), as a forklift's mast."""
        return self.height_min < self.height_max

    @property
    def half_width(self) -> float:
        """Half the vehicle width, m (the lethal inflation radius of the cost grid)."""
        return 0.5 * self.width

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
    if not kw["name"].strip():
        raise ConfigError(f"{src}: key 'name' must not be empty")

    def need(ok: bool, key: str, what: str) -> None:
        if not ok:
            value = kw.get(key, data.get(key))
            raise ConfigError(f"{src}: key '{key}' {what}, got {value!r}")

    for key in ("height_min", "height_max", "h_max", "length", "width", "v_max", "a_max", "j_max"):
        if key in kw:
            need(kw[key] > 0, key, "must be > 0")
    for key in ("ground_clearance", "min_turning_radius", "a_lat_max", "v_creep", "vegetation_max_m"):
        if key in kw:
            need(kw[key] >= 0, key, "must be >= 0")
    need(kw["height_min"] <= kw["height_max"], "height_min", f"must be <= height_max ({kw['height_max']})")
    need(0 < kw["theta_max_deg"] < 90, "theta_max_deg", "must be in (0, 90) degrees")
    for key in ("w_theta", "w_h", "w_vegetation"):
        if key in kw:
            need(0 <= kw[key] <= 1, key, "must be in [0, 1]")
    need(
        abs(kw["w_theta"] + kw["w_h"] - 1.0) < 1e-6,
        "w_h",
        f"must make w_theta + w_h = 1 (w_theta = {kw['w_theta']})",
    )
    drive = kw.get("drive", "diff")
    need(drive in DRIVES, "drive", f"must be one of {', '.join(DRIVES)}")
    if drive == "car":
        need(kw.get("min_turning_radius", 0.0) > 0, "min_turning_radius", "must be > 0 for drive = 'car'")
    v_max = kw.get("v_max", _FIELDS["v_max"].default)
    need(kw.get("v_creep", 0.2) < v_max, "v_creep", f"must be < v_max ({v_max})")

    ground_raw = data.get("ground", {"unknown": 0.0})
    if not isinstance(ground_raw, Mapping):
        raise ConfigError(f"{src}: key 'ground' must be a table of class name -> g, got {ground_raw!r}")
    ground: dict[str, float] = {}
    for name, g in ground_raw.items():
        if name != "unknown" and name not in CLASS_NAMES:
            raise ConfigError(
                f"{src}: key 'ground.{name}' is not a RUGD class (known: unknown, {', '.join(CLASS_NAMES)})"
            )
        if isinstance(g, bool) or not isinstance(g, (int, float)) or not 0.0 <= g <= 1.0:
            raise ConfigError(f"{src}: key 'ground.{name}' must be a number in [0, 1], got {g!r}")
        ground[name] = float(g)
    ground.setdefault("unknown", 0.0)
    kw["ground"] = MappingProxyType(ground)
    return Vehicle(**kw)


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
