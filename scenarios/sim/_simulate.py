"""Run a scenario's sensors along its trajectory and write everything the other verbs read.

Layout of the output folder (documented in ``docs/simulation.md``)::

    scenario.toml                      the scenario as loaded
    meta.json                          summary: scenario, seed, sensors, scans, files
    scans/<stamp>.npz                  xyz (N,3) float32 world, class_id (N,) int16, ring (N,) int16,
                                       origin (3,) float64, pose (4,4) world_from_lidar, stamp, pass_index
    images/<stamp>_<camera>.png        RGB
    masks/<stamp>_<camera>.png         class of each pixel in RUGD's colour palette
    poses/lidar_poses.csv              stamp,T00..T23: world_from_lidar (monoforce's format)
    poses/base_poses.csv               stamp,T00..T23: world_from_base
    calibration/cameras/<camera>.yaml  ROS camera_info
    calibration/transformations.yaml   T_base_link__os_sensor, T_base_link__<camera>
    truth/<vehicle>.npz                truth layers of the final world (CostGrid NPZ contract)
    truth/pass<k>/<vehicle>.npz        truth of the world during pass k (scenarios with several passes)

Stamps are ``<seconds:06d>_<nanoseconds:09d>``. The same scenario gives the same bytes. The folder
is written whole or not at all: everything goes to a new folder beside it, which then replaces it
(:func:`perception.atomic_dir`), so no file of an earlier simulation stays behind and a run that is
interrupted or fails leaves the old folder as it was. A folder that holds something else (another
scenario's simulation, other files) is refused unless ``force``.
"""

from __future__ import annotations

import json
from collections.abc import Callable, Iterator
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np

from perception import (
    InputError,
    atomic_dir,
    check_outputs,
    ids_to_colors,
    write_json_atomic,
    write_text_atomic,
)
from perception.io import CameraImage, Frame

from ._calibration import camera_info_yaml, transformations_yaml
from ._camera_sim import RenderStyle, render_view
from ._files import write_grid, write_npz, write_png, write_poses_csv
from ._lidar import LidarSpec, simulate_scan
from ._rig import camera_in_world
from ._scenario import Scenario, load_scenario
from ._schema import spec_to_dict
from ._textures import Palette
from ._trajectory import pose_count, trajectory_poses
from ._truth import compute_truth

__all__ = ["SimulationResult", "iter_frames", "simulate", "stamp_name"]


@dataclass(frozen=True)
class SimulationResult:
    """What :func:`simulate` wrote: the folder, counts and the files by kind."""

    out_dir: Path
    scans: int
    points: int
    images: int
    files: dict[str, list[str]]


#: The simulator's frame names: the world and the LiDAR of the rig.
WORLD_FRAME, LIDAR_FRAME = "world", "os_sensor"


def stamp_name(stamp_ns: int) -> str:
    """File name stem of a stamp, ns: ``<seconds:06d>_<nanoseconds:09d>``."""
    return f"{stamp_ns // 1_000_000_000:06d}_{stamp_ns % 1_000_000_000:09d}"


