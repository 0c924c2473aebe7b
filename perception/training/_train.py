"""The training loop: weighted cross-entropy, AdamW with a one-cycle schedule, fixed seeds.

Reproducible: the same samples, config and thread count give the same weights bit for bit
(numpy and torch seeded, deterministic algorithms, no data-loader workers).
"""

from __future__ import annotations

import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import asdict, dataclass, field

import numpy as np
import torch
from torch.nn import functional as F

from .._classes import NUM_CLASSES
from .._errors import ConfigError, InputError
from ._augment import AugmentParams, augment, resize_to_input
from ._data import Sample
from ._metrics import SegmentationScores, confusion_matrix, scores_from_confusion
from ._unet import UNet, UNetConfig

__all__ = ["IMAGENET_MEAN", "IMAGENET_STD", "TrainConfig", "TrainResult", "train_unet"]

IMAGENET_MEAN = (0.485, 0.456, 0.406)
IMAGENET_STD = (0.229, 0.224, 0.225)


@dataclass(frozen=True)
class TrainConfig:
    """Everything that decides the trained weights.

    Attributes
    ----------
    input_hw : (int, int)
        Model input (inference) size, pixels; multiples of ``unet.multiple``.
    crop_hw : (int, int)
        Training crop size, pixels; multiples of ``unet.multiple``.
    unet : UNetConfig
    epochs : int
        Passes of ``steps_per_epoch`` batches.
    steps_per_epoch : int
    batch_size : int
        Crops per step.
    lr : float
        Peak learning rate of the one-cycle schedule.
    weight_decay : float
    class_weight_power : float
        Class weight = (frequency / median frequency) ** -power, clipped to [0.2, 5]; 0 for no weights.
    sim_fraction : float
        Share of crops drawn from simulator renders when there are any.
    seed : int
    threads : int
        torch intra-op threads.
    mean, std : (3,) tuple of float
        Normalisation of ``pixel / 255`` (RGB), stored in the model's metadata.
    augment : AugmentParams
    """

    input_hw: tuple[int, int] = (256, 320)
    crop_hw: tuple[int, int] = (192, 256)
    unet: UNetConfig = field(
        default_factory=lambda: UNetConfig(base_channels=16, max_channels=128, stem_stride=2)
    )
    epochs: int = 80
    steps_per_epoch: int = 16
    batch_size: int = 8
    lr: float = 3e-3
    weight_decay: float = 1e-4
    class_weight_power: float = 0.5
    sim_fraction: float = 0.3
    seed: int = 0
    threads: int = 2
    mean: tuple[float, float, float] = IMAGENET_MEAN
    std: tuple[float, float, float] = IMAGENET_STD
    augment: AugmentParams = field(default_factory=AugmentParams)

    def validate(self) -> None:
        """Raise :class:`ConfigError` naming the first bad field."""
        self.unet.validate()
        self.augment.validate()
        m = self.unet.multiple
        for name in ("input_hw", "crop_hw"):
            hw = getattr(self, name)
            if len(hw) != 2 or any(int(v) <= 0 or int(v) % m for v in hw):
                raise ConfigError(f"TrainConfig.{name} must be two positive multiples of {m}, got {hw}")
        for name in ("epochs", "steps_per_epoch", "batch_size", "threads"):
            if int(getattr(self, name)) < 1:
                raise ConfigError(f"TrainConfig.{name} must be >= 1, got {getattr(self, name)}")
        if self.batch_size < 2:
            raise ConfigError(f"TrainConfig.batch_size must be >= 2 (batch norm), got {self.batch_size}")
        if not self.lr > 0 or not self.weight_decay >= 0:
            raise ConfigError(
                f"TrainConfig.lr must be > 0 and weight_decay >= 0, got {self.lr}, {self.weight_decay}"
            )
        if not 0 <= self.sim_fraction <= 1:
            raise ConfigError(f"TrainConfig.sim_fraction must be in [0, 1], got {self.sim_fraction}")
        if min(self.std) <= 0:
            raise ConfigError(f"TrainConfig.std must be positive, got {self.std}")

    def to_dict(self) -> dict[str, object]:
        return asdict(self)


@dataclass(frozen=True)
class TrainResult:
    """A trained model and how it got there.

    Attributes
    ----------
    model : UNet
        In eval mode.
    loss : (epochs,) float64 ndarray
        Mean training loss per epoch.
    validation : dict of str -> SegmentationScores
        Final scores of the torch model on each validation set (inference pipeline, full size).
    seconds : float
        Wall-clock training time, s.
    """

    model: UNet
    loss: np.ndarray
    validation: Mapping[str, SegmentationScores]
    seconds: float


