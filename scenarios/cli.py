"""The ``trav`` command. Each verb lives in ``scenarios/_verbs/<verb>.py`` and is a thin wrapper over one
public function: it parses its arguments, calls the function, and maps errors to exit codes.

Exit codes: 0 success; 1 an expected failure (no path, a regression); 2 a user error (bad file,
bad config, bad argument), printed as one line ``trav <verb>: error: ...``; 130 / 143 interrupted by
Ctrl-C / SIGTERM (temporary files removed, existing outputs untouched). ``docs/errors.md`` has the
whole contract.

Streams: progress bars, summaries, warnings and errors go to stderr; stdout is left for data (the
``--help`` and ``--version`` texts). ``-q/--quiet`` on every verb keeps only the errors.

A verb module defines ``NAME`` (the verb), ``HELP`` (one line), ``EXAMPLES`` (the ``--help`` epilog),
``add_arguments(parser)`` and ``run(args) -> int``. Verb modules import nothing heavy at the top (the
stack's packages are imported inside ``run``), so that ``trav --help`` stays fast (``bench/cli_startup.py``).
"""

from __future__ import annotations

import argparse
import importlib
import pkgutil
import signal
import sys
import warnings
from collections.abc import Sequence
from pathlib import Path
from types import ModuleType
from typing import NoReturn

__all__ = ["build_parser", "main"]

_EXAMPLES = """examples:
  trav analyse scan.pcd --vehicle rover -o cloud.npz
  trav costmap cloud.npz --vehicle rover -o grid.npz --png grid.png
  trav plan grid.npz --vehicle rover --start 1,5 --goal 11,5 -o plan.json
  trav run small -o build/demo
  trav VERB --help          the options and examples of one verb"""

# Exceptions of the file-format libraries (by module prefix, so that none is imported to match):
# bad data that reached a library without a check of ours is still one line and exit 2.
_LIBRARY_ERRORS = (
    "zipfile",
    "zlib",
    "struct",
    "tomllib",
    "json",
    "yaml",
    "PIL",
    "cv2",
    "laspy",
    "lazrs",
    "rosbags",
    "apsw",
    "onnx",
    "onnxruntime",
    "google.protobuf",
    "open3d",
    "csv",
)
_USER_BUILTINS = (UnicodeDecodeError, MemoryError, OverflowError, RecursionError)


class _OneLineParser(argparse.ArgumentParser):
    """argparse with usage errors on one line (``trav plan: error: ... (see trav plan --help)``)."""

    def error(self, message: str) -> NoReturn:
        self.exit(2, f"{self.prog}: error: {' '.join(message.split())} (see {self.prog} --help)\n")


class _Terminated(SystemExit):
    """SIGTERM, raised in the main thread so that ``finally`` blocks remove temporary files."""


def _on_sigterm(signum: int, frame: object) -> NoReturn:
    raise _Terminated(128 + signum)


def _verb_modules() -> list[ModuleType]:
    from . import _verbs

    mods = [
        importlib.import_module(f"{_verbs.__name__}.{m.name}")
        for m in pkgutil.iter_modules(_verbs.__path__)
        if not m.name.startswith("_")
    ]
    return sorted((m for m in mods if hasattr(m, "NAME")), key=lambda m: m.NAME)


def _version() -> str:
    from importlib.metadata import PackageNotFoundError, version

    try:
        return version("trav-stack")
    except PackageNotFoundError:
        return "unknown (not installed)"


class _VersionAction(argparse.Action):
    """``--version``: the installed version, looked up only when asked for (importlib.metadata takes
    longer to import than a ``trav plan`` may spend before planning)."""

    def __init__(self, option_strings: Sequence[str], dest: str, **kwargs: object) -> None:
        super().__init__(option_strings, dest, nargs=0, help="show the version and exit")

    def __call__(self, parser: argparse.ArgumentParser, *args: object) -> NoReturn:
        print(f"trav-stack {_version()}")  # on stdout, as argparse's own version action
        parser.exit()


