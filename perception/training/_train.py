"""The training loop: a group-aware weighted cross-entropy, AdamW with a one-cycle schedule, fixed seeds.

A pixel whose target is a group of RUGD classes (:mod:`._targets`) is supervised on the summed
probability of the group, ``-log(sum_{c in group} softmax(z)_c)``; for a single class this is the
usual cross-entropy. Each batch draws its frames from the sources (``ycor``, ``rugd``, ``sim``) with
the shares of ``TrainConfig.source_mix`` and uniformly within a source.

Reproducible: the same samples, config and thread count give the same weights bit for bit
(numpy and torch seeded, deterministic algorithms, no data-loader workers).
"""

from __future__ import annotations

import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import asdict, dataclass, field

import numpy as np
import torch
from torch import nn
from torch.nn import functional as F

from .._errors import ConfigError, InputError
from ._augment import AugmentParams, augment, resize_to_input
from ._data import Sample
from ._litenet import LiteSeg, LiteSegConfig
from ._metrics import SegmentationScores, confusion_matrix, scores_from_confusion
from ._targets import COARSE_NAMES, NUM_TARGETS, coarse_of_target, group_matrix
from ._unet import UNet, UNetConfig

#: Largest training seed: torch's generator takes [0, 2^64 - 1] (numpy's any integer >= 0).
MAX_SEED = 2**64 - 1

__all__ = ["IMAGENET_MEAN", "IMAGENET_STD", "TrainConfig", "TrainResult", "build_model", "train_model"]

IMAGENET_MEAN = (0.485, 0.456, 0.406)
IMAGENET_STD = (0.229, 0.224, 0.225)


