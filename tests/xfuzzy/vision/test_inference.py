"""The fast inference path: same eq. 9 output as the module, input checks, precision choice, allocator."""

from __future__ import annotations

import platform
from pathlib import Path

import numpy as np
import pytest
import torch

import xfuzzy.vision.inference as inference
from xfuzzy.bundle import save_bundle
from xfuzzy.vision.inference import DistanceEstimator, configure_allocator, cpu_supports_bf16
from xfuzzy.vision.models import CNNConfig, DistanceCNN
from xfuzzy.vision.train import batch_images


def images(n: int = 16, size: int = 32, seed: int = 0) -> np.ndarray:
    return np.random.default_rng(seed).integers(0, 256, (n, size, size, 3), dtype=np.uint8)


@pytest.fixture(params=[True, False], ids=["multitask", "regression"])
def net(request: pytest.FixtureRequest) -> DistanceCNN:
    return DistanceCNN(CNNConfig(image_size=32, multitask=request.param), generator=torch.Generator().manual_seed(2))


def test_fp32_path_matches_the_module(net: DistanceCNN) -> None:
    est = DistanceEstimator(net, precision="fp32")
    x = images()
    with torch.no_grad():
        reference = net.distances(batch_images(x, channels_last=False)).numpy()
        reg, logits = net(batch_images(x, channels_last=False))
    out = est(x)
    assert out.shape == (16, 4) and out.dtype == np.float32
    np.testing.assert_allclose(out, reference, atol=1e-5)
    r, p = est.heads(x)
    np.testing.assert_allclose(r, reg.numpy(), atol=1e-5)
    if logits is None:
        assert p is None
    else:
        assert p is not None
        np.testing.assert_allclose(p, torch.sigmoid(logits).numpy(), atol=1e-6)
    assert est.path == "fp32+channels_last"
    assert DistanceEstimator(net, precision="fp32", channels_last=False).path == "fp32"
    # the caller's network is left as it was
    assert net.trunk[0].weight.is_contiguous()


def test_loads_a_bundle_folder(net: DistanceCNN, tmp_path: Path) -> None:
    folder = save_bundle(net, tmp_path / "cnn")
    x = images()
    np.testing.assert_array_equal(
        DistanceEstimator(folder, precision="fp32")(x), DistanceEstimator(net, precision="fp32")(x)
    )


def test_bf16_path_where_supported(net: DistanceCNN) -> None:
    if not cpu_supports_bf16():
        pytest.skip("this CPU has no native bf16")
    est = DistanceEstimator(net, precision="auto")
    assert est.path == "bf16-autocast+channels_last"
    out, ref = est(images()), DistanceEstimator(net, precision="fp32")(images())
    both = (out < 10) & (ref < 10)
    assert np.abs(out - ref)[both].max() < 0.05  # an untrained net: only a coarse check here


def test_unsupported_bf16_falls_back_or_refuses(net: DistanceCNN, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(inference, "cpu_supports_bf16", lambda: False)
    assert DistanceEstimator(net).path == "fp32+channels_last"
    with pytest.raises(ValueError, match="bf16"):
        DistanceEstimator(net, precision="bf16")


def test_input_checks(net: DistanceCNN) -> None:
    est = DistanceEstimator(net, precision="fp32")
    with pytest.raises(ValueError, match="uint8"):
        est(images().astype(np.float32))
    with pytest.raises(ValueError, match="32, 32, 3"):
        est(images(size=64))
    with pytest.raises(ValueError, match="precision"):
        DistanceEstimator(net, precision="fp16")
    with pytest.raises(TypeError, match="DistanceCNN"):
        DistanceEstimator(object())  # type: ignore[arg-type]
    # non-contiguous input (a camera view) is accepted
    x = np.concatenate([images(), images()], axis=2)[:, :, :32]
    assert est(x).shape == (16, 4)


def test_configure_allocator_reports_whether_it_applied() -> None:
    applied = configure_allocator()
    assert applied == (platform.system() == "Linux" and platform.libc_ver()[0] == "glibc")
