"""The error tree of trav-stack.

Every misuse that a user can cause (a bad file, a bad config, a wrong shape) raises a subclass of
:class:`TravStackError` whose message names the problem in one line. The CLI turns it into that line
and exit code 2. Expected outcomes such as "no path" are statuses on results, never exceptions.

    TravStackError
    ├── InputError    (bad arrays, unreadable or broken files)       also a ValueError
    ├── ConfigError   (bad TOML/YAML keys or values)                 also a ValueError
    └── ModelError    (an ONNX model that does not fit)
"""

from __future__ import annotations

__all__ = ["ConfigError", "InputError", "ModelError", "TravStackError"]


class TravStackError(Exception):
    """Base of every error trav-stack raises on purpose."""


class InputError(TravStackError, ValueError):
    """Bad input data: a wrong shape, NaN where none may be, a missing or broken file."""


class ConfigError(TravStackError, ValueError):
    """A configuration (vehicle, scenario, calibration) with a missing, unknown or bad key."""


class ModelError(TravStackError):
    """A segmentation model whose inputs, outputs or metadata do not fit."""


def value_text(value: object) -> str:
    """A value as an error message shows it: numbers short (``1e+09``, ``-1``, ``nan``), numpy scalars
    as plain numbers, everything else as ``repr``."""
    if hasattr(value, "item") and getattr(value, "shape", None) == ():
        value = value.item()  # type: ignore[union-attr]
    if isinstance(value, float):
        return f"{value:g}"
    return repr(value)