@dataclass(frozen=True)
class TrainConfig:
    """Everything that decides the trained weights.

    Attributes
    ----------
    input_hw : (int, int)
        Model input (inference) size, pixels; multiples of ``model.multiple``.
    crop_hw : (int, int)
        Training crop size, pixels; multiples of ``model.multiple``.
    loss_stride : int
        The loss is computed at ``crop_hw / loss_stride`` (labels sampled there, logits up-sampled
        bilinearly to it): 2 costs a third less per step than the crop's full size.
    model : LiteSegConfig or UNetConfig
        The architecture (:class:`LiteSeg` is the shipped one; the small :class:`UNet` trains from
        scratch, e.g. in tests).
    epochs : int
        Passes of ``steps_per_epoch`` batches.
    steps_per_epoch : int
    batch_size : int
        Crops per step.
    lr : float
        Peak learning rate of the one-cycle schedule (decoder and head).
    encoder_lr_scale : float
        Learning rate of the pretrained encoder relative to ``lr``.
    weight_decay : float
    class_weight_power : float
        Target weight = ``(f_t / median f) ** -power * (F_c / median F) ** -power``, clipped to
        [0.1, 10]: ``f_t`` the expected share of target t among the labelled pixels of a drawn frame,
        ``F_c`` that of its coarse class (:data:`COARSE_NAMES`, the classes every label set can
        say). The second factor keeps a class rare in every set (a puddle: 0.6 % of the pixels)
        from being outweighed by the common ones however many fine classes share its rarity;
        0 for no weights.
    source_mix : tuple of (str, float)
        Share of the crops drawn from each source present in the training set (renormalised over
        the sources present; a source not listed is never drawn).
    repeat_threshold : float
        Rare-class repeat factor (Gupta et al. 2019, LVIS): within a source, a frame is drawn with
        weight ``max(1, max over its targets c of sqrt(repeat_threshold / f_c))``, ``f_c`` the share
        of that source's frames showing c (YCOR's 25 frames with a puddle: 2.7x); 0 draws uniformly.
    rare_crop_prob : float
        Probability that the crop of a frame showing a rare target (one that fewer than
        ``repeat_threshold`` of its source's frames show) is placed around a random pixel of one of
        them (chosen uniformly), so that a small puddle or log is not cropped away.
    ema_decay : float
        0 (the default): the model after the last step is exported. In (0, 1): the exponential
        moving average of the weights and batch-norm statistics over the steps (Polyak averaging;
        0.998 averages about the last 500 of 2,000 steps) is exported instead. It does not change
        the training itself, so the last step's weights are those of the same run without it.
    seed : int
        In [0, :data:`MAX_SEED`] (torch's range).
    threads : int
        torch intra-op threads.
    mean, std : (3,) tuple of float
        Normalisation of ``pixel / 255`` (RGB), stored in the model's metadata.
    augment : AugmentParams
    """

    input_hw: tuple[int, int] = (256, 320)
    crop_hw: tuple[int, int] = (192, 256)
    loss_stride: int = 2
    model: LiteSegConfig | UNetConfig = field(default_factory=LiteSegConfig)
    epochs: int = 40
    steps_per_epoch: int = 50
    batch_size: int = 8
    lr: float = 2e-3
    encoder_lr_scale: float = 0.3
    weight_decay: float = 1e-4
    class_weight_power: float = 0.35
    source_mix: tuple[tuple[str, float], ...] = (("ycor", 0.55), ("rugd", 0.2), ("sim", 0.25))
    repeat_threshold: float = 0.3
    rare_crop_prob: float = 0.5
    ema_decay: float = 0.0
    seed: int = 0
    threads: int = 2
    mean: tuple[float, float, float] = IMAGENET_MEAN
    std: tuple[float, float, float] = IMAGENET_STD
    augment: AugmentParams = field(
        default_factory=lambda: AugmentParams(scale_range=(0.7, 1.8), aspect_jitter=0.6)
    )

    def validate(self) -> None:
        """Raise :class:`ConfigError` naming the first bad field."""
        self.model.validate()
        self.augment.validate()
        m = self.model.multiple
        for name in ("input_hw", "crop_hw"):
            hw = getattr(self, name)
            if len(hw) != 2 or any(int(v) <= 0 or int(v) % m for v in hw):
                raise ConfigError(f"TrainConfig.{name} must be two positive multiples of {m}, got {hw}")
        if self.loss_stride not in (1, 2, 4):
            raise ConfigError(f"TrainConfig.loss_stride must be 1, 2 or 4, got {self.loss_stride}")
        for name in ("epochs", "steps_per_epoch", "batch_size", "threads"):
            if int(getattr(self, name)) < 1:
                raise ConfigError(f"TrainConfig.{name} must be >= 1, got {getattr(self, name)}")
        if self.batch_size < 2:
            raise ConfigError(f"TrainConfig.batch_size must be >= 2 (batch norm), got {self.batch_size}")
        if not self.lr > 0 or not self.weight_decay >= 0 or not self.encoder_lr_scale > 0:
            raise ConfigError(
                "TrainConfig.lr and encoder_lr_scale must be > 0 and weight_decay >= 0, got "
                f"{self.lr}, {self.encoder_lr_scale}, {self.weight_decay}"
            )
        if not self.source_mix or any(not (isinstance(s, str) and w >= 0) for s, w in self.source_mix):
            raise ConfigError(
                f"TrainConfig.source_mix must be (source, share >= 0) pairs, got {self.source_mix}"
            )
        if min(self.std) <= 0:
            raise ConfigError(f"TrainConfig.std must be positive, got {self.std}")
        if not 0 <= self.repeat_threshold <= 1:
            raise ConfigError(f"TrainConfig.repeat_threshold must be in [0, 1], got {self.repeat_threshold}")
        if not 0 <= self.ema_decay < 1:
            raise ConfigError(f"TrainConfig.ema_decay must be in [0, 1), got {self.ema_decay}")
        if not 0 <= self.rare_crop_prob <= 1:
            raise ConfigError(f"TrainConfig.rare_crop_prob must be in [0, 1], got {self.rare_crop_prob}")
        seed = self.seed
        if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or not 0 <= seed <= MAX_SEED:
            raise ConfigError(f"TrainConfig.seed must be an integer in [0, {MAX_SEED}], got {seed!r}")

    def to_dict(self) -> dict[str, object]:
        d = asdict(self)
        d["model"] = self.model.to_dict()
        if not self.ema_decay:  # off: the summary (and so the model's bytes) as before the option
            del d["ema_decay"]
        return d


