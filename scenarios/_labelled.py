"""Scoring the cost grid of a real scan against per-point ground-truth labels (SemanticKITTI).

The simulator's truth is geometry; a real labelled scan's truth is a class per point. A cell of the
cost grid is scored by the labels of the points that fall in it:

- a **ground cell** holds only points of ground classes (road, parking, sidewalk, other-ground,
  terrain: grass and soil). It should not be an obstacle: the share of them that are lethal by T or
  by the height gap (the obstacles themselves, :meth:`costmap.CostGrid.lethal_mask` with
  ``inflated=False``) and the share left unknown (T NaN) are reported;
- an **obstacle cell** holds a point of a rigid obstacle class (trunk, pole, fence, building, car,
  person) between ``obstacle_min_m`` above the ground and the vehicle's ``height_max``: something
  the body would hit. It should be lethal after the footprint inflation.

"Above the ground" is measured against a reference ground made from the ground-labelled points
alone: the median height of the ground points per cell, carried to cells without ground points from
the nearest cell that has some (within ``ground_fill_m``). Points with labels outside both sets
(vegetation, unlabelled, outliers, other objects) only decide that a cell is neither.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
from scipy import ndimage

from costmap import CostGrid
from perception import InputError

__all__ = [
    "KITTI_GROUND",
    "KITTI_OBSTACLE",
    "LabelledScores",
    "read_semantickitti",
    "read_semantickitti_poses",
    "score_labelled_grid",
]

#: SemanticKITTI ground classes: road, parking, sidewalk, other-ground, terrain (grass, soil).
KITTI_GROUND = (40, 44, 48, 49, 72)
#: SemanticKITTI rigid obstacles: car, person, building, fence, trunk, pole, and the moving car
#: and person.
KITTI_OBSTACLE = (10, 30, 50, 51, 71, 80, 252, 254)


@dataclass(frozen=True)
class LabelledScores:
    """Cell scores of one cost grid against labelled points.

    Attributes
    ----------
    ground_cells : int
        Cells within range holding only ground-class points.
    ground_lethal : float
        Share of them lethal by T = 0 or the height gap (inflation not counted).
    ground_unknown : float
        Share of them with T unknown (NaN) and not lethal by T or the height gap.
    obstacle_cells : int
        Cells within range holding an obstacle-class point in the band above the ground.
    obstacle_lethal : float
        Share of them lethal after inflation.
    obstacle_unknown : float
        Share of them neither lethal nor assessed (T NaN).
    """

    ground_cells: int
    ground_lethal: float
    ground_unknown: float
    obstacle_cells: int
    obstacle_lethal: float
    obstacle_unknown: float

    def as_dict(self) -> dict[str, float | int]:
        """The scores as a plain dict (JSON)."""
        return dict(self.__dict__)


def read_semantickitti(scan: str | Path, labels: str | Path | None = None) -> tuple[np.ndarray, np.ndarray]:
    """A SemanticKITTI scan and its labels.

    Parameters
    ----------
    scan : path
        ``.bin``: float32 x, y, z, remission per point, the lidar frame.
    labels : path, optional
        ``.label``: uint32 per point, the semantic id in the low 16 bits. Default: the scan's
        ``velodyne/NNNNNN.bin`` -> ``labels/NNNNNN.label``, or ``NNNNNN.label`` beside it.

    Returns
    -------
    points : (N, 3) float64 ndarray, m, lidar frame
    semantic : (N,) int64 ndarray
        SemanticKITTI class ids.
    """
    scan = Path(scan)
    if labels is None:
        beside = scan.with_suffix(".label")
        labels = beside if beside.exists() else scan.parent.parent / "labels" / beside.name
    labels = Path(labels)
    try:
        raw = np.fromfile(scan, dtype=np.float32)
        lab = np.fromfile(labels, dtype=np.uint32)
    except OSError as exc:
        raise InputError(f"SemanticKITTI {exc.filename}: cannot read ({exc.strerror})") from None
    if raw.size % 4:
        raise InputError(f"SemanticKITTI scan {scan}: {raw.size} floats is not a multiple of 4 (x, y, z, r)")
    pts = raw.reshape(-1, 4)[:, :3].astype(np.float64)
    if len(lab) != len(pts):
        raise InputError(f"SemanticKITTI labels {labels}: {len(lab)} labels for {len(pts)} points")
    return pts, (lab & 0xFFFF).astype(np.int64)


def read_semantickitti_poses(folder: str | Path) -> np.ndarray:
    """Lidar poses of a SemanticKITTI sequence in the first scan's lidar frame.

    Parameters
    ----------
    folder : path
        Holds ``poses_kitti_gt.txt`` (camera poses, 3 x 4 row-major per line) and ``calib.txt``
        (``Tr``: the lidar-to-camera extrinsic).

    Returns
    -------
    (K, 4, 4) float64 ndarray
        ``T_i = inv(Tr) @ P_i @ Tr``: the lidar pose of scan i.
    """
    folder = Path(folder)
    try:
        poses = np.loadtxt(folder / "poses_kitti_gt.txt", ndmin=2)
        calib = {
            line.split(":")[0]: np.array(line.split(":")[1].split(), dtype=np.float64)
            for line in (folder / "calib.txt").read_text().splitlines()
            if ":" in line
        }
    except (OSError, ValueError) as exc:
        raise InputError(f"SemanticKITTI poses in {folder}: {exc}") from None
    if "Tr" not in calib or calib["Tr"].size != 12 or poses.shape[1] != 12:
        raise InputError(f"SemanticKITTI {folder}: calib.txt needs Tr (12 numbers), poses 12 per line")
    tr = np.eye(4)
    tr[:3] = calib["Tr"].reshape(3, 4)
    p = np.tile(np.eye(4), (len(poses), 1, 1))
    p[:, :3] = poses.reshape(-1, 3, 4)
    return np.linalg.inv(tr) @ p @ tr


def _reference_ground(
    grid: CostGrid, rows: np.ndarray, cols: np.ndarray, z: np.ndarray, is_ground: np.ndarray, fill_m: float
) -> np.ndarray:
    """(H, W) median height of the ground-labelled points per cell, filled from the nearest cell
    with ground points within ``fill_m``; NaN beyond."""
    h, w = grid.shape
    flat = rows[is_ground] * w + cols[is_ground]
    zg = z[is_ground]
    order = np.lexsort((zg, flat))
    flat, zg = flat[order], zg[order]
    ground = np.full(h * w, np.nan)
    if len(flat):
        starts = np.flatnonzero(np.r_[True, flat[1:] != flat[:-1]])
        counts = np.diff(np.r_[starts, len(flat)])
        ground[flat[starts]] = zg[starts + counts // 2]
    ground = ground.reshape(h, w)
    missing = np.isnan(ground)
    if missing.all():
        return ground
    dist, (ii, jj) = ndimage.distance_transform_edt(missing, return_indices=True)
    filled = ground[ii, jj]
    filled[dist * grid.resolution_m > fill_m] = np.nan
    return filled


def score_labelled_grid(
    grid: CostGrid,
    points: np.ndarray,
    semantic: np.ndarray,
    *,
    height_max: float,
    sensor_xy: np.ndarray | tuple[float, float] = (0.0, 0.0),
    range_m: float = 25.0,
    ground_ids: tuple[int, ...] = KITTI_GROUND,
    obstacle_ids: tuple[int, ...] = KITTI_OBSTACLE,
    obstacle_min_m: float = 0.25,
    ground_fill_m: float = 3.0,
) -> LabelledScores:
    """Score a cost grid against labelled points (see the module docstring).

    Parameters
    ----------
    grid : CostGrid
        Built from the analysis of ``points`` (same frame), with its ``lethal`` and
        ``traversability`` layers.
    points : (N, 3) float ndarray, m, the grid's frame
    semantic : (N,) int ndarray
        Class id per point.
    height_max : float, m
        The vehicle's height: obstacle points above it are not in the body's way.
    sensor_xy : (2,) float, m
        Where the range is measured from.
    range_m : float, m
        Only cells whose centre lies within this horizontal distance of ``sensor_xy``.
    ground_ids, obstacle_ids : tuple of int
        The label sets.
    obstacle_min_m : float, m
        Obstacle points lower than this above the reference ground are not counted (kerb-high
        parts of a wall, a car's wheels' contact): a vehicle's step limit decides those.
    ground_fill_m : float, m
        How far the reference ground is carried from cells with ground points.

    Returns
    -------
    LabelledScores
    """
    pts = np.asarray(points, dtype=np.float64)
    sem = np.asarray(semantic)
    if pts.ndim != 2 or pts.shape[1] != 3 or sem.shape != (len(pts),):
        raise InputError(f"points {pts.shape} and labels {sem.shape} must be (N, 3) and (N,)")
    rows, cols, inside = grid.world_to_index(pts[:, :2])
    rows, cols, z, sem = rows[inside], cols[inside], pts[inside, 2], sem[inside]
    h, w = grid.shape
    flat = rows * w + cols
    is_ground = np.isin(sem, ground_ids)
    ground_z = _reference_ground(grid, rows, cols, z, is_ground, ground_fill_m).ravel()
    above = z - ground_z[flat]
    with np.errstate(invalid="ignore"):
        in_band = np.isin(sem, obstacle_ids) & (above >= obstacle_min_m) & (above <= height_max)
    n_pts = np.bincount(flat, minlength=h * w)
    n_ground = np.bincount(flat, weights=is_ground, minlength=h * w)
    ground_cell = (n_pts > 0) & (n_ground == n_pts)
    obstacle_cell = np.bincount(flat, weights=in_band, minlength=h * w) > 0
    centres = grid.index_to_world(*np.divmod(np.arange(h * w), w))
    near = np.hypot(*(centres - np.asarray(sensor_xy, dtype=np.float64)).T) <= range_m
    obstacle = grid.lethal_mask(inflated=False).ravel()
    lethal = grid.lethal_mask(inflated=True).ravel()
    t_unknown = np.isnan(grid.layers["traversability"]).ravel()

    def share(mask: np.ndarray, of: np.ndarray) -> float:
        n = int(np.count_nonzero(of))
        return float(np.count_nonzero(mask & of) / n) if n else float("nan")

    g = ground_cell & near
    o = obstacle_cell & near
    return LabelledScores(
        ground_cells=int(np.count_nonzero(g)),
        ground_lethal=share(obstacle, g),
        ground_unknown=share(t_unknown & ~obstacle, g),
        obstacle_cells=int(np.count_nonzero(o)),
        obstacle_lethal=share(lethal, o),
        obstacle_unknown=share(t_unknown & ~lethal, o),
    )
