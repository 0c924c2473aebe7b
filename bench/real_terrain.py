"""Real terrain (issue 12): the analysis on real outdoor scans, scored where there is truth.

Run: ``python bench/real_terrain.py [--vehicles rover tall] [--out build/real_terrain]
[--figures docs/figures --tag after] [--json FILE] [--only kitti|monoforce] [--density]``.

1. **SemanticKITTI** (``../shared/data/semantickitti``: per-point labels): ``spvnas_000000`` and the
   three ``seq00`` frames, each alone in its lidar frame, and the three ``seq00`` frames fused with
   their poses. Each is analysed (``TraversabilityAnalyser.update(points, origin=...)``), rasterised
   at 0.2 m (``build_costmap``, the defaults) and scored within 25 m by
   ``scenarios.score_labelled_grid``: ground-only cells lethal by T or height gap and unknown,
   obstacle cells (trunk, pole, fence, building, car, person points 0.25 m to height_max above the
   labelled ground) lethal after inflation. For the fused case, how far its frames' ground heights
   differ where they overlap (:func:`ground_offsets`: registration).
2. **monoforce** (``../shared/data/monoforce``): every scan in its robot's ``base_footprint`` (the
   lidar extrinsic of its calibration; geometry only), through the CLI as a user runs it:
   ``trav analyse``, ``trav costmap`` and ``trav plan --start 0,0,0 --goal G`` with the defaults, G
   "6 m ahead on the visible trail or slope" by one rule for every scan (:func:`goal_ahead`).
   Reported: whether the plan succeeds, the free area connected to the robot's cell (non-lethal
   known cells, 4-connected, m^2) and its part within 45 deg of straight ahead (the camera's view)
   with how far it reaches, a sweep of 6 m goals across the view (:func:`sweep_plans`), the
   shares of the ground within 3 m / 3-6 m / 6-12 m with T > 0, and the voxels straight ahead lower
   than 0.25 m by range (:func:`low_returns_ahead`: is there seen ground where the goal would be).
3. ``--density``: the share of the voxels the robustness stage holds back with the density rule of
   ``docs/method.md`` (Section 7) off and on.

``--figures DIR --tag TAG`` draws ``DIR/real_terrain_<scan>_<TAG>.png`` (T top-down and the cost grid
with the plan), so a change can be shown before and after. The load average is printed.
"""

from __future__ import annotations

import argparse
import contextlib
import io
import json
import os
import sys
import time
from dataclasses import dataclass
from pathlib import Path

# Run as a script, this file's folder comes first on sys.path and its name would hide the package.
sys.path[:] = [p for p in sys.path if Path(p or ".").resolve() != Path(__file__).resolve().parent]

import numpy as np  # noqa: E402

from perception import TravStackError  # noqa: E402

DATA = Path(__file__).resolve().parents[1].parent / "shared" / "data"
KITTI = DATA / "semantickitti"
MONOFORCE = DATA / "monoforce"
ROBOTS = ("marv", "tradr", "tradr_2022", "husky", "husky_oru")
#: The goal: a known, non-lethal cell this far from the robot ...
GOAL_DISTANCE_M = 6.0
#: ... within this angle of straight ahead (the front camera's view), the one nearest straight ahead.
GOAL_HALF_ANGLE_DEG = 30.0
#: Headings of the goal sweep (every 15 deg across the view), deg.
SWEEP_DEG = tuple(range(-45, 46, 15))