@dataclass(frozen=True)
class TrainResult:
    """A trained model and how it got there.

    Attributes
    ----------
    model : torch.nn.Module
        In eval mode.
    loss : (epochs,) float64 ndarray
        Mean training loss per epoch.
    validation : dict of str -> SegmentationScores
        Final scores of the torch model on each validation set (RUGD classes; inference pipeline).
    seconds : float
        Wall-clock training time, s.
    cpu_seconds : float
        CPU time of the training process over the same span, s.
    """

    model: nn.Module
    loss: np.ndarray
    validation: Mapping[str, SegmentationScores]
    seconds: float
    cpu_seconds: float = 0.0


def build_model(config: LiteSegConfig | UNetConfig) -> nn.Module:
    """The network a model config describes."""
    if isinstance(config, LiteSegConfig):
        return LiteSeg(config)
    if isinstance(config, UNetConfig):
        return UNet(config)
    raise ConfigError(f"TrainConfig.model must be a LiteSegConfig or UNetConfig, got {type(config).__name__}")


def _frame_shares(samples: Sequence[Sample]) -> tuple[np.ndarray, np.ndarray]:
    """Which targets each frame shows, (N, NUM_TARGETS) bool, and the share of frames showing each."""
    shows = np.zeros((len(samples), NUM_TARGETS), dtype=bool)
    for i, s in enumerate(samples):
        shows[i, np.unique(s.label[s.label >= 0])] = True
    return shows, shows.mean(axis=0) if len(samples) else np.zeros(NUM_TARGETS)


def _repeat_factors(samples: Sequence[Sample], threshold: float) -> np.ndarray:
    """Per frame ``max(1, max_c sqrt(threshold / f_c))``, f_c the share of the frames showing target c."""
    if threshold <= 0 or not len(samples):
        return np.ones(len(samples))
    shows, f = _frame_shares(samples)
    r = np.where(f > 0, np.sqrt(threshold / np.maximum(f, 1e-12)), 1.0)
    return np.maximum(1.0, np.where(shows, r[None], 1.0).max(axis=1))


def _rare_pixels(samples: Sequence[Sample], threshold: float) -> list[list[np.ndarray]]:
    """Per frame, the flat pixel indices of each rare target it shows (rare within its source)."""
    out: list[list[np.ndarray]] = [[] for _ in samples]
    if threshold <= 0:
        return out
    sources = np.array([s.source for s in samples])
    for src in sorted(set(sources.tolist())):
        idx = np.flatnonzero(sources == src)
        shows, f = _frame_shares([samples[i] for i in idx])
        rare = (f > 0) & (f < threshold)
        for row, i in enumerate(idx):
            flat = samples[i].label.ravel()
            out[i] = [np.flatnonzero(flat == t).astype(np.int32) for t in np.flatnonzero(rare & shows[row])]
    return out


def _draw_probabilities(
    train: Sequence[Sample], mix: Sequence[tuple[str, float]], repeat_threshold: float = 0.0
) -> np.ndarray:
    """Probability of drawing each frame: its source's share, split by rare-class repeat factors."""
    share = dict(mix)
    sources = np.array([s.source for s in train])
    present = {src: share.get(src, 0.0) for src in sorted(set(sources.tolist()))}
    total = sum(present.values())
    if total <= 0:
        raise InputError(
            f"no training sample comes from a source of source_mix {tuple(share)}: {sorted(present)}"
        )
    probs = np.zeros(len(train))
    for src, w in present.items():
        idx = np.flatnonzero(sources == src)
        r = _repeat_factors([train[i] for i in idx], repeat_threshold)
        probs[idx] = w / total * r / r.sum()
    return probs


