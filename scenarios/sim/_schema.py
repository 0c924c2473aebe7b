"""Frozen dataclasses as TOML schemas: every field declares its type and range, ``parse`` checks a table.

A spec class (a terrain piece, an object, the sensor rig, ...) is a frozen dataclass whose fields are
made with :func:`param`. :func:`parse` reads a parsed TOML table into it: unknown keys, missing keys,
wrong types and values out of range raise a :class:`~perception.ConfigError` that names the full key,
e.g. ``scenario forest.toml: key 'world.objects[2].height_m' must be > 0, got -1`` (array indices are
0-based). Cross-field rules live in a ``_check()`` method returning ``(field, message)`` pairs.
"""

from __future__ import annotations

import math
import types
import typing
from collections.abc import Callable, Mapping
from dataclasses import MISSING, field, fields, is_dataclass
from typing import Any, TypeVar

from perception import ConfigError

__all__ = ["param", "parse", "parse_tagged", "spec_to_dict"]

T = TypeVar("T")


def param(
    default: Any = MISSING,
    *,
    gt: float | None = None,
    ge: float | None = None,
    lt: float | None = None,
    le: float | None = None,
    choices: tuple[Any, ...] | Callable[[], tuple[Any, ...]] | None = None,
    length: int | None = None,
    min_length: int | None = None,
    inner: int | None = None,
    registry: Mapping[str, type] | None = None,
    doc: str = "",
) -> Any:
    """A dataclass field with validation metadata.

    Parameters
    ----------
    default
        Default value; leave out for a required key.
    gt, ge, lt, le : float, optional
        Bounds of a number, or of every entry of a vector.
    choices : tuple or callable returning a tuple, optional
        Allowed values of a string (a callable is evaluated lazily, e.g. RUGD class names).
    length, min_length : int, optional
        Exact or minimal length of a list.
    inner : int, optional
        Length of each inner list of a list of lists (2 for ``[[x, y], ...]``).
    registry : mapping of str to type, optional
        For a list of tagged tables: ``type`` value -> spec class.
    doc : str
        One line for the documentation.
    """
    md = {
        "gt": gt,
        "ge": ge,
        "lt": lt,
        "le": le,
        "choices": choices,
        "length": length,
        "min_length": min_length,
        "inner": inner,
        "registry": registry,
        "doc": doc,
    }
    if default is MISSING:
        return field(metadata=md)
    return field(default=default, metadata=md)


def _fail(src: str, key: str, what: str, value: Any = MISSING) -> ConfigError:
    got = "" if value is MISSING else f", got {value!r}"
    return ConfigError(f"{src}: key '{key}' {what}{got}")


def _number(v: Any, key: str, src: str, md: Mapping[str, Any], *, integer: bool = False) -> float | int:
    if isinstance(v, bool) or not isinstance(v, (int, float)) or (integer and not isinstance(v, int)):
        raise _fail(src, key, "must be an integer" if integer else "must be a number", v)
    if not math.isfinite(v):
        raise _fail(src, key, "must be finite", v)
    for op, bound, ok in (
        (">", md.get("gt"), lambda a, b: a > b),
        (">=", md.get("ge"), lambda a, b: a >= b),
        ("<", md.get("lt"), lambda a, b: a < b),
        ("<=", md.get("le"), lambda a, b: a <= b),
    ):
        if bound is not None and not ok(v, bound):
            raise _fail(src, key, f"must be {op} {bound:g}", v)
    return int(v) if integer else float(v)


def _choices(md: Mapping[str, Any]) -> tuple[Any, ...] | None:
    c = md.get("choices")
    return c() if callable(c) else c


