"""Benchmark of the ground-type segmentation (issues 6 and 13): ms per 344 x 275 frame, and the scores.

1. ``frame``: ``Segmenter.predict`` on one 344 x 275 RGB frame (a held-out RUGD frame at half size),
   end to end (resize to the model input, onnxruntime with ``--threads`` threads, logits back to the
   frame and arg-max, the calibrated confidence and its threshold), median over ``--repeats``
   (>= 20) runs after 3 warm-ups; also the parts (pre-processing, the onnxruntime call,
   post-processing). Target: <= 40 ms with 2 threads. The load average is printed before and after.
2. ``projection``: ``project_labels`` of a real 131k-row Ouster scan (monoforce marv) into one
   688 x 550 camera with a synthetic pose, median over the repeats.
3. ``scores``: per-class IoU, mIoU and the most frequent confusions of the model on its held-out
   frames (the ones named in its metadata, else the rules of ``perception.training``): RUGD
   (25 classes, full 688 x 550 and 344 x 275, and coarse), YCOR's test stretches (six coarse
   classes), held-out renders (the seed ``trav train-segmentation`` holds out); and per set the
   share of pixels that keep a class under the calibrated threshold and their accuracy.

Usage: ``python bench/segmentation.py [--model MODEL.onnx] [--threads 2] [--repeats 30] [--sim 16]``
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

# Run as a script, this file's folder comes first on sys.path and bench/perception.py would hide the package.
sys.path[:] = [p for p in sys.path if Path(p or ".").resolve() != Path(__file__).resolve().parent]

import cv2  # noqa: E402
import numpy as np  # noqa: E402

from perception import CameraModel, Segmenter, TravStackError, project_labels  # noqa: E402
from perception._segmentation import _softmax_max, upsampled_argmax  # noqa: E402
from perception.training import (  # noqa: E402
    Sample,
    evaluate_segmenter,
    read_rugd,
    read_ycor,
    rugd_holdout,
    rugd_names,
    score_confidence,
    ycor_names,
    ycor_split,
)

ROOT = Path(__file__).resolve().parents[1]
DATA = Path(os.environ.get("TRAV_SHARED_DATA", ROOT.parent / "shared" / "data"))
FRAME_WH = (344, 275)


def _median_ms(fn, repeats: int, warmup: int = 3, clock=time.perf_counter) -> float:
    for _ in range(warmup):
        fn()
    ts = []
    for _ in range(repeats):
        t = clock()
        fn()
        ts.append(clock() - t)
    return 1e3 * float(np.median(ts))


def _half(s: Sample) -> Sample:
    w, h = FRAME_WH
    rgb = cv2.resize(s.rgb, (w, h), interpolation=cv2.INTER_AREA)
    return Sample(s.name, rgb, cv2.resize(s.label, (w, h), interpolation=cv2.INTER_NEAREST), s.source)


def bench_frame(seg: Segmenter, frame: np.ndarray, repeats: int) -> dict[str, float]:
    size = frame.shape[:2]
    x = seg.preprocess(frame)[None]
    logits = seg.run(x)[0]
    return {
        "predict": _median_ms(lambda: seg.predict(frame), repeats),
        # CPU time of the process (both threads): what the call costs whatever the other jobs do
        "predict, CPU time": _median_ms(lambda: seg.predict(frame), repeats, clock=time.process_time),
        "predict+confidence": _median_ms(lambda: seg.predict(frame, confidence=True), repeats),
        "predict, no threshold": _median_ms(lambda: seg.predict(frame, abstain=False), repeats),
        "  preprocess": _median_ms(lambda: seg.preprocess(frame), repeats),
        "  onnxruntime": _median_ms(lambda: seg.run(x), repeats),
        "  logits->labels": _median_ms(lambda: upsampled_argmax(logits, size), repeats),
        "  confidence": _median_ms(lambda: _softmax_max(logits, seg.info.temperature), repeats),
    }


def bench_projection(repeats: int) -> tuple[float, int, int] | None:
    path = DATA / "monoforce" / "marv"
    files = sorted(path.rglob("*.npz")) if path.is_dir() else []
    if not files:
        return None
    c = np.load(files[0])["cloud"]
    xyz = np.stack([c["x"], c["y"], c["z"]], 1).astype(np.float64)
    xyz = xyz[np.isfinite(xyz).all(1) & np.any(xyz != 0, axis=1)]
    # a forward camera 0.5 m above the lidar, looking along +x (optical z = x, x = -y, y = -z)
    T = np.eye(4)
    T[:3, :3] = [[0, -1, 0], [0, 0, -1], [1, 0, 0]]
    T[:3, 3] = -T[:3, :3] @ np.array([0.0, 0.0, 0.5])
    cam = CameraModel(688, 550, [[400, 0, 343.5], [0, 400, 274.5], [0, 0, 1]], [-0.1, 0.02, 0, 0, 0], T)
    mask = np.random.default_rng(0).integers(0, 25, (550, 688)).astype(np.int16)
    votes = project_labels(xyz, [cam], [mask])
    return _median_ms(lambda: project_labels(xyz, [cam], [mask]), repeats), len(xyz), len(votes)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--model", default=None, help="ONNX model (default: the shipped one)")
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--repeats", type=int, default=30)
    ap.add_argument("--sim", type=int, default=16, help="held-out simulator renders to score (0: none)")
    args = ap.parse_args()
    repeats = max(20, args.repeats)

    seg = Segmenter(args.model, threads=args.threads)
    print(f"{seg!r}\nload average before: {os.getloadavg()}  (2-core machine, shared)")
    data = seg.info.training.get("data", {})
    print(
        f"calibration: temperature {seg.info.temperature:.3f}, min_confidence {seg.info.min_confidence:.3f}"
    )
    held = data.get("rugd_validation") or rugd_holdout(rugd_names(DATA / "rugd"))
    val = read_rugd(DATA / "rugd", held)
    half = [_half(s) for s in val]

    print(f"\n## ms per {FRAME_WH[0]} x {FRAME_WH[1]} frame, {args.threads} threads, median of {repeats}")
    for name, ms in bench_frame(seg, half[0].rgb, repeats).items():
        print(f"{name:24s} {ms:7.1f}")
    print(f"load average: {os.getloadavg()}")
    proj = bench_projection(repeats)
    if proj is not None:
        print(
            f"\n## project_labels: {proj[1]} points, 688 x 550 camera: {proj[0]:.1f} ms median ({proj[2]} votes)"
        )

    sets = {"rugd (688x550)": (val, "rugd"), f"rugd ({FRAME_WH[0]}x{FRAME_WH[1]})": (half, "rugd")}
    sets["rugd coarse (688x550)"] = (val, "coarse")
    if (DATA / "ycor").is_dir():
        test = data.get("ycor_test") or ycor_split(ycor_names(DATA / "ycor")).test
        sets[f"ycor test, coarse ({len(test)} frames, 512x272)"] = (read_ycor(DATA / "ycor", test), "coarse")
    if args.sim:
        try:
            from scenarios import render_training_views
            from scenarios._verbs.train_segmentation import SIM_SIZE, SIM_VALIDATION_SEED_OFFSET
        except ImportError:
            print("\n(simulator not available: no held-out renders scored)")
        else:
            seed = data.get("sim_validation_seed", SIM_VALIDATION_SEED_OFFSET)
            views = render_training_views(args.sim, seed=int(seed), width=SIM_SIZE[0], height=SIM_SIZE[1])
            sets[f"sim held-out (seed {seed})"] = (
                [Sample(f"sim{i}", r, m, "sim") for i, (r, m) in enumerate(views)],
                "rugd",
            )
    for name, (samples, classes) in sets.items():
        s = evaluate_segmenter(seg, samples, classes=classes)
        c = score_confidence(seg, samples)
        print(
            f"\n## {name}: mIoU {s.miou:.3f}, pixel accuracy {s.pixel_accuracy:.3f}, {s.frames} frames\n{s.table()}"
        )
        print(
            f"confidence threshold: {100 * c.coverage:.1f} % of the pixels keep a class, "
            f"{100 * c.kept_accuracy:.1f} % of them right (all pixels: {100 * c.accuracy:.1f} %; "
            "right = in the label's group)"
        )
    print(f"\nload average after: {os.getloadavg()}")


if __name__ == "__main__":
    try:
        sys.exit(main())
    except TravStackError as e:  # a bad name, file or value: the message names it, no traceback
        sys.exit(f"{Path(__file__).name}: error: {e}")
