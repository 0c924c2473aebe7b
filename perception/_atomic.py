"""Atomic file writes: a reader sees the old file(s) or the new one(s), never half of them.

- :func:`atomic_path` writes one file: to a temporary file beside it, moved into place on success.
- :func:`atomic_paths` writes several files that belong together (a grid with its PNG and ROS map,
  a mask with its overlay): every one is written aside first; then a commit journal is written, the
  files are moved into place (signals held back meanwhile) and the journal is removed. A process
  killed before the journal exists leaves the old files; one killed after it leaves a journal that
  the next write to the folder rolls forward, so the group is always all old or all new.
- :func:`atomic_outputs` does the same for writers that add files of their own (a ROS map's YAML
  writes its PGM beside it): each writes into a staging folder under its final names, and every
  file that appears there is moved into place with the others.
- :func:`atomic_dir` replaces a whole folder the same way (``trav simulate``'s output).

Temporary files are named ``.<name>.trav-<pid>-<token>.tmp<suffix>`` (folders ``.tmpdir``): an
exception or SIGTERM (the CLI turns it into an exception) removes them on the way out, and after a
SIGKILL the next write to the same folder finds those of dead processes and removes them
(:func:`remove_stale`). Temporary files of live processes (another ``trav`` writing there) are left.
"""

from __future__ import annotations

import contextlib
import json
import os
import re
import secrets
import shutil
import signal
from collections.abc import Iterable, Iterator
from pathlib import Path
from typing import Any

__all__ = [
    "atomic_dir",
    "atomic_outputs",
    "atomic_path",
    "atomic_paths",
    "check_outputs",
    "remove_stale",
    "write_bytes_atomic",
    "write_json_atomic",
    "write_text_atomic",
]

_TMP = re.compile(r"^\..*\.trav-(?P<pid>\d+)-(?P<token>[0-9a-f]{12})\.(tmp|tmpdir|old)")
_JOURNAL = re.compile(r"^\.trav-commit-(?P<pid>\d+)-(?P<token>[0-9a-f]{12})\.json$")
_NAME_KEEP = 100  # characters of the target's name kept in a temporary name (NAME_MAX is 255)
_cleaned: set[str] = set()  # folders already swept by this process


def _alive(pid: int) -> bool:
    if pid == os.getpid():
        return True
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:  # another user's process
        return True
    return True


def _remove(path: Path) -> None:
    with contextlib.suppress(FileNotFoundError):
        if path.is_dir() and not path.is_symlink():
            shutil.rmtree(path)
        else:
            path.unlink()


def _roll_forward(journal: Path) -> None:
    """Finish the commit a journal describes (its temporary files are complete), then drop it."""
    try:
        doc = json.loads(journal.read_text())
        pairs = [(Path(a), Path(b)) for a, b in doc["pairs"]]
        copies = [Path(p) for p in doc.get("journals", [str(journal)])]
    except (OSError, ValueError, KeyError, TypeError):
        _remove(journal)  # unreadable: written half (the commit had not begun)
        return
    for tmp, target in pairs:
        if tmp.exists():
            if tmp.is_dir() and target.exists():  # a folder swap: keep nothing of the old folder
                _remove(target)
            os.replace(tmp, target)
    for j in copies:
        _remove(j)


def remove_stale(folder: str | os.PathLike[str]) -> None:
    """Finish or undo what killed processes left in ``folder``.

    Commit journals of dead processes are rolled forward (their files were complete); then their
    temporary files and folders are removed. Done once per folder and process by every atomic write.
    """
    folder = Path(folder)
    key = os.path.abspath(folder)
    if key in _cleaned:
        return
    _cleaned.add(key)
    try:
        entries = list(os.scandir(folder))
    except OSError:
        return
    for e in entries:
        m = _JOURNAL.match(e.name)
        if m and not _alive(int(m["pid"])):
            _roll_forward(Path(e.path))
    for e in entries:
        m = _TMP.match(e.name)
        if m and not _alive(int(m["pid"])):
            _remove(Path(e.path))


def _temp_name(target: Path, token: str, kind: str) -> Path:
    name = target.name[:_NAME_KEEP]
    suffix = target.suffix if kind == "tmp" and len(target.suffix) < 20 else ""
    return target.with_name(f".{name}.trav-{os.getpid()}-{token}.{kind}{suffix}")


def _prepare(target: Path) -> None:
    from ._errors import InputError

    try:
        target.parent.mkdir(parents=True, exist_ok=True)
    except (FileExistsError, NotADirectoryError):
        raise InputError(
            f"output {target}: a part of its folder is a file, or a link that leads nowhere"
        ) from None
    except OSError as exc:
        raise InputError(f"output {target}: cannot make its folder ({exc.strerror or exc})") from None
    remove_stale(target.parent)


def _touch(tmp: Path, target: Path) -> None:
    """Create the empty temporary file of ``target``; an OS refusal names the target, not the temp."""
    from ._errors import InputError

    try:
        tmp.touch(mode=0o600, exist_ok=False)
    except OSError as exc:
        raise InputError(f"output {target}: cannot be written there ({exc.strerror or exc})") from None


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