def build_parser() -> argparse.ArgumentParser:
    """The argument parser of ``trav`` with every verb."""
    fmt = argparse.RawDescriptionHelpFormatter
    parser = _OneLineParser(
        prog="trav",
        description="trav-stack: traversability analysis, cost grids, planning and simulation for off-road vehicles",
        epilog=_EXAMPLES,
        formatter_class=fmt,
    )
    parser.add_argument("--version", action=_VersionAction)
    sub = parser.add_subparsers(dest="verb", metavar="VERB", required=True)
    for mod in _verb_modules():
        p = sub.add_parser(
            mod.NAME,
            help=mod.HELP,
            description=mod.HELP,
            epilog="examples:\n" + "\n".join(f"  {line}" for line in mod.EXAMPLES.strip().splitlines()),
            formatter_class=fmt,
        )
        mod.add_arguments(p)
        p.add_argument("-q", "--quiet", action="store_true", help="print nothing but errors")
        p.set_defaults(_run=mod.run, _parser=p)
    return parser


def _library_error(exc: BaseException) -> bool:
    for cls in type(exc).__mro__:
        mod = cls.__module__ or ""
        if any(mod == p or mod.startswith(p + ".") for p in _LIBRARY_ERRORS):
            return True
    return isinstance(exc, _USER_BUILTINS)


def _describe(exc: BaseException) -> str:
    """One line for an error at the edge."""
    from perception import TravStackError

    if isinstance(exc, TravStackError):
        text = str(exc)
    elif isinstance(exc, OSError) and exc.filename is not None:
        names = f"{exc.filename}" + (f" -> {exc.filename2}" if exc.filename2 is not None else "")
        text = f"{exc.strerror or type(exc).__name__}: {names}"
    elif isinstance(exc, MemoryError):
        text = f"not enough memory{': ' + str(exc) if str(exc) else ''} (an input larger than it says?)"
    else:
        text = f"{type(exc).__name__}: {exc}" if str(exc) else type(exc).__name__
    return " ".join(text.split())


def _sweep_outputs(args: argparse.Namespace) -> None:
    """Remove what a killed earlier run left beside this run's outputs (``perception._atomic``)."""
    from perception._atomic import remove_stale

    for name in ("output", "stats", "png", "ros_map"):
        value = getattr(args, name, None)
        if isinstance(value, str) and value:
            remove_stale(Path(value).parent)


def main(argv: Sequence[str] | None = None) -> int:
    """Run ``trav`` with ``argv`` (default ``sys.argv[1:]``); returns the exit code."""
    parser = build_parser()
    args, extra = parser.parse_known_args(argv)
    if extra:  # said by the verb's own parser: "trav plan: error: ...", not "trav: error: ..."
        args._parser.error(f"unrecognized arguments: {' '.join(extra)}")
    verb = f"trav {args.verb}"
    previous = None
    try:
        previous = signal.signal(signal.SIGTERM, _on_sigterm)
    except ValueError:  # not the main thread: SIGTERM keeps its handler
        pass
    caught: list[warnings.WarningMessage] = []
    try:
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            from perception import TravStackError, retain_freed_memory

            retain_freed_memory()  # the analysis' freed temporaries stay mapped (perception/_malloc.py)

            try:
                _sweep_outputs(args)
                code = int(args._run(args) or 0)
            except (TravStackError, OSError) as exc:
                print(f"{verb}: error: {_describe(exc)}", file=sys.stderr)
                return 2
            except Exception as exc:
                if not _library_error(exc):
                    raise
                print(f"{verb}: error: {_describe(exc)}", file=sys.stderr)
                return 2
        _print_warnings(verb, caught, quiet=args.quiet)
        return code
    except KeyboardInterrupt:
        print(f"{verb}: interrupted", file=sys.stderr)
        return 130
    except _Terminated as exc:
        print(f"{verb}: terminated", file=sys.stderr)
        return int(exc.code or 143)
    finally:
        if previous is not None:
            signal.signal(signal.SIGTERM, previous)


def _print_warnings(verb: str, caught: list[warnings.WarningMessage], *, quiet: bool) -> None:
    """Warnings of a run that succeeded, once each, one line each (none with ``-q`` or after an error)."""
    if quiet:
        return
    seen: set[str] = set()
    for w in caught:
        if not issubclass(w.category, UserWarning | RuntimeWarning):
            continue
        text = " ".join(str(w.message).split())
        if text not in seen:
            seen.add(text)
            print(f"{verb}: warning: {text}", file=sys.stderr)


if __name__ == "__main__":
    sys.exit(main())
