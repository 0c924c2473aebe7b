"""The core of ``trav analyse``: frames in, one analysed cloud (and optionally a map) out.

:func:`analyse_frames` runs the scan loop (:func:`perception.fuse_frames`: each
:class:`perception.io.Frame` fused into a :class:`TraversabilityAnalyser`, its camera images
segmented and their classes voted onto the database) into a new analyser or one loaded from a map
(``map_path``, ``perception/_mapfile.py``). The cloud, the stats JSON and the map are written
atomically after the last scan: a failure anywhere writes nothing (an existing output or map stays
as it was). :func:`perception.analyse_files` and :func:`perception.analyse_bag` make the frames.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterable, Iterator, Sequence
from dataclasses import dataclass, field, fields, replace
from pathlib import Path

import numpy as np

from . import io as pio
from ._analyser import TraversabilityAnalyser
from ._atomic import atomic_paths, write_json_atomic
from ._cloud import AnalysedCloud, save_analysed
from ._errors import ConfigError, InputError
from ._labels import ProjectionParams
from ._mapfile import load_map, write_map
from ._origin import parse_origin, resolve_origin, shift_frame
from ._params import AnalysisParams
from ._pipeline import ScanReport, fuse_frames
from ._register import RegistrationParams
from ._vehicle import Vehicle, load_vehicle

__all__ = ["OUTPUT_SUFFIXES", "AnalyseOptions", "analyse_frames", "check_suffixes", "segmenter_for"]

#: Suffixes of the analysed-cloud files the functions write.
OUTPUT_SUFFIXES = (".npz", ".ply")


@dataclass(frozen=True)
class AnalyseOptions:
    """Matching and labelling settings of :func:`analyse_files`, :func:`analyse_bag`, :func:`analyse_frames`.

    Attributes
    ----------
    pose_tolerance_s : float
        A scan stamp up to this far outside the poses takes the end pose, s.
    pose_max_gap_s : float or None
        Largest gap between the poses around a stamp, s; None: 5 s for a pose CSV, 1 s for a bag.
    image_tolerance_s : float
        Largest stamp difference between an image and its scan, s.
    label_width_px : int or None
        Images wider than this (px) are shrunk, their cameras scaled, before they are segmented and
        projected; None: full size (the same votes on monoforce, ~3x the time: docs/real-data.md).
    threads : int
        onnxruntime threads of the default segmenter.
    projection : ProjectionParams
        Depth buffer and vote weights of :func:`perception.project_labels`.
    allow_empty : bool
        Take scans without a finite point (else such a scan is an :class:`InputError`, "no finite
        points": an empty or all-NaN file is almost always a broken recording).
    register : RegistrationParams or None
        Refine each scan's pose against the database before it is fused (point-to-plane ICP,
        :func:`perception.register_scan`; ``--register``); None: the poses as given.
    """

    pose_tolerance_s: float = 0.1
    pose_max_gap_s: float | None = None
    image_tolerance_s: float = 0.05
    label_width_px: int | None = 640
    threads: int = 2
    projection: ProjectionParams = field(default_factory=ProjectionParams)
    allow_empty: bool = False
    register: RegistrationParams | None = None

    def validate(self) -> AnalyseOptions:
        """Check every field and return ``self``; :class:`ConfigError` names a bad one."""
        for name, v in (
            ("pose_tolerance_s", self.pose_tolerance_s),
            ("image_tolerance_s", self.image_tolerance_s),
            ("pose_max_gap_s", 0.0 if self.pose_max_gap_s is None else self.pose_max_gap_s),
        ):
            if not (isinstance(v, int | float) and math.isfinite(v) and v >= 0):
                raise ConfigError(f"AnalyseOptions.{name} must be a finite number >= 0, got {v!r}")
        for name, v, low in (("label_width_px", self.label_width_px or 2, 2), ("threads", self.threads, 1)):
            if not (isinstance(v, int) and v >= low):
                raise ConfigError(f"AnalyseOptions.{name} must be an integer >= {low}, got {v!r}")
        self.projection.validate()
        if self.register is not None:
            if not isinstance(self.register, RegistrationParams):
                raise ConfigError(
                    f"AnalyseOptions.register must be RegistrationParams or None, got {self.register!r}"
                )
            self.register.validate()
        return self


def check_suffixes(out: str | Path, stats_path: str | Path | None, map_path: str | Path | None) -> Path:
    """The output path, once the suffixes of the output, the stats and the map are right (InputError)."""
    out = Path(out)
    if out.suffix.lower() not in OUTPUT_SUFFIXES:
        raise InputError(f"output {out}: unsupported suffix {out.suffix!r}; use .npz or .ply")
    if stats_path is not None and Path(stats_path).suffix.lower() != ".json":
        raise InputError(f"stats file {stats_path}: use a .json suffix")
    if map_path is not None:
        if Path(map_path).suffix.lower() != ".npz":
            raise InputError(f"map {map_path}: use a .npz suffix")
        if Path(map_path).resolve() == out.resolve():
            raise InputError(
                f"map {map_path} and output {out} are one file: the map keeps the whole state, "
                "the output a snapshot; give two names"
            )
    return out


def segmenter_for(wanted: bool, model: str | Path | None, threads: int) -> object | None:
    """The segmentation model (the shipped one unless ``model``) when images are to be labelled,
    loaded up front."""
    if not wanted and model is not None:
        raise InputError(f"model {model} was given but no camera images to segment")
    from ._segmentation import Segmenter  # onnxruntime is imported when one is made

    return Segmenter(model, threads=threads) if wanted else None


class _LazySegmenter:
    """The segmentation model (the shipped one unless ``model``), loaded when the first image is
    segmented."""

    def __init__(self, model: str | Path | None, threads: int) -> None:
        self.model, self.threads, self.inner = model, threads, None

    def predict(self, images: object, **kwargs: object) -> object:
        if self.inner is None:
            self.inner = segmenter_for(True, self.model, self.threads)
        return self.inner.predict(images, **kwargs)  # type: ignore[attr-defined]


def _differences(a: object, b: object) -> list[str]:
    """``name=value`` of the fields of ``b`` (a dataclass like ``a``) that differ from ``a``'s."""
    return [f"{f.name}={getattr(b, f.name)!r}" for f in fields(a) if getattr(a, f.name) != getattr(b, f.name)]