@contextlib.contextmanager
def _signals_held() -> Iterator[None]:
    """SIGTERM, SIGINT and SIGHUP wait until the block ends (a commit is not cut in two by them)."""
    held = {signal.SIGTERM, signal.SIGINT, signal.SIGHUP}
    try:
        old = signal.pthread_sigmask(signal.SIG_BLOCK, held)
    except (AttributeError, OSError, ValueError):  # no pthread_sigmask on this platform
        yield
        return
    try:
        yield
    finally:
        signal.pthread_sigmask(signal.SIG_SETMASK, old)


@contextlib.contextmanager
def atomic_paths(*paths: str | os.PathLike[str]) -> Iterator[tuple[Path, ...]]:
    """Yield temporary paths beside ``paths``; on success they replace ``paths`` together.

    Each temporary file keeps the suffix of its target so that writers that pick the format from
    the suffix (open3d, numpy, matplotlib) work; it is created empty. On any exception every
    temporary file is removed and the targets are untouched. Parent folders are created.

    Raises
    ------
    ValueError
        Two of ``paths`` are the same file.
    """
    targets = [Path(p) for p in paths]
    seen = {os.path.realpath(t) for t in targets}
    if len(seen) != len(targets):
        raise ValueError(f"atomic_paths: the same file twice in {', '.join(map(str, targets))}")
    token = secrets.token_hex(6)
    temps: list[Path] = []
    try:
        for t in targets:
            _prepare(t)
            tmp = _temp_name(t, token, "tmp")
            _touch(tmp, t)
            temps.append(tmp)
        yield tuple(temps)
        mode = 0o666 & ~_umask()  # a temporary file is 0600; the result gets what open() would give
        for tmp in temps:
            os.chmod(tmp, mode)
        _commit(list(zip(temps, targets, strict=True)), token)
    finally:
        for tmp in temps:
            _remove(tmp)


def _commit(pairs: list[tuple[Path, Path]], token: str) -> None:
    """Move every temporary file (or folder) onto its target; journalled when there are several."""
    for tmp, target in pairs:  # the ways a rename can fail here, found before anything moves
        if tmp.is_dir() and target.exists() and not target.is_dir():
            raise NotADirectoryError(20, "Not a directory (an output folder is a file here)", str(target))
        if not tmp.is_dir() and target.is_dir():
            raise IsADirectoryError(21, "Is a directory (an output must be a file)", str(target))
    olds: list[Path] = []
    if len(pairs) == 1:
        _move(*pairs[0], token, olds)
    else:
        folders = list(dict.fromkeys(t.parent for _, t in pairs))
        journals = [f / f".trav-commit-{os.getpid()}-{token}.json" for f in folders]
        doc = {
            "pairs": [[os.path.abspath(a), os.path.abspath(b)] for a, b in pairs],
            "journals": [os.path.abspath(j) for j in journals],
        }
        text = json.dumps(doc)
        with _signals_held():
            try:
                for j in journals:
                    part = j.with_name(j.name + ".part")
                    part.write_text(text)
                    os.replace(part, j)
                for tmp, target in pairs:
                    _move(tmp, target, token, olds)
            finally:
                for j in journals:
                    _remove(j.with_name(j.name + ".part"))
                    _remove(j)
    for old in olds:
        _remove(old)


def _move(tmp: Path, target: Path, token: str, olds: list[Path]) -> None:
    """``os.replace``, and for a folder onto a folder: the old one aside first (into ``olds``)."""
    if tmp.is_dir() and target.is_dir() and not target.is_symlink():
        old = _temp_name(target, token, "old")
        os.replace(target, old)
        olds.append(old)
    os.replace(tmp, target)


class _Stage:
    """The callable :func:`atomic_outputs` yields: a staging path for each output path."""

    def __init__(self, token: str) -> None:
        self.token = token
        self.dirs: dict[Path, Path] = {}  # target folder -> its staging folder
        self.names: set[str] = set()

    def __call__(self, path: str | os.PathLike[str]) -> Path:
        target = Path(path)
        key = os.path.realpath(target)
        if key in self.names:
            raise ValueError(f"atomic_outputs: {target} is staged twice")
        self.names.add(key)
        folder = target.parent
        if folder not in self.dirs:
            _prepare(target)
            stage = folder / f".stage.trav-{os.getpid()}-{self.token}.tmpdir"
            stage.mkdir(mode=0o700)
            self.dirs[folder] = stage
        return self.dirs[folder] / target.name


