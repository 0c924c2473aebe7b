"""Benchmark of the cost grid (issue 3): full rasterisation and incremental updates.

Run: ``python bench/costmap.py [--repeats 15] [--monoforce]``. Prints medians over repeats.

1. Full build: 100k analysed points into a 400 x 400 grid (0.2 m) with every layer; target <= 20 ms.
   The cloud is a synthetic lidar-like scan (density falling with range, voxelised at 0.1 m) of hilly
   ground with trees (trunks T = 0, canopies overhead), a wall, a 3 m roof and rocks.
2. Incremental: the same grid, then updates that re-analyse the points of a disk of growing radius
   (and append new points at its rim); time per update against the cells it touched. The cost should
   follow the touched cells, not the map.
3. With ``--monoforce`` and when ``perception.TraversabilityAnalyser`` exists: the real scans of
   ``../shared/data/monoforce`` analysed, then rasterised; and each scan revealed in three sectors.

``--figures DIR`` draws the figures of ``docs/costmap.md`` instead.
"""

from __future__ import annotations

import argparse
import os
import statistics
import sys
import time
from pathlib import Path

# Run as a script, this file's folder comes first on sys.path and its name would hide the package.
sys.path[:] = [p for p in sys.path if Path(p or ".").resolve() != Path(__file__).resolve().parent]

import numpy as np  # noqa: E402

from costmap import CostmapBuilder, CostmapParams, build_costmap  # noqa: E402
from perception import AnalysedCloud, TravStackError, load_vehicle  # noqa: E402

VOXEL = 0.1
MONOFORCE = Path(__file__).resolve().parents[1].parent / "shared" / "data" / "monoforce"


def synthetic_scan(n_points: int = 100_000, *, size_m: float = 80.0, seed: int = 0) -> AnalysedCloud:
    """A lidar-like analysed cloud of ``n_points`` voxel means over a ``size_m`` square."""
    rng = np.random.default_rng(seed)
    c = size_m / 2
    m = int(n_points * 2.2)
    # ground: range density ~ 1/r (rings of a spinning lidar), heading uniform
    r = rng.uniform(1.5, c * 1.05, m)
    a = rng.uniform(0, 2 * np.pi, m)
    x, y = c + r * np.cos(a), c + r * np.sin(a)
    z = 0.5 * np.sin(x / 7.0) * np.cos(y / 9.0)
    ground = np.stack([x, y, z], 1)
    parts = [ground]
    kinds = [np.zeros(m, np.int8)]  # 0 ground, 1 obstacle surface, 2 overhead
    # trees: trunks (lethal) and canopies (overhead at 3-5 m)
    for tx, ty in rng.uniform(5, size_m - 5, (40, 2)):
        k = 300
        h = rng.uniform(0, 3, k)
        th = rng.uniform(0, 2 * np.pi, k)
        parts.append(np.stack([tx + 0.2 * np.cos(th), ty + 0.2 * np.sin(th), h], 1))
        kinds.append(np.ones(k, np.int8))
        cr = 2.0 * np.sqrt(rng.uniform(0, 1, 600))
        ca = rng.uniform(0, 2 * np.pi, 600)
        parts.append(np.stack([tx + cr * np.cos(ca), ty + cr * np.sin(ca), rng.uniform(3, 5, 600)], 1))
        kinds.append(np.full(600, 2, np.int8))
    # a wall and a 3 m roof
    wx = rng.uniform(10, 30, 3000)
    parts.append(np.stack([wx, np.full(3000, 60.0), rng.uniform(0, 2, 3000)], 1))
    kinds.append(np.ones(3000, np.int8))
    rx, ry = rng.uniform(50, 56, 3000), rng.uniform(20, 24, 3000)
    parts.append(np.stack([rx, ry, np.full(3000, 3.0)], 1))
    kinds.append(np.full(3000, 2, np.int8))
    xyz = np.concatenate(parts)
    kind = np.concatenate(kinds)
    keep = (xyz[:, :2] >= 0).all(1) & (xyz[:, :2] < size_m).all(1)
    xyz, kind = xyz[keep], kind[keep]
    # voxelise: one mean point per 0.1 m voxel
    vox = np.floor(xyz / VOXEL).astype(np.int64)
    _, first, inv = np.unique(vox, axis=0, return_index=True, return_inverse=True)
    counts = np.bincount(inv.ravel())
    mean = np.stack([np.bincount(inv.ravel(), xyz[:, d]) for d in range(3)], 1) / counts[:, None]
    kind = kind[first]
    pick = rng.permutation(len(mean))[:n_points]
    xyz, kind = mean[pick], kind[pick]
    n = len(xyz)
    in_roof = (xyz[:, 0] >= 50) & (xyz[:, 0] < 56) & (xyz[:, 1] >= 20) & (xyz[:, 1] < 24)
    t = np.where(kind == 0, rng.uniform(0.3, 1.0, n), 0.0).astype(np.float32)
    t[(kind == 0) & (rng.random(n) < 0.002)] = 0.0  # rocks
    surface = kind != 2
    t[~surface] = np.nan
    return AnalysedCloud(
        xyz=xyz,
        traversability=t,
        slope_deg=np.where(surface, rng.uniform(0, 20, n), np.nan),
        roughness=np.where(surface, rng.uniform(0, 0.05, n), np.nan),
        step_m=np.where(surface, rng.uniform(0, 0.1, n), np.nan),
        layer=np.where(kind == 2, 2, 1),
        surface=surface,
        gap_m=np.where(in_roof, 3.0, np.nan),
        class_id=rng.integers(-1, 25, n),
        updated=np.ones(n, bool),
        last_seen=np.zeros(n, np.int32),
        voxel_m=VOXEL,
    )


