"""Vehicle parameter sweeps of a study: ``--set v_max=1,1.5,2 --set h_max=0.1,0.2``.

A setting names a key of the vehicle TOML (``v_max``, ``h_max``, ..., or ``ground.<class>`` for one
entry of the ground table) and the values to try. Every vehicle of the study is crossed with the
cartesian product of the settings; each variant is the vehicle's TOML with the values put in, read
back through :func:`perception.vehicle_from_mapping`, so every variant is validated like a file
(``--set v_max=0.1`` on a vehicle with ``v_creep = 0.2`` fails naming ``v_creep``). A variant keeps
its vehicle's name; the study's rows carry the values in one column per key.
"""

from __future__ import annotations

import itertools
import tomllib
from collections.abc import Mapping, Sequence
from dataclasses import fields
from typing import Any

from perception import CLASS_NAMES, ConfigError, Vehicle, vehicle_from_mapping

__all__ = ["SETTABLE_KEYS", "parse_setting", "vehicle_variants"]

#: Vehicle keys a sweep may set (``ground.<class>`` too); the name identifies the vehicle.
SETTABLE_KEYS = tuple(f.name for f in fields(Vehicle) if f.name not in ("name", "ground", "description"))


def _value(text: str) -> Any:
    """A TOML value (number, boolean, quoted string); a bare word is a string."""
    try:
        return tomllib.loads(f"v = {text}")["v"]
    except tomllib.TOMLDecodeError:
        return text


def _check_key(key: str) -> None:
    if key.startswith("ground."):
        cls = key[len("ground.") :]
        if cls != "unknown" and cls not in CLASS_NAMES:
            raise ConfigError(
                f"--set {key}: '{cls}' is not a RUGD class (known: unknown, {', '.join(CLASS_NAMES)})"
            )
    elif key not in SETTABLE_KEYS:
        raise ConfigError(
            f"--set {key}: not a vehicle key that can be swept (known: {', '.join(SETTABLE_KEYS)}, ground.<class>)"
        )


def parse_setting(text: str) -> tuple[str, tuple[Any, ...]]:
    """``"KEY=V1,V2,..."`` -> ``(KEY, (V1, V2, ...))``, the key checked against the vehicle's keys.

    Raises
    ------
    ConfigError
        No ``=``, no value, a repeated value, or a key that is not a vehicle key (named).
    """
    key, sep, rest = text.partition("=")
    key = key.strip()
    if not sep or not key:
        raise ConfigError(f"--set {text!r}: write KEY=VALUE[,VALUE...], e.g. --set v_max=1,1.5,2")
    _check_key(key)
    values = tuple(_value(v.strip()) for v in rest.split(",") if v.strip())
    if not values:
        raise ConfigError(f"--set {key}: give at least one value (KEY=V1,V2,...)")
    if len({repr(v) for v in values}) != len(values):
        raise ConfigError(f"--set {key}: a value is repeated in {rest!r}")
    return key, values


def vehicle_variants(
    vehicle: Vehicle, settings: Mapping[str, Sequence[Any]] | None
) -> list[tuple[Vehicle, tuple[tuple[str, Any], ...]]]:
    """Every variant of ``vehicle`` under the cartesian product of ``settings`` (key -> values).

    Returns
    -------
    list of (Vehicle, settings)
        ``settings`` as ``((key, value), ...)`` in the order of ``settings``; one ``(vehicle, ())``
        without settings.

    Raises
    ------
    ConfigError
        A key that is not a vehicle key, or a variant the vehicle rules refuse (naming the key).
    """
    if not settings:
        return [(vehicle, ())]
    keys = list(settings)
    for key in keys:
        _check_key(key)
    base = tomllib.loads(vehicle.to_toml())
    out = []
    for combo in itertools.product(*(settings[k] for k in keys)):
        data = {**base, "ground": dict(base.get("ground", {}))}
        for key, value in zip(keys, combo, strict=True):
            if key.startswith("ground."):
                data["ground"][key[len("ground.") :]] = value
            else:
                data[key] = value
        what = ", ".join(f"{k}={v}" for k, v in zip(keys, combo, strict=True))
        variant = vehicle_from_mapping(data, source=f"vehicle '{vehicle.name}' with --set {what}")
        # the values as the vehicle holds them (an integer given for a float key is a float)
        held = tuple(
            (k, variant.ground[k[len("ground.") :]] if k.startswith("ground.") else getattr(variant, k))
            for k in keys
        )
        out.append((variant, held))
    return out
