"""What every verb checks before any work: argument values at parse time (seeds, ROS names) and the
places its outputs go (a file where a folder is, a folder under a regular file, a name too long).

Nothing heavy is imported here: the argparse types run while ``trav --help`` is built and parsed.
The limits repeat those of the libraries (the tests check that they agree):
``planner._validate.MAX_SEED``, ``scenarios.sim._scenario.MAX_SCENARIO_SEED`` and
``perception.training._train.MAX_SEED``.
"""

from __future__ import annotations

import argparse
import contextlib
import errno
import os
import re
from collections.abc import Callable, Iterable, Iterator
from pathlib import Path

#: Planning seeds, OMPL's generator: [1, 2^32 - 1] (``planner._validate.MAX_SEED``).
MAX_PLAN_SEED = 2**32 - 1
#: Scenario (world) seeds: [0, 2^32 - 2], the first planning seed being the scenario's seed + 1.
MAX_SCENARIO_SEED = MAX_PLAN_SEED - 1
#: Training seeds, torch's generator: [0, 2^64 - 1].
MAX_TRAIN_SEED = 2**64 - 1
#: Longest fully qualified ROS 2 topic name (rmw's RMW_TOPIC_MAX_NAME_LENGTH).
MAX_TOPIC_LENGTH = 255 - 8

_NAME_MAX = 255  # bytes of one path component (Linux, macOS)


def int_in(lo: int, hi: int | None, what: str, why: str = "") -> Callable[[str], int]:
    """An argparse ``type``: an integer in [lo, hi] (hi None: >= lo); ``what`` names it in the
    message (``argument --seed: a planning seed must be an integer in [1, 4294967295], got 0``)."""

    def convert(text: str) -> int:
        try:
            value = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"invalid int value: {text!r}") from None
        if value < lo or (hi is not None and value > hi):
            span = f"in [{lo}, {hi}]" if hi is not None else f">= {lo}"
            raise argparse.ArgumentTypeError(f"{what} must be an integer {span}{why}, got {value}")
        return value

    convert.__name__ = "int"
    return convert


#: ``--seed`` of ``trav plan`` and ``trav run``: the (first) planning seed.
plan_seed = int_in(1, MAX_PLAN_SEED, "a planning seed")
#: ``--seeds`` of ``trav study``: scenario seeds.
scenario_seed = int_in(
    0,
    MAX_SCENARIO_SEED,
    "a scenario seed",
    f" (its first planning seed, the scenario seed + 1, must be at most {MAX_PLAN_SEED})",
)
#: ``--seed`` of ``trav train-segmentation``.
train_seed = int_in(0, MAX_TRAIN_SEED, "the training seed", " (torch's seed range)")
#: ``--attempts``, ``--workers``, ``--repeats``: counts of at least one.
count = int_in(1, None, "the number")


_TOPIC_CHARS = re.compile(r"[A-Za-z0-9_/]*")


def ros2_topic(text: str) -> str:
    """An argparse ``type``: a fully qualified ROS 2 topic name (rmw's rules,
    ``rmw_validate_full_topic_name``): it starts with ``/`` and does not end with one, holds only
    letters, digits, ``_`` and ``/``, no ``//``, no token starting with a digit, at most 247
    characters."""
    problem = None
    if not text:
        problem = "must not be empty"
    elif not text.startswith("/"):
        problem = "must be absolute: start with '/'"
    elif text.endswith("/"):
        problem = "must not end with '/'"
    elif not _TOPIC_CHARS.fullmatch(text):
        bad = next(c for c in text if not (c.isascii() and (c.isalnum() or c in "_/")))
        problem = f"may hold only letters, digits, '_' and '/', not {bad!r}"
    elif "//" in text:
        problem = "must not contain '//' (an empty name token)"
    elif re.search(r"/[0-9]", text):
        problem = "must not have a name token that starts with a digit"
    elif len(text) > MAX_TOPIC_LENGTH:
        problem = f"must be at most {MAX_TOPIC_LENGTH} characters long, got {len(text)}"
    if problem:
        raise argparse.ArgumentTypeError(f"ROS 2 topic name {text!r} {problem} (e.g. /grid_map)")
    return text


def check_suffix(name: str, path: str | os.PathLike[str] | None, *suffixes: str) -> None:
    """InputError unless ``path`` (when given) ends with one of ``suffixes`` (lower case, with the dot)."""
    if path is None:
        return
    if not str(path).lower().endswith(tuple(suffixes)):
        from perception import InputError

        raise InputError(f"{name} {path}: use the {' or '.join(suffixes)} suffix")


def check_places(
    files: Iterable[str | os.PathLike[str] | None] = (),
    folders: Iterable[str | os.PathLike[str] | None] = (),
) -> None:
    """Refuse, before any work, output paths that cannot be written: a file output where a folder
    is, a folder output where a file is, a path under a regular file or a link that leads nowhere,
    a name longer than the file system takes, a folder that cannot be written (None entries are
    skipped). What lies inside an existing folder output is the verb's to check.

    Raises
    ------
    InputError
        Naming the output.
    OSError
        ENAMETOOLONG or EACCES, naming the path (one line at the CLI's edge).
    """
    for path, folder in [*((f, False) for f in files), *((d, True) for d in folders)]:
        if path is not None:
            _check_place(Path(path), folder=folder)


def _check_place(path: Path, *, folder: bool) -> None:
    from perception import InputError

    for part in path.parts:
        if len(os.fsencode(part)) > _NAME_MAX:
            raise OSError(errno.ENAMETOOLONG, os.strerror(errno.ENAMETOOLONG), str(path))
    if path.exists():
        if folder and not path.is_dir():
            raise InputError(f"output folder {path} is a file; give a folder")
        if not folder and path.is_dir():
            raise InputError(f"output {path} is a folder; give a file name")
    for above in path.absolute().parents:
        if not os.path.lexists(above):
            continue
        if not above.is_dir():  # a regular file, or a link that is broken or loops
            raise InputError(f"output {path}: a part of its folder is a file, or a link that leads nowhere")
        if not os.access(above, os.W_OK | os.X_OK):
            raise PermissionError(errno.EACCES, os.strerror(errno.EACCES), str(above))
        break


def check_files_in(folder: str | os.PathLike[str], names: Iterable[str]) -> None:
    """InputError when one of the files a verb writes into ``folder`` is a folder there."""
    for name in names:
        p = Path(folder) / name
        if p.is_dir():
            from perception import InputError

            raise InputError(f"output {p} is a folder; move it away, or write to another folder")


@contextlib.contextmanager
def removed_if_failed(folder: str | os.PathLike[str]) -> Iterator[None]:
    """The folders of ``folder``'s path that the block creates are removed again (when empty) if it
    fails: a run that ends in an error leaves no empty output folder behind."""
    path = Path(folder).absolute()
    missing = [p for p in (path, *path.parents) if not os.path.lexists(p)]
    try:
        yield
    except BaseException:
        for p in missing:  # the deepest first
            with contextlib.suppress(OSError):
                p.rmdir()
        raise
