"""Train, export, quantise, calibrate and score a segmentation model in one call (``trav train-segmentation``).

1. Data: RUGD frames (minus the :func:`rugd_holdout` frames), YCOR frames (the training stretches of
   :func:`ycor_split`), simulator renders given by the caller.
2. Train (:func:`train_model`), export to ONNX, quantise to int8 on training frames (optional).
3. On the YCOR calibration stretches and held-out calibration renders, with the model as exported:
   fit per-class logit offsets (:func:`fit_class_offsets`), then calibrate the confidence
   (:func:`calibrate`) of the model with its offsets.
4. Score the exported model on the held-out sets: RUGD frames (25 classes and coarse), YCOR test
   stretches (coarse), held-out renders (25 classes); coverage and accuracy of the kept pixels.
5. Write the calibration and the scores into the model's metadata.
"""

from __future__ import annotations

import hashlib
import json
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np

from .._classes import CLASS_NAMES
from .._errors import InputError
from .._segmentation import ModelInfo, Segmenter
from ._augment import resize_to_input
from ._calibrate import Calibration, ConfidenceScores, calibrate, score_confidence
from ._data import Sample, read_rugd, read_ycor, rugd_names, ycor_names
from ._metrics import SegmentationScores, evaluate_segmenter
from ._offsets import ClassOffsets, fit_class_offsets
from ._splits import rugd_holdout, ycor_split

__all__ = ["MODEL_VERSION", "TrainReport", "train_segmentation_model"]

#: Major version of the shipped model family; the full version adds the data and config hash.
MODEL_VERSION = "2"


@dataclass(frozen=True)
class TrainReport:
    """Outcome of :func:`train_segmentation_model`.

    Attributes
    ----------
    path : Path
        The written ONNX model.
    info : ModelInfo
        Its metadata.
    scores : dict of str -> SegmentationScores
        Scores of the exported model (through :class:`perception.Segmenter`) on each held-out set:
        ``"rugd"`` (25 classes), ``"rugd_coarse"``, ``"ycor_coarse"``, ``"sim"`` (those present).
    confidence : dict of str -> ConfidenceScores
        Coverage and kept-pixel accuracy of the calibrated threshold on the same sets.
    calibration : Calibration or None
    offsets : ClassOffsets or None
        The fitted logit offsets (None when there were no calibration frames or they were not asked).
    loss : (epochs,) float64 ndarray
        Mean training loss per epoch.
    seconds, cpu_seconds : float
        Training wall-clock and CPU time, s (not stored in the model, so that retraining gives the
        same bytes).
    parameters : int
    """

    path: Path
    info: ModelInfo
    scores: Mapping[str, SegmentationScores]
    confidence: Mapping[str, ConfidenceScores]
    calibration: Calibration | None
    offsets: ClassOffsets | None
    loss: np.ndarray
    seconds: float
    cpu_seconds: float
    parameters: int


