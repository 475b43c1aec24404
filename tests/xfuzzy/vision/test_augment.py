"""Colour augmentation: each transform does what it says, seeded, and training records and uses it."""

from __future__ import annotations

import itertools
import json
from pathlib import Path

import numpy as np
import pytest
import torch

from sim2d.config import CameraConfig
from xfuzzy.vision import CNNTrainConfig, CollectSettings
from xfuzzy.vision.augment import LUMA, ColorAugment, color_augment
from xfuzzy.vision.dataset import collect_dataset
from xfuzzy.vision.train import train_cnn


def frames(n: int = 6, seed: int = 0) -> torch.Tensor:
    return torch.rand(n, 3, 5, 7, generator=torch.Generator().manual_seed(seed))


def only(**kwargs: object) -> ColorAugment:
    """An augmentation that does nothing except what ``kwargs`` switch on."""
    base = {"probability": 1.0, "permute_channels": False, "gain": (1, 1), "saturation": (1, 1), "brightness": (1, 1)}
    return ColorAugment(**{**base, **kwargs})  # type: ignore[arg-type]


def test_identity_settings_and_probability_zero_change_nothing() -> None:
    x = frames()
    assert torch.allclose(color_augment(x, torch.Generator().manual_seed(1), only()), x, atol=1e-6)
    assert torch.equal(color_augment(x, torch.Generator().manual_seed(1), ColorAugment(probability=0.0)), x)


def test_channel_permutation_is_one_of_the_six_orders_per_frame() -> None:
    x = frames(32)
    y = color_augment(x, torch.Generator().manual_seed(2), only(permute_channels=True))
    orders = [list(p) for p in itertools.permutations(range(3))]
    seen = set()
    for xi, yi in zip(x, y, strict=True):
        match = [i for i, p in enumerate(orders) if torch.allclose(yi, xi[p], atol=1e-6)]
        assert len(match) == 1
        seen.add(match[0])
    assert len(seen) > 3  # 32 frames draw several orders


def test_saturation_zero_gives_the_luma_in_every_channel() -> None:
    x = frames()
    y = color_augment(x, torch.Generator().manual_seed(3), only(saturation=(0, 0)))
    luma = sum(w * x[:, c] for c, w in enumerate(LUMA))
    for c in range(3):
        assert torch.allclose(y[:, c], luma, atol=1e-6)


def test_gain_and_brightness_scale_and_clip() -> None:
    x = frames()
    y = color_augment(x, torch.Generator().manual_seed(4), only(brightness=(2, 2)))
    assert torch.allclose(y, (x * 2).clamp(0, 1), atol=1e-6)
    dim = x * 0.6 + 0.01  # no pixel clips at a gain of 1.5
    g = color_augment(dim, torch.Generator().manual_seed(4), only(gain=(0.5, 1.5)))
    ratio = g / dim
    per_channel = ratio.flatten(2)
    # one gain per frame and channel, between the bounds
    assert torch.allclose(per_channel.max(2).values, per_channel.min(2).values, atol=1e-4)
    assert bool((per_channel >= 0.5 - 1e-5).all() and (per_channel <= 1.5 + 1e-5).all())


def test_same_generator_seed_same_frames_other_seed_other_frames() -> None:
    x = frames()
    a = color_augment(x, torch.Generator().manual_seed(7), ColorAugment())
    b = color_augment(x, torch.Generator().manual_seed(7), ColorAugment())
    c = color_augment(x, torch.Generator().manual_seed(8), ColorAugment())
    assert torch.equal(a, b) and not torch.equal(a, c)
    assert torch.equal(x, frames())  # the input is not changed


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [({"probability": 1.5}, "probability"), ({"saturation": (2.0, 1.0)}, "saturation"), ({"gain": (-1, 1)}, "gain")],
)
def test_bad_ranges_are_refused(kwargs: dict, match: str) -> None:
    with pytest.raises(ValueError, match=match):
        ColorAugment(**kwargs)
    with pytest.raises(ValueError, match="B, 3, H, W"):
        color_augment(torch.zeros(3, 4, 4), torch.Generator(), ColorAugment())


def test_training_with_augmentation_records_it_and_changes_the_weights(tmp_path: Path) -> None:
    data = tmp_path / "tiny"
    settings = CollectSettings(robots=8, episode_steps=40, record_every=3)
    collect_dataset("train", 200, data, seed=3, settings=settings, camera=CameraConfig(width=32, height=32))
    runs = {}
    for aug in (False, True):
        c = CNNTrainConfig(seed=1, epochs=1, lr=1e-3, color_augment=aug)
        runs[aug] = train_cnn(data, out_dir=tmp_path / f"aug{aug}", config=c, threads=1, progress=False)
    assert runs[False].metrics["settings"]["color_augment"] is None
    assert runs[True].metrics["settings"]["color_augment"] == json.loads(json.dumps(ColorAugment().to_dict()))
    wa = runs[False].model.state_dict()["regression.bias"].numpy()
    wb = runs[True].model.state_dict()["regression.bias"].numpy()
    assert not np.array_equal(wa, wb)  # same seed and batches: only the pixels differ
