"""A map that persists: the whole state of a :class:`TraversabilityAnalyser` in one versioned NPZ.

``trav analyse --map MAP.npz`` loads a map, fuses more scans into it and saves it; fusing A and then
B through a saved map gives the same database, bit for bit, as fusing A and B in one run, because
the file holds everything the next update reads:

- ``store/<name>``: every per-row array of the database (:meth:`VoxelStore.rows`: the analysed
  fields, the keys, the state of the robustness stage, the drop rule, the ray evidence, the
  footprint fill, and the class votes once made); the sorted key index is rebuilt on load;
- ``state/<name>``: every other attribute of the analyser (the scan counter, the held-back count,
  the rows the last update flagged, the origin the drop rule last traced, ...), found generically, so
  that state added to the analyser is saved without a change here (``state_none`` lists the
  attributes that were None);
- ``vehicle`` (its TOML, :meth:`Vehicle.to_toml`), ``params`` (the :class:`AnalysisParams` as
  JSON), ``frame_id`` (the world frame of the points), ``local_origin_m`` (where that frame's zero
  lies in the input's coordinates, ``perception/_origin.py``), ``format`` and ``version``.

No pickle anywhere (``allow_pickle=False`` on load). The file is written atomically: a kill during
the save leaves the old map whole. Loading checks the format, the version and every array's dtype
and shape, and raises :class:`InputError` naming the problem.
"""

from __future__ import annotations

import json
import tomllib
import zipfile
from dataclasses import asdict, dataclass, fields
from pathlib import Path

import numpy as np

from ._analyser import TraversabilityAnalyser
from ._atomic import atomic_path
from ._errors import ConfigError, InputError
from ._params import AnalysisParams
from ._store import VoxelStore
from ._vehicle import vehicle_from_mapping

__all__ = ["MAP_FORMAT", "MAP_VERSION", "LoadedMap", "is_map_file", "load_map", "save_map", "write_map"]

#: ``format`` member of a map file.
MAP_FORMAT = "trav-stack/map"
#: Version of the layout; a map of another version is refused.
MAP_VERSION = 1
# Attributes saved in their own form (the store by rows, the vehicle as TOML, the params as JSON).
_OWN = ("vehicle", "params", "_store")


@dataclass(frozen=True)
class LoadedMap:
    """A map read by :func:`load_map`.

    Attributes
    ----------
    analyser : TraversabilityAnalyser
    frame_id : str
        The world frame of its points.
    local_origin_m : (3,) float64 ndarray, m
        Where that frame's zero lies in the input's coordinates (input = point + origin).
    """

    analyser: TraversabilityAnalyser
    frame_id: str
    local_origin_m: np.ndarray


def _state(analyser: TraversabilityAnalyser) -> tuple[dict[str, np.ndarray], list[str]]:
    """The analyser's attributes (but the store, vehicle and params) as arrays; names of the None ones."""
    arrays, none = {}, []
    for name, value in vars(analyser).items():
        if name in _OWN:
            continue
        if value is None:
            none.append(name)
        elif isinstance(value, np.ndarray | bool | int | float | np.generic):
            arrays[f"state/{name}"] = np.asarray(value)
        else:  # a new kind of state: teach this module to save it
            raise TypeError(f"cannot save analyser attribute {name!r} of type {type(value).__name__}")
    return arrays, none


def write_map(
    path: str | Path, analyser: TraversabilityAnalyser, *, frame_id: str, local_origin_m: np.ndarray | None
) -> None:
    """Write the map to ``path`` as it is (not atomically: :func:`save_map` is the atomic front)."""
    state, none = _state(analyser)
    origin = np.zeros(3) if local_origin_m is None else np.asarray(local_origin_m, dtype=np.float64)
    if origin.shape != (3,) or not np.isfinite(origin).all():
        raise InputError(f"map {path}: local_origin_m must be three finite numbers, got {local_origin_m!r}")
    arrays = {
        "format": np.str_(MAP_FORMAT),
        "version": np.int64(MAP_VERSION),
        "vehicle": np.str_(analyser.vehicle.to_toml()),
        "params": np.str_(json.dumps(asdict(analyser.params))),
        "frame_id": np.str_(frame_id),
        "local_origin_m": origin,
        "state_none": np.array(none, dtype=np.str_),
        **state,
        **{f"store/{k}": v for k, v in analyser._store.rows().items()},
    }
    with open(path, "wb") as fh:
        np.savez(fh, **arrays)


def save_map(
    path: str | Path,
    analyser: TraversabilityAnalyser,
    *,
    frame_id: str = "world",
    local_origin_m: np.ndarray | None = None,
) -> Path:
    """Write the analyser's whole state to ``path`` (``.npz``) atomically; returns the path.

    Raises
    ------
    InputError
        ``path`` does not end in ``.npz``.
    """
    path = Path(path)
    if path.suffix.lower() != ".npz":
        raise InputError(f"map {path}: use a .npz suffix")
    with atomic_path(path) as tmp:
        write_map(tmp, analyser, frame_id=frame_id, local_origin_m=local_origin_m)
    return path


def is_map_file(path: str | Path) -> bool:
    """True when ``path`` is an NPZ whose ``format`` member is :data:`MAP_FORMAT`."""
    try:
        with np.load(path, allow_pickle=False) as z:
            return "format" in z.files and str(z["format"]) == MAP_FORMAT
    except (OSError, ValueError, EOFError, zipfile.BadZipFile):
        return False