def _class_weights(samples: Sequence[Sample], probs: np.ndarray, power: float) -> torch.Tensor:
    freq = np.zeros(NUM_CLASSES)
    for s, p in zip(samples, probs, strict=True):
        lab = s.label[s.label >= 0]
        freq += p * np.bincount(lab, minlength=NUM_CLASSES)[:NUM_CLASSES] / max(1, lab.size)
    w = np.ones(NUM_CLASSES)
    present = freq > 0
    if power > 0 and present.any():
        w[present] = np.clip((freq[present] / np.median(freq[present])) ** -power, 0.2, 5.0)
    return torch.as_tensor(w, dtype=torch.float32)


def _to_tensor(rgbs: list[np.ndarray], mean: np.ndarray, std: np.ndarray) -> torch.Tensor:
    x = (np.stack(rgbs).astype(np.float32) / 255.0 - mean) / std
    return torch.from_numpy(np.ascontiguousarray(x.transpose(0, 3, 1, 2)))


def evaluate_torch(model: UNet, samples: Sequence[Sample], config: TrainConfig) -> SegmentationScores:
    """Scores of a torch model through the inference pipeline (resize in, bilinear logits out)."""
    from .._segmentation import upsampled_argmax

    mean, std = np.asarray(config.mean, np.float32), np.asarray(config.std, np.float32)
    cm = np.zeros((NUM_CLASSES, NUM_CLASSES), dtype=np.int64)
    model.eval()
    with torch.inference_mode():
        for s in samples:
            x = _to_tensor([resize_to_input(s.rgb, config.input_hw)], mean, std)
            logits = model(x)[0].numpy()
            cm += confusion_matrix(upsampled_argmax(logits, s.label.shape), s.label)
    return scores_from_confusion(cm, frames=len(samples))


def train_unet(
    train: Sequence[Sample],
    config: TrainConfig = TrainConfig(),
    *,
    validation: Mapping[str, Sequence[Sample]] | None = None,
    progress: Callable[[int, float, float], None] | None = None,
) -> TrainResult:
    """Train a UNet on labelled frames.

    Parameters
    ----------
    train : sequence of Sample
        Training frames; ``source == "sim"`` frames are drawn with probability ``config.sim_fraction``
        (if there are any), the others uniformly otherwise.
    config : TrainConfig
    validation : dict of str -> sequence of Sample, optional
        Sets scored at the end (e.g. ``{"rugd": [...], "sim": [...]}``).
    progress : callable(epoch, loss, seconds), optional
        Called after each epoch.

    Returns
    -------
    TrainResult
    """
    config.validate()
    if not train:
        raise InputError("no training samples")
    torch.set_num_threads(config.threads)
    torch.manual_seed(config.seed)
    torch.use_deterministic_algorithms(True)
    rng = np.random.default_rng(config.seed)

    is_sim = np.array([s.source == "sim" for s in train])
    probs = np.full(len(train), 1.0 / len(train))
    if is_sim.any() and (~is_sim).any():
        probs = np.where(
            is_sim, config.sim_fraction / is_sim.sum(), (1 - config.sim_fraction) / (~is_sim).sum()
        )
    weights = _class_weights(train, probs, config.class_weight_power)
    mean, std = np.asarray(config.mean, np.float32), np.asarray(config.std, np.float32)

    model = UNet(config.unet)
    opt = torch.optim.AdamW(model.parameters(), lr=config.lr, weight_decay=config.weight_decay)
    total = config.epochs * config.steps_per_epoch
    sched = torch.optim.lr_scheduler.OneCycleLR(opt, max_lr=config.lr, total_steps=total, pct_start=0.15)
    losses = np.zeros(config.epochs)
    t0 = time.perf_counter()
    for epoch in range(config.epochs):
        model.train()
        running = 0.0
        for _ in range(config.steps_per_epoch):
            picks = rng.choice(len(train), size=config.batch_size, p=probs)
            crops = [
                augment(
                    train[i].rgb,
                    train[i].label,
                    rng,
                    input_hw=config.input_hw,
                    crop_hw=config.crop_hw,
                    params=config.augment,
                )
                for i in picks
            ]
            x = _to_tensor([c[0] for c in crops], mean, std)
            y = torch.from_numpy(np.stack([c[1] for c in crops]).astype(np.int64))
            if not bool((y >= 0).any()):  # nothing labelled: the loss would be NaN
                continue
            logits = model(x)
            if logits.shape[-2:] != y.shape[-2:]:
                logits = F.interpolate(logits, size=y.shape[-2:], mode="bilinear", align_corners=False)
            loss = F.cross_entropy(logits, y, weight=weights, ignore_index=-1)
            opt.zero_grad(set_to_none=True)
            loss.backward()
            opt.step()
            sched.step()
            running += loss.detach().item()
        losses[epoch] = running / config.steps_per_epoch
        if progress is not None:
            progress(epoch + 1, losses[epoch], time.perf_counter() - t0)
    seconds = time.perf_counter() - t0
    model.eval()
    scores = {name: evaluate_torch(model, list(s), config) for name, s in (validation or {}).items() if s}
    return TrainResult(model, losses, scores, seconds)