def iter_frames(
    scenario: Scenario | str | Path,
    *,
    lidar: LidarSpec | None = None,
    images: bool = True,
) -> Iterator[Frame]:
    """Simulate the scenario's frames in order (all passes; pass k's scans come after pass k-1's).

    Parameters
    ----------
    scenario : Scenario, built-in name or TOML path
    lidar : LidarSpec, optional
        Replace the rig's LiDAR (e.g. for a noise study).
    images : bool
        Render the cameras (slower).

    Yields
    ------
    perception.io.Frame
        One per pose of the rig, as the file and bag readers make them: the scan in the world
        frame (float32 points, ``fields["ring"]`` the beam of each), stamped in ns of scenario time,
        with the LiDAR pose (``T_world_from_sensor``), the base pose, the true class of every point
        (``class_ids``), the pass, the trajectory's footprint, and the camera images (cameras placed
        in the world: ``T_cam_from_ref`` maps world points) with their true class masks.
    """
    sc = load_scenario(scenario)
    spec = lidar or sc.rig.lidar
    cams = sc.rig.camera_models(sc.base_dir) if images else []
    t_cams = [sc.rig.T_base_camera(c) for c in sc.rig.cameras]
    style = RenderStyle()
    palette = Palette.neutral(sc.seed)
    index, t_end = 0, 0.0
    for p, ps in enumerate(sc.passes):
        world = sc.build_world(p)
        tr = (
            ps.trajectory
            if p == 0
            else replace(ps.trajectory, start_s=t_end + ps.gap_s + ps.trajectory.start_s)
        )
        stamps, poses = trajectory_poses(tr, world.heightfield)
        for i, (stamp, base) in enumerate(zip(stamps, poses, strict=True)):
            rng = np.random.default_rng([sc.seed, 707, p, i])
            scan = simulate_scan(world, spec, base @ sc.rig.T_base_lidar, rng, stamp=float(stamp))
            ns = round(float(stamp) * 1e9)
            shots = []
            for cam, cspec, T in zip(cams, sc.rig.cameras, t_cams, strict=False):
                if i % cspec.every == 0:
                    placed = camera_in_world(cam, base @ T)
                    rgb, mask = render_view(world, placed, style=style, palette=palette, rng=rng)
                    shots.append(CameraImage(rgb, placed, ns, f"sim:{cam.name}", mask=mask))
            yield Frame(
                index=index,
                stamp_ns=ns,
                points=scan.points,
                frame_id=WORLD_FRAME,
                sensor_frame=LIDAR_FRAME,
                T_world_from_sensor=scan.pose,
                fields={"ring": scan.ring},
                images=tuple(shots),
                source=f"sim:{sc.name}#{index}",
                T_world_from_base=base,
                class_ids=scan.labels,
                pass_index=p,
                footprint_m=(float(tr.footprint_m[0]), float(tr.footprint_m[1])),
            )
            index += 1
        t_end = float(stamps[-1]) if len(stamps) else t_end


def _write_scan(path: Path, frame: Frame, fmt: str) -> None:
    if fmt == "npz":
        write_npz(
            path,
            {
                "xyz": frame.points,
                "class_id": frame.class_ids,
                "ring": frame.fields["ring"],
                "origin": frame.origin,
                "pose": frame.T_world_from_sensor,
                "stamp": np.float64(frame.stamp_s),
                "pass_index": np.int64(frame.pass_index),
            },
        )
        return
    import open3d as o3d

    from perception import atomic_path

    pc = o3d.t.geometry.PointCloud(o3d.core.Tensor(frame.points))
    pc.point.class_id = o3d.core.Tensor(frame.class_ids.astype(np.int32).reshape(-1, 1))
    pc.point.ring = o3d.core.Tensor(frame.fields["ring"].astype(np.int32).reshape(-1, 1))
    with atomic_path(path) as tmp:
        if not o3d.t.io.write_point_cloud(str(tmp), pc, write_ascii=False, compressed=False):
            raise InputError(f"could not write {path}")


def simulate(
    scenario: Scenario | str | Path,
    out_dir: str | Path,
    *,
    scan_format: str = "npz",
    images: bool = True,
    truth: bool = True,
    force: bool = False,
    progress: Callable[[int, int], None] | None = None,
) -> SimulationResult:
    """Simulate a scenario and write its scans, images, poses, calibration and truth to ``out_dir``.

    Parameters
    ----------
    scenario : Scenario, built-in name or TOML path
    out_dir : path
        Created if missing; a folder of an earlier simulation of the same scenario (or an empty one)
        is replaced as a whole.
    scan_format : {"npz", "ply"}
    images : bool
        Render and write the camera images and masks.
    truth : bool
        Write the truth layers of every vehicle.
    force : bool
        Replace ``out_dir`` also when it holds something else (another scenario, other files).
    progress : callable(done, total), optional
        Called after each scan.

    Returns
    -------
    SimulationResult

    Raises
    ------
    InputError
        A bad scenario or format; ``out_dir`` is a file, holds the scenario file, or holds something
        else than a simulation of this scenario (without ``force``).
    """
    if scan_format not in ("npz", "ply"):
        raise InputError(f"simulate: scan_format must be 'npz' or 'ply', got {scan_format!r}")
    sc = load_scenario(scenario)
    final = Path(out_dir)
    _check_folder(final, sc, scenario, force)
    with atomic_dir(final) as out:
        result = _write(sc, out, scan_format=scan_format, images=images, truth=truth, progress=progress)
    return replace(result, out_dir=final)


