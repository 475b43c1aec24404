"""The Table I network of the paper: a camera image -> the four left lidar sectors S1..S4.

Four Conv2D(64, 4x4, stride 2, "same" padding, ReLU) layers, Dense 256 ReLU, then the heads:

- ``regression``: Dense 4, linear: the distances (eq. 6);
- ``multitask``: the same trunk and regression head plus Dense 4 + sigmoid: the probability that each
  sector's wall is *in range* (eq. 7).

TensorFlow's "same" padding for a 4x4 kernel at stride 2 on an even input pads one pixel on each
side, so every convolution halves the size: 64 -> 32 -> 16 -> 8 -> 4.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch
from torch import nn


@dataclass(frozen=True)
class CNNConfig:
    """Shape of the distance network (Table I)."""

    image_size: int = 64  # square input, pixels; must be divisible by 16
    channels: int = 3
    filters: int = 64
    hidden: int = 256
    outputs: int = 4  # S1..S4
    multitask: bool = True  # add the in-range classification head

    @property
    def feature_size(self) -> int:
        """Flattened size after the four stride-2 convolutions."""
        return self.filters * (self.image_size // 16) ** 2


class DistanceCNN(nn.Module):
    """Images (B, 3, H, W) in [0, 1] -> regression (B, 4) in metres and, if multitask, logits (B, 4).

    >>> net = DistanceCNN(CNNConfig())
    >>> reg, logits = net(torch.zeros(2, 3, 64, 64))
    >>> tuple(reg.shape), tuple(logits.shape)
    ((2, 4), (2, 4))
    """

    def __init__(self, cfg: CNNConfig | None = None) -> None:
        super().__init__()
        self.cfg = cfg = cfg or CNNConfig()
        if cfg.image_size % 16 or cfg.image_size < 16:
            raise ValueError(f"image_size: expected a multiple of 16, got {cfg.image_size}")
        layers: list[nn.Module] = []
        c = cfg.channels
        for _ in range(4):
            layers += [nn.Conv2d(c, cfg.filters, kernel_size=4, stride=2, padding=1), nn.ReLU()]
            c = cfg.filters
        layers += [nn.Flatten(), nn.Linear(cfg.feature_size, cfg.hidden), nn.ReLU()]
        self.trunk = nn.Sequential(*layers)  # f_h of eq. 5
        self.regression = nn.Linear(cfg.hidden, cfg.outputs)  # f_r of eq. 6
        self.classifier = nn.Linear(cfg.hidden, cfg.outputs) if cfg.multitask else None  # f_c of eq. 7

    def forward(self, images: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor | None]:
        r = self.trunk(images)
        logits = self.classifier(r) if self.classifier is not None else None
        return self.regression(r), logits


def flops_per_image(cfg: CNNConfig) -> int:
    """Multiply-adds x 2 of one forward pass (convolutions and dense layers)."""
    total, c, s = 0, cfg.channels, cfg.image_size
    for _ in range(4):
        s //= 2
        total += 2 * s * s * cfg.filters * c * 16
        c = cfg.filters
    heads = 2 if cfg.multitask else 1
    total += 2 * cfg.feature_size * cfg.hidden + heads * 2 * cfg.hidden * cfg.outputs
    return total
