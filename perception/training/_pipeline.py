"""Train, export and score a segmentation model in one call (what ``trav train-segmentation`` runs)."""

from __future__ import annotations

import hashlib
import json
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from .._classes import CLASS_NAMES
from .._errors import InputError
from .._segmentation import ModelInfo, Segmenter
from ._data import RUGD_VALIDATION_FRAMES, Sample, read_rugd, split_rugd
from ._metrics import SegmentationScores, evaluate_segmenter

__all__ = ["MODEL_VERSION", "TrainReport", "train_segmentation_model"]

#: Major version of the shipped model family; the full version adds the data and config hash.
MODEL_VERSION = "1"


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
        Scores of the exported ONNX model (through :class:`perception.Segmenter`) on each held-out
        set (``"rugd"``, and ``"sim"`` when simulator renders were held out).
    loss : (epochs,) float64 ndarray
        Mean training loss per epoch.
    seconds : float
        Training wall-clock time, s (not stored in the model, so that retraining gives the same bytes).
    parameters : int
        Trainable parameters of the UNet.
    """

    path: Path
    info: ModelInfo
    scores: Mapping[str, SegmentationScores]
    loss: np.ndarray
    seconds: float
    parameters: int


def train_segmentation_model(
    rugd_dir: str | Path,
    out: str | Path,
    *,
    sim_train: Sequence[Sample] = (),
    sim_validation: Sequence[Sample] = (),
    config: Any = None,
    validation_frames: Sequence[str] = RUGD_VALIDATION_FRAMES,
    data_notes: Mapping[str, Any] | None = None,
    progress: Callable[[int, float, float], None] | None = None,
) -> TrainReport:
    """Train the UNet on a RUGD folder (minus ``validation_frames``) plus simulator renders, export it.

    Parameters
    ----------
    rugd_dir : str or Path
        RUGD-layout folder (``images/``, ``annotations/``).
    out : str or Path
        ONNX file to write (atomically).
    sim_train, sim_validation : sequence of Sample
        Simulator renders to train on and to hold out.
    config : TrainConfig, optional
        Default :class:`TrainConfig()`.
    validation_frames : sequence of str
        RUGD frame names held out (must exist in ``rugd_dir``; may be empty).
    data_notes : mapping, optional
        Extra JSON-able facts for the training summary (e.g. how the renders were made).
    progress : callable(epoch, loss, seconds), optional

    Returns
    -------
    TrainReport
    """
    from ._export import export_onnx
    from ._train import TrainConfig, train_unet

    config = config or TrainConfig()
    config.validate()
    samples = read_rugd(rugd_dir)
    known = {s.name for s in samples}
    missing = [n for n in validation_frames if n not in known]
    if missing:
        raise InputError(f"validation frames not in {rugd_dir}: {', '.join(missing)}")
    rugd_train, rugd_val = split_rugd(samples, validation_frames)
    if not rugd_train:
        raise InputError(f"{rugd_dir}: every frame is held out for validation; nothing to train on")
    train = [*rugd_train, *sim_train]
    validation = {"rugd": rugd_val, "sim": list(sim_validation)}
    result = train_unet(train, config, validation=validation, progress=progress)

    data = {
        "rugd_train": [s.name for s in rugd_train],
        "rugd_validation": [s.name for s in rugd_val],
        "sim_train": len(sim_train),
        "sim_validation": len(sim_validation),
        **dict(data_notes or {}),
    }
    summary = {
        "data": data,
        "config": config.to_dict(),
        "parameters": result.model.num_parameters(),
        "final_loss": round(float(result.loss[-1]), 4),
        "validation": {k: v.to_dict() for k, v in result.validation.items()},
    }
    digest = hashlib.sha256(json.dumps(summary, sort_keys=True, default=str).encode()).hexdigest()[:8]
    info = ModelInfo(
        class_names=CLASS_NAMES,
        input_hw=tuple(config.input_hw),  # type: ignore[arg-type]
        mean=tuple(config.mean),  # type: ignore[arg-type]
        std=tuple(config.std),  # type: ignore[arg-type]
        color_order="RGB",
        version=f"{MODEL_VERSION}.rugd{len(rugd_train)}-sim{len(sim_train)}-e{config.epochs}-s{config.seed}+{digest}",
        training=summary,
    )
    path = export_onnx(result.model, out, info)
    seg = Segmenter(path, threads=config.threads)
    scores = {k: evaluate_segmenter(seg, v) for k, v in validation.items() if v}
    return TrainReport(path, seg.info, scores, result.loss, result.seconds, result.model.num_parameters())
