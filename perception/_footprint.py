"""The vehicle's own place in its scan: its body's returns out, the ground it stands on in.

A scan taken from a vehicle sees the vehicle (the lidar's view of its own body, flippers, mast) and
misses the ground under and right around it (the body hides it; the lowest beam reaches the ground
only a metre or more away). Read as they are, the body is an obstacle where the vehicle stands and
its start cell is unknown, so nothing can be planned from where it is (``docs/method.md``,
Section 1a). Elevation mappers clear the robot's footprint the same way: given the pose of the
vehicle's ground-contact frame (``base_footprint``: x forward, y left, z up, z = 0 on the ground),

- returns inside the body's box (its length x width, from the ground up to its height, plus a
  margin) are its own and are dropped;
- the ground it stands on is filled on its contact plane (z = 0 of the frame), and the blind zone
  around it up to ``fill_m`` beyond its footprint with a surface that joins that plane to the
  lowest real returns around (a membrane relaxed over the hole): no false step where the real ground lies a few
  centimetres off the contact plane (mulch, grass, a calibration offset). Only columns no real return
  has reached are filled. The points are marked synthetic: real returns in their column replace
  them later, and no ray is traced from them.
"""

from __future__ import annotations

import cv2
import numpy as np

from ._fusion import column_keys, fuse, unpack_keys, voxelise
from ._params import AnalysisParams
from ._sets import union_sorted
from ._store import VoxelStore

__all__ = ["body_returns", "fill_ground", "ground_fill", "ground_fill_points", "replace_synthetic"]

_EMPTY = np.zeros(0, dtype=np.int64)
_RELAX_STEPS = 60  # Jacobi sweeps of the membrane: enough for a blind ring ~10 columns wide


def _in_base(points: np.ndarray, base_pose: np.ndarray) -> np.ndarray:
    """World points (N, 3) in the base frame."""
    r, t = base_pose[:3, :3], base_pose[:3, 3]
    return (points - t) @ r


def body_returns(
    points: np.ndarray,
    base_pose: np.ndarray,
    *,
    length_m: float,
    width_m: float,
    height_m: float,
    margin_m: float,
) -> np.ndarray:
    """Which points lie inside the vehicle's body box.

    Parameters
    ----------
    points : (N, 3) float64 ndarray, m, world frame
    base_pose : (4, 4) float64 ndarray
        ``T_world_from_base``: the vehicle's ground-contact frame in the world.
    length_m, width_m, height_m : float, m
        The body: ``|x| <= length/2``, ``|y| <= width/2``, ``0 < z <= height`` in the base frame.
    margin_m : float, m
        Added to every side but the bottom, which stays ``margin_m`` above the ground (ground
        returns at the body's edge are kept).

    Returns
    -------
    (N,) bool ndarray
    """
    if len(points) == 0:
        return np.zeros(0, dtype=bool)
    q = _in_base(points, base_pose)
    return (
        (np.abs(q[:, 0]) <= 0.5 * length_m + margin_m)
        & (np.abs(q[:, 1]) <= 0.5 * width_m + margin_m)
        & (q[:, 2] > margin_m)
        & (q[:, 2] <= height_m + margin_m)
    )


def ground_fill_points(
    base_pose: np.ndarray, *, length_m: float, width_m: float, fill_m: float, spacing_m: float
) -> np.ndarray:
    """Points on the contact plane over the footprint grown by ``fill_m``.

    Parameters
    ----------
    base_pose : (4, 4) float64 ndarray
        ``T_world_from_base``.
    length_m, width_m : float, m
        The footprint.
    fill_m : float, m
        How far beyond the footprint (each side) the plane is carried.
    spacing_m : float, m
        Grid spacing (half a voxel puts at least one point into every voxel column it covers).

    Returns
    -------
    (M, 3) float64 ndarray, m, world frame
    """
    hx, hy = 0.5 * length_m + fill_m, 0.5 * width_m + fill_m
    u = np.arange(-hx, hx + 1e-9, spacing_m)
    w = np.arange(-hy, hy + 1e-9, spacing_m)
    uu, ww = np.meshgrid(u, w, indexing="ij")
    local = np.stack([uu.ravel(), ww.ravel(), np.zeros(uu.size)], axis=1)
    return local @ base_pose[:3, :3].T + base_pose[:3, 3]


