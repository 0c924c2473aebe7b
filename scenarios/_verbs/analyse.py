"""``trav analyse``: fuse scans (cloud files or a ROS bag, with camera images and poses) into one
analysed traversability cloud (NPZ or PLY)."""

from __future__ import annotations

import argparse

NAME = "analyse"
HELP = "fuse LiDAR/stereo scans (files or a ROS bag; images, poses) into a per-point traversability cloud"
EXAMPLES = """
trav analyse scan.pcd --vehicle rover -o cloud.npz
trav analyse 1666_0.npz 1667_0.npz --vehicle tall --poses poses.csv -o map.ply --stats stats.json
trav analyse scan.npz --image front.png --camera calib/cameras/front.yaml --vehicle rover -o cloud.npz
trav analyse --bag run.bag --cloud-topic /points --tf --vehicle my_vehicle.toml -o cloud.npz
"""
_BAG_ONLY = ("cloud_topic", "image_topic", "camera_info_topic", "pose_topic", "tf")
_FILES_ONLY = ("image", "poses", "stamp")


def add_arguments(parser: argparse.ArgumentParser) -> None:
    # fmt: off
    add = parser.add_argument
    add("clouds", nargs="*", metavar="CLOUD", help="scans in fusion order (PLY, PCD, LAS, NPY, NPZ, ...)")
    add("--vehicle", required=True, help="preset name or vehicle TOML")
    add("-o", "--output", metavar="OUT", help="analysed cloud, .npz or .ply (required)")
    add("--out", dest="output", help=argparse.SUPPRESS)  # the name before -o/--output everywhere
    add("--map", metavar="MAP.npz", help="the whole state: fused into when it exists, saved with the scans fused")
    add("--params", metavar="FILE.toml", help="[analysis] parameters (a map keeps its own)")
    add("--allow-empty", action="store_true", help="take scans without a finite point (else an error)")
    add("--register", action="store_true",
        help="refine each scan's pose against the map before fusing it (point-to-plane ICP; kept only when trustworthy)")
    add("--voxel", type=float, metavar="M", help="voxel edge, m (0.1; over --params)")
    add("--stats", metavar="STATS.json", help="per-scan counts and timings as JSON")
    add("--origin", default="auto", metavar="auto|none|X,Y,Z",
        help="local origin subtracted from every point, recorded in the outputs (auto: a UTM tile's rounded median)")
    add = parser.add_argument_group("camera labels (images go to the scan of the stamp in their name, else in order)").add_argument
    add("--image", action="append", default=[], metavar="IMG", help="camera image (repeat)")
    add("--camera", action="append", default=[], metavar="CAM.yaml",
        help="ROS camera_info YAML, once for all images or once per image")
    add("--camera-frame", action="append", default=[], metavar="F",
        help="its optical frame in the extrinsics (default: camera_name, file stem)")
    add("--extrinsics", metavar="TF.yaml",
        help="T_<parent>__<child> transforms (default: transformations.yaml beside the cameras/ folder)")
    add("--lidar-frame", metavar="F", help="the clouds' frame in the extrinsics (os_sensor)")
    add("--model", metavar="MODEL.onnx", help="segmentation model (default: the shipped one)")
    add("--threads", type=int, default=2, help="onnxruntime threads (2)")
    add("--label-width", type=int, default=640, metavar="PX", help="shrink wider images before labelling (640; 0: no)")
    add("--image-tolerance", type=float, default=0.05, metavar="S", help="largest image-scan stamp difference, s")
    add = parser.add_argument_group("poses").add_argument
    add("--poses", metavar="CSV", help="stamp + 3x4 pose CSV of the sensor in the world")
    add("--stamp", action="append", default=[], metavar="SEC", help="scan stamp, s, one per cloud (default: file names)")
    add("--pose-tolerance", type=float, default=0.1, metavar="S", help="stamp slack beyond the poses, s (0.1)")
    add("--pose-max-gap", type=float, metavar="S", help="largest gap between two poses, s (5; bags 1)")
    add("--world-frame", metavar="F", help="the poses' frame; without poses, the extrinsics' frame to put scans in")
    add("--base-frame", default="base_footprint", metavar="F",
        help="the vehicle's ground-contact frame in the extrinsics: its own returns are dropped and the "
             "ground it stands on filled (base_footprint; 'none': neither)")
    add = parser.add_argument_group("ROS bag (instead of CLOUD files)").add_argument
    add("--bag", metavar="BAG", help="ROS 1 .bag, ROS 2 folder, .db3 or .mcap")
    add("--cloud-topic", metavar="T", help="sensor_msgs/PointCloud2 topic")
    add("--image-topic", metavar="T", help="Image or CompressedImage topic")
    add("--camera-info-topic", metavar="T", help="CameraInfo topic (or --camera CAM.yaml)")
    add("--pose-topic", metavar="T", help="Odometry, PoseStamped or TransformStamped topic")
    add("--tf", action="store_true", help="poses from the bag's tf")
    # fmt: on