def goal_ahead(
    grid, vehicle: str, *, distance_m: float = GOAL_DISTANCE_M, half_angle_deg: float = GOAL_HALF_ANGLE_DEG
):
    """The goal "6 m ahead on the visible trail or slope", by one rule for every scan: of the cells
    whose centre lies within half a cell of ``distance_m`` from the robot (base_footprint origin)
    and within ``half_angle_deg`` of straight ahead, the one nearest straight ahead that the
    planner takes as a goal (known, not lethal, the vehicle's body fits there at some heading);
    None when there is none. Whether a path reaches it is the plan's question, not the rule's."""
    from planner import plan

    h, w = grid.shape
    rows, cols = np.mgrid[0:h, 0:w]
    xy = grid.index_to_world(rows.ravel(), cols.ravel())
    d = np.hypot(xy[:, 0], xy[:, 1])
    heading = np.degrees(np.arctan2(xy[:, 1], xy[:, 0]))
    cost = np.asarray(grid.cost, dtype=np.float64).ravel()
    ok = (np.abs(d - distance_m) <= 0.5 * grid.resolution_m) & (np.abs(heading) <= half_angle_deg)
    ok &= np.isfinite(cost)
    for k in np.flatnonzero(ok)[np.argsort(np.abs(heading[ok]), kind="stable")]:
        goal = (round(float(xy[k, 0]), 2), round(float(xy[k, 1]), 2))
        p = plan(
            grid, (0.0, 0.0, 0.0), goal, vehicle=vehicle, seed=1, with_profile=False, raise_on_invalid=False
        )
        if p.status.value != "invalid_goal":
            return goal
    return None


def free_ahead(grid, *, half_angle_deg: float = 45.0) -> tuple[float, float]:
    """The part of the free area connected to the robot (:func:`free_area_m2`) that lies within
    ``half_angle_deg`` of straight ahead (the camera's view): its area, m^2, and how far it reaches, m."""
    from scipy import ndimage

    free = np.isfinite(grid.cost)
    lab, _ = ndimage.label(free)
    r, c, inside = grid.world_to_index(np.zeros((1, 2)))
    if not inside[0] or lab[r[0], c[0]] == 0:
        return 0.0, 0.0
    rr, cc = np.nonzero(lab == lab[r[0], c[0]])
    xy = grid.index_to_world(rr, cc)
    ahead = np.abs(np.degrees(np.arctan2(xy[:, 1], xy[:, 0]))) <= half_angle_deg
    reach = float(np.hypot(xy[ahead, 0], xy[ahead, 1]).max()) if ahead.any() else 0.0
    return float(np.count_nonzero(ahead) * grid.resolution_m**2), reach


def sweep_plans(grid, vehicle: str) -> str:
    """One letter per heading of :data:`SWEEP_DEG` for a goal ``GOAL_DISTANCE_M`` away: Y planned,
    n no path, g goal lethal or unknown, s start invalid (``planner.plan``, the CLI's defaults)."""
    from planner import plan

    out = []
    for deg in SWEEP_DEG:
        a = np.radians(deg)
        goal = (GOAL_DISTANCE_M * np.cos(a), GOAL_DISTANCE_M * np.sin(a))
        p = plan(
            grid, (0.0, 0.0, 0.0), goal, vehicle=vehicle, seed=1, with_profile=False, raise_on_invalid=False
        )
        out.append({"ok": "Y", "no_path": "n", "invalid_goal": "g", "invalid_start": "s"}[p.status.value])
    return "".join(out)


@dataclass(frozen=True)
class KittiCase:
    """One scored SemanticKITTI input: its frames (each (scan, labels, pose))."""

    name: str
    frames: tuple[tuple[Path, Path, np.ndarray], ...]
    register: bool = False


def kitti_cases() -> list[KittiCase]:
    """spvnas_000000, the three seq00 frames alone, seq00 fused with the given poses, and seq00
    fused with each pose refined against the database (``register_scan``, as ``trav analyse
    --register`` does)."""
    from scenarios import read_semantickitti_poses

    cases = [
        KittiCase(
            "spvnas_000000",
            ((KITTI / "spvnas_000000" / "000000.bin", KITTI / "spvnas_000000" / "000000.label", np.eye(4)),),
        )
    ]
    seq = KITTI / "seq00"
    poses = read_semantickitti_poses(seq)
    frames = tuple(
        (seq / "velodyne" / f"{i:06d}.bin", seq / "labels" / f"{i:06d}.label", poses[i]) for i in range(3)
    )
    cases += [KittiCase(f"seq00_{i:06d}", ((f[0], f[1], np.eye(4)),)) for i, f in enumerate(frames)]
    cases.append(KittiCase("seq00_fused", frames))
    cases.append(KittiCase("seq00_registered", frames, register=True))
    return cases


