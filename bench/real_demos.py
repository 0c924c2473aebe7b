"""The real-data demos of ``docs/real-data.md``: ``trav analyse`` and ``trav costmap`` on every monoforce
scan, and the figures ``docs/figures/real_*.png``.

Run: ``python bench/real_demos.py [--out build/real] [--figures docs/figures] [--vehicle rover]``.
Each demo runs the two verbs through ``scenarios.cli.main`` with the arguments printed (the same
command lines as the docs), writes ``OUT/<robot>/{analysed.ply,stats.json,grid.npz,grid.png}``, then
draws from those files (nothing is recomputed for the pictures except the camera projection):

- ``real_<robot>.png``: top-down views around the robot (the fused points coloured by T, by class,
  and the cost grid), the sensor's position and heading marked;
- ``real_<robot>_camera.png`` where there is an image: the segmentation over the image, and the
  analysed points the camera sees (depth buffer) coloured by their class and by T.

``--repeats N`` times ``analyse_files`` in-process N times per demo (after one warm-up run) and prints
medians per stage: the numbers quoted in the docs.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import sys
import time
from dataclasses import dataclass
from pathlib import Path

# Run as a script, this file's folder comes first on sys.path and its name would hide the package.
sys.path[:] = [p for p in sys.path if Path(p or ".").resolve() != Path(__file__).resolve().parent]

import numpy as np  # noqa: E402

from perception import TravStackError  # noqa: E402

MONOFORCE = Path(__file__).resolve().parents[1].parent / "shared" / "data" / "monoforce"
VIEW_M = 12.0  # half-width of the top-down views, m


@dataclass(frozen=True)
class Demo:
    """One monoforce scan and how it is placed: poses (``poses=True``) or the lidar in ``base_link``."""

    robot: str
    camera: str | None  # intrinsics file stem under calibration/cameras/, None: geometry only
    poses: bool
    note: str


DEMOS = (
    Demo(
        "husky",
        "camera_front",
        False,
        "grass field with dirt mounds; scan 7 s before the first pose: base_link",
    ),
    Demo("husky_oru", None, True, "no image; poses interpolated (2.4 s before, 2.6 s after)"),
    Demo(
        "marv", None, False, "forest trail; no intrinsics in the shared data; scan 30 min after the last pose"
    ),
    Demo("tradr", None, True, "mulch by bushes; no intrinsics in the shared data; a pose at the stamp"),
    Demo("tradr_2022", "camera_front", True, "steep grass slope; a pose at the stamp"),
)


def inputs(demo: Demo) -> dict[str, object]:
    """The ``analyse_files`` inputs of a demo (the CLI arguments are made from these)."""
    root = MONOFORCE / demo.robot
    kw: dict[str, object] = {"clouds": sorted((root / "clouds").glob("*.npz"))}
    if demo.camera:
        kw["images"] = sorted((root / "images").glob(f"*_{demo.camera}.png"))
        kw["cameras"] = [root / "calibration" / "cameras" / f"{demo.camera}.yaml"]
    if demo.poses:
        kw["poses"] = root / "poses" / "lidar_poses.csv"
    else:  # level the scan with the lidar's extrinsic (from the camera's calibration folder, or given)
        if not demo.camera:
            kw["extrinsics"] = root / "calibration" / "transformations.yaml"
        kw["world_frame"] = "base_link"
    return kw


def analyse_args(demo: Demo, out: Path, vehicle: str) -> list[str]:
    """The ``trav analyse`` arguments of a demo."""
    kw = inputs(demo)
    args = [
        "analyse",
        *map(str, kw.pop("clouds")),
        "--vehicle",
        vehicle,
        "-o",
        str(out / "analysed.ply"),
        "--stats",
        str(out / "stats.json"),
    ]
    flags = {
        "images": "--image",
        "cameras": "--camera",
        "poses": "--poses",
        "extrinsics": "--extrinsics",
        "world_frame": "--world-frame",
    }
    for key, value in kw.items():
        for v in value if isinstance(value, list) else [value]:
            args += [flags[key], str(v)]
    return args


def costmap_args(out: Path, vehicle: str) -> list[str]:
    return [
        "costmap",
        str(out / "analysed.ply"),
        "--vehicle",
        vehicle,
        "-o",
        str(out / "grid.npz"),
        "--png",
        str(out / "grid.png"),
    ]


def _shown(argv: list[str]) -> str:
    return "trav " + " ".join(a.replace(str(MONOFORCE), "$M") for a in argv)


def sensor_pose(demo: Demo) -> np.ndarray:
    """T_world_from_sensor of the demo's scan, placed as ``trav analyse`` places it."""
    from perception.io import iter_file_frames

    root = MONOFORCE / demo.robot
    (cloud,) = sorted((root / "clouds").glob("*.npz"))
    if demo.poses:
        (frame,) = iter_file_frames([cloud], poses=root / "poses" / "lidar_poses.csv")
        return frame.T_world_from_sensor
    return _extrinsics(demo).lookup("base_link", "os_sensor")


