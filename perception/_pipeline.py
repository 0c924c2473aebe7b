"""The one scan loop: frames in, a fused and labelled analysed database out, one report per scan.

Every consumer of scans runs it: ``trav analyse`` on cloud files and bags
(:func:`perception.analyse_frames`), ``trav run`` and ``trav eval`` on simulated scans, and the
benchmarks. Per :class:`perception.io.Frame`, in order:

0. with ``register``, refine the scan's pose against the database (:func:`perception.register_scan`,
   point-to-plane ICP; the given pose stands when the match is not trustworthy);
1. fuse the scan: :meth:`TraversabilityAnalyser.update` with the sensor origin where it is known
   (the rays of the drop rule and the ray evidence), the vehicle's base pose (its own returns, the ground it stands on),
   the scanning vehicle's footprint and, with ``classes="truth"``, the simulator's class per point;
2. with ``classes="camera"``, label from the frame's camera images: segment them and vote their
   classes onto the database (:func:`perception.apply_camera_labels`), which re-assesses T; with
   ``classes="masks"`` the same, from the images' true masks instead of a segmentation (a
   simulator's: a perfect camera classifier, which still sees only what the cameras see);
3. report what happened (:class:`ScanReport`): counts, timings, the images used.

:func:`fuse_frames` yields ``(frame, report)`` after each scan, so that a caller adds its own step
(a cost grid update, a recording, a score at the end of a pass) without another copy of the loop.
"""

from __future__ import annotations

import time
from collections.abc import Iterable, Iterator, Sequence
from dataclasses import dataclass, replace

import cv2
import numpy as np

from . import io as pio
from ._analyser import TraversabilityAnalyser
from ._errors import InputError
from ._labels import ProjectionParams, apply_camera_labels
from ._register import Registration, RegistrationParams, register_scan
from ._results import ScanStats
from ._scan_inputs import finite_rows
from ._segmentation import Segmentation

__all__ = ["CLASS_SOURCES", "ScanReport", "fuse_frames"]

#: Where :func:`fuse_frames` takes the points' classes from.
CLASS_SOURCES = ("camera", "masks", "truth", "none")


@dataclass(frozen=True)
class ScanReport:
    """What :func:`fuse_frames` did with one scan; :meth:`to_dict` is its ``--stats`` entry.

    Attributes
    ----------
    source : str
        Cloud file, ``bag:<topic>#<index>`` or ``sim:<scenario>#<index>``.
    stamp_ns, frame_id : int, str
        Scan time, ns since the epoch (0: unknown); frame of the fused points.
    stats : ScanStats
        Counts and timings (ms) of the geometric update.
    images : tuple of str
        Sources of the images whose classes were voted onto the points in this scan.
    relabelled : int
        Database points whose class these images changed (T re-assessed).
    read_ms, segment_ms, label_ms : float
        Reading (or simulating) the frame; the segmentation network alone; segmentation, projection and votes
        together, ms.
    registration : Registration or None
        The pose refinement, when asked for and the database held points to match.
    register_ms : float
        Its time, ms.
    """

    source: str
    stamp_ns: int
    frame_id: str
    stats: ScanStats
    images: tuple[str, ...] = ()
    relabelled: int = 0
    read_ms: float = 0.0
    segment_ms: float = 0.0
    label_ms: float = 0.0
    registration: Registration | None = None
    register_ms: float = 0.0

    def to_dict(self) -> dict[str, object]:
        """JSON-ready: source, stamp, frame, the :class:`ScanStats` fields, read time and labels."""
        labels = {
            "relabelled": self.relabelled,
            "segment_ms": round(self.segment_ms, 3),
            "project_ms": round(self.label_ms - self.segment_ms, 3),
            "total_ms": round(self.label_ms, 3),
        }
        out = {
            "source": self.source,
            "stamp_ns": self.stamp_ns,
            "frame_id": self.frame_id,
            **self.stats.to_dict(),
            "read_ms": round(self.read_ms, 3),
            "images": list(self.images),
            "labels": labels,
        }
        if self.registration is not None:
            out["registration"] = {**self.registration.to_dict(), "ms": round(self.register_ms, 3)}
        return out


