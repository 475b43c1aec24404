"""The Table I network of the paper: a camera image -> the four left lidar sectors S1..S4.

Four Conv2D(64, 4x4, stride 2, "same" padding, ReLU) layers, Dense 256 ReLU, then the heads:

- ``regression``: Dense 4, linear: the distances (eq. 6);
- ``multitask``: the same trunk and regression head plus Dense 4 + sigmoid: the probability that each
  sector's wall is *in range* (eq. 7).

TensorFlow's "same" padding for a 4x4 kernel at stride 2 on an even input pads one pixel on each
side, so every convolution halves the size: 64 -> 32 -> 16 -> 8 -> 4.

The two heads are exposed separately (:meth:`DistanceCNN.forward` returns both, the explanations
need each on its own); :func:`combine_eq9` and :meth:`DistanceCNN.distances` give the combined
output of eq. 9 that the fuzzy controller reads.

Parameters are initialised from an explicit ``torch.Generator`` with Keras' default scheme, the
framework of the paper's network (Glorot-uniform weights, zero biases: :func:`init_layer`), never
from torch's global random state: the layers are built on the ``meta`` device and materialised
afterwards, so constructing a network does not even advance the global generator. PyTorch's own
default (Kaiming-uniform with a = sqrt 5, a variance of 1 / (3 fan_in)) shrinks the signal through
the five ReLU layers; with it the network sat at the class prior for the first 1-3 epochs of every
demo run and for all 6 epochs of a 4k-frame run, where Glorot left the plateau in epoch 3.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch
from torch import nn

from sim2d.config import SENTINEL, CameraConfig, LidarConfig

#: The lidar range the in-range labels refer to, m (``sim2d.LidarConfig.max_range``).
MAX_RANGE: float = LidarConfig().max_range


@dataclass(frozen=True)
class CNNConfig:
    """Shape of the distance network (Table I) and the meaning of its eq. 9 output."""

    image_size: int = 64  # square input, pixels; must be divisible by 16
    channels: int = 3
    filters: int = 64
    hidden: int = 256
    outputs: int = 4  # S1..S4
    multitask: bool = True  # add the in-range classification head
    sentinel: float = SENTINEL  # eq. 9: value of an out-of-range sector, m
    max_range: float = MAX_RANGE  # lidar range the in-range labels refer to, m

    @property
    def feature_size(self) -> int:
        """Flattened size after the four stride-2 convolutions."""
        return self.filters * (self.image_size // 16) ** 2

    @property
    def regression_threshold(self) -> float:
        """Regression-only eq. 9: a value above this is "out of range", m (midway from max_range to the sentinel).

        The regression-only net is trained to output the sentinel for an out-of-range sector, so its
        outputs form two clusters, [0, max_range] and around the sentinel; the midpoint splits them.
        Measured on the default data set (val and test splits), it is right on 0.985-0.987 of the
        sector readings where the threshold max_range is right on only 0.947-0.948.
        """
        return (self.max_range + self.sentinel) / 2

    @property
    def kind(self) -> str:
        """``"multitask"`` or ``"regression"``."""
        return "multitask" if self.multitask else "regression"


class DistanceCNN(nn.Module):
    """Images (B, 3, H, W) in [0, 1] -> regression (B, 4) in metres and, if multitask, logits (B, 4).

    Args:
        cfg: the network shape (default :class:`CNNConfig`).
        generator: the random source of the initial weights (default: a generator seeded with 0).

    >>> net = DistanceCNN(CNNConfig())
    >>> reg, logits = net(torch.zeros(2, 3, 64, 64))
    >>> tuple(reg.shape), tuple(logits.shape)
    ((2, 4), (2, 4))
    >>> net.distances(torch.zeros(2, 3, 64, 64)).shape
    torch.Size([2, 4])
    """

    def __init__(self, cfg: CNNConfig | None = None, *, generator: torch.Generator | None = None) -> None:
        super().__init__()
        self.cfg = cfg = cfg or CNNConfig()
        if cfg.image_size % 16 or cfg.image_size < 16:
            raise ValueError(f"image_size: expected a multiple of 16, got {cfg.image_size}")
        if not cfg.sentinel > cfg.max_range > 0:
            raise ValueError(f"sentinel and max_range: expected sentinel > max_range > 0, got {cfg}")
        #: Camera settings of the images the network was trained on (set by training and loading).
        self.camera: CameraConfig | None = None
        #: The arithmetic every command runs the network's forward pass in, "fp32" or "bf16" (a property of
        #: the bundle, recorded in its model.json: training sets it, :func:`xfuzzy.vision.inference.estimator_for`
        #: uses it).
        self.inference = "fp32"
        with torch.device("meta"):  # no memory, no draw from the global generator
            layers: list[nn.Module] = []
            c = cfg.channels
            for _ in range(4):
                layers += [nn.Conv2d(c, cfg.filters, kernel_size=4, stride=2, padding=1), nn.ReLU()]
                c = cfg.filters
            layers += [nn.Flatten(), nn.Linear(cfg.feature_size, cfg.hidden), nn.ReLU()]
            self.trunk = nn.Sequential(*layers)  # f_h of eq. 5
            self.regression = nn.Linear(cfg.hidden, cfg.outputs)  # f_r of eq. 6
            self.classifier = nn.Linear(cfg.hidden, cfg.outputs) if cfg.multitask else None  # f_c of eq. 7
        self.to_empty(device="cpu")
        self.reset_parameters(generator if generator is not None else torch.Generator().manual_seed(0))

    def reset_parameters(self, generator: torch.Generator) -> None:
        """Draw fresh weights for every layer with :func:`init_layer` from ``generator``."""
        for m in self.modules():
            if isinstance(m, nn.Conv2d | nn.Linear):
                init_layer(m, generator)

    def channels_last(self, enabled: bool = True) -> DistanceCNN:
        """Store the convolution weights channels-last (or back to contiguous) in place; return self.

        Same numbers either way; oneDNN's CPU convolutions run faster on channels-last tensors.
        """
        fmt = torch.channels_last if enabled else torch.contiguous_format
        with torch.no_grad():
            for p in self.parameters():
                if p.dim() == 4:
                    p.data = p.data.contiguous(memory_format=fmt)
        return self

    def forward(self, images: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor | None]:
        """Both heads: regression (B, 4) in metres (eq. 6) and in-range logits (B, 4) or None (eq. 7)."""
        r = self.trunk(images)  # (B, hidden), the representation of eq. 5
        logits = self.classifier(r) if self.classifier is not None else None
        return self.regression(r), logits

    def in_range_probability(self, images: torch.Tensor) -> torch.Tensor:
        """Probability (B, 4) that each sector's wall is within ``max_range`` (sigmoid of eq. 7)."""
        _, logits = self(images)
        if logits is None:
            raise ValueError("in_range_probability: this is a regression-only network (cfg.multitask is False)")
        return torch.sigmoid(logits)

    def distances(self, images: torch.Tensor) -> torch.Tensor:
        """The combined output of eq. 9, (B, 4) metres, the sentinel where out of range."""
        regression, logits = self(images)
        return combine_eq9(regression, logits, self.cfg)


