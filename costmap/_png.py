"""A picture of one layer of a cost grid, in metres, with a colour bar (matplotlib, Agg)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from perception import CLASS_COLORS, CLASS_NAMES, InputError, atomic_path

from ._grid import LAYERS, CostGrid, LethalReason

__all__ = ["save_png"]

_CMAPS = {
    "traversability": "RdYlGn",
    "cost": "viridis",
    "slope_deg": "magma",
    "step_m": "magma",
    "roughness": "magma",
    "gap_m": "cividis",
    "max_height": "cividis",
    "count": "Greys",
    "last_seen": "plasma",
}
_UNKNOWN_RGB = (0.82, 0.82, 0.82)
_LETHAL_RGB = (0.05, 0.05, 0.05)


def _reasons(bits: int) -> str:
    if bits == 0:
        return "not lethal"
    return "+".join((r.name or "").lower().replace("traversability", "T=0") for r in LethalReason if bits & r)


def save_png(
    path: str | Path, grid: CostGrid, layer: str = "cost", *, title: str | None = None, dpi: int = 120
) -> Path:
    """Draw ``layer`` of ``grid`` to a PNG, atomically.

    Axes are world metres (x right, y up); unknown cells (NaN, class -1, last_seen -1) are light grey,
    +inf (lethal cost) black. ``cost`` uses a log colour scale from 1; ``class_id`` the RUGD colours;
    ``lethal`` one colour per combination of :class:`LethalReason` bits.

    Returns
    -------
    Path

    Raises
    ------
    InputError
        An unknown layer, or a path without ``.png``.
    """
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.colors import BoundaryNorm, ListedColormap, LogNorm, Normalize
    from matplotlib.figure import Figure
    from matplotlib.patches import Patch

    path = Path(path)
    if path.suffix.lower() != ".png":
        raise InputError(f"PNG output {path}: use the .png suffix")
    if layer not in grid.layers:
        raise InputError(f"grid has no layer '{layer}' (layers: {', '.join(grid.layers)})")
    data = np.asarray(grid.layers[layer])
    values = data.astype(np.float64)
    if layer in ("class_id", "last_seen"):
        values[data < 0] = np.nan
    lethal = np.isposinf(values)
    values[np.isinf(values)] = np.nan
    finite = values[np.isfinite(values)]

    fig = Figure(figsize=(7.0, 6.0), dpi=dpi)
    FigureCanvasAgg(fig)
    ax = fig.add_subplot()
    ax.set_facecolor(_UNKNOWN_RGB)
    x0, x1, y0, y1 = grid.extent_m
    kw = {"origin": "lower", "extent": (x0, x1, y0, y1), "interpolation": "nearest"}
    if layer == "class_id":
        cmap = ListedColormap(np.asarray(CLASS_COLORS, dtype=np.float64) / 255.0)
        norm = BoundaryNorm(np.arange(len(CLASS_NAMES) + 1) - 0.5, cmap.N)
    elif layer == "lethal":  # categorical: one colour per combination of reasons present
        present = np.unique(data).astype(int)
        values = np.searchsorted(present, data).astype(np.float64)
        palette = {0: "#f2f2f2", 1: "#d62728", 2: "#1f77b4", 3: "#9467bd", 4: "#ff7f0e", 8: "#7f7f7f"}
        cmap = ListedColormap([palette.get(v, f"C{v % 10}") for v in present])
        norm = BoundaryNorm(np.arange(len(present) + 1) - 0.5, cmap.N)
    else:
        cmap = _CMAPS.get(layer, "viridis")
        lo = float(finite.min()) if finite.size else 0.0
        hi = float(finite.max()) if finite.size else 1.0
        if layer == "traversability":
            lo, hi = 0.0, 1.0
        if layer == "cost" and hi > 1.0:
            norm = LogNorm(vmin=1.0, vmax=hi)
        else:
            norm = Normalize(vmin=lo, vmax=hi if hi > lo else lo + 1.0)
    im = ax.imshow(np.ma.masked_invalid(values), cmap=cmap, norm=norm, **kw)
    if lethal.any():
        ax.imshow(np.ma.masked_where(~lethal, lethal.astype(float)), cmap=ListedColormap([_LETHAL_RGB]), **kw)
    bar = fig.colorbar(im, ax=ax, shrink=0.85)
    if layer == "class_id":
        present = np.unique(data[data >= 0]).astype(int)
        bar.set_ticks(present.tolist(), labels=[CLASS_NAMES[i] for i in present])
    elif layer == "lethal":
        bar.set_ticks(list(range(len(present))), labels=[_reasons(v) for v in present])
    bar.set_label(f"{layer}: {LAYERS[layer][1]}" if layer in LAYERS else layer, fontsize=7)
    handles = [Patch(color=_UNKNOWN_RGB, label="unknown")]
    if lethal.any():
        handles.append(Patch(color=_LETHAL_RGB, label="lethal (+inf)"))
    ax.legend(handles=handles, loc="upper right", fontsize=7, framealpha=0.8)
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    h, w = grid.shape
    ax.set_title(
        title or f"{layer} ({grid.vehicle or 'no vehicle'}, {w} x {h} cells at {grid.resolution_m:g} m)"
    )
    with atomic_path(path) as tmp:
        fig.savefig(tmp, format="png")
    return path