def ground_fill(
    base_pose: np.ndarray,
    *,
    length_m: float,
    width_m: float,
    fill_m: float,
    voxel_m: float,
    real_ij: np.ndarray,
    real_z: np.ndarray,
    slope_deg: float = 30.0,
) -> tuple[np.ndarray, np.ndarray]:
    """The columns to fill under and around the vehicle, and the ground height of each.

    Parameters
    ----------
    base_pose : (4, 4) float64 ndarray
        ``T_world_from_base``.
    length_m, width_m, fill_m : float, m
        The footprint, and how far beyond it the blind zone is filled.
    voxel_m : float
        Column size, m.
    real_ij : (R, 2) int64 ndarray
        World columns near the footprint that hold real returns (not filled, and the inpainting's
        boundary).
    real_z : (R,) float ndarray, m
        The lowest real surface point of each.
    slope_deg : float, degrees
        Only real columns whose lowest point lies within 0.05 m plus this slope's rise over their
        distance from the footprint of the contact plane hold the membrane: ground, not the leaves of
        a plant beside the vehicle (those stay where they are, out of the fill).

    Returns
    -------
    ij : (M, 2) int64 ndarray
        World columns to fill.
    z : (M,) float64 ndarray, m
        Their ground height: the contact plane inside the footprint, inpainted beyond.
    """
    pts = ground_fill_points(
        base_pose, length_m=length_m, width_m=width_m, fill_m=fill_m, spacing_m=0.5 * voxel_m
    )
    cij = np.floor(pts[:, :2] / voxel_m).astype(np.int64)
    ij, inv = np.unique(cij, axis=0, return_inverse=True)
    inv = inv.reshape(-1)
    plane = np.bincount(inv, weights=pts[:, 2]) / np.bincount(inv)
    centre = np.c_[(ij + 0.5) * voxel_m, plane]
    q = _in_base(centre, base_pose)
    under = (np.abs(q[:, 0]) <= 0.5 * length_m) & (np.abs(q[:, 1]) <= 0.5 * width_m)
    lo = np.minimum(ij.min(axis=0), real_ij.min(axis=0) if len(real_ij) else ij.min(axis=0)) - 1
    hi = np.maximum(ij.max(axis=0), real_ij.max(axis=0) if len(real_ij) else ij.max(axis=0)) + 1
    a, b = (hi - lo + 1).tolist()
    img = np.zeros((a, b), dtype=np.float32)
    known = np.zeros((a, b), dtype=bool)
    taken = np.zeros((a, b), dtype=bool)
    if len(real_ij):
        rq = _in_base(np.c_[(real_ij + 0.5) * voxel_m, real_z], base_pose)
        d = np.hypot(
            np.maximum(np.abs(rq[:, 0]) - 0.5 * length_m, 0), np.maximum(np.abs(rq[:, 1]) - 0.5 * width_m, 0)
        )
        ground = np.abs(rq[:, 2]) <= 0.05 + d * np.tan(np.radians(slope_deg))
        ri, rj = real_ij[:, 0] - lo[0], real_ij[:, 1] - lo[1]
        taken[ri, rj] = True
        img[ri[ground], rj[ground]] = real_z[ground]
        known[ri[ground], rj[ground]] = True
    fi, fj = ij[:, 0] - lo[0], ij[:, 1] - lo[1]
    empty = ~taken[fi, fj]
    foot = empty & under
    img[fi[foot], fj[foot]] = plane[foot]
    known[fi[foot], fj[foot]] = True
    hole = np.zeros((a, b), dtype=np.uint8)
    hole[fi[empty & ~under], fj[empty & ~under]] = 1
    z = plane.copy()
    if hole.any() and known.any():
        # a membrane over the hole (Laplace's equation, relaxed): it meets every known height around
        # it without a step; started from a Gaussian-weighted mean of the known heights
        sigma = max(1.0, fill_m / voxel_m)
        k = int(2 * np.ceil(2 * sigma) + 1)
        num = cv2.GaussianBlur(
            np.where(known, img, 0).astype(np.float32), (k, k), sigma, borderType=cv2.BORDER_CONSTANT
        )
        den = cv2.GaussianBlur(known.astype(np.float32), (k, k), sigma, borderType=cv2.BORDER_CONSTANT)
        h = hole.astype(bool)
        est = np.where(known, img, np.where(h & (den > 1e-6), num / np.maximum(den, 1e-6), 0.0)).astype(
            np.float32
        )
        defined = (known | h).astype(np.float32)
        cross = np.array([[0, 1, 0], [1, 0, 1], [0, 1, 0]], np.float32)
        wsum = cv2.filter2D(defined, -1, cross, borderType=cv2.BORDER_CONSTANT)
        for _ in range(_RELAX_STEPS):
            avg = cv2.filter2D(est * defined, -1, cross, borderType=cv2.BORDER_CONSTANT) / np.maximum(
                wsum, 1.0
            )
            est = np.where(h & (wsum > 0), avg, est).astype(np.float32)
        rest = empty & ~under
        z[rest] = est[fi[rest], fj[rest]]
    return ij[empty], z[empty]


