"""``trav analyse``: fuse cloud files into one analysed traversability cloud (NPZ or PLY)."""

from __future__ import annotations

import argparse

NAME = "analyse"
HELP = "fuse LiDAR/stereo clouds (world frame) into a per-point traversability cloud (NPZ or PLY)"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "clouds", nargs="+", metavar="CLOUD", help="scans in fusion order (PLY, PCD, NPY, NPZ, ...)"
    )
    parser.add_argument("--vehicle", required=True, help="preset name or vehicle TOML")
    parser.add_argument("-o", "--out", required=True, metavar="OUT", help="analysed cloud, .npz or .ply")
    parser.add_argument("--voxel", type=float, default=0.1, metavar="M", help="voxel edge, m (0.1)")
    parser.add_argument("--stats", metavar="STATS.json", help="per-scan counts and timings as JSON")


def run(args: argparse.Namespace) -> int:
    import numpy as np

    from perception import analyse_files

    total = {"points": 0, "ms": 0.0}

    def progress(i, path, stats):
        total["points"] += stats.points_in - stats.points_dropped
        total["ms"] += stats.total_ms

    cloud = analyse_files(args.clouds, args.vehicle, args.out, voxel_m=args.voxel, stats_path=args.stats,
                          on_scan=progress)  # fmt: skip
    t = cloud.traversability[cloud.surface]
    n = max(len(t), 1)
    print(
        f"{args.out}: {len(args.clouds)} scan(s), {total['points']} points -> {len(cloud)} voxels "
        f"({cloud.surface.sum()} surface); traversable (T > 0) {np.count_nonzero(t > 0) / n:.1%}, "
        f"lethal (T = 0) {np.count_nonzero(t == 0) / n:.1%}, unknown {np.count_nonzero(np.isnan(t)) / n:.1%}; "
        f"{total['ms']:.0f} ms analysis"
    )
    return 0