def corrected_frame(frame: pio.Frame, correction: np.ndarray) -> pio.Frame:
    """``frame`` moved by a world -> world ``correction``: its points, sensor and base poses and its
    cameras' extrinsics (so that images still project onto the points they saw)."""
    T = np.asarray(correction, dtype=np.float64)
    inv = np.linalg.inv(T)
    pts = np.asarray(frame.points)
    moved = (pts.astype(np.float64) @ T[:3, :3].T + T[:3, 3]).astype(pts.dtype)  # NaN rows stay NaN
    images = tuple(
        replace(ci, camera=ci.camera.with_extrinsic(ci.camera.T_cam_from_ref @ inv)) for ci in frame.images
    )
    base = None if frame.T_world_from_base is None else T @ frame.T_world_from_base
    return replace(
        frame,
        points=moved,
        T_world_from_sensor=T @ frame.T_world_from_sensor,
        T_world_from_base=base,
        images=images,
    )


class _TimedSegmenter:
    """Wraps a segmenter and adds up the milliseconds of its ``predict`` calls."""

    def __init__(self, segmenter: object) -> None:
        self.segmenter, self.ms = segmenter, 0.0

    def predict(self, images: object, **kwargs: object) -> object:
        t = time.perf_counter()
        out = self.segmenter.predict(images, **kwargs)  # type: ignore[attr-defined]
        self.ms += (time.perf_counter() - t) * 1e3
        return out


class _MaskSegmenter:
    """Segmentations read from the frame's true masks (``classes="masks"``): confidence 1, and no
    class (-1) where the simulator knows none; each mask resized to its labelled image's size."""

    def __init__(self, images: Sequence[pio.CameraImage]) -> None:
        for ci in images:
            if ci.mask is None:
                raise InputError(
                    f"{ci.source or 'camera image'}: classes 'masks' needs the true mask of every image"
                )
        self.masks = [ci.mask for ci in images]

    def predict(self, images: Sequence[np.ndarray], **_: object) -> list[Segmentation]:
        out = []
        for mask, img in zip(self.masks, images, strict=True):
            h, w = img.shape[:2]
            if mask.shape != (h, w):
                mask = cv2.resize(mask, (w, h), interpolation=cv2.INTER_NEAREST)
            ids = np.asarray(mask, dtype=np.int16)
            out.append(Segmentation(ids, np.ones(ids.shape, dtype=np.float32)))
        return out


def _label_inputs(images: Sequence[pio.CameraImage], width_px: int | None) -> tuple[list, list]:
    """Images and their cameras for labelling; wider than ``width_px``: shrunk, camera scaled."""
    out_images, out_cameras = [], []
    for ci in images:
        img, cam = ci.image, ci.camera
        h, w = img.shape[:2]
        if width_px and w > width_px:
            nh = max(2, round(h * width_px / w))
            img = cv2.resize(img, (width_px, nh), interpolation=cv2.INTER_AREA)
            cam = cam.scaled(width_px, nh)
        out_images.append(img)
        out_cameras.append(cam)
    return out_images, out_cameras


