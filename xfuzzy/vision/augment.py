"""Photometric colour augmentation of training batches: the same frame in other colours.

Appearance randomisation (:mod:`sim2d.appearance`) renders whole episodes in other looks, within
documented ranges. This module changes the pixels of a training batch instead, per frame and per
epoch, so that the network cannot key on the absolute colour of a floor, a wall or the sky: what
stays is the geometry of the picture (where the floor meets the wall, the horizon, the tiles'
pattern). Each transformed frame gets, in this order:

1. a random order of its three colour channels (one of the six permutations);
2. a gain per channel (a colour cast);
3. a saturation factor: the frame is mixed with its own luma (ITU-R BT.601 weights), 0 gives a grey
   frame and values above 1 push the colours away from grey;
4. a brightness factor; the result is clipped to [0, 1].

The transforms act on pixels only: the labels (distances, in-range flags) do not change, since no
transform moves anything in the picture. Every number comes from the torch generator passed in
(the training loop seeds it per epoch), so the same seed gives the same batches.

>>> import torch
>>> x = torch.rand(4, 3, 8, 8, generator=torch.Generator().manual_seed(0))
>>> y = color_augment(x, torch.Generator().manual_seed(1), ColorAugment())
>>> y.shape == x.shape, bool(y.min() >= 0 and y.max() <= 1)
(True, True)
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass, fields
from typing import Any, Final

import torch

#: ITU-R BT.601 luma weights of R, G, B.
LUMA: Final = (0.299, 0.587, 0.114)

_PERMUTATIONS: Final = torch.tensor(list(itertools.permutations(range(3))))


@dataclass(frozen=True)
class ColorAugment:
    """The ranges of the colour transforms (each drawn uniformly, per frame)."""

    probability: float = 0.8  # share of the frames of a batch that are transformed
    permute_channels: bool = True
    gain: tuple[float, float] = (0.75, 1.25)  # per channel
    saturation: tuple[float, float] = (0.0, 2.0)  # 0: grey, 1: unchanged
    brightness: tuple[float, float] = (0.75, 1.15)

    def __post_init__(self) -> None:
        if not 0.0 <= self.probability <= 1.0:
            raise ValueError(f"color_augment.probability: expected a share in [0, 1], got {self.probability}")
        for f in fields(self):
            value = getattr(self, f.name)
            if isinstance(value, tuple):
                lo, hi = value
                if not (0.0 <= lo <= hi < 10.0):
                    raise ValueError(f"color_augment.{f.name}: expected a range 0 <= low <= high < 10, got {value}")

    def to_dict(self) -> dict[str, Any]:
        return {f.name: (list(v) if isinstance(v := getattr(self, f.name), tuple) else v) for f in fields(self)}


def color_augment(x: torch.Tensor, generator: torch.Generator, aug: ColorAugment) -> torch.Tensor:
    """A batch ``x`` (B, 3, H, W) in [0, 1] with ``aug``'s transforms applied to a random share of
    its frames (a new tensor in ``x``'s memory format; ``x`` is not changed)."""
    if x.ndim != 4 or x.shape[1] != 3:
        raise ValueError(f"color_augment: expected frames (B, 3, H, W), got shape {tuple(x.shape)}")
    b = x.shape[0]

    def uniform(r: tuple[float, float], *shape: int) -> torch.Tensor:
        return torch.rand(b, *shape, generator=generator) * (r[1] - r[0]) + r[0]

    chosen = torch.rand(b, generator=generator) < aug.probability
    perm = torch.randint(0, len(_PERMUTATIONS), (b,), generator=generator)
    gain = uniform(aug.gain, 3)
    sat = uniform(aug.saturation)
    bright = uniform(aug.brightness)
    y = x
    if aug.permute_channels:
        index = _PERMUTATIONS[perm].view(b, 3, 1, 1).expand_as(x)
        y = torch.gather(x, 1, index)
    y = y * gain.view(b, 3, 1, 1)
    luma = (y * torch.tensor(LUMA).view(1, 3, 1, 1)).sum(dim=1, keepdim=True)
    y = luma + (y - luma) * sat.view(b, 1, 1, 1)
    y = (y * bright.view(b, 1, 1, 1)).clamp_(0.0, 1.0)
    return torch.where(chosen.view(b, 1, 1, 1), y, x)
