"""Rigid transforms and a graph of named frames (static extrinsics and time-varying poses).

Convention (as ROS tf): the edge ``(parent, child)`` holds ``T_parent_from_child``, the pose of the
child frame in the parent frame; it maps homogeneous points of the child frame into the parent
frame. :meth:`FrameGraph.lookup` composes the edges along the path between any two frames, walking
an edge backwards by inverting it, so the frames need not form a tree rooted at the target.
"""

from __future__ import annotations

from collections import deque
from collections.abc import Mapping
from dataclasses import dataclass, field
from types import MappingProxyType
from typing import TYPE_CHECKING

import numpy as np

from .._errors import InputError

if TYPE_CHECKING:
    from ._poses import PoseTrack

__all__ = ["FrameGraph", "as_rigid", "invert_rigid", "transform_points"]

#: Largest |R R^T - I| accepted as a rotation (calibration files print 3 decimals: ~1.5e-3).
_ORTHO_TOL = 1e-2


def as_rigid(T: object, what: str) -> np.ndarray:
    """Check that ``T`` is a rigid 4x4 transform (or a stack of them) and return it cleaned up.

    Parameters
    ----------
    T : (4, 4) or (M, 4, 4) array-like
        Homogeneous transform(s), translation in m.
    what : str
        What ``T`` is (a key, a file, a topic), named in the error.

    Returns
    -------
    (4, 4) or (M, 4, 4) float64 ndarray
        A new array whose rotation block is replaced by the nearest rotation matrix (SVD), so that
        files that print rotations with few decimals compose to rigid transforms.

    Raises
    ------
    InputError
        Wrong shape, NaN/inf, last row not ``0 0 0 1``, or a rotation block that is not a proper
        rotation (not orthonormal within 1e-2, or a reflection).
    """
    arr = np.array(T, dtype=np.float64)
    if arr.shape[-2:] != (4, 4) or arr.ndim not in (2, 3):
        raise InputError(f"{what}: a transform must be 4 x 4, got shape {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise InputError(f"{what}: transform contains NaN or inf")
    stack = arr.reshape(-1, 4, 4)
    if not np.allclose(stack[:, 3], [0.0, 0.0, 0.0, 1.0], atol=1e-9):
        bad = int(np.flatnonzero(~np.all(np.isclose(stack[:, 3], [0, 0, 0, 1]), axis=1))[0])
        raise InputError(f"{what}: last row of a transform must be 0 0 0 1, got {stack[bad, 3].tolist()}")
    R = stack[:, :3, :3]
    err = np.abs(R @ R.transpose(0, 2, 1) - np.eye(3)).max(axis=(1, 2))
    det = np.linalg.det(R)
    bad = np.flatnonzero((err > _ORTHO_TOL) | (det <= 0))
    if bad.size:
        i = int(bad[0])
        raise InputError(
            f"{what}: rotation block is not a rotation (|R R^T - I| = {err[i]:.3g}, det = {det[i]:.3g})"
            + (f" at row {i}" if arr.ndim == 3 else "")
        )
    U, _, Vt = np.linalg.svd(R)
    stack[:, :3, :3] = U @ Vt
    return stack.reshape(arr.shape)


def invert_rigid(T: np.ndarray) -> np.ndarray:
    """Inverse of rigid transform(s) ``T``, (..., 4, 4), without a general matrix inverse."""
    T = np.asarray(T, dtype=np.float64)
    R = T[..., :3, :3]
    t = T[..., :3, 3]
    out = np.zeros_like(T)
    Rt = np.swapaxes(R, -1, -2)
    out[..., :3, :3] = Rt
    out[..., :3, 3] = -np.einsum("...ij,...j->...i", Rt, t)
    out[..., 3, 3] = 1.0
    return out


def transform_points(T: np.ndarray, points: np.ndarray) -> np.ndarray:
    """Apply a rigid transform to points.

    Parameters
    ----------
    T : (4, 4) float ndarray
        ``T_target_from_source``.
    points : (N, 3) float ndarray, m, source frame
        Rows with a NaN or an inf stay non-finite (the readers' callers drop and count them), silently.

    Returns
    -------
    (N, 3) float64 ndarray, m, target frame
        A new array.
    """
    T = np.asarray(T, dtype=np.float64)
    p = np.asarray(points, dtype=np.float64)
    if T.shape != (4, 4):
        raise InputError(f"transform must be 4 x 4, got shape {T.shape}")
    if p.ndim != 2 or p.shape[1] != 3:
        raise InputError(f"points must be (N, 3), got shape {p.shape}")
    with np.errstate(invalid="ignore", over="ignore"):  # an inf row (inf * 0: NaN) stays non-finite, silently
        return p @ T[:3, :3].T + T[:3, 3]


@dataclass(frozen=True)
class FrameGraph:
    """Named frames joined by static transforms and time-varying pose tracks.

    Attributes
    ----------
    static : Mapping[(str, str), (4, 4) float64 ndarray]
        ``(parent, child) -> T_parent_from_child``; translation in m.
    tracks : Mapping[(str, str), PoseTrack]
        ``(parent, child) -> poses of child in parent over time`` (tf, odometry, a pose CSV).

    Examples
    --------
    >>> import numpy as np
    >>> T = np.eye(4); T[2, 3] = 0.5
    >>> g = FrameGraph(static={("base_link", "lidar"): T})
    >>> float(g.lookup("base_link", "lidar")[2, 3]), float(g.lookup("lidar", "base_link")[2, 3])
    (0.5, -0.5)
    """

    static: Mapping[tuple[str, str], np.ndarray] = field(default_factory=dict)
    tracks: Mapping[tuple[str, str], PoseTrack] = field(default_factory=dict)

    def __post_init__(self) -> None:
        static = {}
        for (parent, child), T in self.static.items():
            arr = as_rigid(T, f"transform {parent} -> {child}")
            arr.setflags(write=False)
            static[(str(parent), str(child))] = arr
        for parent, child in self.tracks:
            if (parent, child) in static:
                del static[(parent, child)]  # a moving edge overrides a static one
        object.__setattr__(self, "static", MappingProxyType(static))
        object.__setattr__(self, "tracks", MappingProxyType(dict(self.tracks)))

    @property
    def frames(self) -> tuple[str, ...]:
        """All frame names, sorted."""
        names = {f for edge in (*self.static, *self.tracks) for f in edge}
        return tuple(sorted(names))

    def roots(self) -> tuple[str, ...]:
        """Frames that are nobody's child (``map``, ``odom``, ``base_link`` of a calibration file)."""
        children = {c for _, c in (*self.static, *self.tracks)}
        return tuple(f for f in self.frames if f not in children)

    def root_of(self, frame: str) -> str:
        """The topmost ancestor of ``frame`` (follow child -> parent edges); ``frame`` if it has none."""
        parent_of = {c: p for p, c in (*self.static, *self.tracks)}
        seen = {frame}
        while frame in parent_of and parent_of[frame] not in seen:
            frame = parent_of[frame]
            seen.add(frame)
        return frame

    def merged(self, other: FrameGraph) -> FrameGraph:
        """A new graph with the edges of both; ``other`` wins where both hold an edge."""
        return FrameGraph(static={**self.static, **other.static}, tracks={**self.tracks, **other.tracks})

    def path(self, target: str, source: str) -> list[tuple[str, str, bool]]:
        """The edges from ``source`` to ``target`` with the fewest hops.

        Returns
        -------
        list of (parent, child, forward)
            In the order they apply to a point of ``source``; ``forward`` is False where the
            edge is walked from parent to child (its inverse is applied).

        Raises
        ------
        InputError
            An unknown frame, or two frames that are not connected.
        """
        if target == source:
            return []
        frames = self.frames
        for name, f in (("target", target), ("source", source)):
            if f not in frames:
                raise InputError(
                    f"unknown {name} frame {f!r} (frames: {', '.join(frames) if frames else 'none'})"
                )
        adj: dict[str, list[tuple[str, tuple[str, str, bool]]]] = {f: [] for f in frames}
        for parent, child in (*self.static, *self.tracks):
            adj[child].append((parent, (parent, child, True)))  # child -> parent: T_parent_from_child
            adj[parent].append((child, (parent, child, False)))
        prev: dict[str, tuple[str, tuple[str, str, bool]] | None] = {source: None}
        queue = deque([source])
        while queue:
            f = queue.popleft()
            if f == target:
                break
            for nxt, edge in adj[f]:
                if nxt not in prev:
                    prev[nxt] = (f, edge)
                    queue.append(nxt)
        if target not in prev:
            raise InputError(
                f"no chain of transforms from frame {source!r} to frame {target!r} "
                f"(roots of the known trees: {', '.join(self.roots())})"
            )
        edges = []
        f = target
        while (step := prev[f]) is not None:
            f, edge = step
            edges.append(edge)
        return edges[::-1]

    def lookup(
        self,
        target: str,
        source: str,
        stamp_ns: int | None = None,
        *,
        tolerance_s: float = 0.1,
        max_gap_s: float = 5.0,
    ) -> np.ndarray:
        """``T_target_from_source`` at a time.

        Parameters
        ----------
        target, source : str
            Frame names.
        stamp_ns : int, optional
            Time, ns since the epoch; needed when the path crosses a pose track.
        tolerance_s, max_gap_s : float, s
            Passed to :meth:`PoseTrack.at` for each track on the path.

        Returns
        -------
        (4, 4) float64 ndarray
            Maps points of ``source`` into ``target``; a new array.
        """
        T = np.eye(4)
        for parent, child, forward in self.path(target, source):
            if (parent, child) in self.static:
                E = self.static[(parent, child)]
            else:
                if stamp_ns is None:
                    raise InputError(
                        f"transform {parent} -> {child} moves over time: a stamp is needed to look it up"
                    )
                E = self.tracks[(parent, child)].at(
                    np.array([stamp_ns], dtype=np.int64), tolerance_s=tolerance_s, max_gap_s=max_gap_s
                )[0]
            T = (E if forward else invert_rigid(E)) @ T
        return T
