"""A package's public names, imported on first use (PEP 562).

A package ``__init__`` lists which private module holds each name it exports and installs the
module-level ``__getattr__`` and ``__dir__`` this returns, so that importing the package loads none of
them: ``from perception import InputError`` loads ``perception._errors`` alone, not open3d,
onnxruntime or scipy (``trav plan`` pays only for what it uses; ``bench/cli_startup.py``).
"""

from __future__ import annotations

import importlib
import sys
from collections.abc import Callable, Mapping, Sequence
from typing import Any

__all__ = ["lazy_exports"]


def lazy_exports(
    package: str, table: Mapping[str, Sequence[str | tuple[str, str]]]
) -> tuple[Callable[[str], Any], Callable[[], list[str]]]:
    """The ``__getattr__`` and ``__dir__`` of a package whose names load on first use.

    Parameters
    ----------
    package : str
        The package's ``__name__``.
    table : mapping of str to sequence of (str or (str, str))
        Relative module name (``"._errors"``) -> the names it provides; ``(exported, attribute)`` for a
        name exported under another name.

    Returns
    -------
    __getattr__, __dir__
        To be bound as the package's module-level functions. The first access imports the module,
        binds the name in the package (later accesses are plain attribute lookups) and returns it.
    """
    where: dict[str, tuple[str, str]] = {}
    for module, names in table.items():
        for entry in names:
            exported, attribute = (entry, entry) if isinstance(entry, str) else entry
            where[exported] = (module, attribute)

    def __getattr__(name: str) -> Any:
        found = where.get(name)
        if found is None:
            raise AttributeError(f"module {package!r} has no attribute {name!r}")
        module, attribute = found
        value = getattr(importlib.import_module(module, package), attribute)
        setattr(sys.modules[package], name, value)
        return value

    def __dir__() -> list[str]:
        return sorted(set(vars(sys.modules[package])) | set(where))

    return __getattr__, __dir__
