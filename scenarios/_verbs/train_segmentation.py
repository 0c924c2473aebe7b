"""``trav train-segmentation``: train the ground-type UNet on RUGD frames (+ simulator renders), export ONNX.

``trav train-segmentation --rugd ../shared/data/rugd --sim 192 -o perception/models/unet_rugd.onnx``
reproduces the shipped model (the exact command is in docs/segmentation.md). Needs the ``train`` extra.
"""

from __future__ import annotations

import argparse

NAME = "train-segmentation"
HELP = "train the ground-type segmentation UNet (needs torch) and export it to ONNX"
EXAMPLES = """
trav train-segmentation --rugd ../shared/data/rugd --sim 192 -o perception/models/unet_rugd.onnx
trav train-segmentation --rugd my_rugd_layout --epochs 5 --report scores.json -o model.onnx
"""

SIM_SIZE = (344, 275)  # width, height of the simulator renders, pixels (half a RUGD frame)
SIM_VALIDATION_SEED_OFFSET = 1_000_003  # held-out renders come from a seed the training never sees


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "--rugd", required=True, help="RUGD-layout folder: images/ and annotations/ (same file names)"
    )
    p.add_argument(
        "--sim", type=int, default=0, metavar="N", help="simulator renders to train on (default 0)"
    )
    p.add_argument(
        "--sim-val",
        type=int,
        default=None,
        metavar="M",
        help="held-out renders to score (default N // 4, at least 4)",
    )
    p.add_argument(
        "--epochs", type=int, default=None, metavar="E", help="training epochs (default TrainConfig)"
    )
    p.add_argument(
        "--hold-out",
        default=None,
        metavar="NAMES",
        help="comma-separated RUGD frame names to hold out for validation (default: the 4 of docs/segmentation.md)",
    )
    p.add_argument("--seed", type=int, default=0, help="seed of training and of the renders (default 0)")
    p.add_argument("--threads", type=int, default=2, help="torch threads (default 2)")
    p.add_argument("--report", default=None, metavar="JSON", help="also write the scores and timing as JSON")
    p.add_argument("-o", "--output", required=True, metavar="MODEL.onnx", help="ONNX file to write")


def run(args: argparse.Namespace) -> int:
    import sys
    from dataclasses import replace

    from perception import InputError, TravStackError, check_outputs, write_json_atomic

    from .._console import say

    check_outputs([args.output, args.report], [args.rugd])
    if args.sim < 0 or (args.sim_val is not None and args.sim_val < 0):
        raise InputError(f"--sim and --sim-val must be >= 0, got {args.sim} and {args.sim_val}")
    from perception.training import RUGD_VALIDATION_FRAMES, samples_from_arrays, train_segmentation_model

    try:
        from perception.training import TrainConfig
    except ModuleNotFoundError as exc:  # torch is the optional extra `train`
        raise TravStackError(str(exc)) from None

    config = replace(TrainConfig(), seed=args.seed, threads=args.threads)
    if args.epochs is not None:
        config = replace(config, epochs=args.epochs)
    sim_train, sim_val, notes = [], [], {}
    n_val = (max(4, args.sim // 4) if args.sim else 0) if args.sim_val is None else args.sim_val
    if args.sim or n_val:
        from scenarios import render_training_views

        w, h = SIM_SIZE
        seed_val = args.seed + SIM_VALIDATION_SEED_OFFSET
        sim_train = samples_from_arrays(render_training_views(args.sim, seed=args.seed, width=w, height=h))
        sim_val = samples_from_arrays(
            render_training_views(n_val, seed=seed_val, width=w, height=h), prefix="simval"
        )
        notes = {"sim_size": [w, h], "sim_seed": args.seed, "sim_validation_seed": seed_val}

    def progress(epoch: int, loss: float, seconds: float) -> None:
        if not args.quiet:
            print(
                f"epoch {epoch:3d}/{config.epochs}  loss {loss:.4f}  {seconds:6.0f} s",
                file=sys.stderr,
                flush=True,
            )

    hold_out = RUGD_VALIDATION_FRAMES if args.hold_out is None else [n for n in args.hold_out.split(",") if n]
    report = train_segmentation_model(
        args.rugd,
        args.output,
        sim_train=sim_train,
        sim_validation=sim_val,
        config=config,
        validation_frames=hold_out,
        data_notes=notes,
        progress=progress,
    )
    say(
        args,
        f"wrote {report.path} ({report.path.stat().st_size / 1e6:.1f} MB, {report.parameters} parameters, "
        f"version {report.info.version}) in {report.seconds:.0f} s of training",
    )
    for name, s in report.scores.items():
        say(args, f"\nheld-out {name}:\n{s.table()}")
    if args.report:
        write_json_atomic(
            args.report,
            {
                "model": str(report.path),
                "version": report.info.version,
                "training_seconds": report.seconds,
                "loss": report.loss,
                "scores": {k: v.to_dict() for k, v in report.scores.items()},
            },
        )
    return 0
