"""The analysed cloud: the per-point result of the traversability analysis, and its files.

One row per voxel of the persistent database (the mean point of the voxel's latest measurement).
Written as NPZ (arrays by field name, ``xyz`` as (N, 3)) or as binary PLY (the same fields as
per-vertex properties; bools as uchar, small ints as int, readable by Open3D and CloudCompare), whose
vertices are also coloured for viewers: ``red``/``green``/``blue`` by T (red lethal, yellow, green
perfect, grey unknown) and, when any point has a class, ``class_red``/``class_green``/``class_blue`` in
RUGD's colours. The metadata (voxel size, vehicle, frame, local origin) is a header comment.
"""

from __future__ import annotations

from dataclasses import dataclass, field, fields
from pathlib import Path

import numpy as np

from ._atomic import atomic_path
from ._cloud_check import check_analysed_arrays, check_voxel
from ._colors import class_colors, traversability_colors
from ._errors import InputError

__all__ = ["FIELDS", "AnalysedCloud", "load_analysed", "save_analysed"]

#: Field name -> (dtype, meaning). Order is the file order.
FIELDS: dict[str, tuple[np.dtype, str]] = {
    "xyz": (np.dtype(np.float64), "(N, 3) mean point of the voxel, m, world frame (z up)"),
    "traversability": (
        np.dtype(np.float32),
        "T in [0, 1] (Eq. 2, corrected); NaN where not assessed (not surface)",
    ),
    "slope_deg": (
        np.dtype(np.float32),
        "surface inclination against the vertical, degrees; NaN where not computed",
    ),
    "roughness": (
        np.dtype(np.float32),
        "sqrt of the smallest PCA eigenvalue, m (RMS distance to the local plane)",
    ),
    "slope_radius_m": (
        np.dtype(np.float32),
        "radius of the PCA disc that decided the slope, m (wider: sparser data); NaN where none found a "
        "plane or the slope was not evaluated (a step decided)",
    ),
    "step_m": (
        np.dtype(np.float32),
        "step height read across an edge through this column, m; 0 where no edge",
    ),
    "vegetation_m": (
        np.dtype(np.float32),
        "height of permeable vegetation above the supporting ground of the point's column, m; 0 none; "
        "NaN where not assessed",
    ),
    "ground_m": (
        np.dtype(np.float32),
        "height (z) of the supporting ground of the point's column, m, world frame; NaN where not assessed",
    ),
    "layer": (
        np.dtype(np.int8),
        "layer of Eq. 1 in the voxel column: 1 principal, 2.. above a gap > height_max; "
        "0 not analysed (held back: no scan confirmed it; or cleared: later rays passed through it)",
    ),
    "surface": (np.dtype(np.bool_), "True for the driving surface (assessed); False for overhead points"),
    "gap_m": (np.dtype(np.float32), "free height of the column above the ground surface, m; NaN where none"),
    "class_id": (np.dtype(np.int16), "RUGD class id, -1 unknown"),
    "updated": (np.dtype(np.bool_), "Point-Update-State of the last update: True if (re)analysed"),
    "last_seen": (np.dtype(np.int32), "index of the last scan that measured this voxel"),
}


# Fields newer than the first file format: optional in the constructor, and files written before
# them read as NaN (not assessed).
_OPTIONAL = ("slope_radius_m", "vegetation_m", "ground_m")


