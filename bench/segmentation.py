"""Benchmark of the ground-type segmentation (issue 6): ms per 344 x 275 frame, and the model's mIoU.

1. ``frame``: ``Segmenter.predict`` on one 344 x 275 RGB frame (a RUGD validation frame at half size),
   end to end (resize to the model input, onnxruntime with ``--threads`` threads, logits back to the
   frame and arg-max), median over ``--repeats`` (>= 20) runs after 3 warm-ups; also the parts
   (pre-processing, the onnxruntime call, post-processing) and the same with per-pixel confidence.
   Target: <= 40 ms with 2 threads.
2. ``projection``: ``project_labels`` of a real 131k-row Ouster scan (monoforce marv) into one
   688 x 550 camera with a synthetic pose (the scan's own camera calibration is the real-data
   issue's), median over the repeats.
3. ``mIoU``: per-class IoU and mIoU of the model on the held-out RUGD frames (full 688 x 550 and at
   344 x 275) and, when the simulator is available, on held-out renders (the seed that
   ``trav train-segmentation`` holds out).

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

from perception import CameraModel, Segmenter, project_labels  # noqa: E402
from perception._segmentation import _softmax_max, upsampled_argmax  # noqa: E402
from perception.training import RUGD_VALIDATION_FRAMES, Sample, evaluate_segmenter, read_rugd  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
DATA = Path(os.environ.get("TRAV_SHARED_DATA", ROOT.parent / "shared" / "data"))
FRAME_WH = (344, 275)


def _median_ms(fn, repeats: int, warmup: int = 3) -> float:
    for _ in range(warmup):
        fn()
    ts = []
    for _ in range(repeats):
        t = time.perf_counter()
        fn()
        ts.append(time.perf_counter() - t)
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
        "predict+confidence": _median_ms(lambda: seg.predict(frame, confidence=True), repeats),
        "  preprocess": _median_ms(lambda: seg.preprocess(frame), repeats),
        "  onnxruntime": _median_ms(lambda: seg.run(x), repeats),
        "  logits->labels": _median_ms(lambda: upsampled_argmax(logits, size), repeats),
        "  confidence": _median_ms(lambda: _softmax_max(logits), repeats),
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
    print(f"{seg!r}\nload average before: {os.getloadavg()[0]:.2f}  (2-core machine, shared)")
    val = read_rugd(DATA / "rugd", RUGD_VALIDATION_FRAMES)
    half = [_half(s) for s in val]

    print(f"\n## ms per {FRAME_WH[0]} x {FRAME_WH[1]} frame, {args.threads} threads, median of {repeats}")
    for name, ms in bench_frame(seg, half[0].rgb, repeats).items():
        print(f"{name:22s} {ms:7.1f}")
    proj = bench_projection(repeats)
    if proj is not None:
        print(
            f"\n## project_labels: {proj[1]} points, 688 x 550 camera: {proj[0]:.1f} ms median ({proj[2]} votes)"
        )

    sets = {"rugd (688x550)": val, f"rugd ({FRAME_WH[0]}x{FRAME_WH[1]})": half}
    if args.sim:
        try:
            from scenarios import render_training_views
            from scenarios._verbs.train_segmentation import SIM_SIZE, SIM_VALIDATION_SEED_OFFSET
        except ImportError:
            print("\n(simulator not available: no held-out renders scored)")
        else:
            seed = seg.info.training.get("data", {}).get("sim_validation_seed", SIM_VALIDATION_SEED_OFFSET)
            views = render_training_views(args.sim, seed=int(seed), width=SIM_SIZE[0], height=SIM_SIZE[1])
            sets[f"sim held-out (seed {seed})"] = [
                Sample(f"sim{i}", r, m, "sim") for i, (r, m) in enumerate(views)
            ]
    for name, samples in sets.items():
        s = evaluate_segmenter(seg, samples)
        print(
            f"\n## {name}: mIoU {s.miou:.3f}, pixel accuracy {s.pixel_accuracy:.3f}, {s.frames} frames\n{s.table()}"
        )
    print(f"\nload average after: {os.getloadavg()[0]:.2f}")


if __name__ == "__main__":
    main()
