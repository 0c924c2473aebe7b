"""A small UNet (Ronneberger et al., 2015): an encoder-decoder with skip connections.

Four 2x down-samplings, so the input's height and width must be multiples of 16. Each level is two
3x3 conv + batch-norm + ReLU blocks; the decoder up-samples bilinearly (cheaper than transposed
convolutions and free of their checkerboard artefacts), concatenates the encoder's features of the
same level and applies two more blocks. A 1x1 convolution gives one logit per class.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import torch
from torch import nn
from torch.nn import functional as F

from .._classes import NUM_CLASSES
from .._errors import ConfigError

__all__ = ["UNet", "UNetConfig"]


@dataclass(frozen=True)
class UNetConfig:
    """Size of the UNet.

    Attributes
    ----------
    base_channels : int
        Channels of the first level; level ``i`` has ``base_channels * 2**i``, capped at ``max_channels``.
    max_channels : int
        Cap on the channels of the deep levels (keeps the parameter count small).
    depth : int
        Number of 2x down-samplings; the input size must be a multiple of ``2**depth``.
    num_classes : int
        Output classes (RUGD: 25).
    stem_stride : int
        1: the first level works at the input resolution (the original UNet); 2: a stride-2 first
        convolution, so every level works at half the resolution and the logits come out at
        (H/2, W/2) -- about 3x less compute for a little boundary sharpness. Inference resizes the
        logits to each image's size either way.
    """

    base_channels: int = 16
    max_channels: int = 128
    depth: int = 4
    num_classes: int = NUM_CLASSES
    stem_stride: int = 1

    def validate(self) -> None:
        """Raise :class:`ConfigError` naming the first bad field."""
        for name in ("base_channels", "max_channels", "depth", "num_classes"):
            v = getattr(self, name)
            if not isinstance(v, int) or v < 1:
                raise ConfigError(f"UNetConfig.{name} must be a positive integer, got {v!r}")
        if self.stem_stride not in (1, 2):
            raise ConfigError(f"UNetConfig.stem_stride must be 1 or 2, got {self.stem_stride!r}")
        if self.max_channels < self.base_channels:
            raise ConfigError(
                f"UNetConfig.max_channels ({self.max_channels}) must be >= base_channels ({self.base_channels})"
            )

    @property
    def multiple(self) -> int:
        """The input height and width must be multiples of this (``stem_stride * 2**depth``) pixels."""
        return self.stem_stride * 2**self.depth

    def to_dict(self) -> dict[str, int]:
        return asdict(self)


def _block(cin: int, cout: int, stride: int = 1) -> nn.Sequential:
    return nn.Sequential(
        nn.Conv2d(cin, cout, 3, stride=stride, padding=1, bias=False),
        nn.BatchNorm2d(cout),
        nn.ReLU(inplace=True),
        nn.Conv2d(cout, cout, 3, padding=1, bias=False),
        nn.BatchNorm2d(cout),
        nn.ReLU(inplace=True),
    )


class UNet(nn.Module):
    """UNet mapping (N, 3, H, W) normalised images to (N, num_classes, H/s, W/s) logits, s = stem_stride."""

    def __init__(self, config: UNetConfig | None = None) -> None:
        super().__init__()
        self.config = config or UNetConfig()
        self.config.validate()
        c = self.config
        widths = [min(c.base_channels * 2**i, c.max_channels) for i in range(c.depth + 1)]
        self.encoder = nn.ModuleList([_block(3, widths[0], c.stem_stride)])
        self.encoder.extend(_block(widths[i], widths[i + 1]) for i in range(c.depth))
        self.decoder = nn.ModuleList(
            _block(widths[i + 1] + widths[i], widths[i]) for i in reversed(range(c.depth))
        )
        self.head = nn.Conv2d(widths[0], c.num_classes, 1)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        skips = []
        for i, enc in enumerate(self.encoder):
            x = enc(x if i == 0 else F.max_pool2d(x, 2))
            skips.append(x)
        x = skips.pop()
        for dec in self.decoder:
            skip = skips.pop()
            x = F.interpolate(x, size=skip.shape[-2:], mode="bilinear", align_corners=False)
            x = dec(torch.cat([x, skip], dim=1))
        return self.head(x)

    def num_parameters(self) -> int:
        """Number of trainable parameters."""
        return sum(p.numel() for p in self.parameters() if p.requires_grad)
