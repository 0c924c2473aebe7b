"""Benchmark of the simulator (issue 5): world build, BVH, LiDAR scans, camera images, truth.

Run: ``python bench/simulation.py [--repeats 15] [--scenario forest_trail]``. Prints medians over
repeats, in ms, and the load (``os.getloadavg``).

1. Build the scenario's world (heightfield + objects -> one mesh) and its BVH (first cast).
2. One scan of each preset from the middle of the trajectory: the full ``simulate_scan`` (cast, noise,
   world-frame points) and the bare ``RaycastingScene.cast_rays``; target: 64 x 1024 in <= 20 ms.
3. One 480 x 300 camera image (RGB + class mask, sun shadows) and the truth of the first vehicle.
4. The cost of vegetation (``--vegetation`` scenarios): one OS1-64 / OS1-128 scan of the world with
   and without its vegetation (the same world with the vegetation pieces and the vegetation-class
   objects left out), timed in alternation; the ratio is the price of tracing the rays through it.
"""

from __future__ import annotations

import argparse
import os
import statistics
import sys
import time
from dataclasses import replace
from pathlib import Path

# Run as a script, this file's folder comes first on sys.path and its name would hide the package.
sys.path[:] = [p for p in sys.path if Path(p or ".").resolve() != Path(__file__).resolve().parent]

import numpy as np  # noqa: E402

from perception import TravStackError  # noqa: E402
from scenarios import (  # noqa: E402
    LIDAR_PRESETS,
    build_world,
    compute_truth,
    load_scenario,
    render_view,
    simulate_scan,
)
from scenarios.sim._lidar import lidar_directions  # noqa: E402
from scenarios.sim._rig import camera_in_world  # noqa: E402
from scenarios.sim._trajectory import trajectory_poses  # noqa: E402


def _median_ms(fn, repeats: int) -> float:
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        times.append((time.perf_counter() - t0) * 1e3)
    return statistics.median(times)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=15)
    ap.add_argument("--scenario", default="forest_trail")
    ap.add_argument("--vegetation", nargs="*", default=["forest_trail", "forest_litter", "grass_slope"])
    args = ap.parse_args()
    import open3d as o3d

    sc = load_scenario(args.scenario)
    print(
        f"scenario {sc.name}: {sc.world.size_m[0]:g} x {sc.world.size_m[1]:g} m at {sc.world.resolution_m} m"
    )
    print(f"load average at start: {os.getloadavg()[0]:.2f} (1 min)")
    t0 = time.perf_counter()
    world = sc.build_world(0)
    t_build = (time.perf_counter() - t0) * 1e3
    _, poses = trajectory_poses(sc.passes[0].trajectory, world.heightfield)
    pose = poses[len(poses) // 2] @ sc.rig.T_base_lidar
    t0 = time.perf_counter()
    world.cast(pose[:3, 3], np.array([[0.0, 0.0, -1.0]]))
    t_bvh = (time.perf_counter() - t0) * 1e3
    print(
        f"world build: {t_build:.0f} ms ({len(world.triangles):,} triangles); BVH build + first cast: {t_bvh:.0f} ms"
    )

    rng = np.random.default_rng(0)
    print(f"{'lidar':<8} {'rays':>7} {'points':>7} {'scan ms':>8} {'cast_rays ms':>13}")
    for name, spec in LIDAR_PRESETS.items():
        dirs = lidar_directions(spec) @ pose[:3, :3].T
        rays = o3d.core.Tensor(
            np.concatenate([np.broadcast_to(pose[:3, 3], dirs.shape), dirs], 1).astype(np.float32)
        )
        scan = simulate_scan(world, spec, pose, rng)
        ms_scan = _median_ms(lambda spec=spec: simulate_scan(world, spec, pose, rng), args.repeats)
        ms_cast = _median_ms(lambda rays=rays: world.scene.cast_rays(rays), args.repeats)
        print(f"{name:<8} {spec.rays:>7} {len(scan):>7} {ms_scan:>8.1f} {ms_cast:>13.1f}")

    if sc.rig.cameras:
        cam = sc.rig.camera_models(sc.base_dir)[0]
        placed = camera_in_world(cam, poses[len(poses) // 2] @ sc.rig.T_base_camera(sc.rig.cameras[0]))
        render_view(world, placed)
        ms = _median_ms(lambda: render_view(world, placed), max(3, args.repeats // 3))
        print(f"camera {cam.width} x {cam.height}: {ms:.0f} ms per image (RGB + mask, shadows)")
    v = sc.vehicles[0]
    ms = _median_ms(lambda: compute_truth(world, v, params=sc.truth), 3)
    print(f"truth for {v.name} at {sc.truth.resolution_m} m: {ms:.0f} ms")
    for name in args.vegetation:
        _vegetation_cost(name, args.repeats)
    print(f"load average at end: {os.getloadavg()[0]:.2f} (1 min)")


def _vegetation_cost(name: str, repeats: int) -> None:
    """Scan time with and without the scenario's vegetation, alternating the two worlds."""
    from scenarios.sim._vegetation import VEGETATION_CLASSES, Vegetation

    sc = load_scenario(name)
    world = sc.build_world(0)
    spec = replace(
        sc.world,
        terrain=tuple(t for t in sc.world.terrain if not isinstance(t, Vegetation)),
        objects=tuple(o for o in sc.world.objects if getattr(o, "label", "") not in VEGETATION_CLASSES),
    )
    bare = build_world(spec, seed=sc.seed)
    _, poses = trajectory_poses(sc.passes[0].trajectory, world.heightfield)
    pose = poses[len(poses) // 2] @ sc.rig.T_base_lidar
    print(
        f"vegetation, {name} ({len(world.triangles):,} / {len(bare.triangles):,} triangles), load {os.getloadavg()[0]:.2f}:"
    )
    for lidar in ("OS1-64", "OS1-128"):
        lid = LIDAR_PRESETS[lidar]
        rng = np.random.default_rng(0)
        simulate_scan(world, lid, pose, rng)
        simulate_scan(bare, lid, pose, rng)
        times: dict[str, list[float]] = {"veg": [], "bare": []}
        for _ in range(repeats):
            for key, w in (("veg", world), ("bare", bare)):
                t0 = time.perf_counter()
                simulate_scan(w, lid, pose, rng)
                times[key].append((time.perf_counter() - t0) * 1e3)
        a, b = statistics.median(times["veg"]), statistics.median(times["bare"])
        dirs = lidar_directions(lid) @ pose[:3, :3].T
        hits = world.cast(pose[:3, 3], dirs, depth=rng.standard_exponential(len(dirs)))
        share = hits.in_vegetation[hits.hit].mean()
        print(
            f"  {lidar}: {a:.1f} ms with vegetation ({share:.0%} of the returns inside it), {b:.1f} ms without:"
            f" x{a / b:.2f}"
        )


if __name__ == "__main__":
    try:
        sys.exit(main())
    except TravStackError as e:  # a bad name, file or value: the message names it, no traceback
        sys.exit(f"{Path(__file__).name}: error: {e}")
