"""``analyse_files``: the function behind ``trav analyse`` (clouds in, one analysed cloud file out)."""

from __future__ import annotations

from collections.abc import Callable, Sequence
from pathlib import Path

from ._analyser import TraversabilityAnalyser
from ._atomic import write_json_atomic
from ._cloud import AnalysedCloud, save_analysed
from ._errors import InputError
from ._params import AnalysisParams
from ._results import ScanStats
from ._vehicle import Vehicle, load_vehicle
from .io import read_cloud

__all__ = ["OUTPUT_SUFFIXES", "analyse_files"]

#: Suffixes of the analysed-cloud files :func:`analyse_files` writes.
OUTPUT_SUFFIXES = (".npz", ".ply")


def analyse_files(
    clouds: Sequence[str | Path],
    vehicle: Vehicle | str,
    out: str | Path,
    *,
    voxel_m: float = 0.1,
    stats_path: str | Path | None = None,
    on_scan: Callable[[int, Path, ScanStats], None] | None = None,
) -> AnalysedCloud:
    """Fuse cloud files in order into one analysed cloud and write it.

    Parameters
    ----------
    clouds : sequence of path
        Scans in the world frame (z up), fused in the order given; any format of
        :func:`perception.io.read_cloud`.
    vehicle : Vehicle or str
        A vehicle, a preset name or a vehicle TOML path.
    out : path
        Output file, ``.npz`` or ``.ply`` (see :func:`perception.save_analysed`); written atomically.
    voxel_m : float
        Voxel edge, m.
    stats_path : path, optional
        JSON file with one :meth:`ScanStats.to_dict` entry per scan, written atomically.
    on_scan : callable, optional
        Called as ``on_scan(i, path, stats)`` after each scan (progress output).

    Returns
    -------
    AnalysedCloud
        The analysed cloud that was written.

    Raises
    ------
    InputError
        No clouds, an unsupported output suffix, a missing or unreadable cloud.
    ConfigError
        A bad vehicle or voxel size.
    """
    paths = [Path(c) for c in clouds]
    if not paths:
        raise InputError("no cloud files given")
    out = Path(out)
    if out.suffix.lower() not in OUTPUT_SUFFIXES:
        raise InputError(f"output {out}: unsupported suffix {out.suffix!r}; use .npz or .ply")
    if stats_path is not None and Path(stats_path).suffix.lower() != ".json":
        raise InputError(f"stats file {stats_path}: use a .json suffix")
    for p in paths:  # fail before any work on a missing file
        if not p.is_file():
            raise InputError(f"cloud {p} does not exist")
    analyser = TraversabilityAnalyser(load_vehicle(vehicle), AnalysisParams(voxel_m=voxel_m))
    stats: list[dict[str, object]] = []
    for i, path in enumerate(paths):
        result = analyser.update(read_cloud(path))
        entry = {"file": str(path), **result.stats.to_dict()}
        stats.append(entry)
        if on_scan is not None:
            on_scan(i, path, result.stats)
    cloud = analyser.cloud
    save_analysed(out, cloud)
    if stats_path is not None:
        write_json_atomic(stats_path, stats)
    return cloud