def _open_analyser(
    vehicle: Vehicle | str, params: AnalysisParams | None, voxel_m: float | None, map_path: Path | None
) -> tuple[TraversabilityAnalyser, str | None, np.ndarray | None]:
    """The analyser to fuse into: the map's when ``map_path`` exists (checked against the vehicle and
    the parameters asked for), else a new one; the world frame of its points and their local origin
    (None, None: a new one)."""
    veh = load_vehicle(vehicle)
    asked = params if params is not None else AnalysisParams()
    if voxel_m is not None:
        asked = replace(asked, voxel_m=voxel_m)
    if map_path is None or not map_path.exists():
        return TraversabilityAnalyser(veh, asked), None, None
    saved = load_map(map_path)
    ana = saved.analyser
    if ana.vehicle != veh:
        diff = _differences(ana.vehicle, veh) if ana.vehicle.name == veh.name else [f"name={veh.name!r}"]
        raise InputError(
            f"map {map_path} was made for vehicle {ana.vehicle.name!r}; the vehicle given differs "
            f"({', '.join(diff)}): a map holds one vehicle's analysis"
        )
    if (params is not None or voxel_m is not None) and asked != ana.params:
        raise InputError(
            f"map {map_path} was made with other analysis parameters than those given "
            f"({', '.join(_differences(ana.params, asked))}); leave them out to use the map's"
        )
    return ana, saved.frame_id, saved.local_origin_m


def _map_origin(spec: str | Sequence[float] | None, saved: np.ndarray, map_path: Path) -> np.ndarray:
    """The map's local origin, unless ``spec`` asks for another one (an error)."""
    parsed = parse_origin(spec) if isinstance(spec, str) else spec
    if parsed == "auto":
        return saved
    wanted = resolve_origin(parsed, np.zeros((0, 3)))
    if not np.array_equal(wanted, saved):
        raise InputError(
            f"map {map_path} has the local origin {saved.tolist()} m; the origin given is "
            f"{wanted.tolist()} m (leave it out, or auto, to use the map's)"
        )
    return saved


class _Prepared:
    """The frames checked (no empty scan unless allowed) and moved to the local origin, which is
    resolved from the first frame unless known (a map's)."""

    def __init__(
        self, frames: Iterable[pio.Frame], spec: object, local: np.ndarray | None, allow_empty: bool
    ):
        self.frames, self.spec, self.local, self.allow_empty = frames, spec, local, allow_empty

    def __iter__(self) -> Iterator[pio.Frame]:
        for frame in self.frames:
            if not self.allow_empty and not np.isfinite(frame.points).all(axis=1).any():
                raise InputError(
                    f"{frame.source}: no finite points (an empty scan; allow_empty / --allow-empty takes it)"
                )
            if self.local is None:
                self.local = resolve_origin(self.spec, frame.points)
            yield shift_frame(frame, self.local)