def base_pose(demo: Demo) -> np.ndarray:
    """T_world_from_base: where the robot is and where it heads (base_link x)."""
    from perception.io import invert_rigid

    return sensor_pose(demo) @ invert_rigid(_extrinsics(demo).lookup("base_link", "os_sensor"))


def _extrinsics(demo: Demo):
    from perception.io import read_transforms

    return read_transforms(MONOFORCE / demo.robot / "calibration" / "transformations.yaml")


def _class_rgb(class_id: np.ndarray) -> np.ndarray:
    from perception import CLASS_COLORS

    rgb = np.full((len(class_id), 3), 0.75)
    known = class_id >= 0
    rgb[known] = np.asarray(CLASS_COLORS, np.float64)[class_id[known]] / 255.0
    return rgb


def _legend(ax, class_ids: np.ndarray) -> None:
    from matplotlib.patches import Patch

    from perception import CLASS_COLORS, CLASS_NAMES

    ids, counts = np.unique(class_ids[class_ids >= 0], return_counts=True)
    top = ids[np.argsort(-counts)][:8]
    handles = [Patch(color=np.asarray(CLASS_COLORS[i]) / 255.0, label=CLASS_NAMES[i]) for i in top]
    handles.append(Patch(color=(0.75, 0.75, 0.75), label="no class"))
    ax.legend(handles=handles, loc="lower left", fontsize=7, framealpha=0.8)


def _save(fig, path: Path) -> None:
    """Write the figure as a 256-colour PNG (a third of the bytes of a full-colour one)."""
    from PIL import Image

    fig.canvas.draw()
    rgba = np.asarray(fig.canvas.buffer_rgba())
    path.parent.mkdir(parents=True, exist_ok=True)
    Image.fromarray(rgba[..., :3]).quantize(256, dither=Image.Dither.NONE).save(path, optimize=True)


def _colorbar(fig, ax, mappable, label: str) -> None:
    """A colour bar beside ``ax`` that does not shrink it (the panels keep one size)."""
    fig.colorbar(mappable, cax=ax.inset_axes((1.02, 0.08, 0.035, 0.84)), label=label)


def _scatter_values(ax, fig, x, y, values, *, cmap, vmin, vmax, label) -> None:
    unknown = np.isnan(values)
    ax.scatter(x[unknown], y[unknown], s=1.5, c="0.55", label="unknown (NaN)")
    sc = ax.scatter(x[~unknown], y[~unknown], s=1.5, c=values[~unknown], cmap=cmap, vmin=vmin, vmax=vmax)
    _colorbar(fig, ax, sc, label)