def fuse_frames(
    analyser: TraversabilityAnalyser,
    frames: Iterable[pio.Frame],
    *,
    classes: str = "camera",
    segmenter: object | None = None,
    label_width_px: int | None = None,
    projection: ProjectionParams | None = None,
    frame_id: str | None = None,
    footprint_m: tuple[float, float] | None = None,
    register: RegistrationParams | None = None,
) -> Iterator[tuple[pio.Frame, ScanReport]]:
    """Fuse frames in order into ``analyser`` and label them; yield each frame with its report.

    Parameters
    ----------
    analyser : TraversabilityAnalyser
        The database the scans are fused into (new, or loaded from a saved map).
    frames : iterable of perception.io.Frame
        Scans in one world frame (z up, against gravity, for slopes to be true).
    classes : {"camera", "masks", "truth", "none"}
        ``camera``: the frames' camera images segmented by ``segmenter`` and voted onto the
        points; ``masks``: the images' true masks voted the same way (``CameraImage.mask``, a
        simulator's; what a perfect camera classifier gives); ``truth``: each frame's
        ``class_ids`` (a simulator's true class of every point, seen by a camera or not);
        ``none``: geometry only (images are ignored).
    segmenter : object with ``predict(images)``, optional
        Segments the camera images (:class:`perception.Segmenter` or one that wraps it); needed
        when a frame has images and ``classes`` is ``camera``.
    label_width_px : int, optional
        Images wider than this (px) are shrunk, their cameras scaled, before they are segmented.
    projection : ProjectionParams, optional
        Depth buffer and vote weights of the projection (default :class:`ProjectionParams`).
    frame_id : str, optional
        The world frame the database is in (a loaded map's); default that of the first frame.
    footprint_m : (2,) float, m, optional
        Length and width of the scanning vehicle for every frame, over the frames' own
        ``footprint_m``; None: each frame's, else the analysed vehicle's.
    register : RegistrationParams, optional
        Refine each scan's pose against the database before fusing it (once the database holds
        points); the yielded frame is the corrected one. None: the poses as given.

    Yields
    ------
    frame : perception.io.Frame
    report : ScanReport
        After the frame was fused and labelled.

    Raises
    ------
    InputError
        A frame in another world frame than the others (or the map), ``classes="truth"`` on a frame
        without ``class_ids``, ``classes="masks"`` on an image without a mask, camera images without
        a segmenter, and whatever reading a frame or
        :meth:`TraversabilityAnalyser.update` raises.
    """
    if classes not in CLASS_SOURCES:
        raise InputError(f"classes must be one of {', '.join(CLASS_SOURCES)}, got {classes!r}")
    timed = None if segmenter is None else _TimedSegmenter(segmenter)
    projection = projection if projection is not None else ProjectionParams()
    first = "the map" if frame_id is not None else "the first one"
    source = iter(frames)
    while True:
        t0 = time.perf_counter()
        if (frame := next(source, None)) is None:
            return
        read_ms = (time.perf_counter() - t0) * 1e3
        if frame_id is not None and frame.frame_id != frame_id:
            raise InputError(
                f"{frame.source}: scan is in frame {frame.frame_id!r} but {first} is in {frame_id!r}; "
                "give poses for every scan or for none"
            )
        frame_id = frame.frame_id
        registration, register_ms = None, 0.0
        if register is not None and len(analyser):
            t1 = time.perf_counter()
            # the map is cut around the sensor, or around the scan's middle where no pose placed it
            pts = np.asarray(frame.points)
            finite = pts[finite_rows(pts)]
            if len(finite):  # an empty scan (allow_empty) has nothing to match
                centre = frame.origin if frame.origin_known else np.median(finite, axis=0)
                near = analyser.points_near(centre, register.range_m)
                registration = register_scan(near, finite, centre, register)
                if registration.accepted:
                    frame = corrected_frame(frame, registration.correction)
            register_ms = (time.perf_counter() - t1) * 1e3
        ids = None
        if classes == "truth":
            if frame.class_ids is None:
                raise InputError(f"{frame.source}: classes 'truth' needs the true class of every point")
            ids = frame.class_ids
        result = analyser.update(
            frame.points,
            class_ids=ids,
            origin=frame.origin if frame.origin_known else None,
            base_pose=frame.T_world_from_base,
            footprint_m=footprint_m if footprint_m is not None else frame.footprint_m,
        )
        relabelled, seg_ms, label_ms, used = 0, 0.0, 0.0, ()
        if classes in ("camera", "masks") and frame.images:
            if classes == "camera" and timed is None:
                raise InputError(f"{frame.source}: camera images to label but no segmenter")
            labeller = timed if classes == "camera" else _MaskSegmenter(frame.images)
            before, t1 = (timed.ms if timed is not None else 0.0), time.perf_counter()
            imgs, cams = _label_inputs(frame.images, label_width_px)
            changed = apply_camera_labels(analyser, imgs, cams, segmenter=labeller, params=projection)
            relabelled = len(changed)
            seg_ms = timed.ms - before if labeller is timed else 0.0  # the network alone
            label_ms = (time.perf_counter() - t1) * 1e3
            used = tuple(ci.source for ci in frame.images)
        report = ScanReport(
            frame.source,
            frame.stamp_ns,
            frame.frame_id,
            result.stats,
            used,
            relabelled,
            read_ms,
            seg_ms,
            label_ms,
            registration,
            register_ms,
        )
        yield frame, report
