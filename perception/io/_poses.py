"""Timed poses: a CSV of stamp + 3 x 4 pose, interpolated (linear + SLERP) at scan stamps.

Stamps are integer nanoseconds since the epoch throughout, so that ``1727353472_601360559`` and
``1727353472.601360559`` name the same instant exactly (a float64 of seconds keeps only ~0.2 us).
"""

from __future__ import annotations

import re
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from scipy.spatial.transform import Rotation

from .._errors import InputError
from ._points import require_file
from ._tf import as_rigid

__all__ = ["PoseCoverageError", "PoseTrack", "parse_stamp", "read_pose_csv", "stamp_from_path"]

_NS = 1_000_000_000
_SEC_NSEC = re.compile(r"^(\d+)[_.](\d{1,9})(?!\d)")


class PoseCoverageError(InputError):
    """A stamp the poses do not cover: outside their range or in a gap between them."""


def parse_stamp(text: str) -> int:
    """A stamp written as seconds (``"1714571311.192420483"``) to integer nanoseconds.

    Examples
    --------
    >>> parse_stamp("1666877650.2679234")
    1666877650267923400
    """
    s = text.strip()
    m = re.fullmatch(r"(\d+)(?:\.(\d*))?", s)
    if m:
        frac = (m.group(2) or "")[:9].ljust(9, "0")
        return int(m.group(1)) * _NS + int(frac)
    try:
        value = float(s)
    except ValueError:
        raise InputError(f"stamp {text!r} is not a number of seconds") from None
    if not np.isfinite(value):
        raise InputError(f"stamp {text!r} is not finite")
    return round(value * _NS)


def stamp_from_path(path: str | Path) -> int:
    """The stamp in a file name ``<sec>_<nsec>...`` (monoforce) or ``<sec>.<frac>...``, in ns.

    Examples
    --------
    >>> stamp_from_path("clouds/1727353472_601360559.npz")
    1727353472601360559

    Raises
    ------
    InputError
        The file name does not start with such a stamp.
    """
    name = Path(path).name
    m = _SEC_NSEC.match(name)
    if m is None:
        raise InputError(
            f"cannot read a stamp from the file name {name!r} (expected <sec>_<nsec>, e.g. "
            "1727353472_601360559.npz); pass the stamps explicitly"
        )
    sec, frac = m.groups()
    # sec_nsec: the digits after '_' are nanoseconds (ROS); after '.' they are a decimal fraction
    nsec = int(frac) if name[len(sec)] == "_" else int(frac.ljust(9, "0"))
    return int(sec) * _NS + nsec


def _fmt_stamp(ns: int) -> str:
    return f"{ns // _NS}.{ns % _NS:09d}"


