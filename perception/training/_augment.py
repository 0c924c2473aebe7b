"""Augmentation for segmentation training (numpy + OpenCV, no torch).

One affine warp per sample does the random scale, crop and horizontal flip at once (bilinear for
the image, nearest for the labels; pixels from outside the frame get label -1 and are ignored),
then a colour jitter in HSV (hue, saturation, value), a white-balance change (a gain per channel,
for cameras other than RUGD's), a contrast change and a gamma curve (light), and with their own
probabilities: rain (streaks, a grey veil and a softer image), motion blur along a random
direction, defocus blur and sensor noise. Labels are untouched by the photometric steps.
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
    gamma : float
        Light curve ``out = in ** g`` with ``g`` drawn log-uniformly in ``[1/(1+x), 1+x]``.
    rain_prob, motion_blur_prob, blur_prob : float
        Probability of rain, of a motion blur (a line kernel of 3-``motion_blur_px`` pixels at a
        random angle) and of a defocus blur (Gaussian, sigma 0.5-``blur_sigma_px``).
    motion_blur_px, blur_sigma_px : float
        Longest motion blur, pixels; largest defocus sigma, pixels.
    noise_std : float
        Largest standard deviation of additive Gaussian noise (drawn uniformly), grey levels.
    """

    scale_range: tuple[float, float] = (0.75, 1.6)
    aspect_jitter: float = 0.1
    flip_prob: float = 0.5
    brightness: float = 0.3
    contrast: float = 0.3
    saturation: float = 0.3
    hue_deg: float = 8.0
    white_balance: float = 0.15
    gamma: float = 0.5
    rain_prob: float = 0.15
    motion_blur_prob: float = 0.2
    blur_prob: float = 0.15
    motion_blur_px: float = 11.0
    blur_sigma_px: float = 1.8
    noise_std: float = 6.0

    def validate(self) -> None:
        """Raise :class:`ConfigError` naming the first bad field."""
        lo, hi = self.scale_range
        if not 0 < lo <= hi:
            raise ConfigError(f"AugmentParams.scale_range must be 0 < lo <= hi, got {self.scale_range}")
        if not 0 <= self.flip_prob <= 1:
            raise ConfigError(f"AugmentParams.flip_prob must be in [0, 1], got {self.flip_prob}")
        for name in ("rain_prob", "motion_blur_prob", "blur_prob"):
            if not 0 <= getattr(self, name) <= 1:
                raise ConfigError(f"AugmentParams.{name} must be in [0, 1], got {getattr(self, name)}")
        for name in (
            "aspect_jitter",
            "brightness",
            "contrast",
            "saturation",
            "hue_deg",
            "white_balance",
            "gamma",
            "motion_blur_px",
            "blur_sigma_px",
            "noise_std",
        ):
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
    label_stride: int = 1,
    focus: tuple[int, int] | None = None,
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
    label_stride : int
        Down-sampling of the returned labels (1: the crop's size); must divide ``crop_hw``.
    focus : (row, col) of int, optional
        A source pixel the crop must contain, at least a quarter of the crop's size from its
        edges where the frame allows (a pixel of a rare class, see :class:`TrainConfig`); the
        crop's position is drawn uniformly among those that do.

    Returns
    -------
    rgb : (h, w, 3) uint8 ndarray
    label : (h / label_stride, w / label_stride) int16 ndarray
        Labels of the crop, sampled at the centres of ``label_stride`` x ``label_stride`` cells
        (nearest neighbour; the training loss is computed at that resolution).
    """
    H, W = label.shape
    ch, cw = crop_hw
    lo, hi = params.scale_range
    zoom = np.exp(rng.uniform(np.log(lo), np.log(hi)))
    a = np.exp(rng.uniform(-np.log1p(params.aspect_jitter), np.log1p(params.aspect_jitter)))
    sx = input_hw[1] / W * zoom * a
    sy = input_hw[0] / H * zoom / a
    # Top-left of the crop in the scaled frame; a frame smaller than the crop is centred at random.
    fy, fx = (None, None) if focus is None else focus
    x0 = rng.uniform(*_crop_range(W * sx, cw, None if fx is None else sx * (fx + 0.5) - 0.5))
    y0 = rng.uniform(*_crop_range(H * sy, ch, None if fy is None else sy * (fy + 0.5) - 0.5))
    flip = rng.random() < params.flip_prob
    # pixel centres: out = s * (in + 0.5) - 0.5 - offset
    M = np.array([[sx, 0.0, 0.5 * sx - 0.5 - x0], [0.0, sy, 0.5 * sy - 0.5 - y0]])
    if flip:
        M[0] = -M[0]
        M[0, 2] += cw - 1
    img = cv2.warpAffine(rgb, M, (cw, ch), flags=cv2.INTER_LINEAR, borderMode=cv2.BORDER_CONSTANT)
    if label_stride < 1 or ch % label_stride or cw % label_stride:
        raise ConfigError(f"label_stride {label_stride} must divide the crop size {crop_hw}")
    # the label grid's pixel centres: out_k = (out + 0.5) / k - 0.5
    Mk = M / label_stride
    Mk[:, 2] += 0.5 / label_stride - 0.5
    lab = cv2.warpAffine(
        label.astype(np.int16),
        Mk,
        (cw // label_stride, ch // label_stride),
        flags=cv2.INTER_NEAREST,
        borderMode=cv2.BORDER_CONSTANT,
        borderValue=-1,
    )
    return _weather(_jitter(img, rng, params), rng, params), lab


def _crop_range(size: float, crop: int, focus: float | None) -> tuple[float, float]:
    """Range of a crop's start along one axis of the scaled frame (``size`` long), containing ``focus``."""
    lo, hi = min(0.0, size - crop), max(0.0, size - crop)
    if focus is None:
        return lo, hi
    margin = crop / 4
    flo, fhi = max(lo, focus - crop + margin), min(hi, focus - margin)
    if flo > fhi:  # the focus is nearer the frame's edge than the margin: the crop nearest to it
        flo = fhi = float(np.clip(focus - crop / 2, lo, hi))
    return flo, fhi


def _jitter(img: np.ndarray, rng: np.random.Generator, p: AugmentParams) -> np.ndarray:
    hsv = cv2.cvtColor(img, cv2.COLOR_RGB2HSV_FULL).astype(np.float32)
    hsv[..., 0] = (hsv[..., 0] + rng.uniform(-p.hue_deg, p.hue_deg) * 256.0 / 360.0) % 256.0
    hsv[..., 1] *= rng.uniform(1 - p.saturation, 1 + p.saturation)
    hsv[..., 2] *= rng.uniform(1 - p.brightness, 1 + p.brightness)
    out = cv2.cvtColor(np.clip(hsv, 0, 255).astype(np.uint8), cv2.COLOR_HSV2RGB_FULL).astype(np.float32)
    out *= rng.uniform(1 - p.white_balance, 1 + p.white_balance, 3).astype(np.float32)
    c = rng.uniform(1 - p.contrast, 1 + p.contrast)
    out = (out - out.mean()) * c + out.mean()
    g = np.exp(rng.uniform(-np.log1p(p.gamma), np.log1p(p.gamma)))
    out = 255.0 * (np.clip(out, 0, 255) / 255.0) ** g
    return np.clip(out + 0.5, 0, 255).astype(np.uint8)


def _weather(img: np.ndarray, rng: np.random.Generator, p: AugmentParams) -> np.ndarray:
    """Rain, motion blur, defocus blur and noise, each drawn with its probability (always drawn, so
    the random stream does not depend on which of them apply)."""
    h, w = img.shape[:2]
    u = rng.random(3)
    out = img.astype(np.float32)
    if u[0] < p.rain_prob:
        # streaks: short bright lines at one slant, drawn on a layer, blurred along their direction
        layer = np.zeros((h, w), np.float32)
        n = int(rng.integers(h * w // 600, h * w // 150 + 1))
        angle = rng.uniform(-0.4, 0.4)  # rad from vertical
        length = rng.uniform(6, 18)
        start = np.stack([rng.uniform(0, w, n), rng.uniform(0, h, n)], 1)
        end = start + length * np.array([np.sin(angle), np.cos(angle)])
        cv2.polylines(
            layer, list(np.stack([start, end], 1).round().astype(np.int32)), False, 1.0, 1, cv2.LINE_AA
        )
        alpha = rng.uniform(0.15, 0.45)
        veil = rng.uniform(0.1, 0.3)  # haze towards grey
        out = (1 - veil) * out + veil * out.mean()
        out = cv2.GaussianBlur(out, (0, 0), rng.uniform(0.5, 1.2))
        out = out * (1 - alpha * layer[..., None]) + 220.0 * alpha * layer[..., None]
    if u[1] < p.motion_blur_prob:
        k = int(rng.integers(3, max(4, int(p.motion_blur_px) + 1)))
        kernel = np.zeros((k, k), np.float32)
        kernel[k // 2] = 1.0 / k
        rot = cv2.getRotationMatrix2D(((k - 1) / 2, (k - 1) / 2), rng.uniform(0, 180), 1.0)
        kernel = cv2.warpAffine(kernel, rot, (k, k))
        out = cv2.filter2D(out, -1, kernel / max(kernel.sum(), 1e-6), borderType=cv2.BORDER_REFLECT)
    if u[2] < p.blur_prob:
        out = cv2.GaussianBlur(out, (0, 0), rng.uniform(0.5, max(0.5, p.blur_sigma_px)))
    sigma = rng.uniform(0, p.noise_std)
    if sigma > 0:
        out = out + rng.normal(0, sigma, out.shape).astype(np.float32)
    return np.clip(out + 0.5, 0, 255).astype(np.uint8)