def _median_ms(fn, repeats: int, *, cpu: bool = False) -> float:
    """Median wall time of ``fn`` in ms (or process CPU time: steadier on a shared machine)."""
    clock = time.process_time if cpu else time.perf_counter
    fn()  # warm-up
    times = []
    for _ in range(repeats):
        t0 = clock()
        fn()
        times.append((clock() - t0) * 1e3)
    return statistics.median(times)


def bench_full(cloud: AnalysedCloud, repeats: int) -> None:
    rover = load_vehicle("rover")
    grid = build_costmap(cloud, rover, origin_xy_m=(0.0, 0.0), shape=(400, 400))

    def fixed():
        return build_costmap(cloud, rover, origin_xy_m=(0.0, 0.0), shape=(400, 400))

    ms = _median_ms(fixed, repeats)
    cpu = _median_ms(fixed, repeats, cpu=True)
    best = min(_median_ms(fixed, 1) for _ in range(repeats))
    auto = _median_ms(lambda: build_costmap(cloud, rover), repeats)
    known = int(np.count_nonzero(~np.isnan(grid.layers["traversability"])))
    print(f"full build, {len(cloud):,} points -> 400 x 400 cells ({known:,} known), all layers:")
    print(f"  fixed extent  median {ms:7.2f} ms   (target <= 20 ms: {'met' if ms <= 20 else 'NOT met'})")
    print(f"  fixed extent  median {cpu:7.2f} ms of process CPU time (all threads)")
    print(f"  fixed extent  best   {best:7.2f} ms wall (the least disturbed run of {repeats})")
    print(f"  auto extent   median {auto:7.2f} ms   (grid {build_costmap(cloud, 'rover').shape})")


