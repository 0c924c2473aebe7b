"""The cost grid: named 2-D layers on one square-cell geometry (in the spirit of grid_map).

Geometry, written once here: cell (i, j) -- row i along y, column j along x -- covers
``x in [origin_x + j*res, origin_x + (j+1)*res)`` and ``y in [origin_y + i*res, origin_y + (i+1)*res)``.

File contract (NPZ): ``origin`` (2,) float64 m, ``resolution`` () float64 m, one (H, W) array per
layer under its name, ``vehicle``, ``cost_rule``, ``frame_id`` and ``vehicle_toml`` (the whole vehicle
the costs were computed for, :meth:`perception.Vehicle.to_toml`) as strings, ``local_origin_m`` (3,)
float64 m (absent in older files: zeros; no ``vehicle_toml``: "").
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from enum import IntFlag
from pathlib import Path
from types import MappingProxyType

import numpy as np

from perception import InputError, atomic_path
from perception.io import read_npz

__all__ = [
    "LAYERS",
    "LETHAL",
    "MAX_CELLS",
    "RESOLUTION_RANGE_M",
    "UNKNOWN",
    "CostGrid",
    "LethalReason",
    "load_grid",
    "save_grid",
    "world_to_cell",
    "world_to_units",
]

#: Cost of a lethal cell.
LETHAL = float("inf")

#: Value of an unknown cell in a float layer (``np.isnan`` tests for it).
UNKNOWN = float("nan")

#: Cell edges a grid may have, m: from a centimetre map to a 10 m regional one.
RESOLUTION_RANGE_M = (0.01, 10.0)

#: Largest grid made or read (a guard against a stray far-away point, or a file's headers that ask
#: for more memory than any map needs), cells.
MAX_CELLS = 16_000_000

_META = ("vehicle", "cost_rule", "frame_id", "vehicle_toml")


class LethalReason(IntFlag):
    """Bits of the ``lethal`` layer (uint8): why a cell's cost is +inf. 0 = not lethal."""

    TRAVERSABILITY = 1  #: the cell's aggregate T is at or below the lethal threshold (T = 0)
    HEIGHT_GAP = 2  #: the free height under an overhang is below the vehicle's height_min
    INFLATION = 4  #: within the inflation radius (half the vehicle width) of an obstacle cell
    UNKNOWN = 8  #: unknown cell made lethal by the unknown policy ``lethal``


#: Layer name -> (dtype, unit and meaning).
LAYERS: dict[str, tuple[np.dtype, str]] = {
    "traversability": (np.dtype(np.float32), "aggregate T of the cell's surface points, [0, 1]; NaN unknown"),
    "cost": (np.dtype(np.float32), "cost per metre, >= 1 where traversable; +inf lethal; NaN unknown"),
    "slope_deg": (np.dtype(np.float32), "surface slope, degrees"),
    "step_m": (np.dtype(np.float32), "step height, m"),
    "roughness": (np.dtype(np.float32), "surface roughness, m"),
    "slope_radius_m": (np.dtype(np.float32), "widest PCA disc a slope in the cell needed, m (sparse data)"),
    "vegetation_m": (np.dtype(np.float32), "tallest permeable vegetation on the supporting ground, m"),
    "ground_m": (np.dtype(np.float32), "height of the supporting ground (z), m"),
    "gap_m": (np.dtype(np.float32), "free height between ground and the lowest overhead point, m; NaN none"),
    "max_height": (np.dtype(np.float32), "height the vehicle must not exceed here, m; NaN no limit"),
    "class_id": (np.dtype(np.int16), "most frequent RUGD class id, -1 unknown"),
    "count": (np.dtype(np.int32), "number of analysed points in the cell"),
    "last_seen": (np.dtype(np.int32), "latest scan index of the cell's points, -1 never"),
    "lethal": (np.dtype(np.uint8), "why the cell is lethal: bit mask of LethalReason, 0 not lethal"),
    "filled": (
        np.dtype(np.uint8),
        "1: no point fell here; T is the lowest of the known cells around (a gap)",
    ),
}