def _target_weights(samples: Sequence[Sample], probs: np.ndarray, power: float) -> torch.Tensor:
    """Per target ``(f_t / median f) ** -power * (F_c / median F) ** -power`` (see :class:`TrainConfig`)."""
    freq = np.zeros(NUM_TARGETS)
    for s, p in zip(samples, probs, strict=True):
        lab = s.label[s.label >= 0]
        freq += p * np.bincount(lab, minlength=NUM_TARGETS)[:NUM_TARGETS] / max(1, lab.size)
    w = np.ones(NUM_TARGETS)
    present = freq > 0
    if power <= 0 or not present.any():
        return torch.as_tensor(w, dtype=torch.float32)
    coarse = coarse_of_target(np.arange(NUM_TARGETS))
    cfreq = np.bincount(coarse[coarse >= 0], weights=freq[coarse >= 0], minlength=len(COARSE_NAMES))
    ratio = np.ones(NUM_TARGETS)
    has = coarse >= 0
    ratio[has] = cfreq[coarse[has]] / np.median(cfreq[cfreq > 0])
    w[present] = np.clip(
        (freq[present] / np.median(freq[present])) ** -power * ratio[present] ** -power, 0.1, 10.0
    )
    return torch.as_tensor(w, dtype=torch.float32)


def _focus(
    sample: Sample, rare: Sequence[np.ndarray], rng: np.random.Generator, prob: float
) -> tuple[int, int] | None:
    """(row, col) of a random pixel of a random rare target of the frame, with probability ``prob``."""
    if not rare or rng.random() >= prob:
        return None
    pixels = rare[int(rng.integers(len(rare)))]
    r, c = divmod(int(pixels[rng.integers(len(pixels))]), sample.label.shape[1])
    return r, c


def group_loss(logits: torch.Tensor, target: torch.Tensor, weights: torch.Tensor) -> torch.Tensor:
    """Weighted mean of ``-log(sum of softmax over the target's group)``; target -1 ignored.

    Parameters
    ----------
    logits : (N, 25, H, W) float tensor
    target : (N, H, W) int64 tensor
        Target ids (``-1`` ignored).
    weights : (NUM_TARGETS,) float tensor
    """
    groups = torch.from_numpy(group_matrix())
    valid = target >= 0
    t = target.clamp(min=0)
    logp = F.log_softmax(logits, dim=1)
    member = groups[t].permute(0, 3, 1, 2)  # (N, 25, H, W) bool
    nll = -torch.logsumexp(logp.masked_fill(~member, float("-inf")), dim=1)
    w = weights[t] * valid
    return (nll * w).sum() / w.sum().clamp(min=1e-12)


def _to_tensor(rgbs: list[np.ndarray], mean: np.ndarray, std: np.ndarray) -> torch.Tensor:
    x = (np.stack(rgbs).astype(np.float32) / 255.0 - mean) / std
    return torch.from_numpy(np.ascontiguousarray(x.transpose(0, 3, 1, 2)))


def evaluate_torch(model: nn.Module, samples: Sequence[Sample], config: TrainConfig) -> SegmentationScores:
    """RUGD-class scores of a torch model through the inference pipeline (resize in, bilinear logits out)."""
    from .._segmentation import upsampled_argmax

    mean, std = np.asarray(config.mean, np.float32), np.asarray(config.std, np.float32)
    cm = None
    model.eval()
    with torch.inference_mode():
        for s in samples:
            x = _to_tensor([resize_to_input(s.rgb, config.input_hw)], mean, std)
            logits = model(x)[0].numpy()
            c = confusion_matrix(upsampled_argmax(logits, s.label.shape), s.label)
            cm = c if cm is None else cm + c
    return scores_from_confusion(cm, frames=len(samples))