@dataclass(frozen=True)
class PoseTrack:
    """Poses of a frame over time, interpolated between samples.

    Attributes
    ----------
    stamps_ns : (M,) int64 ndarray
        Strictly increasing sample times, ns since the epoch.
    rotations : (M, 4) float64 ndarray
        Orientation of ``child_frame`` in ``frame_id`` as unit quaternions (x, y, z, w).
    translations : (M, 3) float64 ndarray
        Position of ``child_frame`` in ``frame_id``, m.
    frame_id : str
        The fixed frame (world, odom, map); z should point up, against gravity.
    child_frame : str
        The moving frame (the sensor or the robot base).
    """

    stamps_ns: np.ndarray
    rotations: np.ndarray
    translations: np.ndarray
    frame_id: str = "world"
    child_frame: str = "lidar"

    def __post_init__(self) -> None:
        stamps = np.asarray(self.stamps_ns, dtype=np.int64).ravel()
        q = np.array(self.rotations, dtype=np.float64).reshape(-1, 4)
        t = np.array(self.translations, dtype=np.float64).reshape(-1, 3)
        what = f"poses of {self.child_frame} in {self.frame_id}"
        if len(stamps) == 0:
            raise InputError(f"{what}: no poses")
        if not (len(stamps) == len(q) == len(t)):
            raise InputError(f"{what}: {len(stamps)} stamps, {len(q)} rotations, {len(t)} translations")
        if np.any(np.diff(stamps) <= 0):
            i = int(np.flatnonzero(np.diff(stamps) <= 0)[0])
            raise InputError(
                f"{what}: stamps must increase; {_fmt_stamp(int(stamps[i + 1]))} follows "
                f"{_fmt_stamp(int(stamps[i]))}"
            )
        norm = np.linalg.norm(q, axis=1)
        if not np.all(np.isfinite(q)) or not np.all(np.isfinite(t)) or np.any(norm < 1e-9):
            raise InputError(f"{what}: NaN, inf or zero quaternions")
        for name, arr in (("stamps_ns", stamps), ("rotations", q / norm[:, None]), ("translations", t)):
            arr.setflags(write=False)
            object.__setattr__(self, name, arr)

    @classmethod
    def from_matrices(
        cls, stamps_ns: np.ndarray, T: np.ndarray, *, frame_id: str = "world", child_frame: str = "lidar"
    ) -> PoseTrack:
        """Build from (M,) stamps in ns and (M, 4, 4) rigid ``T_frame_from_child``; sorts by stamp."""
        stamps = np.asarray(stamps_ns, dtype=np.int64).ravel()
        T = as_rigid(np.asarray(T, dtype=np.float64).reshape(-1, 4, 4), f"poses of {child_frame}")
        if len(T) != len(stamps):
            raise InputError(f"poses of {child_frame}: {len(stamps)} stamps but {len(T)} poses")
        order = np.argsort(stamps, kind="stable")
        q = Rotation.from_matrix(T[order, :3, :3]).as_quat()
        return cls(stamps[order], q, T[order, :3, 3], frame_id=frame_id, child_frame=child_frame)

    def __len__(self) -> int:
        return len(self.stamps_ns)

    @property
    def span_ns(self) -> tuple[int, int]:
        """First and last stamp, ns."""
        return int(self.stamps_ns[0]), int(self.stamps_ns[-1])

    def at(self, stamps_ns: np.ndarray, *, tolerance_s: float = 0.1, max_gap_s: float = 5.0) -> np.ndarray:
        """Poses at the given times: linear in position, SLERP in orientation.

        Parameters
        ----------
        stamps_ns : (K,) int ndarray
            Query times, ns since the epoch.
        tolerance_s : float, s
            A stamp up to this far before the first or after the last sample takes that sample.
        max_gap_s : float, s
            Two samples around a stamp may be at most this far apart (no interpolation across
            holes in the recording). A sample closer than ``tolerance_s`` is taken as is.

        Returns
        -------
        (K, 4, 4) float64 ndarray
            ``T_frame_from_child`` at each stamp.

        Raises
        ------
        InputError
            A stamp outside the covered range (naming the stamp and the range) or inside a gap.
        """
        q_ns = np.asarray(stamps_ns, dtype=np.int64).ravel()
        tol_ns, gap_ns = round(tolerance_s * _NS), round(max_gap_s * _NS)
        s = self.stamps_ns
        lo, hi = self.span_ns
        outside = (q_ns < lo - tol_ns) | (q_ns > hi + tol_ns)
        if np.any(outside):
            bad = int(q_ns[np.flatnonzero(outside)[0]])
            raise PoseCoverageError(
                f"stamp {_fmt_stamp(bad)} is outside the poses of {self.child_frame} in {self.frame_id} "
                f"({_fmt_stamp(lo)} .. {_fmt_stamp(hi)}, tolerance {tolerance_s:g} s)"
            )
        clamped = np.clip(q_ns, lo, hi)
        i1 = np.clip(np.searchsorted(s, clamped, side="left"), 1, max(len(s) - 1, 1))
        i0 = i1 - 1 if len(s) > 1 else np.zeros_like(i1)
        i1 = np.minimum(i1, len(s) - 1)
        t0, t1 = s[i0], s[i1]
        span = (t1 - t0).astype(np.float64)
        alpha = np.where(span > 0, (clamped - t0) / np.where(span > 0, span, 1.0), 0.0)
        near = np.minimum(np.abs(q_ns - t0), np.abs(q_ns - t1)) <= tol_ns
        gap = (t1 - t0 > gap_ns) & ~near
        if np.any(gap):
            k = int(np.flatnonzero(gap)[0])
            raise PoseCoverageError(
                f"stamp {_fmt_stamp(int(q_ns[k]))} falls in a gap of {(t1[k] - t0[k]) / _NS:.3f} s between "
                f"poses of {self.child_frame} (max_gap_s = {max_gap_s:g})"
            )
        r0 = Rotation.from_quat(self.rotations[i0])
        r1 = Rotation.from_quat(self.rotations[i1])
        rot = r0 * Rotation.from_rotvec((r0.inv() * r1).as_rotvec() * alpha[:, None])
        trans = (1 - alpha)[:, None] * self.translations[i0] + alpha[:, None] * self.translations[i1]
        out = np.zeros((len(q_ns), 4, 4))
        out[:, :3, :3] = rot.as_matrix()
        out[:, :3, 3] = trans
        out[:, 3, 3] = 1.0
        return out


