"""Training the ground-type segmentation network (LiteSeg by default, or a UNet; PyTorch, the
optional extra ``train``).

The only package that imports torch, and only when a name that needs it is used: importing
``perception.training`` (for the datasets, augmentation and scores, which are numpy) works
without torch. Inference never needs it (see :class:`perception.Segmenter`).

    from perception.training import TrainConfig, train_segmentation_model
    report = train_segmentation_model(
        "model.onnx", rugd_dir="../shared/data/rugd", ycor_dir="../shared/data/ycor", config=TrainConfig(epochs=5)
    )
"""

from __future__ import annotations

import importlib
from typing import Any

__all__ = [
    "COARSE_MEMBERS",
    "COARSE_NAMES",
    "IMAGENET_MEAN",
    "IMAGENET_STD",
    "MODEL_VERSION",
    "NUM_TARGETS",
    "OPSET",
    "RUGD_VALIDATION_FRAMES",
    "TARGET_GROUPS",
    "TARGET_NAMES",
    "YCOR_CLASSES",
    "YCOR_TARGETS",
    "AugmentParams",
    "Calibration",
    "ClassOffsets",
    "ConfidenceScores",
    "LiteSeg",
    "LiteSegConfig",
    "Sample",
    "SegmentationScores",
    "TrainConfig",
    "TrainReport",
    "TrainResult",
    "UNet",
    "UNetConfig",
    "YcorSplit",
    "augment",
    "build_model",
    "calibrate",
    "coarse_confusion",
    "coarse_of_prediction",
    "coarse_of_target",
    "confusion_matrix",
    "evaluate_segmenter",
    "evaluate_torch",
    "export_onnx",
    "fit_class_offsets",
    "group_matrix",
    "read_rugd",
    "read_ycor",
    "rugd_holdout",
    "rugd_names",
    "samples_from_arrays",
    "score_confidence",
    "scores_from_confusion",
    "set_metadata",
    "split_rugd",
    "train_model",
    "train_segmentation_model",
    "write_metadata",
    "ycor_names",
    "ycor_split",
]

# name -> private module; modules marked * import torch when loaded.
_WHERE = {
    "AugmentParams": "_augment",
    "augment": "_augment",
    "RUGD_VALIDATION_FRAMES": "_data",
    "Sample": "_data",
    "read_rugd": "_data",
    "read_ycor": "_data",
    "rugd_names": "_data",
    "samples_from_arrays": "_data",
    "split_rugd": "_data",
    "ycor_names": "_data",
    "YcorSplit": "_splits",
    "rugd_holdout": "_splits",
    "ycor_split": "_splits",
    "COARSE_MEMBERS": "_targets",
    "COARSE_NAMES": "_targets",
    "NUM_TARGETS": "_targets",
    "TARGET_GROUPS": "_targets",
    "TARGET_NAMES": "_targets",
    "YCOR_CLASSES": "_targets",
    "YCOR_TARGETS": "_targets",
    "coarse_of_prediction": "_targets",
    "coarse_of_target": "_targets",
    "group_matrix": "_targets",
    "SegmentationScores": "_metrics",
    "confusion_matrix": "_metrics",
    "evaluate_segmenter": "_metrics",
    "scores_from_confusion": "_metrics",
    "MODEL_VERSION": "_pipeline",
    "TrainReport": "_pipeline",
    "train_segmentation_model": "_pipeline",
    "IMAGENET_MEAN": "_train",  # *
    "IMAGENET_STD": "_train",  # *
    "TrainConfig": "_train",  # *
    "TrainResult": "_train",  # *
    "evaluate_torch": "_train",  # *
    "train_model": "_train",  # *
    "build_model": "_train",  # *
    "LiteSeg": "_litenet",  # *
    "LiteSegConfig": "_litenet",  # *
    "Calibration": "_calibrate",
    "ClassOffsets": "_offsets",
    "fit_class_offsets": "_offsets",
    "ConfidenceScores": "_calibrate",
    "calibrate": "_calibrate",
    "score_confidence": "_calibrate",
    "coarse_confusion": "_metrics",
    "write_metadata": "_export",  # *
    "UNet": "_unet",  # *
    "UNetConfig": "_unet",  # *
    "OPSET": "_export",  # *
    "export_onnx": "_export",  # *
    "set_metadata": "_export",  # *
}


def __getattr__(name: str) -> Any:
    module = _WHERE.get(name)
    if module is None:
        raise AttributeError(f"module 'perception.training' has no attribute {name!r}")
    try:
        mod = importlib.import_module(f".{module}", __name__)
    except ModuleNotFoundError as exc:
        if exc.name == "torch":
            raise ModuleNotFoundError(
                f"perception.training.{name} needs PyTorch: pip install 'trav-stack[train]'", name="torch"
            ) from None
        raise
    value = getattr(mod, name)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted(__all__)