def _optimiser(model: nn.Module, config: TrainConfig, total: int) -> tuple[torch.optim.Optimizer, object]:
    encoder = [
        p for n, p in model.named_parameters() if p.requires_grad and n.startswith(("stem.", "blocks."))
    ]
    other = [
        p for n, p in model.named_parameters() if p.requires_grad and not n.startswith(("stem.", "blocks."))
    ]
    scale = config.encoder_lr_scale if isinstance(config.model, LiteSegConfig) else 1.0
    groups = [{"params": p} for p in (encoder, other) if p]
    lrs = [config.lr * scale] * bool(encoder) + [config.lr] * bool(other)
    opt = torch.optim.AdamW(groups, lr=config.lr, weight_decay=config.weight_decay)
    sched = torch.optim.lr_scheduler.OneCycleLR(opt, max_lr=lrs, total_steps=total, pct_start=0.1)
    return opt, sched


def train_model(
    train: Sequence[Sample],
    config: TrainConfig = TrainConfig(),
    *,
    validation: Mapping[str, Sequence[Sample]] | None = None,
    progress: Callable[[int, float, float], None] | None = None,
) -> TrainResult:
    """Train a segmentation network on labelled frames.

    Parameters
    ----------
    train : sequence of Sample
        Training frames of any source; drawn per ``config.source_mix``.
    config : TrainConfig
    validation : dict of str -> sequence of Sample, optional
        Sets scored at the end on RUGD classes (e.g. ``{"rugd": [...], "sim": [...]}``).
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

    probs = _draw_probabilities(train, config.source_mix, config.repeat_threshold)
    weights = _target_weights(train, probs, config.class_weight_power)
    rare = _rare_pixels(train, config.repeat_threshold) if config.rare_crop_prob > 0 else [[]] * len(train)
    mean, std = np.asarray(config.mean, np.float32), np.asarray(config.std, np.float32)

    model = build_model(config.model)
    total = config.epochs * config.steps_per_epoch
    opt, sched = _optimiser(model, config, total)
    ema = None
    if config.ema_decay > 0:  # a copy averaged after each step; it draws no random number
        from torch.optim.swa_utils import AveragedModel, get_ema_multi_avg_fn

        ema = AveragedModel(model, multi_avg_fn=get_ema_multi_avg_fn(config.ema_decay), use_buffers=True)
    losses = np.zeros(config.epochs)
    t0, c0 = time.perf_counter(), time.process_time()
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
                    label_stride=config.loss_stride,
                    focus=_focus(train[i], rare[i], rng, config.rare_crop_prob),
                )
                for i in picks
            ]
            x = _to_tensor([c[0] for c in crops], mean, std)
            y = torch.from_numpy(np.stack([c[1] for c in crops]).astype(np.int64))
            if not bool((y >= 0).any()):  # nothing labelled: the loss would be NaN
                sched.step()
                continue
            logits = model(x)
            if logits.shape[-2:] != y.shape[-2:]:
                logits = F.interpolate(logits, size=y.shape[-2:], mode="bilinear", align_corners=False)
            loss = group_loss(logits, y, weights)
            opt.zero_grad(set_to_none=True)
            loss.backward()
            opt.step()
            sched.step()
            if ema is not None:
                ema.update_parameters(model)
            running += loss.detach().item()
        losses[epoch] = running / config.steps_per_epoch
        if progress is not None:
            progress(epoch + 1, losses[epoch], time.perf_counter() - t0)
    seconds, cpu = time.perf_counter() - t0, time.process_time() - c0
    if ema is not None:
        model = ema.module
    model.eval()
    scores = {name: evaluate_torch(model, list(s), config) for name, s in (validation or {}).items() if s}
    return TrainResult(model, losses, scores, seconds, cpu)