def _params(text: str, where: str) -> AnalysisParams:
    try:
        data = json.loads(text)
    except json.JSONDecodeError as exc:
        raise InputError(f"{where}: 'params' is not JSON ({exc})") from None
    known = {f.name for f in fields(AnalysisParams)}
    if not isinstance(data, dict) or set(data) != known:
        got = set(data) if isinstance(data, dict) else set()
        odd = sorted(got - known) or sorted(known - got)
        raise InputError(
            f"{where}: analysis parameter '{odd[0] if odd else '?'}' is "
            f"{'unknown' if set(got) - known else 'missing'} (a map of another version of trav-stack?)"
        )
    try:
        return AnalysisParams(**data).validate()
    except ConfigError as exc:
        raise InputError(f"{where}: {exc}") from None


def _restore_state(
    analyser: TraversabilityAnalyser, saved: dict[str, np.ndarray], none: set[str], where: str
) -> None:
    """Set the analyser's attributes from the file, each checked against a fresh analyser's."""
    fresh = {k: v for k, v in vars(analyser).items() if k not in _OWN}
    extra = sorted((set(saved) | none) - set(fresh))
    lacking = sorted(set(fresh) - set(saved) - none)
    if extra or lacking:
        what = f"unknown state '{extra[0]}'" if extra else f"no state '{lacking[0]}'"
        raise InputError(f"{where}: {what} (a map of another version of trav-stack?)")
    for name, like in fresh.items():
        if name in none:
            setattr(analyser, name, None)
            continue
        arr = saved[name]
        if isinstance(like, bool | int | float):
            kinds = {bool: "b", int: "iu", float: "fiu"}[type(like)]
            if arr.ndim != 0 or arr.dtype.kind not in kinds:
                raise InputError(
                    f"{where}: state '{name}' must be one {type(like).__name__}, got {arr.dtype} {arr.shape}"
                )
            setattr(analyser, name, type(like)(arr.item()))
        elif isinstance(like, np.ndarray) and (arr.dtype != like.dtype or arr.ndim != like.ndim):
            raise InputError(
                f"{where}: state '{name}' is {arr.dtype} with {arr.ndim} axes, expected {like.dtype} with {like.ndim}"
            )
        elif arr.dtype.kind not in "biuf":
            raise InputError(f"{where}: state '{name}' must be numeric, got {arr.dtype}")
        else:
            setattr(analyser, name, arr)


def load_map(path: str | Path) -> LoadedMap:
    """Read a map written by :func:`save_map`.

    Raises
    ------
    InputError
        The file is missing, not an NPZ, an analysed cloud rather than a map, of another format
        version, or has a missing, unknown or malformed member (named).
    """
    path = Path(path)
    where = f"map {path}"
    if not path.is_file():
        raise InputError(f"{where} does not exist")
    try:
        with np.load(path, allow_pickle=False) as z:
            members = {k: z[k] for k in z.files}
    except (OSError, ValueError, EOFError, zipfile.BadZipFile) as exc:
        raise InputError(f"{where}: not a map (unreadable NPZ: {exc})") from None
    if "format" not in members:
        if "cost" in members and "resolution" in members:
            kind = "a cost grid (trav costmap's output), not a map"
        elif "traversability" in members:
            kind = "an analysed cloud (a snapshot, not a map)"
        else:
            kind = "not a map"
        raise InputError(f"{where}: {kind}; maps are written by trav analyse --map")
    if str(members["format"]) != MAP_FORMAT:
        raise InputError(f"{where}: format {str(members['format'])!r} is not {MAP_FORMAT!r}")
    version = members.get("version")
    if version is None or version.ndim != 0 or version.dtype.kind not in "iu" or int(version) != MAP_VERSION:
        raise InputError(f"{where}: version {version!r} is not {MAP_VERSION} (written by another trav-stack)")
    for key in ("vehicle", "params", "frame_id", "local_origin_m", "state_none"):
        if key not in members:
            raise InputError(f"{where}: no '{key}' member")
    z = members
    vehicle_text = _scalar_text(z["vehicle"], "vehicle", where)
    try:
        vehicle = vehicle_from_mapping(tomllib.loads(vehicle_text), source=f"{where}, vehicle")
    except (tomllib.TOMLDecodeError, ConfigError) as exc:
        raise InputError(f"{where}: bad vehicle ({exc})") from None
    params = _params(_scalar_text(z["params"], "params", where), where)
    frame_id = _scalar_text(z["frame_id"], "frame_id", where)
    local = z["local_origin_m"]
    if local.shape != (3,) or local.dtype != np.float64 or not np.isfinite(local).all():
        raise InputError(
            f"{where}: 'local_origin_m' must be three finite float64, got {local.dtype} {local.shape}"
        )
    none_arr = z["state_none"]
    if none_arr.ndim != 1 or (len(none_arr) and none_arr.dtype.kind != "U"):
        raise InputError(f"{where}: 'state_none' must be a list of names")
    analyser = TraversabilityAnalyser(vehicle, params)
    rows = {k[len("store/") :]: v for k, v in z.items() if k.startswith("store/")}
    analyser._store = VoxelStore.from_rows(rows, where=where)
    saved = {k[len("state/") :]: v for k, v in z.items() if k.startswith("state/")}
    _restore_state(analyser, saved, {str(s) for s in none_arr}, where)
    return LoadedMap(analyser, frame_id, local)


def _scalar_text(arr: np.ndarray, key: str, where: str) -> str:
    if arr.ndim != 0 or arr.dtype.kind != "U":
        raise InputError(f"{where}: '{key}' must be a text, got {arr.dtype} {arr.shape}")
    return str(arr)
