"""What a segmentation model says about itself: its ONNX ``metadata_props`` (no onnxruntime here)."""

from __future__ import annotations

import json
import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from types import MappingProxyType
from typing import Any

from ._classes import CLASS_NAMES, NUM_CLASSES
from ._errors import ModelError

__all__ = ["MODEL_FORMAT", "ModelInfo"]

#: Value of the ``format`` metadata key of every trav-stack segmentation model.
MODEL_FORMAT = "trav-stack-segmentation/1"
_REQUIRED = ("format", "class_names", "input_height", "input_width", "mean", "std", "color_order", "version")


@dataclass(frozen=True)
class ModelInfo:
    """What a segmentation model says about itself (its ONNX ``metadata_props``).

    Attributes
    ----------
    class_names : tuple of str
        Output channel names; must be RUGD's 25 classes in id order.
    input_hw : (int, int)
        Model input height and width, pixels.
    mean, std : (3,) tuple of float
        Normalisation per channel of ``pixel / 255``: ``x = (pixel / 255 - mean) / std``, in
        ``color_order``.
    color_order : str
        ``"RGB"`` or ``"BGR"``: channel order the model expects.
    version : str
        Model version string.
    training : Mapping
        Training summary (data, epochs, seed, validation IoU, time); free-form JSON.
    temperature : float
        Softmax temperature of the confidence, ``softmax(logits / temperature)``, fitted on held-out
        frames (metadata key ``temperature``; 1 when absent).
    min_confidence : float
        Pixels whose (tempered) confidence is below this get no class, -1 (key ``min_confidence``;
        0 when absent: every pixel keeps its class).
    class_offsets : tuple of float
        Added to the network's logits per class before anything else (key ``class_offsets``, a
        JSON list of 25 numbers; empty when absent: no offset). Fitted on held-out frames after
        training (:func:`perception.training.fit_class_offsets`): they move the decision
        boundaries between classes that the training's class weights shifted (logit adjustment).
    """

    class_names: tuple[str, ...]
    input_hw: tuple[int, int]
    mean: tuple[float, float, float]
    std: tuple[float, float, float]
    color_order: str = "RGB"
    version: str = ""
    training: Mapping[str, Any] = field(default_factory=lambda: MappingProxyType({}))
    temperature: float = 1.0
    min_confidence: float = 0.0
    class_offsets: tuple[float, ...] = ()

    def to_metadata(self) -> dict[str, str]:
        """The ``metadata_props`` strings that :meth:`from_metadata` reads back."""
        return {
            "format": MODEL_FORMAT,
            "class_names": json.dumps(list(self.class_names)),
            "input_height": str(self.input_hw[0]),
            "input_width": str(self.input_hw[1]),
            "mean": json.dumps(list(self.mean)),
            "std": json.dumps(list(self.std)),
            "color_order": self.color_order,
            "version": self.version,
            "training": json.dumps(dict(self.training)),
            "temperature": repr(float(self.temperature)),
            "min_confidence": repr(float(self.min_confidence)),
        } | (
            {"class_offsets": json.dumps([float(v) for v in self.class_offsets])}
            if self.class_offsets
            else {}
        )

    @classmethod
    def from_metadata(cls, props: Mapping[str, str], *, source: str = "model") -> ModelInfo:
        """Parse and check metadata; :class:`ModelError` names the missing or bad key."""
        missing = [k for k in _REQUIRED if k not in props]
        if missing:
            raise ModelError(
                f"{source}: metadata lacks {', '.join(missing)} (not a trav-stack segmentation model; "
                "export it with perception.training.export_onnx)"
            )
        if props["format"] != MODEL_FORMAT:
            raise ModelError(f"{source}: metadata format is {props['format']!r}, expected {MODEL_FORMAT!r}")

        def parse(key: str) -> Any:
            try:
                return json.loads(props[key])
            except json.JSONDecodeError:
                raise ModelError(f"{source}: metadata {key!r} is not JSON: {props[key]!r}") from None

        names = parse("class_names")
        if not isinstance(names, list) or tuple(names) != CLASS_NAMES:
            n = len(names) if isinstance(names, list) else "?"
            raise ModelError(
                f"{source}: metadata class_names ({n} names) must be RUGD's {NUM_CLASSES} classes in id order "
                f"({CLASS_NAMES[0]}, {CLASS_NAMES[1]}, ...)"
            )
        try:
            hw = (int(props["input_height"]), int(props["input_width"]))
        except ValueError:
            raise ModelError(
                f"{source}: metadata input_height/input_width must be integers, "
                f"got {props['input_height']!r} x {props['input_width']!r}"
            ) from None
        mean, std = parse("mean"), parse("std")
        for key, v in (("mean", mean), ("std", std)):
            if not (isinstance(v, list) and len(v) == 3 and all(isinstance(x, int | float) for x in v)):
                raise ModelError(f"{source}: metadata {key!r} must be 3 numbers, got {props[key]!r}")
        if min(std) <= 0:
            raise ModelError(f"{source}: metadata 'std' must be positive, got {std}")
        if props["color_order"] not in ("RGB", "BGR"):
            raise ModelError(
                f"{source}: metadata color_order must be RGB or BGR, got {props['color_order']!r}"
            )
        training = parse("training") if "training" in props else {}
        calib = {}
        for key, default, ok, rule in (
            ("temperature", 1.0, lambda v: v > 0, "> 0"),
            ("min_confidence", 0.0, lambda v: 0 <= v <= 1, "in [0, 1]"),
        ):
            try:
                value = float(props.get(key, default))
            except ValueError:
                value = math.nan
            if not (math.isfinite(value) and ok(value)):
                raise ModelError(f"{source}: metadata {key!r} must be a number {rule}, got {props[key]!r}")
            calib[key] = value
        offsets = parse("class_offsets") if "class_offsets" in props else []
        if not (
            isinstance(offsets, list)
            and len(offsets) in (0, NUM_CLASSES)
            and all(isinstance(v, int | float) and math.isfinite(v) for v in offsets)
        ):
            raise ModelError(
                f"{source}: metadata 'class_offsets' must be {NUM_CLASSES} finite numbers, "
                f"got {props['class_offsets']!r}"
            )
        return cls(
            class_names=tuple(names),
            input_hw=hw,
            mean=tuple(float(x) for x in mean),  # type: ignore[arg-type]
            std=tuple(float(x) for x in std),  # type: ignore[arg-type]
            color_order=props["color_order"],
            version=props["version"],
            training=MappingProxyType(training if isinstance(training, dict) else {}),
            class_offsets=tuple(float(v) for v in offsets),
            **calib,
        )