def world_to_units(xy: np.ndarray, origin_xy_m: np.ndarray, resolution_m: float) -> np.ndarray:
    """World points in *cell units*: ``(xy - origin) / res``, so that cell ``(row, col)`` spans
    ``[col, col + 1) x [row, row + 1)`` (the planner's continuous coordinates).

    Parameters
    ----------
    xy : (N, 2) or (2,) float ndarray, m
    origin_xy_m : (2,) float ndarray, m
        Lower-left corner of the grid.
    resolution_m : float

    Returns
    -------
    (N, 2) or (2,) float64 ndarray
        ``u`` (along x, columns) and ``v`` (along y, rows), the shape of ``xy``.
    """
    return (np.asarray(xy, dtype=np.float64) - np.asarray(origin_xy_m, dtype=np.float64)) / resolution_m


def world_to_cell(
    xy: np.ndarray, origin_xy_m: np.ndarray, resolution_m: float, shape: tuple[int, int]
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The cell formula of the file contract, vectorised: the floor of :func:`world_to_units`.

    Parameters
    ----------
    xy : (N, 2) float ndarray, m
    origin_xy_m : (2,) float ndarray, m
        Lower-left corner of the grid.
    resolution_m : float
    shape : (H, W)

    Returns
    -------
    rows, cols : (N,) int64 ndarray
        ``rows = floor((y - origin_y) / res)``, ``cols = floor((x - origin_x) / res)``, clamped to
        ``[-1, H + 1]`` and ``[-1, W + 1]`` (NaN -> -1), so that far-away points cannot overflow.
    inside : (N,) bool ndarray
        True where the point is finite and lies in the grid.
    """
    p = np.asarray(xy, dtype=np.float64).reshape(-1, 2)
    origin = np.asarray(origin_xy_m, dtype=np.float64)
    h, w = shape
    out = []
    for axis, size in ((1, h), (0, w)):  # one column at a time: (N, 2) strided ops are slow
        f = np.floor(world_to_units(p[:, axis], origin[axis], resolution_m))
        np.fmax(f, -1, out=f)  # NaN -> -1 (fmax ignores NaN); far-away points cannot overflow the cast
        np.fmin(f, size + 1, out=f)
        out.append(f.astype(np.int64))
    rows, cols = out
    inside = (rows >= 0) & (rows < h) & (cols >= 0) & (cols < w)
    return rows, cols, inside


@dataclass(frozen=True)
class CostGrid:
    """A multi-layer grid.

    Attributes
    ----------
    origin_xy_m : (2,) float64 ndarray
        x, y of the grid's lower-left corner, m, in ``frame_id``.
    resolution_m : float
        Cell edge length, m.
    layers : mapping of str to (H, W) ndarray
        All layers have the same shape; row = y, column = x.
    vehicle : str
        Name of the vehicle the costs were computed for.
    cost_rule : str
        A one-line description of the cost rule (stored in files).
    frame_id : str
    local_origin_m : (3,) float64 ndarray, m
        Where the frame's zero lies in the input's coordinates (the analysed cloud's, e.g. a UTM
        point): input = grid position + ``local_origin_m``. Zeros when the input was used as it was.
    vehicle_toml : str
        The vehicle the costs were computed for, as :meth:`perception.Vehicle.to_toml` writes it
        ("" when unknown): :func:`planner.plan` refuses to plan for another vehicle on the grid.
    """

    origin_xy_m: np.ndarray
    resolution_m: float
    layers: Mapping[str, np.ndarray] = field(default_factory=dict)
    vehicle: str = ""
    cost_rule: str = ""
    frame_id: str = "world"
    local_origin_m: np.ndarray = field(default_factory=lambda: np.zeros(3))
    vehicle_toml: str = ""

    def __post_init__(self) -> None:
        local = np.asarray(self.local_origin_m, dtype=np.float64).reshape(-1)
        if local.shape != (3,) or not np.all(np.isfinite(local)):
            raise InputError(f"grid local_origin_m must be three finite numbers, got {self.local_origin_m!r}")
        object.__setattr__(self, "local_origin_m", local)
        origin = np.asarray(self.origin_xy_m, dtype=np.float64).reshape(-1)
        if origin.shape != (2,) or not np.all(np.isfinite(origin)):
            raise InputError(f"grid origin must be two finite numbers (x, y), got {self.origin_xy_m!r}")
        res = float(self.resolution_m)
        if not np.isfinite(res) or res <= 0:
            raise InputError(f"grid resolution must be > 0 m, got {self.resolution_m!r}")
        shape = None
        layers = {}
        for name, arr in self.layers.items():
            a = np.asarray(arr)
            if a.ndim != 2:
                raise InputError(f"grid layer '{name}' must be 2-D, got shape {a.shape}")
            if shape is None:
                shape = a.shape
            elif a.shape != shape:
                raise InputError(f"grid layer '{name}' has shape {a.shape}, other layers {shape}")
            layers[name] = a
        object.__setattr__(self, "origin_xy_m", origin)
        object.__setattr__(self, "resolution_m", res)
        object.__setattr__(self, "layers", MappingProxyType(layers))

    @property
    def shape(self) -> tuple[int, int]:
        """(rows, cols) = (H, W)."""
        for a in self.layers.values():
            return a.shape  # type: ignore[return-value]
        return (0, 0)

    @property
    def cost(self) -> np.ndarray:
        """The ``cost`` layer, (H, W) float32, per metre."""
        if "cost" not in self.layers:
            raise InputError("grid has no 'cost' layer")
        return self.layers["cost"]

    @property
    def extent_m(self) -> tuple[float, float, float, float]:
        """(x_min, x_max, y_min, y_max) of the grid, m."""
        h, w = self.shape
        x0, y0 = self.origin_xy_m
        return (x0, x0 + w * self.resolution_m, y0, y0 + h * self.resolution_m)

    def world_to_index(self, xy: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Cells of world points.

        Parameters
        ----------
        xy : (N, 2) or (2,) float ndarray, m

        Returns
        -------
        rows, cols : (N,) int64 ndarray
        inside : (N,) bool ndarray
            True where the point lies in the grid.
        """
        return world_to_cell(xy, self.origin_xy_m, self.resolution_m, self.shape)

    def world_to_units(self, xy: np.ndarray) -> np.ndarray:
        """World points in cell units, (N, 2) or (2,) float64 (:func:`world_to_units`)."""
        return world_to_units(xy, self.origin_xy_m, self.resolution_m)

    def index_to_world(self, rows: np.ndarray, cols: np.ndarray) -> np.ndarray:
        """Centres of cells, (N, 2) float64, m."""
        rows = np.asarray(rows, dtype=np.float64).reshape(-1)
        cols = np.asarray(cols, dtype=np.float64).reshape(-1)
        return self.origin_xy_m + (np.stack([cols, rows], axis=1) + 0.5) * self.resolution_m

    def sample(self, layer: str, xy: np.ndarray, *, outside: float = np.nan) -> np.ndarray:
        """Values of ``layer`` at world points (nearest cell); ``outside`` beyond the grid."""
        rows, cols, inside = self.world_to_index(xy)
        src = self.layers[layer]
        out = np.full(len(rows), outside, dtype=np.float64)
        out[inside] = src[rows[inside], cols[inside]]
        return out

    def lethal_mask(self, *, inflated: bool = True) -> np.ndarray:
        """(H, W) bool: cells whose cost is lethal; with ``inflated=False`` only the obstacles
        themselves (T = 0 or a too-low height gap), as a simulator scores collisions."""
        if not inflated and "lethal" in self.layers:
            bits = LethalReason.TRAVERSABILITY | LethalReason.HEIGHT_GAP
            return (self.layers["lethal"] & bits) != 0
        return np.isposinf(self.cost)

    def with_layers(self, **layers: np.ndarray) -> CostGrid:
        """A new grid with some layers replaced or added."""
        merged = dict(self.layers)
        merged.update(layers)
        return CostGrid(
            self.origin_xy_m,
            self.resolution_m,
            merged,
            self.vehicle,
            self.cost_rule,
            self.frame_id,
            self.local_origin_m,
            self.vehicle_toml,
        )


def save_grid(path: str | Path, grid: CostGrid) -> Path:
    """Write ``grid`` as NPZ (the contract above) atomically; returns the path."""
    path = Path(path)
    if path.suffix.lower() != ".npz":
        raise InputError(f"grid output {path}: use the .npz suffix")
    with atomic_path(path) as tmp, open(tmp, "wb") as fh:
        np.savez_compressed(fh, **grid_arrays(grid))
    return path


def grid_arrays(grid: CostGrid) -> dict[str, np.ndarray]:
    """The arrays of the file contract, by member name."""
    return {
        "origin": grid.origin_xy_m,
        "resolution": np.float64(grid.resolution_m),
        **{k: np.str_(getattr(grid, k)) for k in _META},
        "local_origin_m": grid.local_origin_m,
        **dict(grid.layers),
    }


_NOT_LAYERS = ("origin", "resolution", "local_origin_m", *_META)


def load_grid(path: str | Path) -> CostGrid:
    """Read a grid written by :func:`save_grid`, checking it before trusting it.

    Raises
    ------
    InputError
        Missing or unreadable file; no ``origin``, ``resolution`` or ``cost``; an origin that is not
        two finite numbers; a resolution outside :data:`RESOLUTION_RANGE_M`; a layer that is not a
        2-D array of numbers, or of another shape than the others; more cells than
        :data:`costmap.MAX_CELLS` (checked on the headers, before the layers are read).
    """
    path = Path(path)
    where = f"grid {path}"
    if not path.is_file():
        raise InputError(f"{where} does not exist")
    names, z = read_npz(path, what="grid", max_bytes=MAX_CELLS * 8)
    missing = [k for k in ("origin", "resolution", "cost") if k not in names]
    if missing:
        raise InputError(f"{path}: not a cost grid, missing {', '.join(missing)}")
    origin, res = z["origin"], z["resolution"]
    if origin.dtype.kind not in "iuf" or origin.shape != (2,) or not np.isfinite(origin).all():
        raise InputError(f"{where}: 'origin' must be two finite numbers (x, y), got {origin!r}")
    if res.dtype.kind not in "iuf" or res.shape != () or not np.isfinite(res):
        raise InputError(f"{where}: 'resolution' must be one finite number, got {res!r}")
    lo, hi = RESOLUTION_RANGE_M
    if not lo <= float(res) <= hi:
        raise InputError(f"{where}: 'resolution' must be in [{lo:g}, {hi:g}] m, got {float(res):g}")
    meta = {}
    for k in _META:
        v = z.get(k, np.str_(""))
        if v.shape != () or v.dtype.kind not in "US":
            raise InputError(f"{where}: '{k}' must be a string, got {v!r}")
        meta[k] = str(v)
    local = z.get("local_origin_m", np.zeros(3))
    if local.dtype.kind not in "iuf" or local.shape != (3,) or not np.isfinite(local).all():
        raise InputError(f"{where}: 'local_origin_m' must be three finite numbers, got {local!r}")
    layers = {k: v for k, v in z.items() if k not in _NOT_LAYERS}
    for name, arr in layers.items():
        if arr.dtype.kind not in "biuf" or arr.dtype.shape != ():
            raise InputError(f"{where}: layer '{name}' must hold numbers, got dtype {arr.dtype}")
        if arr.ndim != 2:
            raise InputError(f"{where}: layer '{name}' must be 2-D, got shape {arr.shape}")
        if arr.size > MAX_CELLS:
            raise InputError(f"{where}: layer '{name}' has {arr.size:,} cells, more than {MAX_CELLS:,}")
    if layers["cost"].dtype.kind != "f":
        raise InputError(f"{where}: layer 'cost' must be floats (per metre, inf lethal, NaN unknown)")
    try:
        return CostGrid(
            origin,
            float(res),
            layers,
            meta["vehicle"],
            meta["cost_rule"],
            meta["frame_id"] or "world",
            local,
            meta["vehicle_toml"],
        )
    except InputError as exc:
        raise InputError(f"{where}: {exc}") from None
