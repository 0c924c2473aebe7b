"""ONNX export of a trained UNet, with the metadata that makes the file self-describing.

Uses the legacy TorchScript exporter (``dynamo=False``; the dynamo exporter needs onnxscript),
opset 17, a dynamic batch dimension and a fixed height and width. The exported graph is checked with
``onnx.checker``, loaded by :class:`perception.Segmenter` (which checks its inputs, outputs and
metadata) and its onnxruntime output compared against torch on a random batch.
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
from ._unet import UNet

__all__ = ["OPSET", "export_onnx", "set_metadata"]

OPSET = 17


def export_onnx(
    model: UNet, path: str | Path, info: ModelInfo, *, check: bool = True, atol: float = 1e-3
) -> Path:
    """Export ``model`` to ``path`` (atomically) with ``info`` as metadata.

    Parameters
    ----------
    model : UNet
    path : str or Path
        Output ``.onnx`` file.
    info : ModelInfo
        Class names, input size, normalisation, colour order, version and training summary.
    check : bool
        Run ``onnx.checker`` and compare onnxruntime's logits with torch's.
    atol : float
        Largest allowed absolute difference of the logits.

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
    return path


def set_metadata(proto: object, info: ModelInfo) -> None:
    """Replace an ONNX ModelProto's ``metadata_props`` with ``info`` (in place)."""
    import onnx

    del proto.metadata_props[:]  # type: ignore[attr-defined]
    onnx.helper.set_model_props(proto, info.to_metadata())  # type: ignore[arg-type]
    proto.producer_name = "trav-stack"  # type: ignore[attr-defined]
    proto.doc_string = (  # type: ignore[attr-defined]
        f"UNet ground-type segmentation, RUGD {len(info.class_names)} classes, input "
        f"{info.input_hw[0]}x{info.input_hw[1]} {info.color_order}, version {info.version}"
    )


def _compare(model: UNet, segmenter: Segmenter, atol: float) -> None:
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