def _int8_inputs(
    train: Sequence[Sample], input_hw: tuple[int, int], mean: Any, std: Any, n: int
) -> np.ndarray:
    """Normalised model inputs of ``n`` training frames spread over the sources, for int8 ranges."""
    by_source: dict[str, list[Sample]] = {}
    for s in train:
        by_source.setdefault(s.source, []).append(s)
    picks = []
    for frames in by_source.values():
        k = max(1, n // len(by_source))
        picks += [frames[i] for i in np.linspace(0, len(frames) - 1, min(k, len(frames))).round().astype(int)]
    m, sd = np.asarray(mean, np.float32), np.asarray(std, np.float32)
    x = np.stack([(resize_to_input(s.rgb, input_hw).astype(np.float32) / 255.0 - m) / sd for s in picks])
    return np.ascontiguousarray(x.transpose(0, 3, 1, 2))


def train_segmentation_model(
    out: str | Path,
    *,
    rugd_dir: str | Path | None = None,
    ycor_dir: str | Path | None = None,
    sim_train: Sequence[Sample] = (),
    sim_validation: Sequence[Sample] = (),
    sim_calibration: Sequence[Sample] = (),
    config: Any = None,
    rugd_validation: Sequence[str] | None = None,
    quantize: bool = True,
    target_accuracy: float = 0.9,
    class_offsets: bool = True,
    data_notes: Mapping[str, Any] | None = None,
    progress: Callable[[int, float, float], None] | None = None,
) -> TrainReport:
    """Train on RUGD, YCOR and simulator frames, export to ONNX, calibrate and score it.

    Parameters
    ----------
    out : str or Path
        ONNX file to write (atomically).
    rugd_dir, ycor_dir : str or Path, optional
        RUGD-layout and YCOR-layout folders (at least one, or renders).
    sim_train, sim_validation, sim_calibration : sequence of Sample
        Simulator renders to train on, to score, and to calibrate the confidence on.
    config : TrainConfig, optional
        Default :class:`TrainConfig()`.
    rugd_validation : sequence of str, optional
        RUGD frames held out (default :func:`rugd_holdout` of the folder's names; may be empty).
    quantize : bool
        Ship int8 weights and activations (onnxruntime static quantisation).
    target_accuracy : float
        Accuracy the pixels that keep a class must reach on the calibration frames; 0 disables
        the threshold (every pixel keeps its class; the temperature is still fitted).
    class_offsets : bool
        Fit per-class logit offsets on the calibration frames (:func:`fit_class_offsets`).
    data_notes : mapping, optional
        Extra JSON-able facts for the training summary (e.g. how the renders were made).
    progress : callable(epoch, loss, seconds), optional

    Returns
    -------
    TrainReport
    """
    from ._export import export_onnx, write_metadata
    from ._train import TrainConfig, train_model

    config = config or TrainConfig()
    config.validate()
    if rugd_dir is None and ycor_dir is None and not sim_train:
        raise InputError("nothing to train on: give a RUGD folder, a YCOR folder or renders")
    data: dict[str, Any] = {}
    train, validation, calib = list(sim_train), {}, list(sim_calibration)
    if rugd_dir is not None:
        names = rugd_names(rugd_dir)
        held = rugd_holdout(names) if rugd_validation is None else list(rugd_validation)
        missing = [n for n in held if n not in names]
        if missing:
            raise InputError(f"validation frames not in {rugd_dir}: {', '.join(missing)}")
        if len(held) == len(names):
            raise InputError(f"{rugd_dir}: every frame is held out for validation; nothing to train on")
        samples = read_rugd(rugd_dir)
        train += [s for s in samples if s.name not in held]
        validation["rugd"] = [s for s in samples if s.name in held]
        data |= {"rugd_train": [n for n in names if n not in held], "rugd_validation": list(held)}
    if ycor_dir is not None:
        split = ycor_split(ycor_names(ycor_dir))
        train += read_ycor(ycor_dir, split.train)
        validation["ycor"] = read_ycor(ycor_dir, split.test)
        calib += read_ycor(ycor_dir, split.calibration)
        data |= {
            "ycor_split": "5 parts of the sorted names: 20 test frames mid-part, 10 calibration frames "
            "at its start, 3 dropped on each side of both",
            "ycor_train": len(split.train),
            "ycor_test": list(split.test),
            "ycor_calibration": list(split.calibration),
        }
    validation["sim"] = list(sim_validation)
    data |= {"sim_train": len(sim_train), "sim_validation": len(sim_validation)}
    data |= {"sim_calibration": len(sim_calibration), **dict(data_notes or {})}

    result = train_model(train, config, progress=progress)
    base = ModelInfo(
        class_names=CLASS_NAMES,
        input_hw=tuple(config.input_hw),  # type: ignore[arg-type]
        mean=tuple(config.mean),  # type: ignore[arg-type]
        std=tuple(config.std),  # type: ignore[arg-type]
        color_order="RGB",
        version=f"{MODEL_VERSION}.untrained",
    )
    int8 = _int8_inputs(train, config.input_hw, config.mean, config.std, 32) if quantize else None
    path = export_onnx(result.model, out, base, int8_inputs=int8)
    seg = Segmenter(path, threads=config.threads)
    calibration = offsets = None
    if calib and class_offsets:
        offsets = fit_class_offsets(seg, calib)
        base = replace(base, class_offsets=offsets.offsets)
        write_metadata(path, base)
        seg = Segmenter(path, threads=config.threads)
    if calib:
        calibration = calibrate(seg, calib, target_accuracy=target_accuracy if target_accuracy > 0 else 0.5)
        if target_accuracy <= 0:
            calibration = replace(calibration, min_confidence=0.0, coverage=1.0)
        base = replace(base, temperature=calibration.temperature, min_confidence=calibration.min_confidence)
        write_metadata(path, base)
        seg = Segmenter(path, threads=config.threads)

    scores: dict[str, SegmentationScores] = {}
    confidence: dict[str, ConfidenceScores] = {}
    for name, frames in validation.items():
        if not frames:
            continue
        if name in ("rugd", "sim"):
            scores[name] = evaluate_segmenter(seg, frames)
        if name in ("rugd", "ycor"):
            scores[f"{name}_coarse"] = evaluate_segmenter(seg, frames, classes="coarse")
        confidence[name] = score_confidence(seg, frames)

    summary = {
        "data": data,
        "config": config.to_dict(),
        "parameters": result.model.num_parameters(),
        "int8": bool(quantize),
        "final_loss": round(float(result.loss[-1]), 4),
        "calibration": calibration.to_dict() if calibration else None,
        "class_offsets": offsets.to_dict() if offsets else None,
        "validation": {k: v.to_dict() for k, v in scores.items()},
        "confidence": {k: v.to_dict() for k, v in confidence.items()},
    }
    digest = hashlib.sha256(json.dumps(summary, sort_keys=True, default=str).encode()).hexdigest()[:8]
    sources = "-".join(f"{k}{v}" for k, v in _counts(train).items())
    info = replace(
        base,
        version=f"{MODEL_VERSION}.{sources}-e{config.epochs}-s{config.seed}{'-int8' if quantize else ''}+{digest}",
        training=summary,
    )
    write_metadata(path, info)
    seg = Segmenter(path, threads=config.threads)
    return TrainReport(
        path,
        seg.info,
        scores,
        confidence,
        calibration,
        offsets,
        result.loss,
        result.seconds,
        result.cpu_seconds,
        result.model.num_parameters(),
    )


def _counts(samples: Sequence[Sample]) -> dict[str, int]:
    out: dict[str, int] = {}
    for s in samples:
        out[s.source] = out.get(s.source, 0) + 1
    return dict(sorted(out.items()))
