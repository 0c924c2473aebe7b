"""``trav segment IMAGE [--model MODEL.onnx] -o MASK.png``: ground types of one camera image."""

from __future__ import annotations

import argparse

NAME = "segment"
HELP = "segment a camera image into RUGD's 25 ground types; write the colour mask and an overlay"
EXAMPLES = """
trav segment frame.jpg -o frame_mask.png          (also frame_mask_overlay.png)
trav segment frame.png --model my_unet.onnx --alpha 0.3 -o out/mask.png
"""


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("image", help="input image (PNG, JPEG, ...)")
    p.add_argument(
        "--model", default=None, metavar="MODEL.onnx", help="ONNX model (default: the shipped one)"
    )
    p.add_argument("--threads", type=int, default=2, help="onnxruntime threads (default 2)")
    p.add_argument("--alpha", type=float, default=0.5, help="weight of the class colours in the overlay")
    p.add_argument(
        "-o",
        "--output",
        required=True,
        metavar="MASK.png",
        help="colour mask; the overlay goes to MASK_overlay.png",
    )


def run(args: argparse.Namespace) -> int:
    from pathlib import Path

    from perception import check_outputs, segment_file

    from .._console import say
    from ._checks import check_places

    out = Path(args.output)
    overlay = out.with_name(f"{out.stem}_overlay.png")
    check_outputs([out, overlay], [args.image, args.model])
    check_places([out, overlay])
    mask, over = segment_file(
        args.image, args.output, model=args.model, threads=args.threads, alpha=args.alpha
    )
    say(args, f"wrote {mask} and {over}")
    return 0