def top_down_figure(demo: Demo, out: Path, path: Path, view_m: float = VIEW_M) -> None:
    """T, slope, class and cost grid around the robot, from the files the verbs wrote."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.colors import LogNorm
    from matplotlib.figure import Figure

    from costmap import load_grid
    from perception import load_analysed

    cloud, grid = load_analysed(out / "analysed.ply"), load_grid(out / "grid.npz")
    T_wb = base_pose(demo)
    ox, oy = T_wb[:2, 3]
    heading = T_wb[:2, 0] / max(np.linalg.norm(T_wb[:2, 0]), 1e-9)
    near = (np.abs(cloud.xyz[:, 0] - ox) < view_m) & (np.abs(cloud.xyz[:, 1] - oy) < view_m)
    surf, over = near & cloud.surface, near & ~cloud.surface
    order = np.flatnonzero(surf)[np.argsort(cloud.xyz[surf, 2])]  # higher points drawn last
    x, y = cloud.xyz[order, 0], cloud.xyz[order, 1]
    fig = Figure(figsize=(12.5, 11), dpi=80)
    FigureCanvasAgg(fig)
    axes = fig.subplots(2, 2).ravel()
    axes[0].scatter(cloud.xyz[over, 0], cloud.xyz[over, 1], s=0.5, c="0.82", label="overhead (not surface)")
    _scatter_values(
        axes[0],
        fig,
        x,
        y,
        cloud.traversability[order],
        cmap="RdYlGn",
        vmin=0,
        vmax=1,
        label="T (0 lethal, 1 perfect)",
    )
    axes[0].legend(loc="lower left", fontsize=7, markerscale=6)
    axes[0].set_title(f"{demo.robot}: T for the {cloud.vehicle} ({cloud.frame_id} frame)")
    _scatter_values(
        axes[1],
        fig,
        x,
        y,
        cloud.slope_deg[order],
        cmap="magma",
        vmin=0,
        vmax=45,
        label="slope, deg (grey: none, e.g. on a lethal step)",
    )
    axes[1].set_title("slope against the frame's vertical")
    axes[2].scatter(x, y, s=1.5, c=_class_rgb(cloud.class_id[order]))
    _legend(axes[2], cloud.class_id[order])
    labelled = np.count_nonzero(cloud.class_id[surf] >= 0)
    axes[2].set_title(
        f"class (camera votes): {labelled} of {surf.sum()} surface points"
        if labelled
        else "no camera image: no classes (g = ground.unknown)"
    )
    ax = axes[3]
    cost = np.asarray(grid.cost, np.float64)
    ax.set_facecolor((0.82, 0.82, 0.82))
    kw = {"origin": "lower", "extent": grid.extent_m, "interpolation": "nearest"}
    shown = np.where(np.isfinite(cost), cost, np.nan)
    im = ax.imshow(shown, cmap="viridis", norm=LogNorm(1, max(2.0, np.nanmax(shown))), **kw)
    ax.imshow(np.where(np.isposinf(cost), 1.0, np.nan), cmap="gray_r", vmin=0, vmax=1, **kw)
    _colorbar(fig, ax, im, "cost per m (black lethal, grey unknown)")
    ax.set_title(f"cost grid, {grid.resolution_m:g} m cells ({grid.vehicle}, inflated)")
    for ax in axes:
        ax.plot([ox], [oy], "o", ms=7, mfc="none", mec="magenta", mew=2)
        ax.arrow(ox, oy, 1.5 * heading[0], 1.5 * heading[1], width=0.06, color="magenta")
        ax.set_xlim(ox - view_m, ox + view_m)
        ax.set_ylim(oy - view_m, oy + view_m)
        ax.set_aspect("equal")
    fig.subplots_adjust(left=0.05, right=0.9, bottom=0.04, top=0.96, wspace=0.35, hspace=0.15)
    _save(fig, path)


def camera_figure(demo: Demo, out: Path, path: Path, model: str | None) -> None:
    """The segmentation over the image, and the analysed points it sees coloured by class and by T."""
    import cv2
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    from perception import Segmenter, load_analysed, overlay, visible_pixels
    from perception.io import camera_from_calibration, fit_camera_to_image, invert_rigid, read_image

    root = MONOFORCE / demo.robot
    (image_path,) = sorted((root / "images").glob(f"*_{demo.camera}.png"))
    img = read_image(image_path)
    small = cv2.resize(img, (640, round(img.shape[0] * 640 / img.shape[1])), interpolation=cv2.INTER_AREA)
    cam = camera_from_calibration(root / "calibration", demo.camera, ref_frame="os_sensor")
    cam = fit_camera_to_image(cam, small)
    cam = cam.with_extrinsic(cam.T_cam_from_ref @ invert_rigid(sensor_pose(demo)))
    seg = Segmenter(model).predict([small])[0]
    cloud = load_analysed(out / "analysed.ply")
    idx, rows, cols, _ = visible_pixels(cloud.xyz, cam)
    portrait = small.shape[0] > small.shape[1]
    fig = Figure(figsize=(15, 7.5 if portrait else 3.9), dpi=72)
    FigureCanvasAgg(fig)
    axes = fig.subplots(1, 3)
    axes[0].imshow(overlay(small, seg.class_id, alpha=0.55))
    _legend(axes[0], seg.class_id.ravel())
    axes[0].set_title(f"{demo.robot}: the segmentation network's classes")
    axes[1].imshow(small)
    axes[1].scatter(cols, rows, s=2, c=_class_rgb(cloud.class_id[idx]))
    axes[1].set_title(f"{len(idx)} analysed points it sees: their class")
    axes[2].imshow(small)
    t = cloud.traversability[idx]
    ok = np.isfinite(t)
    axes[2].scatter(cols[~ok], rows[~ok], s=2, c="0.6")
    sc = axes[2].scatter(cols[ok], rows[ok], s=2, c=t[ok], cmap="RdYlGn", vmin=0, vmax=1)
    _colorbar(fig, axes[2], sc, "T")
    axes[2].set_title(f"their T for the {cloud.vehicle} (grey: unknown)")
    for ax in axes:
        ax.set_axis_off()
    fig.subplots_adjust(left=0.01, right=0.95, bottom=0.02, top=0.92, wspace=0.12)
    _save(fig, path)


def summary(demo: Demo, out: Path) -> str:
    """Counts of the run and the shares of T > 0 / T = 0 / unknown among surface points by distance."""
    from perception import load_analysed

    (entry,) = json.loads((out / "stats.json").read_text())
    cloud = load_analysed(out / "analysed.ply")
    d = np.linalg.norm(cloud.xyz[:, :2] - base_pose(demo)[:2, 3], axis=1)
    parts = [
        f"{entry['points_in'] - entry['points_dropped']} returns -> {entry['voxels']} voxels, "
        f"{np.mean(cloud.class_id >= 0):.0%} with a class; analysis {entry['total_ms']:.0f} ms, "
        f"labels {entry['labels']['total_ms']:.0f} ms (segmentation {entry['labels']['segment_ms']:.0f})"
    ]
    for lo, hi in ((0, 3), (3, 6), (6, 12)):
        t = cloud.traversability[cloud.surface & (d >= lo) & (d < hi)]
        parts.append(
            f"{lo}-{hi} m: T>0 {np.mean(t > 0):.0%} lethal {np.mean(t == 0):.0%} "
            f"unknown {np.mean(np.isnan(t)):.0%}"
        )
    return "; ".join(parts)


def timings(demo: Demo, vehicle: str, repeats: int, out: Path) -> None:
    """Median ms per stage of ``analyse_files`` on the demo (after one warm-up run), per label width."""
    from perception._analyse_files import AnalyseOptions, analyse_files

    kw = inputs(demo)
    clouds = kw.pop("clouds")
    for width in (640, None) if demo.camera else (640,):
        rows = []
        for k in range(repeats + 1):
            reports: list = []
            t = time.perf_counter()
            analyse_files(
                clouds,
                vehicle,
                out / "timing.npz",
                options=AnalyseOptions(label_width_px=width),
                on_scan=reports.append,
                **kw,
            )
            wall = (time.perf_counter() - t) * 1e3
            (r,) = reports
            if k:
                rows.append(
                    {
                        "read": r.read_ms,
                        "analysis": r.stats.total_ms,
                        "segment": r.segment_ms,
                        "project+vote": r.label_ms - r.segment_ms,
                        "call (model load incl.)": wall,
                    }
                )
        med = {key: statistics.median(row[key] for row in rows) for key in rows[0]}
        print(
            f"  median of {repeats}, label width {width or 'full'}: "
            + ", ".join(f"{k} {v:.0f} ms" for k, v in med.items())
        )
    (out / "timing.npz").unlink(missing_ok=True)


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--out", type=Path, default=Path("build/real"), help="output folder (build/real)")
    parser.add_argument(
        "--figures", type=Path, default=Path("docs/figures"), help="figure folder (docs/figures)"
    )
    parser.add_argument("--vehicle", default="rover", help="vehicle preset (rover)")
    parser.add_argument("--model", default=None, help="segmentation model for the camera figures (shipped)")
    parser.add_argument("--repeats", type=int, default=0, help="also time analyse_files, N repeats")
    parser.add_argument("--only", nargs="*", default=None, help="robots to run (default all)")
    parser.add_argument(
        "--figures-only", action="store_true", help="redraw from the outputs of a previous run"
    )
    args = parser.parse_args()

    from scenarios.cli import main as trav

    if not MONOFORCE.is_dir():
        print(f"no monoforce data at {MONOFORCE}", file=sys.stderr)
        return 2
    print(f"load average {os.getloadavg()[0]:.1f} on {os.cpu_count()} cores")
    for demo in DEMOS:
        if args.only and demo.robot not in args.only:
            continue
        out = args.out / demo.robot
        out.mkdir(parents=True, exist_ok=True)
        print(f"\n# {demo.robot}: {demo.note}")
        for argv in (analyse_args(demo, out, args.vehicle), costmap_args(out, args.vehicle)):
            print(_shown(argv))
            if not args.figures_only and trav(argv) != 0:
                return 1
        top_down_figure(demo, out, args.figures / f"real_{demo.robot}.png")
        if demo.camera:
            camera_figure(demo, out, args.figures / f"real_{demo.robot}_camera.png", args.model)
        print(summary(demo, out))
        if args.repeats:
            timings(demo, args.vehicle, args.repeats, out)
    print(f"\nload average {os.getloadavg()[0]:.1f}")
    return 0


if __name__ == "__main__":
    try:
        sys.exit(main())
    except TravStackError as e:  # a bad name, file or value: the message names it, no traceback
        sys.exit(f"{Path(__file__).name}: error: {e}")
