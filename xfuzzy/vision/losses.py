"""Eq. 8 (the CNN's loss) and the conversion of uint8 frames to the network's input."""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
import torch
from torch import nn


class LossParts(NamedTuple):
    """The terms of eq. 8 for one batch (scalars)."""

    total: torch.Tensor
    regression: torch.Tensor  # mean squared error, m^2
    classification: torch.Tensor  # sum over labels of the mean binary cross-entropy (0 without a classifier)


def eq8_loss(
    regression: torch.Tensor,
    logits: torch.Tensor | None,
    distances: torch.Tensor,
    in_range: torch.Tensor,
    *,
    alpha: float,
    masked: bool,
) -> LossParts:
    """Eq. 8: regression error + alpha * sum of per-label binary cross-entropies.

    Args:
        regression: (B, 4) regression head, m.
        logits: (B, 4) classifier logits, or None (regression-only: no classification term).
        distances: (B, 4) targets, m (the sentinel where out of range).
        in_range: (B, 4) bool or 0/1 labels.
        alpha: weight of the classification term (0 for the regression-only model).
        masked: leave out-of-range sectors out of the regression error.

    >>> reg = torch.tensor([[1.0, 2.0, 3.0, 4.0]])
    >>> parts = eq8_loss(reg, torch.zeros(1, 4), torch.tensor([[1.5, 2.0, 10.0, 10.0]]),
    ...                  torch.tensor([[True, True, False, False]]), alpha=1.0, masked=True)
    >>> round(parts.regression.item(), 4), round(parts.classification.item(), 4)  # 0.25 / 2, 4 ln 2
    (0.125, 2.7726)
    """
    err = (regression - distances) ** 2  # (B, 4), m^2
    labels = in_range.to(regression.dtype)
    if masked:
        reg = (err * labels).sum() / labels.sum().clamp_min(1.0)
    else:
        reg = err.mean()
    if logits is None:
        cls = torch.zeros((), dtype=regression.dtype)
    else:
        bce = nn.functional.binary_cross_entropy_with_logits(logits, labels, reduction="none")  # (B, 4)
        cls = bce.mean(dim=0).sum()
    return LossParts(reg + alpha * cls, reg, cls)


def batch_images(images: np.ndarray, channels_last: bool = True) -> torch.Tensor:
    """uint8 frames (B, H, W, 3) -> float32 (B, 3, H, W) in [0, 1] (channels-last in memory by default)."""
    x = torch.from_numpy(np.ascontiguousarray(images)).permute(0, 3, 1, 2).float().div_(255.0)
    return x if channels_last else x.contiguous()