def run(args: argparse.Namespace) -> int:
    from costmap import ParamTables, load_params
    from perception import AnalyseOptions, InputError, RegistrationParams, analyse_bag, analyse_files
    from perception._origin import parse_origin
    from perception.io import parse_stamp

    from .._console import say
    from ._checks import check_places

    if not args.output:
        raise InputError("the -o/--output file is required (.npz or .ply)")
    check_places([args.output, args.stats, args.map])

    wrong = [o for o in (_FILES_ONLY if args.bag else _BAG_ONLY) if getattr(args, o)]
    if wrong:
        raise InputError(
            f"--{wrong[0].replace('_', '-')} does not go with {'--bag' if args.bag else 'cloud files'}"
        )
    if bool(args.bag) == bool(args.clouds):
        raise InputError("give CLOUD files or --bag, one of them")
    if args.bag and max(len(args.camera), len(args.camera_frame)) > 1:
        raise InputError("with --bag give at most one --camera and one --camera-frame")
    reports: list = []
    opts = AnalyseOptions(
        pose_tolerance_s=args.pose_tolerance,
        pose_max_gap_s=args.pose_max_gap,
        threads=args.threads,
        image_tolerance_s=args.image_tolerance,
        label_width_px=args.label_width or None,
        allow_empty=args.allow_empty,
        register=RegistrationParams() if args.register else None,
    )
    params = None
    if args.params:  # checked at the voxel the analysis will use: --voxel goes over the file's voxel_m
        voxel = ParamTables({"voxel_m": args.voxel}, source="--voxel") if args.voxel is not None else None
        params = load_params(args.params, over=voxel).apply().analysis
    common = dict(
        extrinsics=args.extrinsics,
        world_frame=args.world_frame,
        model=args.model,
        voxel_m=args.voxel,
        params=params,
        map_path=args.map,
        stats_path=args.stats,
        options=opts,
        on_scan=reports.append,
        origin=parse_origin(args.origin),
    )
    if args.bag:
        cloud = analyse_bag(
            args.bag,
            args.vehicle,
            args.output,
            cloud_topic=args.cloud_topic,
            image_topic=args.image_topic,
            camera_info_topic=args.camera_info_topic,
            camera=next(iter(args.camera), None),
            camera_frame=next(iter(args.camera_frame), None),
            pose_topic=args.pose_topic,
            use_tf=args.tf,
            lidar_frame=args.lidar_frame or "os_sensor",
            **common,
        )
    else:
        cloud = analyse_files(
            args.clouds,
            args.vehicle,
            args.output,
            images=args.image,
            cameras=args.camera,
            camera_frames=args.camera_frame,
            lidar_frame=args.lidar_frame,
            poses=args.poses,
            base_frame=None if args.base_frame.lower() == "none" else args.base_frame,
            stamps_ns=[parse_stamp(s) for s in args.stamp] or None,
            **common,
        )
    say(args, _summary(args.output, cloud, reports) + (f"; map {args.map}" if args.map else ""))
    return 0


def _summary(out: str, cloud, reports: list) -> str:
    import numpy as np

    t, n = cloud.traversability[cloud.surface], max(int(cloud.surface.sum()), 1)
    points = sum(r.stats.points_in - r.stats.points_dropped for r in reports)
    labelled = np.count_nonzero(cloud.class_id >= 0) / max(len(cloud), 1)
    shift = f" (local origin {cloud.local_origin_m.tolist()} m)" if cloud.local_origin_m.any() else ""
    return (
        f"{out}: {len(reports)} scan(s), {points} points -> {len(cloud)} voxels ({cloud.surface.sum()} surface) "
        f"in frame {cloud.frame_id}{shift}; {sum(len(r.images) for r in reports)} image(s), {labelled:.1%} of the "
        f"voxels with a class; traversable (T > 0) {np.count_nonzero(t > 0) / n:.1%}, lethal (T = 0) "
        f"{np.count_nonzero(t == 0) / n:.1%}, unknown {np.count_nonzero(np.isnan(t)) / n:.1%}; "
        f"{sum(r.stats.total_ms for r in reports):.0f} ms analysis + {sum(r.label_ms for r in reports):.0f} ms labels"
    )
