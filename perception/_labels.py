"""Ground types onto points: project the cloud into segmented images, keep what each camera truly sees.

Per camera, vectorised over the points (no loop per point):

1. ``CameraModel.project`` gives pixel, depth and "in front of the camera and inside the image".
2. A depth buffer holds the nearest depth per pixel. LiDAR points are sparse in an image, so each
   point is splatted as a square of ``2r + 1`` pixels, ``r = round(f * splat_radius_m / depth)``
   (clipped to ``max_splat_px``), that hangs below the point: its top row is the point's row. A sort
   gives the nearest depth per pixel for the points of each radius, and a min-filter (``cv2.erode``
   with that window) spreads it. Hanging the squares keeps the ground from occluding itself: ground
   seen from above gets nearer further down the image, so a square centred on a ground point would
   cover the farther ground just above it, while one hanging below covers only nearer ground. Any
   obstacle in front of a point reaches above it in the image and still covers it. (Cameras are
   assumed upright, image rows roughly along gravity, as on ground vehicles.)
3. A point takes its pixel's class only if its depth is within ``depth_tolerance_m +
   depth_tolerance_rel * z_near`` of that buffer's nearest depth ``z_near``; points behind another
   surface get no label.
4. Pixels without a class (-1: below the model's confidence threshold) and pixels of a class a
   LiDAR return cannot be (``ignore_classes``, default ``sky``: a sky pixel on a point is the
   blur of a boundary, e.g. the far edge of the ground against the horizon) give no vote.

Fusion rule (across the cameras of a scan and across scans): every observation is a vote for its
pixel's class with weight ``w = confidence * 1 / (1 + (depth / range_scale_m)**2)`` (softmax
maximum of the pixel, halved at ``range_scale_m``, where pixels cover more ground and boundaries
blur). Votes add up per point; the class of a point is the one with the largest total weight
(:func:`fuse_votes`; ``TraversabilityAnalyser.add_class_votes`` keeps the same sums in its database).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import cv2
import numpy as np

from ._camera import CameraModel
from ._classes import CLASS_NAMES, NUM_CLASSES, UNKNOWN_CLASS
from ._errors import ConfigError, InputError

__all__ = [
    "ClassVotes",
    "ProjectionParams",
    "apply_camera_labels",
    "fuse_votes",
    "project_labels",
    "visible_pixels",
]


@dataclass(frozen=True)
class ProjectionParams:
    """How points take classes from images.

    Attributes
    ----------
    depth_tolerance_m : float
        Absolute slack of the occlusion test, m.
    depth_tolerance_rel : float
        Relative slack of the occlusion test, as a fraction of the nearest depth at the pixel. It must
        cover the depth spread within one pixel row of ground seen at a grazing angle,
        ``z / (f * camera height)`` (0.1 at 18 m for f = 300 px and a camera 0.6 m up).
    splat_radius_m : float
        Half-width of each point's square in the depth buffer, m (about half the point spacing, e.g.
        half the voxel; 0 splats single pixels).
    max_splat_px : int
        Largest splat half-width, pixels (bounds the cost and the reach of very near points).
    max_depth_m : float
        Points farther from the camera take no label, m.
    min_confidence : float
        Pixels whose confidence is below this give no vote.
    range_scale_m : float
        Depth at which a vote's weight is halved, m (``inf``: no range weighting).
    ignore_classes : tuple of str
        RUGD classes whose pixels give no vote: what a LiDAR return cannot be (default ``sky``).
    """

    depth_tolerance_m: float = 0.25
    depth_tolerance_rel: float = 0.1
    splat_radius_m: float = 0.05
    max_splat_px: int = 8
    max_depth_m: float = 50.0
    min_confidence: float = 0.0
    range_scale_m: float = 15.0
    ignore_classes: tuple[str, ...] = ("sky",)

    def validate(self) -> None:
        """Raise :class:`ConfigError` naming the first bad field."""
        for name in ("depth_tolerance_m", "depth_tolerance_rel", "splat_radius_m", "min_confidence"):
            v = getattr(self, name)
            if not (isinstance(v, int | float) and math.isfinite(v) and v >= 0):
                raise ConfigError(f"ProjectionParams.{name} must be a finite number >= 0, got {v!r}")
        if not isinstance(self.max_splat_px, int) or self.max_splat_px < 0:
            raise ConfigError(
                f"ProjectionParams.max_splat_px must be an integer >= 0, got {self.max_splat_px!r}"
            )
        for name in ("max_depth_m", "range_scale_m"):
            v = getattr(self, name)
            if not (isinstance(v, int | float) and v > 0):
                raise ConfigError(f"ProjectionParams.{name} must be > 0 (inf allowed), got {v!r}")
        if self.min_confidence > 1:
            raise ConfigError(f"ProjectionParams.min_confidence must be <= 1, got {self.min_confidence}")
        unknown = [c for c in self.ignore_classes if c not in CLASS_NAMES]
        if isinstance(self.ignore_classes, str) or unknown:
            raise ConfigError(
                f"ProjectionParams.ignore_classes must be a tuple of RUGD class names, got {self.ignore_classes!r}"
            )


@dataclass(frozen=True)
class ClassVotes:
    """Class observations of points: one row per (point, camera) that sees the point.

    Attributes
    ----------
    indices : (M,) int64 ndarray
        Point index (row of the projected cloud).
    class_ids : (M,) int16 ndarray
        RUGD class of the pixel, 0-24.
    weights : (M,) float32 ndarray
        Vote weight, > 0 (see the module's fusion rule).
    camera : (M,) int16 ndarray
        Index of the camera in the list given.
    """

    indices: np.ndarray
    class_ids: np.ndarray
    weights: np.ndarray
    camera: np.ndarray

    def __len__(self) -> int:
        return len(self.indices)


def _hanging_min(zbuf: np.ndarray, r: int) -> np.ndarray:
    """Spread each pixel's depth over the (2r+1) x (2r+1) square hanging below it (min filter)."""
    if r == 0:
        return zbuf
    # dst(v, u) = min of src over rows v-2r..v and columns u-r..u+r
    kernel = np.ones((2 * r + 1, 2 * r + 1), np.uint8)
    return cv2.erode(zbuf, kernel, anchor=(r, 2 * r), borderType=cv2.BORDER_CONSTANT, borderValue=np.inf)


def visible_pixels(
    points: np.ndarray, camera: CameraModel, *, params: ProjectionParams = ProjectionParams()
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """The points a camera sees, with their pixels: in front, inside the image, not occluded.

    Parameters
    ----------
    points : (N, 3) float ndarray, m, the camera's reference frame
    camera : CameraModel
    params : ProjectionParams

    Returns
    -------
    indices : (K,) int64 ndarray
        Rows of ``points`` that are seen, ascending.
    rows, cols : (K,) int64 ndarray
        Their pixel (row = v, col = u; pixel centres at integers).
    depth : (K,) float64 ndarray
        Their depth along the optical axis, m.
    """
    params.validate()
    uv, depth, vis = camera.project(points)
    vis &= depth <= params.max_depth_m
    idx = np.flatnonzero(vis)
    H, W = camera.height, camera.width
    cols = np.clip(np.floor(uv[idx, 0] + 0.5).astype(np.int64), 0, W - 1)
    rows = np.clip(np.floor(uv[idx, 1] + 0.5).astype(np.int64), 0, H - 1)
    z = depth[idx]
    if idx.size == 0:
        return idx, rows, cols, z
    pix = rows * W + cols
    f = 0.5 * (camera.K[0, 0] + camera.K[1, 1])
    radius = np.minimum(np.floor(f * params.splat_radius_m / z + 0.5), params.max_splat_px).astype(np.int64)
    zbuf = np.full(H * W, np.inf, dtype=np.float32)
    for r in np.unique(radius):  # a handful of radii, each one vectorised
        sel = radius == r
        p, zz = pix[sel], z[sel]
        order = np.lexsort((zz, p))  # by pixel, nearest first
        p, zz = p[order], zz[order]
        first = np.r_[True, p[1:] != p[:-1]]
        layer = np.full(H * W, np.inf, dtype=np.float32)
        layer[p[first]] = zz[first]
        zbuf = np.minimum(zbuf, _hanging_min(layer.reshape(H, W), int(r)).ravel())
    z_near = zbuf[pix].astype(np.float64)
    keep = z <= z_near * (1.0 + params.depth_tolerance_rel) + params.depth_tolerance_m
    return idx[keep], rows[keep], cols[keep], z[keep]


def _label_arrays(seg: object, camera: CameraModel, i: int) -> tuple[np.ndarray, np.ndarray | None]:
    if hasattr(seg, "class_id"):
        labels, conf = np.asarray(seg.class_id), getattr(seg, "confidence", None)
    else:
        labels, conf = np.asarray(seg), None
    shape = (camera.height, camera.width)
    if labels.shape != shape:
        raise InputError(
            f"segmentations[{i}] is {labels.shape[1] if labels.ndim > 1 else '?'} x {labels.shape[0]} pixels but "
            f"camera {camera.name!r} is {camera.width} x {camera.height} (use camera.scaled(w, h))"
        )
    if not np.issubdtype(labels.dtype, np.integer):
        raise InputError(f"segmentations[{i}] must hold integer class ids, got {labels.dtype}")
    if conf is not None:
        conf = np.asarray(conf, dtype=np.float32)
        if conf.shape != shape:
            raise InputError(
                f"segmentations[{i}].confidence shape {conf.shape} differs from the mask's {shape}"
            )
    return labels, conf


def project_labels(
    points: np.ndarray,
    cameras: Sequence[CameraModel],
    segmentations: Sequence[object],
    *,
    params: ProjectionParams = ProjectionParams(),
) -> ClassVotes:
    """Class votes of points from segmented images of one or several cameras.

    Parameters
    ----------
    points : (N, 3) float ndarray, m, the cameras' reference frame (e.g. world)
    cameras : sequence of CameraModel
        One per image, at the image's size, extrinsic into the points' frame.
    segmentations : sequence of Segmentation or (H, W) int ndarray
        Class ids per pixel (-1 and ``params.ignore_classes`` give no vote); a
        :class:`perception.Segmentation` with ``confidence`` weights its votes by it.
    params : ProjectionParams

    Returns
    -------
    ClassVotes
        Ordered by camera, then point index.
    """
    pts = np.asarray(points, dtype=np.float64)
    if pts.ndim != 2 or pts.shape[1] != 3:
        raise InputError(f"points must be (N, 3), got shape {pts.shape}")
    if not np.all(np.isfinite(pts)):
        raise InputError("points contain NaN or inf")
    if isinstance(cameras, CameraModel):
        cameras = [cameras]
    if len(cameras) != len(segmentations):
        raise InputError(f"got {len(cameras)} cameras but {len(segmentations)} segmentations; one per camera")
    params.validate()
    voting = np.ones(NUM_CLASSES, dtype=bool)
    voting[[CLASS_NAMES.index(c) for c in params.ignore_classes]] = False
    parts = []
    for i, (cam, seg) in enumerate(zip(cameras, segmentations, strict=True)):
        if not isinstance(cam, CameraModel):
            raise InputError(f"cameras[{i}] must be a CameraModel, got {type(cam).__name__}")
        labels, conf = _label_arrays(seg, cam, i)
        idx, rows, cols, z = visible_pixels(pts, cam, params=params)
        cls = labels[rows, cols].astype(np.int16)
        w = np.ones(len(idx), np.float32) if conf is None else conf[rows, cols]
        if math.isfinite(params.range_scale_m):
            w = w / (1.0 + (z / params.range_scale_m) ** 2)
        ok = (cls >= 0) & (cls < NUM_CLASSES) & (w > 0)
        ok[ok] &= voting[cls[ok]]
        if conf is not None:
            ok &= conf[rows, cols] >= params.min_confidence
        parts.append((idx[ok], cls[ok], w[ok].astype(np.float32), np.full(int(ok.sum()), i, np.int16)))
    if not parts:
        empty = np.zeros(0)
        return ClassVotes(
            empty.astype(np.int64), empty.astype(np.int16), empty.astype(np.float32), empty.astype(np.int16)
        )
    return ClassVotes(*(np.concatenate(a) for a in zip(*parts, strict=True)))


def fuse_votes(num_points: int, votes: ClassVotes | Sequence[ClassVotes]) -> tuple[np.ndarray, np.ndarray]:
    """The class of each point by the confidence-weighted vote of all its observations.

    Parameters
    ----------
    num_points : int
        Number of points N.
    votes : ClassVotes or sequence of ClassVotes
        Observations, e.g. of several scans (indices into the same N points).

    Returns
    -------
    class_id : (N,) int16 ndarray
        Class with the largest total weight; ``UNKNOWN_CLASS`` (-1) for points with no vote.
    support : (N,) float32 ndarray
        That class's share of the point's total weight, in (0, 1]; 0 for points with no vote.
    """
    if isinstance(votes, ClassVotes):
        votes = [votes]
    votes = list(votes)
    idx = np.concatenate([np.asarray(v.indices, np.int64) for v in votes]) if votes else np.zeros(0, np.int64)
    cls = (
        np.concatenate([np.asarray(v.class_ids, np.int64) for v in votes]) if votes else np.zeros(0, np.int64)
    )
    wgt = np.concatenate([np.asarray(v.weights, np.float64) for v in votes]) if votes else np.zeros(0)
    if idx.size and (idx.min() < 0 or idx.max() >= num_points):
        raise InputError(f"vote indices must be in [0, {num_points}), got {idx.min()}..{idx.max()}")
    if cls.size and (cls.min() < 0 or cls.max() >= NUM_CLASSES):
        raise InputError(f"vote class ids must be in [0, {NUM_CLASSES}), got {cls.min()}..{cls.max()}")
    # sparse sums per (point, class), then the heaviest class of each point
    keys, inverse = np.unique(idx * NUM_CLASSES + cls, return_inverse=True)
    sums = np.bincount(inverse, weights=wgt, minlength=keys.size)
    point, klass = keys // NUM_CLASSES, keys % NUM_CLASSES
    order = np.lexsort((klass, -sums, point))  # per point: heaviest first, ties to the lower id
    point, klass, sums = point[order], klass[order], sums[order]
    first = np.r_[True, point[1:] != point[:-1]] if point.size else np.zeros(0, bool)
    total = np.bincount(point, weights=sums, minlength=num_points)
    class_id = np.full(num_points, UNKNOWN_CLASS, dtype=np.int16)
    support = np.zeros(num_points, dtype=np.float32)
    win = first & (sums > 0)
    class_id[point[win]] = klass[win]
    support[point[win]] = sums[win] / total[point[win]]
    return class_id, support


def apply_camera_labels(
    analyser: object,
    images: Sequence[np.ndarray],
    cameras: Sequence[CameraModel],
    *,
    segmenter: object | None = None,
    params: ProjectionParams = ProjectionParams(),
) -> np.ndarray:
    """Segment the images of one scan and vote their classes into a traversability analyser.

    Parameters
    ----------
    analyser : TraversabilityAnalyser
        Its points (world frame) within each camera's reach of ``params.max_depth_m``
        (:meth:`CameraModel.reach_m`, found by ``rows_near``: the cost follows the points near the
        cameras, not the size of the map) are projected; votes go to ``add_class_votes``, which sets
        g from the vehicle's ``[ground]`` table and re-assesses T for the points whose class changed.
    images : sequence of (H, W, 3) uint8 ndarray
        RGB images, one per camera.
    cameras : sequence of CameraModel
        Each at its image's size, with the extrinsic world -> camera of this scan.
    segmenter : Segmenter, optional
        Default: the shipped model with 2 threads.
    params : ProjectionParams

    Returns
    -------
    (K,) int64 ndarray
        Indices of the points whose class changed.
    """
    if segmenter is None:
        from ._segmentation import Segmenter

        segmenter = Segmenter()
    segs = segmenter.predict(list(images), confidence=True)  # type: ignore[attr-defined]
    # every point a camera may see lies within its reach: the rest of the map is never copied
    near = [analyser.rows_near(cam.position, cam.reach_m(params.max_depth_m)) for cam in cameras]  # type: ignore[attr-defined]
    rows, xyz = np.zeros(0, dtype=np.int64), np.zeros((0, 3))
    if near:
        rows, first = np.unique(np.concatenate([r for r, _ in near]), return_index=True)
        xyz = np.take(np.concatenate([p for _, p in near]), first, axis=0)
    votes = project_labels(xyz, cameras, segs, params=params)
    return np.asarray(analyser.add_class_votes(rows[votes.indices], votes.class_ids, votes.weights))  # type: ignore[attr-defined]