def ground_offsets(case: KittiCase, *, cell_m: float = 0.5, min_points: int = 5) -> list[tuple]:
    """How well the frames of a fused case agree on the ground: for each pair of frames, the 0.5 m
    cells where both hold >= ``min_points`` ground-labelled points (road, parking, sidewalk, other
    ground, terrain; world frame), and the median and the share above 5 cm of the difference of their
    median heights (pose and per-scan errors make the fused ground two surfaces a few cm apart).
    Returns ``(i, j, cells, median_dz_m, share_above_5cm)`` per pair."""
    from scenarios import read_semantickitti
    from scenarios._labelled import KITTI_GROUND

    medians = []
    for scan, labels, pose in case.frames:
        pts, sem = read_semantickitti(scan, labels)
        w = (pts @ pose[:3, :3].T + pose[:3, 3])[np.isin(sem, KITTI_GROUND)]
        ij = np.floor(w[:, :2] / cell_m).astype(np.int64)
        key = (ij[:, 0] + (1 << 20)) << 21 | (ij[:, 1] + (1 << 20))
        order = np.lexsort((w[:, 2], key))
        key, z = key[order], w[order, 2]
        cells, start, count = np.unique(key, return_index=True, return_counts=True)
        lo, hi = start + (count - 1) // 2, start + count // 2  # the middle one or two of each sorted run
        med = 0.5 * (z[lo] + z[hi])
        keep = count >= min_points
        medians.append((cells[keep], med[keep]))
    out = []
    for i in range(len(medians)):
        for j in range(i + 1, len(medians)):
            _, a_idx, b_idx = np.intersect1d(medians[i][0], medians[j][0], return_indices=True)
            dz = medians[j][1][b_idx] - medians[i][1][a_idx]
            if len(dz):
                out.append((i, j, len(dz), float(np.median(dz)), float(np.mean(np.abs(dz) > 0.05))))
    return out


def run_kitti(case: KittiCase, vehicle: str, params=None) -> dict[str, object]:
    """Analyse, rasterise and score one case for one vehicle."""
    from costmap import build_costmap
    from perception import RegistrationParams, TraversabilityAnalyser, load_vehicle, register_scan
    from scenarios import read_semantickitti, score_labelled_grid

    veh = load_vehicle(vehicle)
    ana = TraversabilityAnalyser(veh, params)
    all_pts, all_sem, ms, regs, poses = [], [], [], [], []
    for scan, labels, pose in case.frames:
        pts, sem = read_semantickitti(scan, labels)
        if case.register and len(ana):
            t0 = time.perf_counter()
            near = ana.points_near(pose[:3, 3], RegistrationParams().range_m)
            reg = register_scan(near, pts @ pose[:3, :3].T + pose[:3, 3], pose[:3, 3])
            regs.append({**reg.to_dict(), "ms": (time.perf_counter() - t0) * 1e3})
            pose = reg.correction @ pose
        poses.append(pose)
        world = pts @ pose[:3, :3].T + pose[:3, 3]
        t0 = time.perf_counter()
        ana.update(world, origin=pose[:3, 3])
        ms.append((time.perf_counter() - t0) * 1e3)
        all_pts.append(world)
        all_sem.append(sem)
    t0 = time.perf_counter()
    grid = build_costmap(ana.cloud, veh)
    grid_ms = (time.perf_counter() - t0) * 1e3
    last = case.frames[-1][2][:2, 3]
    scores = score_labelled_grid(
        grid, np.concatenate(all_pts), np.concatenate(all_sem), height_max=veh.height_max, sensor_xy=last
    )
    return {
        "case": case.name,
        "vehicle": vehicle,
        **scores.as_dict(),
        "analysis_ms": ms,
        "grid_ms": grid_ms,
        "registration": regs,
        "_poses": poses,
        "_grid": grid,
        "_cloud": ana.cloud,
    }


def _trav(args: list[str]) -> tuple[int, str]:
    """``trav ARGS`` in this process; (exit code, stderr + stdout)."""
    from scenarios.cli import main as trav

    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        try:
            code = trav(args)
        except SystemExit as exc:  # argparse
            code = int(exc.code or 0)
    return int(code or 0), (err.getvalue() + out.getvalue()).strip()