@dataclass(frozen=True)
class AnalysedCloud:
    """A snapshot of the analysed cloud. Arrays are (N,) unless noted; see :data:`FIELDS`.

    Attributes
    ----------
    voxel_m : float
        Voxel edge length of the database, m.
    vehicle : str
        Name of the vehicle the analysis was made for.
    vehicle_params : str
        That vehicle's fields the analysis reads (:meth:`perception.Vehicle.analysis_params`; empty
        in clouds written before 2026-12-24): a cost grid is built only for a vehicle with the same.
    frame_id : str
        Frame of ``xyz`` (z must point up, against gravity).
    local_origin_m : (3,) float64 ndarray, m
        Where this frame's zero lies in the input's coordinates: input = ``xyz + local_origin_m``. A
        geo-referenced input (UTM) is analysed near zero, in float64 read and shifted once
        (``trav analyse --origin``); zeros when the input was used as it was.
    """

    xyz: np.ndarray
    traversability: np.ndarray
    slope_deg: np.ndarray
    roughness: np.ndarray
    step_m: np.ndarray
    layer: np.ndarray
    surface: np.ndarray
    gap_m: np.ndarray
    class_id: np.ndarray
    updated: np.ndarray
    last_seen: np.ndarray
    slope_radius_m: np.ndarray | None = None  # optional: NaN (not assessed) when omitted
    vegetation_m: np.ndarray | None = None  # optional: NaN (not assessed) when omitted
    ground_m: np.ndarray | None = None  # optional: NaN (not assessed) when omitted
    voxel_m: float = 0.1
    vehicle: str = ""
    vehicle_params: str = ""
    frame_id: str = "world"
    local_origin_m: np.ndarray = field(default_factory=lambda: np.zeros(3))

    def __post_init__(self) -> None:
        origin = np.asarray(self.local_origin_m, dtype=np.float64).reshape(-1)
        if origin.shape != (3,) or not np.all(np.isfinite(origin)):
            raise InputError(
                f"analysed cloud local_origin_m must be 3 finite numbers, got {self.local_origin_m!r}"
            )
        object.__setattr__(self, "local_origin_m", origin)
        n = None
        for name in _OPTIONAL:
            if getattr(self, name) is None:
                object.__setattr__(
                    self, name, np.full(len(np.asarray(self.xyz).reshape(-1, 3)), np.nan, np.float32)
                )
        for name, (dtype, _) in FIELDS.items():
            arr = np.asarray(getattr(self, name))
            if arr.dtype != dtype:
                arr = arr.astype(dtype)
            expected_ndim = 2 if name == "xyz" else 1
            if arr.ndim != expected_ndim or (name == "xyz" and arr.shape[1] != 3):
                raise InputError(
                    f"analysed cloud field '{name}' has shape {arr.shape}, expected "
                    f"{'(N, 3)' if name == 'xyz' else '(N,)'}"
                )
            if n is None:
                n = len(arr)
            elif len(arr) != n:
                raise InputError(f"analysed cloud field '{name}' has {len(arr)} rows, 'xyz' has {n}")
            object.__setattr__(self, name, arr)

    def __len__(self) -> int:
        return len(self.xyz)

    @classmethod
    def empty(cls, *, voxel_m: float = 0.1, vehicle: str = "", frame_id: str = "world") -> AnalysedCloud:
        """A cloud with no points."""
        arrays = {k: np.zeros((0, 3) if k == "xyz" else (0,), dtype=d) for k, (d, _) in FIELDS.items()}
        return cls(**arrays, voxel_m=voxel_m, vehicle=vehicle, frame_id=frame_id)

    def arrays(self) -> dict[str, np.ndarray]:
        """The per-point arrays by field name."""
        return {k: getattr(self, k) for k in FIELDS}

    def select(self, mask_or_index: np.ndarray) -> AnalysedCloud:
        """A new cloud with the rows chosen by a boolean mask or an index array."""
        return AnalysedCloud(
            **{k: v[mask_or_index] for k, v in self.arrays().items()},
            voxel_m=self.voxel_m,
            vehicle=self.vehicle,
            vehicle_params=self.vehicle_params,
            frame_id=self.frame_id,
            local_origin_m=self.local_origin_m,
        )


_META = [f.name for f in fields(AnalysedCloud) if f.name not in FIELDS]


