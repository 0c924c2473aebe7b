"""Benchmark of the traversability analysis (issue 2, section 6) on the real Ouster scans of monoforce.

For each scan (marv, tradr, tradr_2022; 131,072 rows, 60-95k valid points) at 0.1 m voxels:

1. ``full``: one update into an empty database (a fresh analyser each repeat);
2. ``same``: the same scan again into that database (must analyse nothing);
3. ``sequence``: 50 overlapping scans of one area, fused in turn: the scan shifted by small
   offsets, seeded Gaussian jitter of ``--jitter`` m per axis around one pose (centimetre pose noise
   when a robot re-scans an area), plus an optional drift of ``--step`` m per scan along x (a stress
   case: a static scan shifted in the world smears every surface over the drift); reports the first
   and the 50th update (and the median of updates 41-50).

Medians over ``--repeats`` (>= 5) runs, in milliseconds, per stage and in total; CPU time
(``time.process_time``) beside wall time, because this machine is shared. Targets: full <= 100 ms,
same <= 0.2 x full, 50th <= 1.5 x first.

``--moving SCENARIO``: a physically moving sensor: 50 simulated scans (the scenario's OS1-64, its
noise) taken every ``--move-step`` m along the scenario's path in its static world, each fused with
its sensor origin; reports the 1st and the 50th update, the database size and what the 50th update
measured (new, same, changed voxels, analysed points).

``--shifted SCAN``: issue 14's own moving case: one monoforce scan fused ``--shifted-scans`` (30)
times, shifted ``--shift-step`` (2) m further along x each time, its origin with it; reports scans
1, 10 and the last, their ratio, the points analysed, the map's size and the peak resident memory
(medians over 3 rounds). The shifted copies put conflicting surfaces over the overlap, so this is
not a static world (``--moving`` is).

``--camera-votes SCENARIO``: the class votes of the camera path (the segmentation network on the
scenario's simulated images, all its frames fused): voted classes per voxel and the state per voxel.

``--real``: the robustness stage on every monoforce scan: voxels held back (by range), and the
lethal share (T = 0) of the assessed surface points with the stage off and on, after one scan and
after the 50-scan jittered sequence (re-scans confirm what one scan could not).

``--params FILE.toml``: the ``[analysis]`` keys of a params file over the defaults (as
``trav analyse --params``), e.g. ``noise_tolerance_m`` or ``change_threshold_m`` for every case above.

Usage: ``python bench/perception.py [--repeats 5] [--scans marv tradr tradr_2022] [--jitter 0.02] [--step 0]
[--moving forest_trail] [--move-step 0.2] [--shifted marv] [--camera-votes forest_trail] [--real]
[--params FILE.toml]``
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from itertools import islice, pairwise
from pathlib import Path

# Run as a script, this file's folder comes first on sys.path and its name would hide the package.
sys.path[:] = [p for p in sys.path if Path(p or ".").resolve() != Path(__file__).resolve().parent]

import numpy as np  # noqa: E402

from costmap import load_params  # noqa: E402
from perception import (  # noqa: E402
    NUM_CLASSES,
    AnalysisParams,
    TraversabilityAnalyser,
    TravStackError,
    retain_freed_memory,
)
from perception.io import read_cloud  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
DATA = Path(os.environ.get("TRAV_SHARED_DATA", ROOT.parent / "shared" / "data")) / "monoforce"


_NOT_STAGES = ("total", "cpu", "analysed")


def _timed_update(
    analyser: TraversabilityAnalyser, points: np.ndarray, origin: np.ndarray
) -> dict[str, float]:
    c0 = time.process_time()
    res = analyser.update(points, origin=origin)
    cpu = (time.process_time() - c0) * 1e3
    row = dict(res.stats.timings_ms)
    row["total"] = res.stats.total_ms
    row["cpu"] = cpu
    row["analysed"] = res.stats.analysed
    return row


def _median(rows: list[dict[str, float]]) -> dict[str, float]:
    return {k: float(np.median([r[k] for r in rows])) for k in rows[0]}


def _line(label: str, m: dict[str, float]) -> str:
    stages = " ".join(f"{k}={v:.1f}" for k, v in m.items() if k not in _NOT_STAGES and v >= 0.05)
    return (
        f"  {label:<9} total {m['total']:7.1f} ms  cpu {m['cpu']:7.1f} ms  analysed {int(m['analysed']):6d}  "
        f"[{stages}]"
    )


def floor_ms(pts: np.ndarray, voxel_m: float) -> float:
    """The floor issue 14 compares with: a plain numpy voxelise and per-voxel max height of the
    scan (finite rows, integer voxel keys, unique with inverse, ``np.maximum.at``), ms wall."""
    t0 = time.perf_counter()
    p = pts[np.isfinite(pts).all(axis=1)]
    ijk = np.floor(p / voxel_m).astype(np.int64)
    keys = (ijk[:, 0] << 42) ^ (ijk[:, 1] << 21) ^ (ijk[:, 2] & ((1 << 21) - 1))
    uniq, inv = np.unique(keys, return_inverse=True)
    top = np.full(len(uniq), -np.inf)
    np.maximum.at(top, inv, p[:, 2])
    return (time.perf_counter() - t0) * 1e3


def bench_scan(name: str, repeats: int, step_m: float, jitter_m: float, n_seq: int, params: AnalysisParams):
    path = next((DATA / name / "clouds").glob("*.npz"))
    pts = read_cloud(path)
    valid = int(np.isfinite(pts).all(axis=1).sum())
    print(f"{name}: {path.name}, {len(pts)} rows, {valid} valid points")
    full, same, first, last, tail = [], [], [], [], []
    sensor = np.zeros(3)  # the scans are in their sensor's frame
    TraversabilityAnalyser("tall", params).update(pts, origin=sensor)  # warm-up (imports, caches)
    floors = []
    for _ in range(repeats):  # interleaved with the analysis: the same machine state
        floors.append(floor_ms(pts, params.voxel_m))
        ana = TraversabilityAnalyser("tall", params)
        full.append(_timed_update(ana, pts, sensor))
        same.append(_timed_update(ana, pts, sensor))
    rng = np.random.default_rng(0)
    for _ in range(repeats):
        ana = TraversabilityAnalyser("tall", params)
        rows = []
        for k in range(n_seq):
            offset = np.array([k * step_m, 0.0, 0.0]) + rng.normal(0.0, jitter_m, 3)
            rows.append(_timed_update(ana, pts + offset, offset))
        first.append(rows[0])
        last.append(rows[-1])
        tail.append(_median(rows[-10:]))
        db, held = len(ana), ana.update(np.zeros((0, 3))).stats.unconfirmed
    mf, ms, m1, mn, mt = (_median(x) for x in (full, same, first, last, tail))
    print(_line("full", mf))
    print(_line("same", ms))
    print(_line("seq #1", m1))
    print(_line(f"seq #{n_seq}", mn))
    print(_line("seq 41-50", mt))
    print(
        f"  -> full {mf['total']:.1f} ms (target <= 100: {'met' if mf['total'] <= 100 else 'NOT met'}; "
        f"issue 14's <= 40: {'met' if mf['total'] <= 40 else 'NOT met'}); numpy voxelise + max height "
        f"{np.median(floors):.1f} ms in the same run, full / floor {mf['total'] / np.median(floors):.1f} "
        f"(<= 2: {'met' if mf['total'] <= 2 * np.median(floors) else 'NOT met'}); "
        f"same/full {ms['total'] / mf['total']:.3f} (<= 0.2: {'met' if ms['total'] <= 0.2 * mf['total'] else 'NOT met'}); "
        f"#{n_seq}/#1 {mn['total'] / m1['total']:.2f} (<= 1.5: {'met' if mn['total'] <= 1.5 * m1['total'] else 'NOT met'}); "
        f"database after the sequence {db} voxels ({held} held back)"
    )
    return mf, ms, m1, mn


def bench_moving(name: str, repeats: int, step_m: float, n_seq: int, params: AnalysisParams) -> None:
    """50 scans of a sensor moving through a static simulated world (the scenario's first pass)."""
    from dataclasses import replace

    from scenarios import iter_frames, load_scenario

    sc = load_scenario(name)
    tr = sc.passes[0].trajectory
    way = np.asarray(tr.waypoints_m, dtype=np.float64)
    length = float(np.hypot(*np.diff(way, axis=0).T).sum())
    step_m = min(step_m, length / (n_seq - 1))
    frames = list(islice(iter_frames(sc.first_pass(spacing_m=step_m), images=False), n_seq))
    print(f"moving sensor in {name}: {len(frames)} scans, {step_m:.2f} m apart "
          f"({np.mean([len(f) for f in frames]):.0f} points each), {sc.rig.lidar.name}")  # fmt: skip
    for label, p in (("stage on", params), ("stage off", replace(params, support_min_points=0))):
        first, last, tail, dbs, held, per_voxel, last_stats = [], [], [], [], [], [], None
        for _ in range(repeats):
            ana = TraversabilityAnalyser("tall", p)
            rows = []
            for fr in frames:
                c0 = time.process_time()
                res = ana.update(fr.points, class_ids=fr.class_ids, origin=fr.origin)
                row = dict(res.stats.timings_ms, total=res.stats.total_ms, cpu=(time.process_time() - c0) * 1e3,
                           analysed=res.stats.analysed)  # fmt: skip
                rows.append(row)
                last_stats = res.stats
            first.append(rows[0])
            last.append(rows[-1])
            tail.append(_median(rows[-10:]))
            dbs.append(len(ana))
            held.append(last_stats.unconfirmed)
            per_voxel.append(_bytes_per_voxel(ana))
        m1, mn, mt = _median(first), _median(last), _median(tail)
        print(f" {label}:")
        print(_line("seq #1", m1))
        print(_line(f"seq #{len(frames)}", mn))
        print(_line("seq 41-50", mt))
        st = last_stats
        print(f"  -> #{len(frames)}/#1 {mn['total'] / m1['total']:.2f} (cpu {mn['cpu'] / m1['cpu']:.2f}); database "
              f"{dbs[-1]} voxels ({held[-1]} held back) after {len(frames)} scans; the last scan: {st.voxels} voxels, "
              f"{st.new} new, {st.same} same, {st.changed} changed, {st.confirmed} confirmed, {st.analysed} analysed; "
              f"state {per_voxel[-1][0]:.0f} B per voxel (in memory with the key index "
              f"{per_voxel[-1][1]:.0f} B, allocated {per_voxel[-1][2]:.0f} B)")  # fmt: skip
        # the control: the last scan alone into an empty database (its scene may hold more than the first's)
        alone = []
        for _ in range(repeats):
            fresh = TraversabilityAnalyser("tall", p)
            res = fresh.update(frames[-1].points, class_ids=frames[-1].class_ids, origin=frames[-1].origin)
            alone.append(res.stats)
        ms = float(np.median([a.total_ms for a in alone]))
        print(
            f"  -> scan #{len(frames)} alone into an empty database: {alone[-1].voxels} voxels, "
            f"{alone[-1].analysed} analysed, {ms:.1f} ms: in the sequence {mn['total'] / ms:.2f}x its time, "
            f"{st.analysed / max(alone[-1].analysed, 1):.2f}x its points"
        )


def bench_shifted(name: str, step_m: float, n_scans: int, params: AnalysisParams) -> None:
    """Issue 14's moving case: the scan shifted ``step_m`` along x per update, ``n_scans`` updates."""
    import resource

    pts = read_cloud(next((DATA / name / "clouds").glob("*.npz")))
    TraversabilityAnalyser("tall", params).update(pts, origin=np.zeros(3))  # warm-up: first-call costs
    rounds = []
    for _ in range(3):
        ana, rows = TraversabilityAnalyser("tall", params), []
        for k in range(n_scans):
            off = np.array([step_m * k, 0.0, 0.0])
            st = ana.update(pts + off, origin=off).stats
            rows.append((st.total_ms, st.new, st.analysed, len(ana), st.timings_ms.get("fuse", 0.0)))
        rounds.append(rows)
    med = np.median(np.asarray(rounds, dtype=np.float64), axis=0)  # (n_scans, 5)
    print(f"shifted {name}: {n_scans} updates, {step_m:g} m apart along x (medians of 3 rounds)")
    for k in sorted({0, min(9, n_scans - 1), n_scans - 1}):
        t, new, an, size, fuse = med[k]
        print(
            f"  scan {k + 1:3d}: {t:7.1f} ms  new {new:7.0f}  analysed {an:8.0f}  map {size:9.0f}  fuse {fuse:5.1f} ms"
        )
    last, tenth = med[-1], med[min(9, n_scans - 1)]
    tail = float(np.median(med[-10:, 0]))  # the last 10 scans: the merges of the key index fall on some
    print(
        f"  -> scan {n_scans} / scan 1 {last[0] / med[0, 0]:.2f} (target 1.3), the last 10 scans' median "
        f"{tail:.1f} ms / scan 1 {tail / med[0, 0]:.2f}; scan {n_scans} / scan 10 {last[0] / tenth[0]:.2f} while "
        f"the map grows {tenth[3] / 1e3:.0f} k -> {last[3] / 1e3:.0f} k voxels; peak resident memory "
        f"{resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024:.0f} MB"
    )


def _bytes_per_voxel(ana: TraversabilityAnalyser) -> tuple[float, float, float]:
    """Bytes per database voxel (issue 14: <= 120 B): the state a map saves (every per-row array and
    the sparse class votes, ``VoxelStore.rows``); that plus the sorted key index (rebuilt on load);
    and every array as allocated (the capacity grows by doubling)."""
    s, n = ana._store, max(len(ana), 1)
    state = sum(a.nbytes for a in s.rows().values())
    index = s._index.nbytes
    votes = 0 if s.votes is None else s.votes.nbytes
    allocated = sum(a.nbytes for a in vars(s).values() if isinstance(a, np.ndarray)) + votes + index
    return state / n, (state + index) / n, allocated / n


def bench_camera_votes(name: str, params: AnalysisParams) -> None:
    """Class votes from the camera path (the segmentation network on the simulated images, every
    frame of the scenario fused as ``trav run --labels model`` does): the vote table's size."""
    from perception import Segmenter
    from perception._pipeline import fuse_frames
    from scenarios import iter_frames, load_scenario

    sc = load_scenario(name)
    ana = TraversabilityAnalyser(sc.vehicle(), sc.stack_params().analysis)
    for _ in fuse_frames(ana, iter_frames(sc), classes="camera", segmenter=Segmenter()):
        pass
    s = ana._store
    per = (
        np.bincount(s.votes.codes // NUM_CLASSES, minlength=s.n)
        if s.votes is not None
        else np.zeros(s.n, int)
    )
    spread = " / ".join(str(c) for c in np.bincount(np.minimum(per, 3), minlength=4))
    state, with_index, _ = _bytes_per_voxel(ana)
    print(
        f"camera votes in {name}: {s.n} voxels, {per.mean():.2f} voted classes per voxel (0 / 1 / 2 / 3+: "
        f"{spread}); state {state:.0f} B per voxel ({with_index:.0f} B with the key index)"
    )


def bench_real(params: AnalysisParams, n_seq: int, jitter_m: float) -> None:
    """Held-back voxels and the lethal share on every monoforce scan, stage off and on."""
    from dataclasses import replace

    bins = (0.0, 5.0, 10.0, 20.0, np.inf)
    print(f"robustness stage on the monoforce scans (vehicle tall; range bins {bins[:-1]} m; sequence: "
          f"{n_seq} scans jittered {jitter_m} m)")  # fmt: skip
    for path in sorted(DATA.glob("*/clouds/*.npz")):
        pts = read_cloud(path)
        line = []
        for label, p in (("off", replace(params, support_min_points=0)), ("on", params)):
            ana = TraversabilityAnalyser("tall", p)
            sensor = np.zeros(3)  # the clouds are in the sensor frame
            ana.update(pts, origin=sensor)
            c = ana.cloud
            t = c.traversability[c.surface & np.isfinite(c.traversability)]
            lethal1 = float(np.mean(t == 0)) if len(t) else float("nan")
            held = c.layer == 0
            rng_m = np.linalg.norm(c.xyz, axis=1)  # the clouds are in the sensor frame
            by_range = [held[(rng_m >= a) & (rng_m < b)].mean() * 100 for a, b in pairwise(bins)]
            rs = np.random.default_rng(0)
            for _ in range(n_seq - 1):
                shift = rs.normal(0.0, jitter_m, 3)
                ana.update(pts + shift, origin=shift)
            c = ana.cloud
            t = c.traversability[c.surface & np.isfinite(c.traversability)]
            line.append(
                (
                    label,
                    len(held),
                    int(held.sum()),
                    by_range,
                    lethal1,
                    float(np.mean(t == 0)),
                    int((c.layer == 0).sum()),
                    len(c),
                )
            )
        (_, n, _, _, l_off, ls_off, _, _), (_, _, h, br, l_on, ls_on, hs, ns) = line
        print(f"  {path.parts[-3]:<11} {n:6d} voxels, held back {h:5d} ({100 * h / n:4.1f} %; by range "
              + " / ".join(f"{x:.1f}" for x in br) + f" %); lethal share off {100 * l_off:.1f} % -> on {100 * l_on:.1f} %"
              f" | after {n_seq} scans: held {hs} of {ns} ({100 * hs / ns:.1f} %), lethal off {100 * ls_off:.1f} % -> on {100 * ls_on:.1f} %")  # fmt: skip


def _best_of(fn, repeats: int) -> float:
    fn()
    times = []
    for _ in range(repeats):
        t = time.perf_counter()
        fn()
        times.append((time.perf_counter() - t) * 1e3)
    return float(np.median(times))


def bench_slope_methods(name: str, repeats: int, params: AnalysisParams) -> None:
    """The slope options of issue 2 on one scan's surface voxels: median ms for all of them."""
    import open3d as o3d
    import scipy.sparse as sp
    from scipy.spatial import cKDTree

    from perception._fusion import unpack_keys, voxelise
    from perception._slope import PlaneTest, disc_offsets, local_pca

    pts = read_cloud(next((DATA / name / "clouds").glob("*.npz")))
    vox = voxelise(pts[np.isfinite(pts).all(axis=1)], params.voxel_m)
    xyz, r = vox.means, params.slope_radius_m
    i, j, k = unpack_keys(vox.keys)
    pad = params.slope_radius_px + 1
    b = j.max() - j.min() + 1 + 2 * pad
    pix = (i - i.min() + pad) * b + (j - j.min() + pad)
    n_pix = int((i.max() - i.min() + 1 + 2 * pad) * b)
    disc = disc_offsets(r / params.voxel_m)
    offsets = disc[:, 0] * b + disc[:, 1]

    def moments():
        local_pca(pix, k, xyz, pix, k, n_pix=n_pix, offsets=offsets, kz=params.slope_radius_px,
                  plane=PlaneTest(params.min_neighbours, params.min_spread_m))  # fmt: skip

    def o3d_normals():
        pc = o3d.t.geometry.PointCloud(o3d.core.Tensor(xyz))
        pc.estimate_normals(max_nn=64, radius=r)

    def o3d_radius_search():
        nns = o3d.core.nns.NearestNeighborSearch(o3d.core.Tensor(xyz))
        nns.fixed_radius_index(r)
        nns.fixed_radius_search(o3d.core.Tensor(xyz), r)

    def kdtree_pairs():
        pairs = cKDTree(xyz).query_pairs(r, output_type="ndarray")
        n = len(xyz)
        rows = np.r_[pairs[:, 0], pairs[:, 1], np.arange(n)]
        cols = np.r_[pairs[:, 1], pairs[:, 0], np.arange(n)]
        a = sp.csr_matrix((np.ones(len(rows)), (rows, cols)), shape=(n, n))
        x, y, z = (xyz - xyz[0]).T
        a @ np.stack([np.ones(n), x, y, z, x * x, x * y, x * z, y * y, y * z, z * z], 1)

    print(f"slope methods on {name}: {len(xyz)} voxels, radius {r} m (median ms of {repeats})")
    for label, fn in [
        ("summed voxel moments (used)", moments),
        ("open3d estimate_normals", o3d_normals),
        ("open3d fixed_radius_search only", o3d_radius_search),
        ("scipy cKDTree query_pairs + sparse moments", kdtree_pairs),
    ]:
        print(f"  {label:<44} {_best_of(fn, repeats):8.1f} ms")


def bench_change_rates(name: str, params: AnalysisParams) -> None:
    """Share of voxels a static re-scan with pose noise flags as changed, per threshold."""
    from perception._fusion import voxelise

    pts = read_cloud(next((DATA / name / "clouds").glob("*.npz")))
    pts = pts[np.isfinite(pts).all(axis=1)]
    ref = voxelise(pts, params.voxel_m)
    rng = np.random.default_rng(1)
    print(f"false changes on {name} (static scene re-scanned with Gaussian pose noise, 5 draws):")
    for sigma in (0.01, 0.02):
        rates = {t: [] for t in (0.03, 0.05, 0.07, 0.1)}
        for _ in range(5):
            other = voxelise(pts + rng.normal(0.0, sigma, 3), params.voxel_m)
            _, a, b = np.intersect1d(ref.keys, other.keys, return_indices=True)
            d = np.linalg.norm(ref.means[a] - other.means[b], axis=1)
            for t in rates:
                rates[t].append(np.mean(d > t))
        cells = ", ".join(f"{t:.2f} m: {100 * np.mean(v):.1f}%" for t, v in rates.items())
        print(f"  sigma {sigma:.2f} m -> {cells}")


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--scans", nargs="+", default=["marv", "tradr", "tradr_2022"])
    ap.add_argument("--step", type=float, default=0.0, help="drift per scan along x, m (0)")
    ap.add_argument("--jitter", type=float, default=0.02, help="seeded jitter per axis, m (0.02)")
    ap.add_argument("--sequence", type=int, default=50, help="scans in the sequence (50)")
    ap.add_argument("--slope-methods", action="store_true", help="also compare the slope methods")
    ap.add_argument("--change-rates", action="store_true", help="also measure false change rates")
    ap.add_argument("--moving", metavar="SCENARIO", help="also a sensor moving through a simulated world")
    ap.add_argument("--move-step", type=float, default=0.2, help="distance between the moving scans, m (0.2)")
    ap.add_argument("--shifted", metavar="SCAN", help="also a monoforce scan shifted along x per update")
    ap.add_argument("--shift-step", type=float, default=2.0, help="shift per update of --shifted, m (2)")
    ap.add_argument("--shifted-scans", type=int, default=30, help="updates of --shifted (30)")
    ap.add_argument("--real", action="store_true", help="also the robustness stage on every monoforce scan")
    ap.add_argument("--camera-votes", metavar="SCENARIO", help="also the vote table of the camera path")
    ap.add_argument("--no-scans", action="store_true", help="skip the issue-2 runs on --scans")
    ap.add_argument(
        "--params", metavar="FILE.toml", help="[analysis] keys over the defaults (as trav analyse --params)"
    )
    ap.add_argument(
        "--release-memory",
        action="store_true",
        help="leave glibc's malloc thresholds as they are (the library's default; trav raises them)",
    )
    args = ap.parse_args(argv)
    retained = False if args.release_memory else retain_freed_memory()
    if args.repeats < 5:
        ap.error("--repeats must be >= 5")
    if args.shifted_scans < 2 or args.shift_step <= 0:
        ap.error("--shifted-scans must be >= 2 and --shift-step > 0")
    for name in [*args.scans, *([args.shifted] if args.shifted else [])]:
        if not any((DATA / name / "clouds").glob("*.npz")):
            ap.error(f"no monoforce scan {name!r}: {DATA / name / 'clouds'} holds no .npz cloud")
    params = load_params(args.params).apply().analysis if args.params else AnalysisParams(voxel_m=0.1)
    print(
        f"load average {os.getloadavg()[0]:.2f} on {os.cpu_count()} cores; freed memory retained "
        f"(as trav does): {retained}; {params}"
    )
    if args.slope_methods:
        bench_slope_methods(args.scans[0], args.repeats, params)
    if args.change_rates:
        bench_change_rates(args.scans[0], params)
    if args.real:
        bench_real(params, args.sequence, args.jitter)
    if args.camera_votes:
        bench_camera_votes(args.camera_votes, params)
    if args.moving:
        bench_moving(args.moving, args.repeats, args.move_step, args.sequence, params)
    if args.shifted:
        bench_shifted(args.shifted, args.shift_step, args.shifted_scans, params)
    for name in [] if args.no_scans else args.scans:
        bench_scan(name, args.repeats, args.step, args.jitter, args.sequence, params)
    print(f"load average {os.getloadavg()[0]:.2f}")


if __name__ == "__main__":
    try:
        sys.exit(main())
    except TravStackError as e:  # a bad name, file or value: the message names it, no traceback
        sys.exit(f"{Path(__file__).name}: error: {e}")