def analyse_frames(
    frames: Iterable[pio.Frame],
    vehicle: Vehicle | str,
    out: str | Path,
    *,
    params: AnalysisParams | None = None,
    voxel_m: float | None = None,
    map_path: str | Path | None = None,
    stats_path: str | Path | None = None,
    segmenter: object | None = None,
    model: str | Path | None = None,
    options: AnalyseOptions | None = None,
    on_scan: Callable[[ScanReport], None] | None = None,
    origin: str | Sequence[float] | None = "auto",
) -> AnalysedCloud:
    """Fuse frames in order into one analysed cloud, label it from their images, and write it.

    Parameters
    ----------
    frames : iterable of perception.io.Frame
        Scans in one world frame (z up, against gravity, for slopes to be true), each with the
        camera images (possibly none) whose cameras map that frame.
    vehicle : Vehicle or str
        A vehicle, a preset name or a vehicle TOML path.
    out : path
        ``.npz`` or ``.ply`` (:func:`perception.save_analysed`); its ``frame_id`` is the frames'.
    params : AnalysisParams, optional
        Analysis settings (default :class:`AnalysisParams`; a map's own when ``map_path`` exists).
    voxel_m : float, optional
        Voxel edge, m: replaces ``params.voxel_m`` when given.
    map_path : path, optional
        A map NPZ (:meth:`TraversabilityAnalyser.save`): when it exists the frames are fused into
        it (its vehicle and world frame must be these; ``params`` and ``voxel_m``, when given, must
        be its own), and the map is saved again with the frames fused.
    stats_path : path, optional
        A JSON list of :meth:`ScanReport.to_dict`, one per scan.
    segmenter, model : Segmenter, path, optional
        Segments the images; default one made at the first image from ``model`` (default: shipped).
    options : AnalyseOptions, optional
    on_scan : callable, optional
        Called with each :class:`ScanReport` (progress output).
    origin : "auto", "none" or (3,) float, m
        The local origin subtracted (float64) from every frame before the analysis and recorded as
        the cloud's ``local_origin_m`` (``perception._origin``): ``auto`` moves an axis whose median
        over the first scan lies beyond 1 km (a UTM tile) by that median rounded to 100 m. A map
        keeps its own (another one given is an error).

    Returns
    -------
    AnalysedCloud
        The cloud that was written.

    Raises
    ------
    InputError, ConfigError, ModelError
        A bad output suffix, vehicle, option or model; no frames; an empty scan (unless
        ``options.allow_empty``); frames in different world frames (or in another than the map's);
        a map of another vehicle, other parameters or another origin; whatever
        reading a frame raises (broken file, missing topic, uncovered stamp). Nothing is written
        then.
    """
    out = check_suffixes(out, stats_path, map_path)
    opts = (options if options is not None else AnalyseOptions()).validate()
    if origin is not None and not (isinstance(origin, str) and parse_origin(origin) == "auto"):
        resolve_origin(origin, np.zeros((0, 3)))  # checked before the first scan is read
    mp = Path(map_path) if map_path is not None else None
    analyser, frame_id, local = _open_analyser(vehicle, params, voxel_m, mp)
    if local is not None:
        local = _map_origin(origin, local, mp)
    prepared = _Prepared(frames, origin, local, opts.allow_empty)
    seg = segmenter if segmenter is not None else _LazySegmenter(model, opts.threads)
    reports: list[dict[str, object]] = []
    fused = fuse_frames(
        analyser,
        prepared,
        classes="camera",
        segmenter=seg,
        label_width_px=opts.label_width_px,
        projection=opts.projection,
        frame_id=frame_id,
        register=opts.register,
    )
    for frame, report in fused:
        frame_id = frame.frame_id
        reports.append(report.to_dict())
        if on_scan is not None:
            on_scan(report)
    if not reports:
        raise InputError("no scans to analyse")
    cloud = replace(analyser.cloud, frame_id=frame_id, local_origin_m=prepared.local)
    # the files appear together or not at all (each is written aside first, then all are moved)
    extra = [p for p in (stats_path, mp) if p is not None]
    with atomic_paths(out, *extra) as tmps:
        save_analysed(tmps[0], cloud)
        if stats_path:
            write_json_atomic(tmps[1], reports)
        if mp is not None:
            write_map(tmps[-1], analyser, frame_id=frame_id, local_origin_m=prepared.local)
    return cloud
