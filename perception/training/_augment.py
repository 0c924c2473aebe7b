"""Augmentation for segmentation training (numpy + OpenCV, no torch).

One affine warp per sample does the random scale, crop and horizontal flip at once (bilinear for
the image, nearest for the labels; pixels from outside the frame get label -1 and are ignored),
then a colour jitter in HSV (hue, saturation, value), a white-balance change (a gain per channel,
for cameras other than RUGD's) and a contrast change.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from .._errors import ConfigError

__all__ = ["AugmentParams", "augment", "resize_to_input"]


@dataclass(frozen=True)
class AugmentParams:
    """Random augmentation ranges.

    Attributes
    ----------
    scale_range : (float, float)
        Zoom relative to the inference scale (the whole frame resized to the model input), drawn
        log-uniformly; > 1 zooms in.
    aspect_jitter : float
        Extra independent zoom of x against y, drawn log-uniformly in ``[1/(1+a), 1+a]``.
    flip_prob : float
        Probability of a horizontal flip.
    brightness, contrast, saturation : float
        Relative jitter: a factor drawn uniformly in ``[1 - x, 1 + x]``.
    hue_deg : float
        Hue shift drawn uniformly in ``[-hue_deg, hue_deg]``, degrees.
    white_balance : float
        Gain of each colour channel drawn uniformly in ``[1 - x, 1 + x]``.
    """

    scale_range: tuple[float, float] = (0.75, 1.6)
    aspect_jitter: float = 0.1
    flip_prob: float = 0.5
    brightness: float = 0.3
    contrast: float = 0.3
    saturation: float = 0.3
    hue_deg: float = 8.0
    white_balance: float = 0.15

    def validate(self) -> None:
        """Raise :class:`ConfigError` naming the first bad field."""
        lo, hi = self.scale_range
        if not 0 < lo <= hi:
            raise ConfigError(f"AugmentParams.scale_range must be 0 < lo <= hi, got {self.scale_range}")
        if not 0 <= self.flip_prob <= 1:
            raise ConfigError(f"AugmentParams.flip_prob must be in [0, 1], got {self.flip_prob}")
        for name in ("aspect_jitter", "brightness", "contrast", "saturation", "hue_deg", "white_balance"):
            v = getattr(self, name)
            if not v >= 0:
                raise ConfigError(f"AugmentParams.{name} must be >= 0, got {v}")
        for name in ("brightness", "contrast", "saturation", "white_balance"):
            if getattr(self, name) >= 1:
                raise ConfigError(f"AugmentParams.{name} must be < 1, got {getattr(self, name)}")


def resize_to_input(rgb: np.ndarray, input_hw: tuple[int, int]) -> np.ndarray:
    """Resize an (H, W, 3) uint8 image to the model input (h, w) the way inference does (area/bilinear)."""
    h, w = input_hw
    interp = cv2.INTER_AREA if rgb.shape[0] > h and rgb.shape[1] > w else cv2.INTER_LINEAR
    return cv2.resize(rgb, (w, h), interpolation=interp)


def augment(
    rgb: np.ndarray,
    label: np.ndarray,
    rng: np.random.Generator,
    *,
    input_hw: tuple[int, int],
    crop_hw: tuple[int, int],
    params: AugmentParams = AugmentParams(),
) -> tuple[np.ndarray, np.ndarray]:
    """One random training crop of a frame.

    Parameters
    ----------
    rgb : (H, W, 3) uint8 ndarray
    label : (H, W) int16 ndarray
        Class ids, -1 ignored.
    rng : numpy Generator
        The only source of randomness (seeded by the caller for reproducible training).
    input_hw : (int, int)
        The model's inference input size; scale 1 maps the whole frame onto it.
    crop_hw : (int, int)
        Output size, pixels.
    params : AugmentParams

    Returns
    -------
    rgb : (h, w, 3) uint8 ndarray
    label : (h, w) int16 ndarray
    """
    H, W = label.shape
    ch, cw = crop_hw
    lo, hi = params.scale_range
    zoom = np.exp(rng.uniform(np.log(lo), np.log(hi)))
    a = np.exp(rng.uniform(-np.log1p(params.aspect_jitter), np.log1p(params.aspect_jitter)))
    sx = input_hw[1] / W * zoom * a
    sy = input_hw[0] / H * zoom / a
    # Top-left of the crop in the scaled frame; a frame smaller than the crop is centred at random.
    x0 = rng.uniform(min(0.0, W * sx - cw), max(0.0, W * sx - cw))
    y0 = rng.uniform(min(0.0, H * sy - ch), max(0.0, H * sy - ch))
    flip = rng.random() < params.flip_prob
    # pixel centres: out = s * (in + 0.5) - 0.5 - offset
    M = np.array([[sx, 0.0, 0.5 * sx - 0.5 - x0], [0.0, sy, 0.5 * sy - 0.5 - y0]])
    if flip:
        M[0] = -M[0]
        M[0, 2] += cw - 1
    img = cv2.warpAffine(rgb, M, (cw, ch), flags=cv2.INTER_LINEAR, borderMode=cv2.BORDER_CONSTANT)
    lab = cv2.warpAffine(
        label.astype(np.int16),
        M,
        (cw, ch),
        flags=cv2.INTER_NEAREST,
        borderMode=cv2.BORDER_CONSTANT,
        borderValue=-1,
    )
    return _jitter(img, rng, params), lab


def _jitter(img: np.ndarray, rng: np.random.Generator, p: AugmentParams) -> np.ndarray:
    hsv = cv2.cvtColor(img, cv2.COLOR_RGB2HSV_FULL).astype(np.float32)
    hsv[..., 0] = (hsv[..., 0] + rng.uniform(-p.hue_deg, p.hue_deg) * 256.0 / 360.0) % 256.0
    hsv[..., 1] *= rng.uniform(1 - p.saturation, 1 + p.saturation)
    hsv[..., 2] *= rng.uniform(1 - p.brightness, 1 + p.brightness)
    out = cv2.cvtColor(np.clip(hsv, 0, 255).astype(np.uint8), cv2.COLOR_HSV2RGB_FULL).astype(np.float32)
    out *= rng.uniform(1 - p.white_balance, 1 + p.white_balance, 3).astype(np.float32)
    c = rng.uniform(1 - p.contrast, 1 + p.contrast)
    out = (out - out.mean()) * c + out.mean()
    return np.clip(out + 0.5, 0, 255).astype(np.uint8)
