"""Ground types from camera images: a segmentation network in ONNX, run with onnxruntime.

The only module that imports onnxruntime. A model is self-describing: its ``metadata_props`` hold
the class names, the input size, the normalisation, the colour order, a version, the calibration
of its confidence and a training summary (see :class:`ModelInfo`), so inference needs no side file. The shipped model is
``perception/models/ground_types.onnx``; ``docs/segmentation.md`` says how it was trained and how well
it does.

Inference resizes each image to the model's input, runs the batch, and brings the logits back to
each image's own size by bilinear interpolation before the arg-max (done exactly and cheaply: where
the four low-resolution neighbours agree, a convex combination of logits keeps their arg-max, so only
pixels near class boundaries are interpolated). The confidence of a pixel is the maximum of
``softmax(logits / temperature)``; pixels whose confidence is below the model's ``min_confidence``
get no class (-1), so the vehicle's ``ground.unknown`` factor applies there instead of a guess.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from importlib import resources
from pathlib import Path

import cv2
import numpy as np

from ._atomic import atomic_paths
from ._classes import NUM_CLASSES, UNKNOWN_CLASS, ids_to_colors
from ._errors import InputError, ModelError
from ._model_info import MODEL_FORMAT, ModelInfo

__all__ = [
    "MODEL_FORMAT",
    "ModelInfo",
    "Segmentation",
    "Segmenter",
    "overlay",
    "read_image",
    "segment_file",
    "shipped_model_path",
]


def shipped_model_path() -> Path:
    """Path of the model shipped inside the package (``perception/models/ground_types.onnx``)."""
    ref = resources.files("perception") / "models" / "ground_types.onnx"
    return Path(str(ref))


@dataclass(frozen=True)
class Segmentation:
    """The segmentation of one image.

    Attributes
    ----------
    class_id : (H, W) int16 ndarray
        RUGD class id per pixel (0-24), at the image's own size; -1 (``UNKNOWN_CLASS``) where the
        confidence is below the model's ``min_confidence``.
    confidence : (H, W) float32 ndarray or None
        Tempered softmax maximum per pixel in (0, 1] (computed at the model's output resolution and
        interpolated bilinearly); None unless asked for.
    """

    class_id: np.ndarray
    confidence: np.ndarray | None = None

    def colors(self) -> np.ndarray:
        """The class mask in RUGD's palette, (H, W, 3) uint8 RGB."""
        return ids_to_colors(self.class_id)


