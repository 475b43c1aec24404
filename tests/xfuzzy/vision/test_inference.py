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


def test_reused_input_buffer_gives_the_fresh_result(net: DistanceCNN) -> None:
    x = images(24)
    fresh = [DistanceEstimator(net, precision="fp32")(x[:k]) for k in (24, 5, 24)]
    est = DistanceEstimator(net, precision="fp32")
    for k, ref in zip((24, 5, 24), fresh, strict=True):  # the buffer shrinks to a view and back
        np.testing.assert_array_equal(est(x[:k]), ref)
    rgba = np.concatenate([x, np.zeros_like(x[..., :1])], axis=3)
    np.testing.assert_array_equal(est(rgba[..., :3]), fresh[0])  # a strided view
    flipped = np.ascontiguousarray(x[::-1])
    np.testing.assert_array_equal(est(x[::-1]), est(flipped))  # negative strides
    frozen = x.copy()
    frozen.flags.writeable = False
    np.testing.assert_array_equal(est(frozen), fresh[0])


def test_thread_policy_is_scoped_to_the_call(net: DistanceCNN) -> None:
    before = torch.get_num_threads()
    seen: list[int] = []
    est = DistanceEstimator(net, precision="fp32", threads=1)
    forward = est.model.forward

    def spy(x: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor | None]:
        seen.append(torch.get_num_threads())
        return forward(x)

    est.model.forward = spy  # type: ignore[method-assign]
    x = images()
    out = est(x)
    assert seen == [1] and torch.get_num_threads() == before
    np.testing.assert_allclose(out, DistanceEstimator(net, precision="fp32")(x), atol=1e-5)


def test_auto_policy_probes_switches_and_backs_off(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(inference, "usable_cpus", lambda: 2)
    policy = inference.ThreadPolicy("auto", probe_every=4, max_probe_every=16)
    assert policy.candidates == (1, 2) and policy.current == 2
    cost = {1: 1.0, 2: 3.0}  # seconds per image: one thread is faster (a busy core)
    batch = inference.MIN_PARALLEL_BATCH

    def run(calls: int) -> list[int]:
        used = []
        for _ in range(calls):
            t = policy.choose(batch)
            used.append(t)
            policy.record(t, cost[t] * batch, batch)
        return used

    assert run(3) == [2, 2, 1]  # the first pass warms up; a probe after the second wins
    assert policy.current == 1 and policy.switches == 1
    used = run(40)  # the probes of 2 lose, so they come 4, then 8, then 16 passes apart
    assert [i for i, t in enumerate(used) if t == 2] == [3, 11, 27]
    cost[1] = 6.0  # the load changed: a pass far slower than lately brings the next probe closer
    used = run(6)
    assert 2 in used and policy.current == 2
    assert policy.choose(batch - 1) == 1  # small batches always run on one thread


def test_threads_from_the_environment(monkeypatch: pytest.MonkeyPatch) -> None:
    for value, want in (("", None), ("torch", None), ("auto", "auto"), ("3", 3)):
        monkeypatch.setenv(inference.THREADS_ENV, value)
        assert inference.ThreadPolicy.from_env().threads == want
    monkeypatch.setenv(inference.THREADS_ENV, "0")
    with pytest.raises(ValueError, match="XFUZZY_CNN_THREADS"):
        inference.ThreadPolicy.from_env()
    with pytest.raises(ValueError, match="threads"):
        inference.ThreadPolicy("many")