def free_area_m2(grid, start_xy=(0.0, 0.0)) -> float:
    """Area of the non-lethal known cells 4-connected to the cell of ``start_xy``, m^2."""
    from scipy import ndimage

    free = np.isfinite(grid.cost)
    lab, _ = ndimage.label(free)
    r, c, inside = grid.world_to_index(np.asarray([start_xy], dtype=np.float64))
    if not inside[0] or lab[r[0], c[0]] == 0:
        return 0.0
    return float(np.count_nonzero(lab == lab[r[0], c[0]]) * grid.resolution_m**2)


def ground_shares(cloud) -> dict[str, float]:
    """Shares T > 0 / T = 0 / unknown of the lowest surface voxel of each column, by range band."""
    surf = cloud.surface
    xyz = cloud.xyz[surf]
    t = cloud.traversability[surf]
    col = np.floor(xyz[:, :2] / cloud.voxel_m).astype(np.int64)
    key = col[:, 0] * 1_000_003 + col[:, 1]
    order = np.lexsort((xyz[:, 2], key))
    first = order[np.r_[True, key[order][1:] != key[order][:-1]]]
    rng = np.hypot(xyz[first, 0], xyz[first, 1])
    out = {}
    for lo, hi in ((0.0, 3.0), (3.0, 6.0), (6.0, 12.0)):
        m = (rng >= lo) & (rng < hi)
        n = max(1, int(m.sum()))
        tt = t[first][m]
        out[f"ground_{lo:g}_{hi:g}_traversable"] = float(np.count_nonzero(tt > 0) / n)
        out[f"ground_{lo:g}_{hi:g}_lethal"] = float(np.count_nonzero(tt == 0) / n)
    return out


#: Range bins straight ahead (m along x of base_footprint) for :func:`low_returns_ahead`.
AHEAD_BINS_M = ((1.0, 3.0), (3.0, 4.5), (4.5, 6.0), (6.0, 8.0))


def low_returns_ahead(cloud, *, half_width_m: float = 1.0, low_m: float = 0.25) -> dict[str, int]:
    """Voxels straight ahead (``|y| < half_width_m``, base_footprint) lower than ``low_m`` above the
    robot's contact plane, per range bin of :data:`AHEAD_BINS_M`: whether the scan sees any ground
    where a goal "6 m ahead on the trail" would lie (on level ground; a slope rises out of it)."""
    x, y, z = cloud.xyz[:, 0], cloud.xyz[:, 1], cloud.xyz[:, 2]
    near = (np.abs(y) < half_width_m) & (z < low_m)
    return {
        f"low_{lo:g}_{hi:g}": int(np.count_nonzero(near & (x >= lo) & (x < hi))) for lo, hi in AHEAD_BINS_M
    }