def _check_folder(out: Path, sc: Scenario, scenario: object, force: bool) -> None:
    """InputError unless ``out`` is missing, empty, or a simulation of ``sc`` (or ``force``)."""
    sources = [scenario if isinstance(scenario, str | Path) and Path(scenario).is_file() else None]
    check_outputs([out], sources)
    if not out.exists():
        return
    if not out.is_dir():
        raise InputError(f"output folder {out} is a file")
    if sc.base_dir is not None and Path(sc.base_dir).resolve().is_relative_to(out.resolve()):
        raise InputError(
            f"output folder {out} holds the scenario's own files ({sc.base_dir}); write elsewhere"
        )
    entries = [e.name for e in out.iterdir()]
    if not entries or force:
        return
    try:
        owner = json.loads((out / "meta.json").read_text()).get("scenario")
    except (OSError, ValueError, AttributeError):
        owner = None
    if owner == sc.name:
        return
    n = len(entries)
    what = (
        f"a simulation of '{owner}'"
        if owner
        else ("1 entry that is" if n == 1 else f"{n} entries that are") + " no simulation"
    )
    raise InputError(
        f"output folder {out} holds {what}; give another folder, or --force (force=True) to replace it"
    )


def _write(
    sc: Scenario,
    out: Path,
    *,
    scan_format: str,
    images: bool,
    truth: bool,
    progress: Callable[[int, int], None] | None,
) -> SimulationResult:
    """Every file of the simulation, into the (new, empty) folder ``out``."""
    total = sum(pose_count(ps.trajectory) for ps in sc.passes)
    files: dict[str, list[str]] = {"scans": [], "images": [], "masks": [], "truth": []}
    stamps, lidar_poses, base_poses = [], [], []
    n_points = n_images = 0
    for frame in iter_frames(sc, images=images):
        name = stamp_name(frame.stamp_ns)
        rel = f"scans/{name}.{scan_format}"
        _write_scan(out / rel, frame, scan_format)
        files["scans"].append(rel)
        for shot in frame.images:
            for kind, img in (("images", shot.image), ("masks", ids_to_colors(shot.mask))):
                rel_img = f"{kind}/{name}_{shot.camera.name}.png"
                write_png(out / rel_img, img)
                files[kind].append(rel_img)
            n_images += 1
        stamps.append(frame.stamp_s)
        lidar_poses.append(frame.T_world_from_sensor)
        base_poses.append(frame.T_world_from_base)
        n_points += len(frame)
        if progress is not None:
            progress(frame.index + 1, total)
    write_poses_csv(out / "poses" / "lidar_poses.csv", np.array(stamps), np.array(lidar_poses))
    write_poses_csv(out / "poses" / "base_poses.csv", np.array(stamps), np.array(base_poses))
    frames = {"os_sensor": sc.rig.T_base_lidar}
    for cspec, cam in zip(sc.rig.cameras, sc.rig.camera_models(sc.base_dir), strict=True):
        frames[cspec.name] = sc.rig.T_base_camera(cspec)
        write_text_atomic(out / "calibration" / "cameras" / f"{cspec.name}.yaml", camera_info_yaml(cam))
    write_text_atomic(out / "calibration" / "transformations.yaml", transformations_yaml(frames))
    if truth:
        n_pass = len(sc.passes)
        for p in range(n_pass):
            world = sc.build_world(p)
            for v in sc.vehicles:
                grid = compute_truth(world, v, params=sc.truth, use_classes=sc.eval.classes == "truth")
                rel = f"truth/{v.name}.npz" if p == n_pass - 1 else f"truth/pass{p}/{v.name}.npz"
                write_grid(out / rel, grid)
                files["truth"].append(rel)
    write_text_atomic(out / "scenario.toml", sc.text)
    meta = {
        "scenario": sc.name,
        "description": sc.description,
        "seed": sc.seed,
        "vehicles": [v.name for v in sc.vehicles],
        "lidar": spec_to_dict(sc.rig.lidar),
        "cameras": [c.name for c in sc.rig.cameras],
        "passes": len(sc.passes),
        "scans": len(files["scans"]),
        "points": n_points,
        "images": n_images,
        "truth_resolution_m": sc.truth.resolution_m,
        "files": files,
    }
    write_json_atomic(out / "meta.json", meta)
    return SimulationResult(out, len(files["scans"]), n_points, n_images, files)