def replace_synthetic(store: VoxelStore, fu, revived: np.ndarray) -> np.ndarray:
    """Synthetic ground (:func:`ground_fill`) in the columns of real new, moved or revived voxels
    gives way to them: cleared; returns those rows (sorted)."""
    s = store
    if not s.synthetic[: s.n].any():
        return _EMPTY
    real = np.concatenate([fu.new, fu.changed, revived])
    cols = np.unique(column_keys(s.keys[real]))
    rows = s.rows_in_columns(cols)
    rows = np.sort(rows[s.synthetic[rows] & ~s.cleared[rows]])
    rows = rows[~np.isin(rows, fu.index)]
    if len(rows):
        s.clear_rows(rows)
    return rows


def fill_ground(
    store: VoxelStore,
    base: np.ndarray,
    footprint_m: tuple[float, float],
    scan_index: int,
    params: AnalysisParams,
    *,
    slope_deg: float,
) -> np.ndarray:
    """The ground under the scanning vehicle, and on the first scan its blind zone, where no real
    return is: synthetic voxels (:func:`ground_fill`); ``base`` is the (4, 4) pose of the vehicle's
    ground-contact frame in the store's frame, ``slope_deg`` the steepest ground the fill may join (the
    vehicle's ``theta_max_deg``). Later scans fill the footprint alone: by then
    the ground around the vehicle was seen from farther away, and a ditch the vehicle drives up
    to must not be filled. Returns the rows added or moved (sorted)."""
    s, p, fp = store, params, footprint_m
    v = p.voxel_m
    reach = 0.5 * np.hypot(*fp) + p.blind_fill_m + 1.0  # the footprint's ring of real returns too
    ci, cj = np.floor((base[:2, 3][:, None] + reach * np.array([-1.0, 1.0])) / v).astype(np.int64)
    rows = s.rows_in_rect(ci[0], ci[1], cj[0], cj[1])
    rows = rows[s.surface[rows] & s.confirmed[rows] & ~s.cleared[rows] & ~s.synthetic[rows]]
    ri, rj, _ = unpack_keys(s.keys[rows])
    col = (ri - ci[0]) * (cj[1] - cj[0] + 1) + (rj - cj[0])
    order = np.lexsort((s.xyz[rows, 2], col))
    first = order[np.r_[True, col[order][1:] != col[order][:-1]]] if len(order) else order
    ij, z = ground_fill(
        base,
        length_m=fp[0],
        width_m=fp[1],
        fill_m=p.blind_fill_m if scan_index == 0 else 0.0,
        voxel_m=v,
        real_ij=np.stack([ri[first], rj[first]], axis=1),
        real_z=s.xyz[rows[first], 2],
        slope_deg=slope_deg,
    )
    if len(ij) == 0:
        return _EMPTY
    means = np.column_stack([(ij + 0.5) * v, z])
    fvox = voxelise(means, v, inverse=False)
    fu = fuse(s, fvox, p.change_threshold_m)
    added = union_sorted(fu.new, fu.changed)
    back = fu.index[s.cleared[fu.index]]  # synthetic ground cleared earlier, needed again
    s.cleared[back] = False
    s.synthetic[fu.index] = True
    s.confirmed[fu.index] = True
    s.last_seen[fu.index] = scan_index
    return union_sorted(added, back)