def run_monoforce(robot: str, vehicle: str, out: Path) -> dict:
    """The CLI on one monoforce scan in base_footprint: analyse, costmap, plan to :func:`goal_ahead`."""
    from costmap import load_grid
    from perception import load_analysed

    root = MONOFORCE / robot
    d = out / robot
    d.mkdir(parents=True, exist_ok=True)
    cloud_file = sorted((root / "clouds").glob("*.npz"))[0]
    t0 = time.perf_counter()
    code, msg = _trav(
        [
            "analyse",
            str(cloud_file),
            "--extrinsics",
            str(root / "calibration" / "transformations.yaml"),
            "--world-frame",
            "base_footprint",
            "--vehicle",
            vehicle,
            "-o",
            str(d / "analysed.npz"),
        ]
    )
    analyse_s = time.perf_counter() - t0
    if code:
        return {"robot": robot, "vehicle": vehicle, "error": msg}
    code, msg = _trav(["costmap", str(d / "analysed.npz"), "--vehicle", vehicle, "-o", str(d / "grid.npz")])
    if code:
        return {"robot": robot, "vehicle": vehicle, "error": msg}
    grid = load_grid(d / "grid.npz")
    cloud = load_analysed(d / "analysed.npz")
    goal = goal_ahead(grid, vehicle)
    plan_code, plan_msg, plan_s = 1, f"no cell {GOAL_DISTANCE_M:g} m ahead the planner takes as a goal", 0.0
    if goal is not None:
        t0 = time.perf_counter()
        plan_code, plan_msg = _trav(
            [
                "plan",
                str(d / "grid.npz"),
                "--vehicle",
                vehicle,
                "--start",
                "0,0,0",
                "--goal",
                f"{goal[0]:.2f},{goal[1]:.2f}",
                "-o",
                str(d / "plan.json"),
            ]
        )
        plan_s = time.perf_counter() - t0
    ahead_m2, reach_m = free_ahead(grid)
    row = {
        "robot": robot,
        "vehicle": vehicle,
        "goal": goal,
        "plan_ok": plan_code == 0,
        "plan_message": plan_msg.splitlines()[-1:],
        "free_area_m2": free_area_m2(grid),
        "free_ahead_m2": ahead_m2,
        "free_ahead_reach_m": reach_m,
        "sweep": sweep_plans(grid, vehicle),
        "analyse_s": analyse_s,
        "plan_s": plan_s,
        **ground_shares(cloud),
        **low_returns_ahead(cloud),
    }
    if plan_code == 0:
        plan = json.loads((d / "plan.json").read_text())
        row["path_length_m"] = plan.get("length_m")
    row["_grid"], row["_cloud"] = grid, cloud
    row["_plan"] = json.loads((d / "plan.json").read_text()) if plan_code == 0 else None
    return row


def density_inputs():
    """(name, points, sensor origin, far range) for the held-back comparison: every monoforce scan
    in base_footprint and two SemanticKITTI frames in their lidar frame."""
    from perception.io import read_cloud, read_transforms
    from scenarios import read_semantickitti

    for robot in ROBOTS:
        root = MONOFORCE / robot
        pts = read_cloud(sorted((root / "clouds").glob("*.npz"))[0])
        t = read_transforms(root / "calibration" / "transformations.yaml").lookup(
            "base_footprint", "os_sensor"
        )
        pts = pts[np.isfinite(pts).all(axis=1)] @ t[:3, :3].T + t[:3, 3]
        yield robot, pts, t[:3, 3], 20.0
    for name, scan in (
        ("spvnas_000000", KITTI / "spvnas_000000" / "000000.bin"),
        ("seq00_000000", KITTI / "seq00" / "velodyne" / "000000.bin"),
    ):
        yield name, read_semantickitti(scan)[0], np.zeros(3), 25.0


def held_back(pts, origin, far_m: float, density_max_m: float) -> tuple[float, float, int]:
    """Share of the voxels held back by the robustness stage (all, and beyond ``far_m``), and how
    many voxels lie beyond it."""
    from perception import UNCONFIRMED_LAYER, AnalysisParams, TraversabilityAnalyser

    ana = TraversabilityAnalyser("tall", AnalysisParams(support_density_max_m=density_max_m))
    ana.update(pts, origin=origin)
    c = ana.cloud
    held = c.layer == UNCONFIRMED_LAYER
    far = np.linalg.norm(c.xyz - origin, axis=1) > far_m
    return float(held.mean()), float(held[far].mean()) if far.any() else 0.0, int(far.sum())