def bench_incremental(cloud: AnalysedCloud, repeats: int) -> None:
    print("incremental update: re-analyse the points of a disk of radius R (and add 1% new points)")
    print(
        f"  {'R m':>5} {'points':>8} {'touched cells':>14} {'window cells':>13} {'median ms':>10} {'us/cell':>8}"
    )
    rng = np.random.default_rng(1)
    rover = load_vehicle("rover")
    first: list[float] = []
    xy = cloud.xyz[:, :2]
    for radius in (0.5, 1, 2, 4, 8, 16, 32):
        centre = np.array([40.0, 40.0])
        sel = np.flatnonzero(np.linalg.norm(xy - centre, axis=1) <= radius)
        k = max(len(sel) // 100, 1)
        ang = rng.uniform(0, 2 * np.pi, k)
        new_xy = centre + radius * np.stack([np.cos(ang), np.sin(ang)], 1)
        extra = {f: getattr(cloud, f)[:k].copy() for f in cloud.arrays()}
        extra["xyz"] = np.c_[new_xy, np.zeros(k)]
        grown = AnalysedCloud(
            **{f: np.concatenate([getattr(cloud, f), extra[f]]) for f in cloud.arrays()}, voxel_m=VOXEL
        )
        analysed = np.r_[sel, np.arange(len(cloud), len(grown))]
        times, touched, window = [], 0, 0
        for _ in range(repeats):
            builder = CostmapBuilder(rover, CostmapParams(), origin_xy_m=(0.0, 0.0), shape=(400, 400))
            builder.update(cloud)
            t0 = time.perf_counter()
            builder.update(cloud, np.array([0]))  # the first incremental update sorts the CSR index
            first.append((time.perf_counter() - t0) * 1e3)
            t0 = time.perf_counter()
            up = builder.update(grown, analysed)
            times.append((time.perf_counter() - t0) * 1e3)
            touched = up.cells_touched
            r0, r1, c0, c1 = up.window
            window = (r1 - r0) * (c1 - c0)
        ms = statistics.median(times)
        print(
            f"  {radius:5.1f} {len(analysed):8,} {touched:14,} {window:13,} {ms:10.2f} {1e3 * ms / max(touched, 1):8.1f}"
        )
    print(
        f"  (after each full rebuild, the first incremental update also sorts the point index: median "
        f"{statistics.median(first):.2f} ms for {len(cloud):,} points, not in the times above)"
    )


def _analyser_class():
    import perception

    cls = getattr(perception, "TraversabilityAnalyser", None)
    if cls is None:  # not exported yet: the module, if it exists
        try:
            from perception._analyser import TraversabilityAnalyser as cls
        except ImportError:
            return None
    return cls


def bench_monoforce(repeats: int) -> None:
    """Real scans: the analysed cloud rasterised at once; then a scan revealed in three 120 degree
    sectors, one update each (the second and third add new ground, as a turning robot sees it)."""
    analyser_cls = _analyser_class()
    if analyser_cls is None or not MONOFORCE.is_dir():
        print("monoforce: skipped (no perception.TraversabilityAnalyser yet, or no data)")
        return
    from perception.io import read_cloud

    rover = load_vehicle("rover")
    print("monoforce scans, rover, 0.2 m cells:")
    for scan in sorted(MONOFORCE.glob("*/clouds/*.npz")):
        points = read_cloud(scan)
        analyser = analyser_cls(rover)
        analyser.update(points)
        cloud = analyser.cloud
        ms = _median_ms(lambda cloud=cloud: build_costmap(cloud, rover), repeats)
        grid = build_costmap(cloud, rover)
        line = f"  {scan.parts[-3]:>10}: {len(cloud):7,} points -> {grid.shape} cells, full {ms:6.2f} ms;"
        sector = (np.degrees(np.arctan2(points[:, 1], points[:, 0])) + 180.0) // 120.0
        analyser, builder = analyser_cls(rover), CostmapBuilder(rover)
        for k in range(3):
            res = analyser.update(points[sector == k])
            t0 = time.perf_counter()
            up = builder.update(analyser.cloud, res.analysed)
            dt = (time.perf_counter() - t0) * 1e3
            line += f" sector {k + 1}: {up.cells_touched:,} cells {'full' if up.full else 'incr'} {dt:.1f} ms"
        print(line)


def figures(folder: Path) -> None:
    """The figures of docs/costmap.md."""
    from costmap import save_png

    folder.mkdir(parents=True, exist_ok=True)
    cloud = synthetic_scan()
    fork = build_costmap(cloud, "forklift")
    save_png(folder / "costmap_synthetic_cost.png", fork, "cost", title="cost, forklift, synthetic scan")
    save_png(
        folder / "costmap_synthetic_max_height.png",
        fork,
        "max_height",
        title="max_height, forklift (1.8-3.5 m) under a 3 m roof and tree canopies",
    )
    save_png(
        folder / "costmap_synthetic_lethal.png",
        fork,
        "lethal",
        title="lethal bits: 1 T=0, 2 height gap, 4 inflation",
    )
    analyser_cls = _analyser_class()
    if analyser_cls is not None and MONOFORCE.is_dir():
        from perception.io import read_cloud

        scan = sorted(MONOFORCE.glob("marv/clouds/*.npz"))[0]
        analyser = analyser_cls(load_vehicle("rover"))
        analyser.update(read_cloud(scan))
        grid = build_costmap(analyser.cloud, "rover")
        save_png(
            folder / "costmap_marv_cost.png", grid, "cost", title=f"cost, rover, monoforce marv {scan.stem}"
        )
        save_png(
            folder / "costmap_marv_traversability.png",
            grid,
            "traversability",
            title="traversability (min per cell), rover, monoforce marv",
        )
    print(f"figures in {folder}")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=15)
    ap.add_argument("--monoforce", action="store_true", help="also the real scans (needs the analyser)")
    ap.add_argument("--figures", type=Path, metavar="DIR", help="only draw the figures of docs/costmap.md")
    args = ap.parse_args()
    if args.figures:
        figures(args.figures)
        return
    print(f"load average {os.getloadavg()[0]:.2f} {os.getloadavg()[1]:.2f} (2 cores)")
    cloud = synthetic_scan()
    bench_full(cloud, args.repeats)
    bench_incremental(cloud, max(args.repeats // 3, 3))
    if args.monoforce:
        bench_monoforce(args.repeats)


if __name__ == "__main__":
    try:
        sys.exit(main())
    except TravStackError as e:  # a bad name, file or value: the message names it, no traceback
        sys.exit(f"{Path(__file__).name}: error: {e}")