class Segmenter:
    """An onnxruntime session over a trav-stack segmentation model.

    Parameters
    ----------
    model_path : str or Path, optional
        ONNX file; default the shipped model (:func:`shipped_model_path`).
    threads : int
        onnxruntime intra-op threads.
    batch_size : int
        Images per inference call (a model with a fixed batch dimension uses that instead).

    Raises
    ------
    InputError
        The file does not exist.
    ModelError
        The file is not a loadable ONNX model, or its input (rank 4, 3 channels, a fixed height and
        width matching the metadata), its output (rank 4 with 25 channels) or its metadata does not fit.
    """

    def __init__(
        self, model_path: str | Path | None = None, *, threads: int = 2, batch_size: int = 4
    ) -> None:
        import onnxruntime as ort

        path = Path(model_path) if model_path is not None else shipped_model_path()
        if not path.is_file():
            raise InputError(f"segmentation model not found: {path}")
        if int(threads) < 1:
            raise InputError(f"threads must be >= 1, got {threads}")
        if int(batch_size) < 1:
            raise InputError(f"batch_size must be >= 1, got {batch_size}")
        opts = ort.SessionOptions()
        opts.intra_op_num_threads = int(threads)
        opts.inter_op_num_threads = 1
        opts.execution_mode = ort.ExecutionMode.ORT_SEQUENTIAL
        opts.graph_optimization_level = ort.GraphOptimizationLevel.ORT_ENABLE_ALL
        opts.log_severity_level = 3
        try:
            self._session = ort.InferenceSession(str(path), opts, providers=["CPUExecutionProvider"])
        except Exception as exc:  # onnxruntime raises its own untyped errors for broken files
            raise ModelError(f"{path}: not a loadable ONNX model: {str(exc).splitlines()[0]}") from None
        self.path = path
        self.threads = int(threads)
        self.info = ModelInfo.from_metadata(
            self._session.get_modelmeta().custom_metadata_map, source=str(path)
        )
        self._input_name, self._fixed_batch = self._check_io()
        self.batch_size = self._fixed_batch or int(batch_size)
        self._mean = np.asarray(self.info.mean, dtype=np.float32) * 255.0
        self._inv_std = 1.0 / (np.asarray(self.info.std, dtype=np.float32) * 255.0)
        self._offsets = (
            np.asarray(self.info.class_offsets, dtype=np.float32)[None, :, None, None]
            if any(self.info.class_offsets)
            else None
        )

    def __repr__(self) -> str:
        h, w = self.info.input_hw
        return f"Segmenter({str(self.path)!r}, threads={self.threads}, input={h}x{w}, version={self.info.version!r})"

    def _check_io(self) -> tuple[str, int | None]:
        src = str(self.path)
        inputs, outputs = self._session.get_inputs(), self._session.get_outputs()
        if len(inputs) != 1:
            raise ModelError(
                f"{src}: expected 1 input (N, 3, H, W), got {len(inputs)}: {[i.name for i in inputs]}"
            )
        inp = inputs[0]
        shape = list(inp.shape)
        if len(shape) != 4:
            raise ModelError(f"{src}: input {inp.name!r} must have rank 4 (N, 3, H, W), got shape {shape}")
        if inp.type != "tensor(float)":
            raise ModelError(f"{src}: input {inp.name!r} must be float32, got {inp.type}")
        if shape[1] != 3:
            raise ModelError(f"{src}: input {inp.name!r} must have 3 colour channels, got shape {shape}")
        if tuple(shape[2:]) != self.info.input_hw:
            raise ModelError(
                f"{src}: input {inp.name!r} has size {shape[2]} x {shape[3]}, but the metadata says "
                f"{self.info.input_hw[0]} x {self.info.input_hw[1]} (height and width must be fixed)"
            )
        if not outputs:
            raise ModelError(f"{src}: model has no output")
        oshape = list(outputs[0].shape)
        if len(oshape) != 4:
            raise ModelError(
                f"{src}: output {outputs[0].name!r} must have rank 4 (N, 25, h, w), got {oshape}"
            )
        if isinstance(oshape[1], int) and oshape[1] != NUM_CLASSES:
            raise ModelError(
                f"{src}: output {outputs[0].name!r} has {oshape[1]} classes, expected {NUM_CLASSES} (RUGD)"
            )
        fixed = shape[0] if isinstance(shape[0], int) and shape[0] > 0 else None
        return inp.name, fixed

    def preprocess(self, image: np.ndarray) -> np.ndarray:
        """One (H, W, 3) uint8 RGB image to the model's normalised (3, h, w) float32 input."""
        h, w = self.info.input_hw
        if image.shape[:2] != (h, w):
            shrink = image.shape[0] > h and image.shape[1] > w
            image = cv2.resize(image, (w, h), interpolation=cv2.INTER_AREA if shrink else cv2.INTER_LINEAR)
        x = np.empty((3, h, w), dtype=np.float32)
        order = (2, 1, 0) if self.info.color_order == "BGR" else (0, 1, 2)
        for c, src in enumerate(order):  # plane by plane: ~10x faster than one HWC expression
            x[c] = image[:, :, src]
            x[c] -= self._mean[c]
            x[c] *= self._inv_std[c]
        return x

    def logits(self, images: np.ndarray | Sequence[np.ndarray]) -> np.ndarray:
        """Logits of the model (with its class offsets) for images of any size, (N, 25, h, w) float32 at
        the model's output size."""
        imgs = _check_images(images)
        return self.run(np.stack([self.preprocess(im) for im in imgs]))

    def run(self, x: np.ndarray) -> np.ndarray:
        """Run the model on already normalised input.

        Parameters
        ----------
        x : (N, 3, h, w) float32 ndarray
            Model input at ``info.input_hw``, normalised as :meth:`preprocess` does.

        Returns
        -------
        (N, 25, h', w') float32 ndarray
            Logits at the model's output resolution, plus the model's ``class_offsets`` if it has any.
        """
        x = np.asarray(x, dtype=np.float32)
        if x.ndim != 4 or x.shape[1] != 3 or tuple(x.shape[2:]) != self.info.input_hw:
            h, w = self.info.input_hw
            raise InputError(f"model input must be (N, 3, {h}, {w}), got {x.shape}")
        outs = []
        for start in range(0, len(x), self.batch_size):
            chunk = x[start : start + self.batch_size]
            n = len(chunk)
            if self._fixed_batch and n < self._fixed_batch:
                chunk = np.concatenate(
                    [chunk, np.zeros((self._fixed_batch - n, *chunk.shape[1:]), chunk.dtype)]
                )
            out = self._session.run(None, {self._input_name: chunk})[0]
            if out.ndim != 4 or out.shape[1] != NUM_CLASSES:
                raise ModelError(
                    f"{self.path}: output has shape {out.shape}, expected (N, {NUM_CLASSES}, h, w)"
                )
            if not np.isfinite(out[:n]).all():
                raise ModelError(f"{self.path}: the model gives NaN or inf logits (a broken model or input)")
            outs.append(out[:n])
        logits = np.concatenate(outs).astype(np.float32, copy=False)
        if self._offsets is not None:
            logits += self._offsets
        return logits

    def predict(
        self, images: np.ndarray | Sequence[np.ndarray], *, confidence: bool = False, abstain: bool = True
    ) -> list[Segmentation]:
        """Segment images.

        Parameters
        ----------
        images : (H, W, 3) uint8 ndarray or sequence of them
            RGB images, each of any size; a single image gives a list of one.
        confidence : bool
            Also return the per-pixel confidence (tempered softmax maximum).
        abstain : bool
            Give pixels below the model's ``min_confidence`` class -1 (False: every pixel its
            arg-max class, e.g. for IoU scores).

        Returns
        -------
        list of Segmentation
            One per image, at that image's size.
        """
        imgs = _check_images(images)
        threshold = self.info.min_confidence if abstain else 0.0
        out = []
        for im, lg in zip(imgs, self.logits(imgs), strict=True):
            size = im.shape[:2]
            labels = upsampled_argmax(lg, size)
            conf = None
            if confidence or threshold > 0:
                conf = _softmax_max(lg, self.info.temperature)
                if conf.shape != size:
                    conf = cv2.resize(conf, (size[1], size[0]), interpolation=cv2.INTER_LINEAR)
                if threshold > 0:
                    labels[conf < threshold] = UNKNOWN_CLASS
            out.append(Segmentation(labels, conf if confidence else None))
        return out


