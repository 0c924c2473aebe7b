"""Training the ground-type UNet (PyTorch; the optional extra ``train``).

The only package that imports torch, and only when a name that needs it is used: importing
``perception.training`` (for the datasets, augmentation and scores, which are numpy) works
without torch. Inference never needs it (see :class:`perception.Segmenter`).

    from perception.training import TrainConfig, train_segmentation_model
    report = train_segmentation_model("../shared/data/rugd", "unet.onnx", config=TrainConfig(epochs=5))
"""

from __future__ import annotations

import importlib
from typing import Any

__all__ = [
    "IMAGENET_MEAN",
    "IMAGENET_STD",
    "MODEL_VERSION",
    "OPSET",
    "RUGD_VALIDATION_FRAMES",
    "AugmentParams",
    "Sample",
    "SegmentationScores",
    "TrainConfig",
    "TrainReport",
    "TrainResult",
    "UNet",
    "UNetConfig",
    "augment",
    "confusion_matrix",
    "evaluate_segmenter",
    "evaluate_torch",
    "export_onnx",
    "read_rugd",
    "rugd_names",
    "samples_from_arrays",
    "scores_from_confusion",
    "set_metadata",
    "split_rugd",
    "train_segmentation_model",
    "train_unet",
]

# name -> private module; modules marked * import torch when loaded.
_WHERE = {
    "AugmentParams": "_augment",
    "augment": "_augment",
    "RUGD_VALIDATION_FRAMES": "_data",
    "Sample": "_data",
    "read_rugd": "_data",
    "rugd_names": "_data",
    "samples_from_arrays": "_data",
    "split_rugd": "_data",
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
    "train_unet": "_train",  # *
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