@contextlib.contextmanager
def atomic_outputs() -> Iterator[Any]:
    """Yield ``stage(path) -> Path``: write each output to ``stage(output)`` instead of ``output``.

    On success every file or folder written into the staging folders (also those a writer adds
    beside its own, such as a ROS map's PGM) replaces the one of the same name beside its output
    (a folder replaces a folder whole), all together as in :func:`atomic_paths`; on any exception
    nothing is moved and the staging folders are removed.

    Examples
    --------
    >>> with atomic_outputs() as stage:  # doctest: +SKIP
    ...     save_grid(stage("grid.npz"), grid)
    ...     save_ros_map(stage("maps/grid.yaml"), grid)  # maps/grid.pgm comes along
    """
    stage = _Stage(secrets.token_hex(6))
    try:
        yield stage
        mode = 0o666 & ~_umask()
        pairs = []
        for folder, sdir in stage.dirs.items():
            for e in sorted(os.scandir(sdir), key=lambda e: e.name):
                if _TMP.match(e.name):
                    continue  # a writer's own temporary file, not an output
                if not e.is_dir(follow_symlinks=False):
                    os.chmod(e.path, mode)
                pairs.append((Path(e.path), folder / e.name))
        if pairs:
            _commit(pairs, stage.token)
    finally:
        for sdir in stage.dirs.values():
            _remove(sdir)


@contextlib.contextmanager
def atomic_path(path: str | os.PathLike[str]) -> Iterator[Path]:
    """Yield a temporary path beside ``path``; on success it replaces ``path`` in one step.

    As :func:`atomic_paths` with one file: on any exception the temporary file is removed and the
    original file, if any, is untouched. Parent folders are created.
    """
    with atomic_paths(path) as (tmp,):
        yield tmp


@contextlib.contextmanager
def atomic_dir(path: str | os.PathLike[str]) -> Iterator[Path]:
    """Yield a new empty folder beside ``path``; on success it replaces ``path`` (and all it held).

    On any exception the new folder is removed and ``path`` is untouched. The swap is journalled
    as in :func:`atomic_paths`: a kill in the middle of it is finished by the next write there.
    """
    target = Path(path)
    _prepare(target)
    token = secrets.token_hex(6)
    tmp = _temp_name(target, token, "tmpdir")
    tmp.mkdir(mode=0o777)
    try:
        yield tmp
        journal = target.parent / f".trav-commit-{os.getpid()}-{token}.json"
        doc = {"pairs": [[os.path.abspath(tmp), os.path.abspath(target)]], "journals": [str(journal)]}
        with _signals_held():
            part = journal.with_name(journal.name + ".part")
            part.write_text(json.dumps(doc))
            os.replace(part, journal)
            old = _temp_name(target, token, "old")
            if target.exists() or target.is_symlink():
                os.replace(target, old)
            os.replace(tmp, target)
            _remove(journal)
        _remove(old)
    finally:
        _remove(tmp)


def write_bytes_atomic(path: str | os.PathLike[str], data: bytes) -> None:
    """Write ``data`` to ``path`` atomically."""
    with atomic_path(path) as tmp:
        tmp.write_bytes(data)


def write_text_atomic(path: str | os.PathLike[str], text: str) -> None:
    """Write UTF-8 ``text`` to ``path`` atomically."""
    write_bytes_atomic(path, text.encode("utf-8"))


def write_json_atomic(path: str | os.PathLike[str], obj: Any, *, indent: int = 2) -> None:
    """Write ``obj`` as JSON (NaN and inf become null) to ``path`` atomically."""
    write_text_atomic(path, json.dumps(_json_safe(obj), indent=indent) + "\n")


def _same_file(a: str | os.PathLike[str], b: str | os.PathLike[str]) -> bool:
    """True when ``a`` and ``b`` name one file (through links, hard links or different spellings)."""
    try:
        return os.path.samefile(a, b)
    except (OSError, ValueError):
        return os.path.realpath(a) == os.path.realpath(b)


def check_outputs(
    outputs: Iterable[str | os.PathLike[str] | None], inputs: Iterable[str | os.PathLike[str] | None]
) -> None:
    """Refuse outputs that would replace an input, or one another.

    Parameters
    ----------
    outputs, inputs : iterable of path or None
        What a command writes and what it reads (None entries are skipped). A folder among the
        inputs protects everything under it; an output folder may not hold an input.

    Raises
    ------
    InputError
        Naming the output and the input it would replace.
    """
    from ._errors import InputError

    outs = [Path(o) for o in outputs if o is not None]
    ins = [Path(i) for i in inputs if i is not None]
    for k, out in enumerate(outs):
        for other in outs[:k]:
            if _same_file(out, other):
                raise InputError(f"output {out} is given twice (also as {other})")
        real = os.path.realpath(out)
        for src in ins:
            if _same_file(out, src):
                raise InputError(f"output {out} would replace the input {src}; write it elsewhere")
            if src.is_dir() and real.startswith(os.path.realpath(src) + os.sep):
                raise InputError(f"output {out} lies inside the input folder {src}; write it elsewhere")
            if out.is_dir() and os.path.realpath(src).startswith(real + os.sep):
                raise InputError(f"output folder {out} holds the input {src}; write it elsewhere")


def _json_safe(obj: Any) -> Any:
    """Replace non-finite floats by None and numpy scalars/arrays by Python values."""
    import math

    import numpy as np

    if isinstance(obj, dict):
        return {str(k): _json_safe(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_json_safe(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return _json_safe(obj.tolist())
    if isinstance(obj, np.generic):
        return _json_safe(obj.item())
    if isinstance(obj, float) and not math.isfinite(obj):
        return None
    return obj