def _check_images(images: np.ndarray | Sequence[np.ndarray]) -> list[np.ndarray]:
    if isinstance(images, np.ndarray) and images.ndim == 3:
        images = [images]
    imgs = [np.asarray(im) for im in images]
    if not imgs:
        raise InputError("images is empty")
    for i, im in enumerate(imgs):
        if im.ndim != 3 or im.shape[2] != 3 or im.dtype != np.uint8:
            raise InputError(f"images[{i}] must be (H, W, 3) uint8 RGB, got shape {im.shape} {im.dtype}")
        if im.shape[0] < 2 or im.shape[1] < 2:
            raise InputError(f"images[{i}] is too small: {im.shape[1]} x {im.shape[0]} pixels")
    return imgs


def _softmax_max(logits: np.ndarray, temperature: float = 1.0) -> np.ndarray:
    """(C, h, w) logits -> (h, w) float32 maximum of ``softmax(logits / temperature)``."""
    m = logits.max(axis=0)
    return (1.0 / np.exp((logits - m) * (1.0 / temperature)).sum(axis=0)).astype(np.float32)


def _bilinear_taps(n_out: int, n_in: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Half-pixel bilinear source indices i0, i1 and weight of i1 (as OpenCV/ONNX Resize)."""
    src = np.clip((np.arange(n_out) + 0.5) * (n_in / n_out) - 0.5, 0, n_in - 1)
    i0 = np.floor(src).astype(np.intp)
    i1 = np.minimum(i0 + 1, n_in - 1)
    return i0, i1, (src - i0).astype(np.float32)


def upsampled_argmax(logits: np.ndarray, size: tuple[int, int]) -> np.ndarray:
    """Arg-max over classes of the logits resized bilinearly to ``size``.

    Parameters
    ----------
    logits : (C, h, w) float ndarray
    size : (int, int)
        Output (H, W), pixels.

    Returns
    -------
    (H, W) int16 ndarray
    """
    h, w = logits.shape[1:]
    H, W = size
    flat = np.ascontiguousarray(logits.reshape(logits.shape[0], -1).T)  # (h*w, C): arg-max is faster
    low = flat.argmax(axis=1).astype(np.int16).reshape(h, w)
    if (h, w) == (H, W):
        return low
    y0, y1, wy = _bilinear_taps(H, h)
    x0, x1, wx = _bilinear_taps(W, w)
    # A convex combination of vectors sharing an arg-max keeps it: only where the four taps
    # disagree do the logits need interpolating.
    a, b = low[y0][:, x0], low[y0][:, x1]
    c, d = low[y1][:, x0], low[y1][:, x1]
    out = a.copy()
    r, q = np.nonzero((a != b) | (a != c) | (a != d))
    if r.size:
        fy, fx = wy[r, None], wx[q, None]
        top, right = flat[y0[r] * w + x0[q]], flat[y0[r] * w + x1[q]]
        bot, bot_right = flat[y1[r] * w + x0[q]], flat[y1[r] * w + x1[q]]
        right -= top  # in place: top += fx (right - top), bot likewise, then top += fy (bot - top)
        right *= fx
        top += right
        bot_right -= bot
        bot_right *= fx
        bot += bot_right
        bot -= top
        bot *= fy
        top += bot
        out[r, q] = top.argmax(axis=1)
    return out


def overlay(rgb: np.ndarray, class_id: np.ndarray, *, alpha: float = 0.5) -> np.ndarray:
    """Blend the class colours over an image.

    Parameters
    ----------
    rgb : (H, W, 3) uint8 ndarray
    class_id : (H, W) int ndarray
    alpha : float
        Weight of the class colour, in [0, 1].

    Returns
    -------
    (H, W, 3) uint8 ndarray
    """
    rgb = np.asarray(rgb)
    if rgb.ndim != 3 or rgb.shape[2] != 3 or rgb.dtype != np.uint8:
        raise InputError(f"rgb must be (H, W, 3) uint8, got {rgb.shape} {rgb.dtype}")
    if np.shape(class_id) != rgb.shape[:2]:
        raise InputError(f"class_id shape {np.shape(class_id)} does not match the image {rgb.shape[:2]}")
    if not 0 <= alpha <= 1:
        raise InputError(f"alpha must be in [0, 1], got {alpha}")
    return cv2.addWeighted(ids_to_colors(class_id), float(alpha), rgb, 1.0 - float(alpha), 0.0)


def read_image(path: str | Path) -> np.ndarray:
    """Read an image file (PNG, JPEG, ...) as (H, W, 3) uint8 RGB; alpha is dropped, grey expanded."""
    from PIL import Image, UnidentifiedImageError

    from .io._images import check_image
    from .io._points import require_file

    p = Path(path)
    require_file(p, "image")
    check_image(p, where=f"image {p}")  # its pixel count, before PIL decodes it
    try:
        with Image.open(p) as im:
            return np.asarray(im.convert("RGB"))
    except (UnidentifiedImageError, OSError) as exc:
        raise InputError(f"cannot read image {p}: {exc}") from None


def segment_file(
    image: str | Path,
    out: str | Path,
    *,
    model: str | Path | Segmenter | None = None,
    threads: int = 2,
    alpha: float = 0.5,
) -> tuple[Path, Path]:
    """Segment an image file; write its colour mask and an overlay (PNG, atomically).

    Parameters
    ----------
    image : str or Path
        Input image.
    out : str or Path
        Mask file, ``.png``: RUGD palette colours at the image's size. The overlay goes beside it
        as ``<stem>_overlay.png``.
    model : str, Path or Segmenter, optional
        ONNX model (default the shipped one), or a ready segmenter.
    threads : int
        onnxruntime threads when a model path is given.
    alpha : float
        Weight of the class colours in the overlay.

    Returns
    -------
    mask_path, overlay_path : Path
    """
    from PIL import Image

    out = Path(out)
    if out.suffix.lower() != ".png":
        raise InputError(f"mask output must be a .png file (lossless palette colours), got {out}")
    if not 0 <= alpha <= 1:
        raise InputError(f"alpha must be in [0, 1], got {alpha}")
    rgb = read_image(image)
    if rgb.shape[0] < 2 or rgb.shape[1] < 2:
        raise InputError(f"image {image}: {rgb.shape[1]} x {rgb.shape[0]} pixels is too small to segment")
    seg = model if isinstance(model, Segmenter) else Segmenter(model, threads=threads)
    result = seg.predict(rgb)[0]
    over_path = out.with_name(f"{out.stem}_overlay.png")
    with atomic_paths(out, over_path) as tmps:  # the pair appears together or not at all
        for tmp, arr in zip(tmps, (result.colors(), overlay(rgb, result.class_id, alpha=alpha)), strict=True):
            Image.fromarray(arr).save(tmp, format="PNG")
    return out, over_path