#: Stamps read as seconds beyond this many (the year 5138) are integers of a finer unit.
_MAX_SECONDS = 10**11
#: (upper bound of the integer as written, nanoseconds per unit): ms, us, ns epoch stamps.
_FINER_UNITS = ((10**14, 10**6), (10**17, 10**3), (10**20, 1))


def _stamps_in_ns(stamps_as_seconds: list[int], path: Path) -> list[int]:
    """The stamps of a pose file in ns, told apart by magnitude: seconds, or integer ms, us or ns.

    ``parse_stamp`` reads every stamp as seconds. An epoch stamp in seconds is below 10^11 (the year
    5138), in milliseconds 10^12-10^14, in microseconds 10^15-10^17, in nanoseconds 10^18-10^20: a
    file's largest stamp tells its unit, which then holds for every line.
    """
    largest = max(stamps_as_seconds)
    if largest < _MAX_SECONDS * _NS:
        return stamps_as_seconds
    written = [t // _NS for t in stamps_as_seconds]  # the integers as written
    if any(t % _NS for t in stamps_as_seconds):
        raise InputError(
            f"pose file {path}: stamps up to {largest // _NS} with decimals: not seconds since the epoch "
            f"(write seconds, or integer milliseconds, microseconds or nanoseconds)"
        )
    for bound, ns_per_unit in _FINER_UNITS:
        if max(written) < bound:
            return [t * ns_per_unit for t in written]
    raise InputError(
        f"pose file {path}: stamp {max(written)} is too large for seconds, ms, us or ns since the epoch"
    )


def read_pose_csv(path: str | Path, *, frame_id: str = "world", child_frame: str = "lidar") -> PoseTrack:
    """Read a CSV of ``stamp, T00, T01, ..., T23`` (a 3 x 4 row-major pose per line).

    Parameters
    ----------
    path : str or Path
        The file (as ``poses/lidar_poses.csv`` of monoforce); a header line is optional, spaces
        after commas are allowed. Stamps are seconds (since the epoch or any other start), or
        integer milliseconds, microseconds or nanoseconds since the epoch, told apart by their size
        (an epoch stamp in seconds is below 10^11).
    frame_id, child_frame : str
        Names of the fixed frame and of the frame whose poses these are.

    Returns
    -------
    PoseTrack
        Sorted by stamp; rotations re-orthonormalised (files print few decimals).

    Raises
    ------
    InputError
        A missing file, a line without 13 numbers (naming the line), a pose that is not rigid,
        or repeated stamps.
    """
    path = Path(path)
    require_file(path, "pose file")
    stamps: list[int] = []
    rows: list[list[float]] = []
    for lineno, line in enumerate(path.read_text(errors="replace").splitlines(), start=1):
        cells = [c.strip() for c in line.split(",")]
        if not line.strip() or line.lstrip().startswith("#"):
            continue
        if lineno == 1 and not re.match(r"^[-+.\d]", cells[0]):
            continue  # header
        if len(cells) != 13:
            raise InputError(f"pose file {path}, line {lineno}: expected stamp + 12 values, got {len(cells)}")
        try:
            stamps.append(parse_stamp(cells[0]))
            rows.append([float(c) for c in cells[1:]])
        except (ValueError, InputError):
            raise InputError(f"pose file {path}, line {lineno}: not numbers: {line.strip()[:80]!r}") from None
    if not rows:
        raise InputError(f"pose file {path} holds no poses")
    T = np.zeros((len(rows), 4, 4))
    T[:, :3, :] = np.asarray(rows).reshape(-1, 3, 4)
    T[:, 3, 3] = 1.0
    stamps_arr = np.asarray(_stamps_in_ns(stamps, path), dtype=np.int64)
    if len(np.unique(stamps_arr)) != len(stamps_arr):
        raise InputError(f"pose file {path}: repeated stamps")
    try:
        return PoseTrack.from_matrices(stamps_arr, T, frame_id=frame_id, child_frame=child_frame)
    except InputError as exc:
        raise InputError(f"pose file {path}: {exc}") from None
