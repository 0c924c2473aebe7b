"""ONNX export of a trained network, with the metadata that makes the file self-describing.

Uses the legacy TorchScript exporter (``dynamo=False``; the dynamo exporter needs onnxscript),
opset 17, a dynamic batch dimension and a fixed height and width. The exported graph is checked with
``onnx.checker``, loaded by :class:`perception.Segmenter` (which checks its inputs, outputs and
metadata) and its onnxruntime output compared against torch on a random batch. Optionally it is then
quantised to int8 (:func:`perception.training._quantize.quantize_int8`) and the int8 model's
arg-max compared with the float model's on real inputs.
"""

from __future__ import annotations

import io
import warnings
from pathlib import Path

import numpy as np
import torch

from .._atomic import atomic_path
from .._errors import ModelError
from .._segmentation import ModelInfo, Segmenter

__all__ = ["OPSET", "export_onnx", "set_metadata", "write_metadata"]

OPSET = 17


def export_onnx(
    model: torch.nn.Module,
    path: str | Path,
    info: ModelInfo,
    *,
    check: bool = True,
    atol: float = 1e-3,
    int8_inputs: np.ndarray | None = None,
    min_agreement: float = 0.95,
) -> Path:
    """Export ``model`` to ``path`` (atomically) with ``info`` as metadata.

    Parameters
    ----------
    model : torch.nn.Module
        (N, 3, H, W) -> (N, 25, h, w) logits, e.g. :class:`LiteSeg` or :class:`UNet`.
    path : str or Path
        Output ``.onnx`` file.
    info : ModelInfo
        Class names, input size, normalisation, colour order, version, calibration, training summary.
    check : bool
        Run ``onnx.checker`` and compare onnxruntime's logits with torch's.
    atol : float
        Largest allowed absolute difference of the float model's logits.
    int8_inputs : (N, 3, H, W) float32 ndarray, optional
        Quantise to int8 with these normalised inputs as calibration; the int8 model's arg-max must
        agree with the float model's on ``min_agreement`` of the output pixels where the float
        model is sure (softmax maximum >= 0.5). Elsewhere the classes are near ties (e.g. tree
        against bush on frames whose labels say only "vegetation") that int8 may flip and that the
        confidence threshold withholds anyway.
    min_agreement : float

    Returns
    -------
    Path
    """
    import onnx

    h, w = info.input_hw
    model = model.eval()
    dummy = torch.zeros(1, 3, h, w)
    buf = io.BytesIO()
    with warnings.catch_warnings():
        # the legacy exporter warns that it is legacy; it is the one that needs no onnxscript
        warnings.simplefilter("ignore", DeprecationWarning)
        warnings.simplefilter("ignore", torch.jit.TracerWarning)
        # a stride-2 slice in the encoder's padding cannot be folded; the graph is right without
        warnings.filterwarnings("ignore", message="Constant folding - Only steps=1", category=UserWarning)
        torch.onnx.export(
            model,
            (dummy,),
            buf,
            dynamo=False,
            opset_version=OPSET,
            input_names=["image"],
            output_names=["logits"],
            dynamic_axes={"image": {0: "batch"}, "logits": {0: "batch"}},
            do_constant_folding=True,
        )
    proto = onnx.load_from_string(buf.getvalue())
    set_metadata(proto, info)
    if check:
        onnx.checker.check_model(proto, full_check=True)
    path = Path(path)
    with atomic_path(path) as tmp:
        tmp.write_bytes(proto.SerializeToString())
        if check:
            _compare(model, Segmenter(tmp, threads=2), atol)
        if int8_inputs is not None:
            from ._quantize import quantize_int8

            logits = Segmenter(tmp, threads=2).run(int8_inputs)
            reference = logits.argmax(axis=1)
            e = np.exp(logits - logits.max(axis=1, keepdims=True))
            sure = (1.0 / e.sum(axis=1)) >= 0.5
            proto = onnx.load_from_string(quantize_int8(proto.SerializeToString(), int8_inputs))
            set_metadata(proto, info)
            tmp.write_bytes(proto.SerializeToString())
            same = Segmenter(tmp, threads=2).run(int8_inputs).argmax(axis=1) == reference
            agree = float(same[sure].mean()) if sure.any() else 1.0
            if agree < min_agreement:
                raise ModelError(
                    f"the int8 model's classes agree with the float model's on {100 * agree:.1f} % of the "
                    f"pixels where the float model is sure, below {100 * min_agreement:.0f} %: "
                    "export without quantisation"
                )
    return path


def write_metadata(path: str | Path, info: ModelInfo) -> Path:
    """Replace the metadata of an ONNX file (atomically), e.g. after calibrating it; weights untouched."""
    import onnx

    path = Path(path)
    proto = onnx.load(str(path))
    set_metadata(proto, info)
    with atomic_path(path) as tmp:
        tmp.write_bytes(proto.SerializeToString())
        Segmenter(tmp, threads=1)  # its checks, metadata included
    return path


def set_metadata(proto: object, info: ModelInfo) -> None:
    """Replace an ONNX ModelProto's ``metadata_props`` with ``info`` (in place)."""
    import onnx

    del proto.metadata_props[:]  # type: ignore[attr-defined]
    onnx.helper.set_model_props(proto, info.to_metadata())  # type: ignore[arg-type]
    proto.producer_name = "trav-stack"  # type: ignore[attr-defined]
    proto.doc_string = (  # type: ignore[attr-defined]
        f"Ground-type segmentation, RUGD {len(info.class_names)} classes, input "
        f"{info.input_hw[0]}x{info.input_hw[1]} {info.color_order}, version {info.version}"
    )


def _compare(model: torch.nn.Module, segmenter: Segmenter, atol: float) -> None:
    h, w = segmenter.info.input_hw
    x = np.random.default_rng(0).standard_normal((2, 3, h, w)).astype(np.float32)
    with torch.inference_mode():
        ref = model(torch.from_numpy(x)).numpy()
    out = segmenter.run(x)
    if out.shape != ref.shape:
        raise ModelError(f"exported model gives logits of shape {out.shape}, torch {ref.shape}")
    err = float(np.abs(out - ref).max())
    if err > atol * max(1.0, float(np.abs(ref).max())):
        raise ModelError(f"exported model differs from torch by {err:.2e} (allowed {atol:.0e})")
