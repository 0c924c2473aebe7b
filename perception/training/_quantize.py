"""int8 quantisation of an exported model with onnxruntime's tools (export time only).

Static quantisation (``onnxruntime.quantization.quantize_static``): weights int8 per output channel
with a reduced (7-bit) range, which keeps the u8 x s8 products of x86 CPUs without VNNI from
saturating, activations uint8 with ranges from the min/max seen on calibration inputs (real training
frames), operator format (QLinearConv and friends: the fastest kernels of onnxruntime's CPU
provider). Measured on a model of the shipped recipe: the reduced range kept the float model's class
on 92 % of the pixels against 86 % with the full range, the same coarse scores either way. The
only module that imports ``onnxruntime.quantization``; inference needs nothing of it.
"""

from __future__ import annotations

import logging
import tempfile
from pathlib import Path

import numpy as np

from .._errors import ModelError

__all__ = ["quantize_int8"]


class _Reader:
    """onnxruntime's CalibrationDataReader protocol over an (N, 3, h, w) array, one image per call."""

    def __init__(self, name: str, x: np.ndarray) -> None:
        self._name, self._x, self._i = name, x, 0

    def get_next(self) -> dict[str, np.ndarray] | None:
        if self._i >= len(self._x):
            return None
        self._i += 1
        return {self._name: self._x[self._i - 1 : self._i]}

    def rewind(self) -> None:
        self._i = 0


def quantize_int8(model_bytes: bytes, calibration: np.ndarray, *, input_name: str = "image") -> bytes:
    """Quantise a float32 ONNX model to int8.

    Parameters
    ----------
    model_bytes : bytes
        The float32 model (a serialised ModelProto).
    calibration : (N, 3, h, w) float32 ndarray
        Normalised model inputs whose activation ranges set the quantisation (N >= 1).
    input_name : str

    Returns
    -------
    bytes
        The quantised model; its metadata is the caller's to set.
    """
    from onnxruntime.quantization import CalibrationMethod, QuantFormat, QuantType, quantize_static

    x = np.ascontiguousarray(calibration, dtype=np.float32)
    if x.ndim != 4 or len(x) == 0:
        raise ModelError(f"quantisation needs (N, 3, h, w) calibration inputs, got {x.shape}")
    quiet = logging.getLogger().level
    logging.getLogger().setLevel(logging.ERROR)  # it advises running its pre-processing; ours is done
    try:
        with tempfile.TemporaryDirectory() as tmp:
            src, dst = Path(tmp) / "float.onnx", Path(tmp) / "int8.onnx"
            src.write_bytes(model_bytes)
            quantize_static(
                str(src),
                str(dst),
                _Reader(input_name, x),
                quant_format=QuantFormat.QOperator,
                activation_type=QuantType.QUInt8,
                weight_type=QuantType.QInt8,
                per_channel=True,
                reduce_range=True,
                calibrate_method=CalibrationMethod.MinMax,
            )
            return dst.read_bytes()
    finally:
        logging.getLogger().setLevel(quiet)