def draw(row: dict, path: Path, title: str, view_m: float) -> None:
    """T top-down and the cost grid (with the plan if any)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    cloud, grid = row["_cloud"], row["_grid"]
    fig, axes = plt.subplots(1, 2, figsize=(12, 5.6), constrained_layout=True)
    surf = cloud.surface
    xyz, t = cloud.xyz, cloud.traversability
    ax = axes[0]
    ax.scatter(xyz[~surf, 0], xyz[~surf, 1], s=0.3, c="0.85", label="overhead / held back")
    unk = surf & np.isnan(t)
    ax.scatter(xyz[unk, 0], xyz[unk, 1], s=0.5, c="0.55", label="unknown")
    ok = surf & np.isfinite(t)
    order = np.argsort(xyz[ok, 2])
    sc = ax.scatter(
        xyz[ok, 0][order], xyz[ok, 1][order], s=0.6, c=t[ok][order], cmap="RdYlGn", vmin=0, vmax=1
    )
    fig.colorbar(sc, ax=ax, label="T")
    ax.set_title(f"{title}: T per point")
    cost = np.asarray(grid.cost, dtype=np.float64)
    img = np.where(np.isposinf(cost), -1.0, np.log10(np.where(np.isfinite(cost), cost, np.nan)))
    x0, x1, y0, y1 = grid.extent_m
    ax = axes[1]
    shown = np.ma.masked_invalid(img)
    cmap = plt.get_cmap("viridis").copy()
    cmap.set_under("black")
    cmap.set_bad("0.8")
    im = ax.imshow(
        shown, origin="lower", extent=(x0, x1, y0, y1), cmap=cmap, vmin=0, vmax=1.2, interpolation="nearest"
    )
    fig.colorbar(im, ax=ax, label="log10 cost per m (black lethal, grey unknown)")
    plan = row.get("_plan")
    if plan and plan.get("poses"):
        p = np.asarray(plan["poses"], dtype=np.float64)
        ax.plot(p[:, 0], p[:, 1], "m-", lw=2, label="plan")
    ax.set_title(f"{title}: cost grid" + ("" if plan else " (no plan)"))
    for ax in axes:
        ax.plot(0, 0, "mo", ms=6)
        ax.set_xlim(-view_m, view_m)
        ax.set_ylim(-view_m, view_m)
        ax.set_aspect("equal")
        ax.set_xlabel("x, m")
        ax.set_ylabel("y, m")
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=90)
    plt.close(fig)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--vehicles", nargs="+", default=["rover", "tall"])
    ap.add_argument("--out", type=Path, default=Path("build/real_terrain"))
    ap.add_argument("--only", choices=("kitti", "monoforce"))
    ap.add_argument("--figures", type=Path, help="draw figures into this folder")
    ap.add_argument("--tag", default="after", help="figure name suffix (before / after)")
    ap.add_argument("--json", type=Path, help="write every row as JSON")
    ap.add_argument(
        "--density", action="store_true", help="also: held-back voxels with the density rule off/on"
    )
    ap.add_argument(
        "--set",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="an AnalysisParams field for the SemanticKITTI runs (repeatable)",
    )
    a = ap.parse_args(argv)
    from dataclasses import fields

    from perception import AnalysisParams

    kinds = {f.name: type(f.default) for f in fields(AnalysisParams)}
    params = AnalysisParams(**{k: kinds[k](v) for k, v in (s.split("=", 1) for s in a.set)}).validate()
    print(f"load average {os.getloadavg()[0]:.1f} on {os.cpu_count()} cores")
    rows: list[dict] = []
    if a.only != "monoforce":
        print(
            "\nSemanticKITTI, 0.2 m cells within 25 m (ground: lethal by T/gap, unknown; obstacles: lethal inflated)"
        )
        print(
            f"{'case':15s} {'vehicle':8s} {'ground':>7s} {'lethal':>7s} {'unknown':>8s} {'obst.':>6s} {'lethal':>7s} {'ms':>6s}"
        )
        for case in kitti_cases():
            for v in a.vehicles:
                r = run_kitti(case, v, params)
                rows.append(r)
                print(
                    f"{r['case']:15s} {v:8s} {r['ground_cells']:7d} {r['ground_lethal']:7.1%} {r['ground_unknown']:8.1%} "
                    f"{r['obstacle_cells']:6d} {r['obstacle_lethal']:7.1%} {np.median(r['analysis_ms']):6.0f}"
                )
                if a.figures and v == a.vehicles[0] and case.name in ("spvnas_000000", "seq00_fused"):
                    draw(r, a.figures / f"real_terrain_{case.name}_{a.tag}.png", f"{case.name} / {v}", 25.0)
                for reg in r["registration"]:
                    print(
                        f"  {'accepted' if reg['accepted'] else 'refused: ' + reg['reason']}: "
                        f"{reg['translation_m'] * 100:.1f} cm, {reg['rotation_deg']:.2f} deg, fitness {reg['fitness']:.2f}, "
                        f"{reg['ms']:.0f} ms"
                    )
            if len(case.frames) > 1:
                fused = KittiCase(
                    case.name, tuple((f[0], f[1], P) for f, P in zip(case.frames, r["_poses"], strict=True))
                )
                pairs = ", ".join(
                    f"{i}-{j}: {dz * 100:+.1f} cm median ({share:.0%} of {n} cells > 5 cm)"
                    for i, j, n, dz, share in ground_offsets(fused)
                )
                print(
                    f"  {case.name}: ground height between frames where they overlap (0.5 m cells): {pairs}"
                )
    if a.only != "kitti":
        print(
            f"\nmonoforce in base_footprint (geometry only): trav analyse / costmap / plan --start 0,0,0 --goal "
            f"(the cell {GOAL_DISTANCE_M:g} m away nearest straight ahead within "
            f"+-{GOAL_HALF_ANGLE_DEG:g} deg that the planner takes as a goal); sweep: {GOAL_DISTANCE_M:g} m goals at {SWEEP_DEG[0]}..{SWEEP_DEG[-1]} deg"
        )
        print(
            f"{'robot':11s} {'vehicle':8s} {'goal':>12s} {'plan':5s} {'free m2':>8s} {'ahead m2':>9s} {'reach':>6s} "
            f"{'sweep':>8s} {'T>0 0-3':>8s} {'3-6':>5s} {'6-12':>5s}  message"
        )
        for robot in ROBOTS:
            r = run_monoforce(robot, a.vehicles[0], a.out)
            rows.append(r)
            if "error" in r:
                print(f"{robot:11s} error: {r['error']}")
                continue
            goal = "none" if r["goal"] is None else f"({r['goal'][0]:.1f}, {r['goal'][1]:.1f})"
            print(
                f"{robot:11s} {r['vehicle']:8s} {goal:>12s} {'ok' if r['plan_ok'] else 'FAIL':5s} "
                f"{r['free_area_m2']:8.1f} {r['free_ahead_m2']:9.1f} {r['free_ahead_reach_m']:6.1f} {r['sweep']:>8s} "
                f"{r['ground_0_3_traversable']:8.0%} {r['ground_3_6_traversable']:5.0%} {r['ground_6_12_traversable']:5.0%}  "
                f"{'' if r['plan_ok'] else ' '.join(r['plan_message'])[:80]}"
            )
            if a.figures:
                draw(r, a.figures / f"real_terrain_{robot}_{a.tag}.png", f"{robot} / {r['vehicle']}", 10.0)
        bins = "  ".join(f"{lo:g}-{hi:g} m" for lo, hi in AHEAD_BINS_M)
        print(f"\nvoxels straight ahead (|y| < 1 m) lower than 0.25 m, by range: {bins}")
        for r in rows:
            if "error" not in r and "low_1_3" in r:
                print(
                    f"{r['robot']:11s} "
                    + "  ".join(f"{r[f'low_{lo:g}_{hi:g}']:7d}" for lo, hi in AHEAD_BINS_M)
                )
    if a.density:
        print(
            "\nsparse data (Section 7 of docs/method.md): voxels held back, density rule off -> on (vehicle tall)"
        )
        for name, pts, origin, far_m in density_inputs():
            held = [held_back(pts, origin, far_m, dm) for dm in (0.0, params.support_density_max_m)]
            (h0, f0, nf), (h1, f1, _) = held
            print(
                f"  {name:15s} {h0:5.1%} -> {h1:5.1%}   beyond {far_m:g} m ({nf} voxels): {f0:4.0%} -> {f1:4.0%}"
            )
    print(f"\nload average {os.getloadavg()[0]:.1f}")
    if a.json:
        clean = [{k: v for k, v in r.items() if not k.startswith("_")} for r in rows]
        a.json.parent.mkdir(parents=True, exist_ok=True)
        a.json.write_text(json.dumps(clean, indent=1))
    return 0


if __name__ == "__main__":
    try:
        sys.exit(main())
    except TravStackError as e:  # a bad name, file or value: the message names it, no traceback
        sys.exit(f"{Path(__file__).name}: error: {e}")