def _fill_optional(arrays: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
    n = len(arrays["xyz"])
    for k in _OPTIONAL:
        if k not in arrays:
            arrays[k] = np.full(n, np.nan, dtype=FIELDS[k][0])
    return arrays


def save_analysed(path: str | Path, cloud: AnalysedCloud) -> Path:
    """Write ``cloud`` to ``path`` (``.npz`` or ``.ply``) atomically; returns the path."""
    path = Path(path)
    suffix = path.suffix.lower()
    if suffix not in (".npz", ".ply"):
        raise InputError(f"output {path}: unsupported suffix {path.suffix!r}; use .npz or .ply")
    with atomic_path(path) as tmp:
        if suffix == ".npz":
            meta = {k: np.asarray(getattr(cloud, k)) for k in _META}
            with open(tmp, "wb") as fh:
                np.savez_compressed(fh, **cloud.arrays(), **meta)
        else:
            _write_ply(tmp, cloud)
    return path


def _ply_dtype(dtype: np.dtype) -> np.dtype:
    if dtype == np.bool_:
        return np.dtype(np.uint8)
    if dtype in (np.int8, np.int16):
        return np.dtype(np.int32)
    return dtype


def _write_ply(path: Path, cloud: AnalysedCloud) -> None:
    import open3d as o3d

    pc = o3d.t.geometry.PointCloud()
    pc.point.positions = o3d.core.Tensor(np.ascontiguousarray(cloud.xyz))
    for name, arr in cloud.arrays().items():
        if name != "xyz":
            col = np.ascontiguousarray(arr.astype(_ply_dtype(arr.dtype)).reshape(-1, 1))
            setattr(pc.point, name, o3d.core.Tensor(col))
    # viewers (Open3D's legacy reader, CloudCompare, MeshLab) show red/green/blue as the colour
    pc.point.colors = o3d.core.Tensor(traversability_colors(cloud.traversability))
    if np.any(cloud.class_id >= 0):
        rgb = class_colors(cloud.class_id)
        for k, channel in enumerate(("class_red", "class_green", "class_blue")):
            setattr(pc.point, channel, o3d.core.Tensor(np.ascontiguousarray(rgb[:, k : k + 1])))
    if not o3d.t.io.write_point_cloud(str(path), pc, write_ascii=False, compressed=False):
        raise InputError(f"could not write PLY {path}")
    # Open3D writes no metadata: it goes into a header comment (repr: floats read back exactly).
    data = path.read_bytes()
    head = b"comment Created by Open3D\n"
    origin = ",".join(repr(float(v)) for v in cloud.local_origin_m)
    meta = (
        f"comment trav-stack voxel_m={cloud.voxel_m} vehicle={cloud.vehicle} frame_id={cloud.frame_id} "
        f"local_origin_m={origin}\n"
    )
    if cloud.vehicle_params:  # its own line: about 700 characters with the ground table
        meta += f"comment trav-stack vehicle_params={cloud.vehicle_params}\n"
    path.write_bytes(data.replace(head, head + meta.encode(), 1))


def load_analysed(path: str | Path) -> AnalysedCloud:
    """Read an analysed cloud written by :func:`save_analysed` (NPZ or PLY).

    Raises
    ------
    InputError
        When the file is missing, unreadable or lacks a field, or a field holds what an analysed
        cloud cannot (:func:`perception._cloud_check.check_analysed_arrays`: T outside [0, 1],
        negative free heights, unknown class ids or layers, NaN points).
    """
    path = Path(path)
    if not path.is_file():
        raise InputError(f"analysed cloud {path} does not exist")
    suffix = path.suffix.lower()
    if suffix == ".npz":
        arrays, meta = _read_npz(path)
    elif suffix == ".ply":
        arrays, meta = _read_ply(path)
    else:
        raise InputError(f"analysed cloud {path}: unsupported suffix {path.suffix!r}; use .npz or .ply")
    where = f"analysed cloud {path}"
    checked = check_analysed_arrays(arrays, FIELDS, where)
    lengths = {k: len(v) for k, v in checked.items()}
    if len(set(lengths.values())) > 1:
        raise InputError(
            f"{where}: fields of different lengths ({', '.join(f'{k} {n}' for k, n in lengths.items())})"
        )
    kw: dict[str, object] = {}
    for key, value in meta.items():
        if key == "voxel_m":
            kw[key] = check_voxel(value, where)
        elif key == "local_origin_m":
            v = np.asarray(value)
            if v.dtype.kind not in "iuf" or v.shape != (3,) or not np.isfinite(v).all():
                raise InputError(f"{where}: 'local_origin_m' must be three finite numbers, got {value!r}")
            kw[key] = v.astype(np.float64)
        else:
            v = np.asarray(value)
            if v.shape != () or v.dtype.kind not in "US":
                raise InputError(f"{where}: '{key}' must be a string, got {value!r}")
            kw[key] = str(v)
    return AnalysedCloud(**checked, **kw)  # type: ignore[arg-type]


def _read_npz(path: Path) -> tuple[dict[str, np.ndarray], dict[str, object]]:
    from .io._npy import read_npz

    names, arrays = read_npz(path, what="analysed cloud", members=[*FIELDS, *_META])
    missing = [k for k in FIELDS if k not in names and k not in _OPTIONAL]
    if missing:
        raise InputError(f"{path}: not an analysed cloud, missing field(s) {', '.join(missing)}")
    fields_ = _fill_optional({k: arrays[k] for k in FIELDS if k in arrays})
    return fields_, {k: arrays[k] for k in _META if k in arrays}


def _read_ply(path: Path) -> tuple[dict[str, np.ndarray], dict[str, object]]:
    from .io._plypcd import read_ply_fields

    cols = read_ply_fields(path)  # the header checked against the data (open3d is silent on damage)
    missing = [k for k in FIELDS if k != "xyz" and k not in cols and k not in _OPTIONAL]
    if missing:
        raise InputError(f"{path}: not an analysed cloud, missing field(s) {', '.join(missing)}")
    arrays = _fill_optional({k: cols[k] for k in FIELDS if k in cols})
    meta: dict[str, object] = {}
    with open(path, "rb") as fh:
        head = fh.read(65536)
    for line in head.decode("latin-1").splitlines():
        if line.strip() == "end_header":  # the header ends only there (a comment may mention it)
            break
        if line.startswith("comment trav-stack "):
            for item in line.split()[2:]:
                key, _, value = item.partition("=")
                if key == "voxel_m":
                    try:
                        meta[key] = float(value)
                    except ValueError:
                        raise InputError(
                            f"{path}: 'voxel_m' in the header must be a number, got {value!r}"
                        ) from None
                elif key == "local_origin_m":
                    try:
                        meta[key] = np.array([float(v) for v in value.split(",")])
                    except ValueError:
                        raise InputError(
                            f"{path}: 'local_origin_m' in the header must be three numbers, got {value!r}"
                        ) from None
                elif key in ("vehicle", "vehicle_params", "frame_id"):
                    meta[key] = value
    return arrays, meta
