"""Every parameter settable: the ``[analysis]`` and ``[costmap]`` tables of a params TOML or a scenario.

One loader for every entry point (``trav analyse``, ``costmap``, ``run``, ``eval``, ``study`` with
``--params FILE.toml``, and the same tables in a scenario TOML)::

    [analysis]            # perception.AnalysisParams fields
    voxel_m = 0.1
    support_min_points = 4

    [costmap]             # costmap.CostmapParams fields
    unknown_policy = "lethal"
    inflation_radius_m = 0.5

:func:`load_params` reads the file into :class:`ParamTables`: the keys as given, each checked on
load (unknown key, wrong type), so that they can be laid over other settings key by key
(:meth:`ParamTables.apply`: defaults, then a scenario's tables, then the file's), and the result
is validated (:meth:`perception.AnalysisParams.validate`, :meth:`CostmapParams.validate`: values out
of range). Every message names the source and the key.
"""

from __future__ import annotations

import enum
import math
import tomllib
import types
import typing
from collections.abc import Mapping
from dataclasses import dataclass, field, fields, replace
from pathlib import Path
from types import MappingProxyType
from typing import Any

from perception import AnalysisParams, ConfigError

from ._params import CostmapParams

__all__ = ["PARAM_TABLES", "ParamTables", "StackParams", "load_params", "param_tables"]

#: The tables of a params file, with the dataclass each one fills.
PARAM_TABLES: Mapping[str, type] = MappingProxyType({"analysis": AnalysisParams, "costmap": CostmapParams})


@dataclass(frozen=True)
class StackParams:
    """The parameters of the perception and the cost grid, validated.

    Attributes
    ----------
    analysis : perception.AnalysisParams
    costmap : CostmapParams
    """

    analysis: AnalysisParams = field(default_factory=AnalysisParams)
    costmap: CostmapParams = field(default_factory=CostmapParams)


def _fail(source: str, key: str, what: str, value: Any) -> ConfigError:
    return ConfigError(f"{source}: key '{key}' {what}, got {value!r}")


def _convert(hint: Any, value: Any, key: str, source: str) -> Any:
    """``value`` as the field type ``hint`` wants it (ints become floats for float fields)."""
    if typing.get_origin(hint) in (typing.Union, types.UnionType):
        inner = [a for a in typing.get_args(hint) if a is not type(None)]
        return _convert(inner[0], value, key, source)
    if hint is bool:
        if not isinstance(value, bool):
            raise _fail(source, key, "must be true or false", value)
        return value
    if hint is int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise _fail(source, key, "must be an integer", value)
        return value
    if hint is float:
        if isinstance(value, bool) or not isinstance(value, int | float):
            raise _fail(source, key, "must be a number", value)
        if not math.isfinite(value):
            raise _fail(source, key, "must be finite", value)
        return float(value)
    if isinstance(hint, type) and issubclass(hint, enum.Enum):
        allowed = [m.value for m in hint]
        if not isinstance(value, str) or value not in allowed:
            raise _fail(source, key, f"must be one of {', '.join(map(str, allowed))}", value)
        return hint(value)
    raise TypeError(f"unsupported parameter type {hint!r} of key {key}")  # a new field type: add it here


def _table(cls: type, data: Any, name: str, source: str) -> Mapping[str, Any]:
    if not isinstance(data, Mapping):
        raise _fail(source, name, "must be a table", data)
    hints = typing.get_type_hints(cls)
    known = [f.name for f in fields(cls)]
    out = {}
    for key, value in data.items():
        if key not in known:
            raise ConfigError(f"{source}: unknown key '{name}.{key}' (known keys: {', '.join(known)})")
        out[key] = _convert(hints[key], value, f"{name}.{key}", source)
    return out


@dataclass(frozen=True)
class ParamTables:
    """The keys of ``[analysis]`` and ``[costmap]`` as read, type-checked, to lay over other settings.

    Attributes
    ----------
    analysis, costmap : dict of str to value
        Field name -> value of :class:`perception.AnalysisParams` and :class:`CostmapParams`
        (read them, do not change them).
    source : str
        Where they came from (``params tuned.toml``), the start of every message.
    """

    analysis: dict[str, Any] = field(default_factory=dict)
    costmap: dict[str, Any] = field(default_factory=dict)
    source: str = "params"

    def __post_init__(self) -> None:
        # own copies, plain dicts: a study pickles its run parameters for its workers and hashes
        # them as JSON (dataclasses.asdict) to recognise finished runs
        object.__setattr__(self, "analysis", dict(self.analysis))
        object.__setattr__(self, "costmap", dict(self.costmap))

    def apply(self, base: StackParams | None = None) -> StackParams:
        """``base`` (default: the defaults) with these keys replaced, validated.

        Raises
        ------
        ConfigError
            A value out of range (or against another), naming the source and the key.
        """
        base = base if base is not None else StackParams()
        try:
            analysis = replace(base.analysis, **self.analysis).validate()
            costmap = replace(base.costmap, **self.costmap).validate()
        except ConfigError as exc:
            raise ConfigError(f"{self.source}: {exc}") from None
        return StackParams(analysis, costmap)

    def then(self, other: ParamTables | None) -> ParamTables:
        """These tables with ``other``'s keys laid over them (``other`` wins)."""
        if other is None:
            return self
        return ParamTables(
            {**self.analysis, **other.analysis},
            {**self.costmap, **other.costmap},
            f"{self.source} + {other.source}",
        )


def param_tables(data: Mapping[str, Any], *, source: str, prefix: str = "") -> ParamTables:
    """:class:`ParamTables` from parsed TOML: a mapping with the tables ``analysis``, ``costmap``.

    Parameters
    ----------
    data : mapping
        At most the two tables (other keys are refused).
    source : str
        The start of every message (``params tuned.toml``, ``scenario forest.toml``).
    prefix : str
        Key path of ``data`` in its file, for messages (``""``: the root).

    Raises
    ------
    ConfigError
        An unknown table or key, a value of the wrong type.
    """
    unknown = sorted(set(data) - set(PARAM_TABLES))
    if unknown:
        raise ConfigError(
            f"{source}: unknown key '{prefix}{unknown[0]}' (known tables: {', '.join(PARAM_TABLES)})"
        )
    tables = {
        name: _table(cls, data[name], f"{prefix}{name}", source)
        for name, cls in PARAM_TABLES.items()
        if name in data
    }
    return ParamTables(**tables, source=source)


def load_params(path: str | Path, *, over: ParamTables | None = None) -> ParamTables:
    """Read a params TOML (tables ``[analysis]`` and ``[costmap]``), checked key by key.

    Parameters
    ----------
    path : path
    over : ParamTables, optional
        Keys that go over the file's (command-line flags such as ``trav analyse --voxel``), laid on
        before the range check: bounds in voxels depend on ``voxel_m`` (``hole_fill_m = 5`` fits
        0.2 m voxels, not 0.1 m ones).

    Returns
    -------
    ParamTables
        The file's keys with ``over``'s laid over them.

    Raises
    ------
    ConfigError
        A missing or unreadable file, invalid TOML, an unknown table or key, a wrong type; values
        out of range are found by :meth:`ParamTables.apply`.
    """
    path = Path(path)
    source = f"params {path}"
    if not path.is_file():
        raise ConfigError(f"{source}: no such file")
    try:
        data = tomllib.loads(path.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError) as exc:
        raise ConfigError(f"{source}: cannot read ({exc})") from None
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"{source}: not valid TOML: {exc}") from None
    tables = param_tables(data, source=source).then(over)
    tables.apply()  # values out of range are named now, not at the first use
    return tables