def init_layer(layer: nn.Module, generator: torch.Generator) -> None:
    """Keras' default initialisation of a Conv2d or Linear, in place: Glorot-uniform weights (the
    bound sqrt(6 / (fan_in + fan_out))) drawn from ``generator``, zero biases.

    >>> lin = nn.Linear(6, 2)
    >>> init_layer(lin, torch.Generator().manual_seed(0))
    >>> bool(lin.weight.abs().max() <= (6 / (6 + 2)) ** 0.5), lin.bias.tolist()
    (True, [0.0, 0.0])
    """
    with torch.no_grad():
        w = layer.weight
        assert isinstance(w, torch.Tensor)
        fresh = torch.empty(w.shape, dtype=torch.float32)
        nn.init.xavier_uniform_(fresh, generator=generator)
        w.copy_(fresh.to(w))
        b = getattr(layer, "bias", None)
        if isinstance(b, torch.Tensor):
            b.zero_()


def combine_eq9(regression: torch.Tensor, logits: torch.Tensor | None, cfg: CNNConfig) -> torch.Tensor:
    """Eq. 9: per sector, the sentinel where the sector is judged out of range, else the regression value.

    Multi-task: out of range where the classifier's in-range probability is below 0.5 (logit < 0).
    Regression only (``logits`` None): out of range where the regression value exceeds
    :attr:`CNNConfig.regression_threshold` (midway between ``max_range`` and the sentinel: the net
    was trained to output the sentinel there). In-range values are clipped to [0, max_range], the
    range a real lidar reading has (a regression-only value of 4 m thus reads 3 m).

    Args:
        regression: (B, 4) regression head, m.
        logits: (B, 4) classifier logits, or None for a regression-only net.
        cfg: gives ``sentinel`` and ``max_range``.

    >>> reg = torch.tensor([[0.8, 2.5, 4.0, 7.0]])
    >>> combine_eq9(reg, torch.tensor([[2.0, -1.0, 3.0, 0.5]]), CNNConfig()).tolist()
    [[0.8, 10.0, 3.0, 3.0]]
    >>> combine_eq9(reg, None, CNNConfig()).tolist()
    [[0.8, 2.5, 3.0, 10.0]]
    """
    out_of_range = logits < 0 if logits is not None else regression > cfg.regression_threshold  # (B, 4), eq. 9
    clipped = regression.clamp(0.0, cfg.max_range)
    return torch.where(out_of_range, torch.full_like(regression, cfg.sentinel), clipped)


def parameter_count(net: nn.Module) -> int:
    """Number of trainable scalars."""
    return sum(p.numel() for p in net.parameters() if p.requires_grad)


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