def _convert(hint: Any, v: Any, key: str, src: str, md: Mapping[str, Any]) -> Any:
    origin = typing.get_origin(hint)
    args = typing.get_args(hint)
    if origin in (typing.Union, types.UnionType):
        inner = [a for a in args if a is not type(None)]
        return _convert(inner[0], v, key, src, md)
    if hint is float:
        return _number(v, key, src, md)
    if hint is int:
        return _number(v, key, src, md, integer=True)
    if hint is bool:
        if not isinstance(v, bool):
            raise _fail(src, key, "must be true or false", v)
        return v
    if hint is str:
        if not isinstance(v, str):
            raise _fail(src, key, "must be a string", v)
        allowed = _choices(md)
        if allowed is not None and v not in allowed:
            raise _fail(src, key, f"must be one of {', '.join(map(str, allowed))}", v)
        return v
    if is_dataclass(hint):
        return parse(hint, v, key, src)
    if origin is tuple:
        if not isinstance(v, (list, tuple)):
            raise _fail(src, key, "must be a list", v)
        n, n_min = md.get("length"), md.get("min_length")
        if n is not None and len(v) != n:
            raise _fail(src, key, f"must have {n} entries", v)
        if n_min is not None and len(v) < n_min:
            raise _fail(src, key, f"must have at least {n_min} entries", v)
        elem = args[0]
        if md.get("registry") is not None:
            return tuple(parse_tagged(md["registry"], item, f"{key}[{i}]", src) for i, item in enumerate(v))
        if typing.get_origin(elem) is tuple:  # list of lists of numbers
            k = md.get("inner")
            out = []
            for i, item in enumerate(v):
                if not isinstance(item, (list, tuple)) or (k is not None and len(item) != k):
                    raise _fail(src, f"{key}[{i}]", f"must be a list of {k} numbers", item)
                out.append(tuple(_number(x, f"{key}[{i}]", src, md) for x in item))
            return tuple(out)
        inner_md = {**md, "length": None, "min_length": None}
        return tuple(_convert(elem, item, f"{key}[{i}]", src, inner_md) for i, item in enumerate(v))
    raise TypeError(f"unsupported schema type {hint!r} for key {key}")  # a bug in a spec class


def parse(cls: type[T], table: Any, where: str, src: str, *, skip: tuple[str, ...] = ()) -> T:
    """Read a TOML table into the spec class ``cls``.

    Parameters
    ----------
    cls : dataclass type
        Fields made with :func:`param`.
    table : mapping
        The parsed TOML table.
    where : str
        Key path of the table (``"world.objects[2]"``), used in messages; ``""`` for the root.
    src : str
        Source of the table (``"scenario forest.toml"``), the start of every message.
    skip : tuple of str
        Keys of the table that the caller handles (e.g. ``type``).

    Raises
    ------
    ConfigError
        Naming the key and the bad value.
    """
    prefix = f"{where}." if where else ""
    if not isinstance(table, Mapping):
        raise _fail(src, where or "(root)", "must be a table", table)
    hints = typing.get_type_hints(cls)
    names = [f.name for f in fields(cls) if f.init]  # type: ignore[arg-type]
    unknown = sorted(set(table) - set(names) - set(skip))
    if unknown:
        raise ConfigError(f"{src}: unknown key '{prefix}{unknown[0]}' (known keys: {', '.join(names)})")
    kw: dict[str, Any] = {}
    for f in fields(cls):  # type: ignore[arg-type]
        if not f.init:
            continue
        key = f"{prefix}{f.name}"
        if f.name not in table:
            if f.default is MISSING and f.default_factory is MISSING:
                raise ConfigError(f"{src}: missing required key '{key}'")
            continue
        kw[f.name] = _convert(hints[f.name], table[f.name], key, src, f.metadata)
    obj = cls(**kw)
    check = getattr(obj, "_check", None)
    if check is not None:
        for name, what in check():
            raise _fail(src, f"{prefix}{name}", what, getattr(obj, name, MISSING))
    return obj


def parse_tagged(registry: Mapping[str, type], table: Any, where: str, src: str) -> Any:
    """Read a table whose ``type`` key picks the spec class from ``registry``."""
    if not isinstance(table, Mapping):
        raise _fail(src, where, "must be a table", table)
    kind = table.get("type", MISSING)
    if kind is MISSING:
        raise ConfigError(f"{src}: missing required key '{where}.type' (one of {', '.join(registry)})")
    if kind not in registry:
        raise _fail(src, f"{where}.type", f"must be one of {', '.join(registry)}", kind)
    return parse(registry[kind], table, where, src, skip=("type",))


def spec_to_dict(obj: Any) -> Any:
    """A spec object as plain dicts/lists (for JSON metadata); tagged specs carry their ``type``."""
    if is_dataclass(obj) and not isinstance(obj, type):
        out: dict[str, Any] = {}
        kind = getattr(type(obj), "TYPE", None)
        if kind:
            out["type"] = kind
        for f in fields(obj):
            if f.init:
                out[f.name] = spec_to_dict(getattr(obj, f.name))
        return out
    if isinstance(obj, (list, tuple)):
        return [spec_to_dict(v) for v in obj]
    return obj
