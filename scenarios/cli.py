"""The ``trav`` command. Each verb lives in ``scenarios/_verbs/<verb>.py`` and is a thin wrapper over one
public function: it parses its arguments, calls the function, and maps errors to exit codes.

Exit codes: 0 success; 1 an expected failure (no path, a regression); 2 a user error (bad file,
bad config, bad argument), printed as one line ``trav <verb>: error: ...``.

A verb module defines ``NAME`` (the verb), ``HELP`` (one line), ``add_arguments(parser)`` and
``run(args) -> int``; heavy imports belong inside ``run`` so that ``trav --help`` stays fast.
"""

from __future__ import annotations

import argparse
import importlib
import pkgutil
import sys
from collections.abc import Sequence
from types import ModuleType

from perception import TravStackError

__all__ = ["build_parser", "main"]


def _verb_modules() -> list[ModuleType]:
    from . import _verbs

    mods = [
        importlib.import_module(f"{_verbs.__name__}.{m.name}") for m in pkgutil.iter_modules(_verbs.__path__)
    ]
    return sorted((m for m in mods if hasattr(m, "NAME")), key=lambda m: m.NAME)


def build_parser() -> argparse.ArgumentParser:
    """The argument parser of ``trav`` with every verb."""
    parser = argparse.ArgumentParser(
        prog="trav",
        description="trav-stack: traversability analysis, cost grids, planning and simulation for off-road vehicles",
    )
    sub = parser.add_subparsers(dest="verb", metavar="VERB", required=True)
    for mod in _verb_modules():
        p = sub.add_parser(mod.NAME, help=mod.HELP, description=mod.HELP)
        mod.add_arguments(p)
        p.set_defaults(_run=mod.run)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Run ``trav`` with ``argv`` (default ``sys.argv[1:]``); returns the exit code."""
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return int(args._run(args) or 0)
    except TravStackError as exc:
        print(f"trav {args.verb}: error: {exc}", file=sys.stderr)
        return 2
    except (FileNotFoundError, IsADirectoryError, PermissionError, NotADirectoryError) as exc:
        print(f"trav {args.verb}: error: {exc.strerror}: {exc.filename}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"trav {args.verb}: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
