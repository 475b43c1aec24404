"""The end-to-end chain: its gradient against torch autograd and finite differences, occlusion against
a hand loop, and the flip search against the sign of the steering itself."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch

from xfuzzy.explain.chain import (
    ChainGradient,
    ChainOcclusion,
    SteeringChain,
    chain_trace,
    decision_sensitivity,
    smallest_flip,
)
from xfuzzy.explain.saliency import as_image_batch
from xfuzzy.fuzzy.tsk import TSK
from xfuzzy.vision.models import CNNConfig, DistanceCNN, combine_eq9

SIZE = 16


@pytest.fixture(scope="module")
def net() -> DistanceCNN:
    """A float64 net with sectors 1 and 3 (S1, S3) in range and S2, S4 out of range."""
    net = DistanceCNN(CNNConfig(image_size=SIZE, filters=8, hidden=16), generator=torch.Generator().manual_seed(4))
    net = net.double()
    with torch.no_grad():
        for p in net.parameters():
            p.mul_(2.0)
        net.classifier.weight.mul_(0.1)  # the biases below decide each sector's branch
        net.regression.weight.mul_(0.2)  # and keep the in-range distances inside (0, 3)
        net.classifier.bias.copy_(torch.tensor([6.0, -6.0, 6.0, -6.0], dtype=torch.float64))
        net.regression.bias.copy_(torch.tensor([1.2, 1.0, 1.5, 1.3], dtype=torch.float64))
    return net


@pytest.fixture(scope="module")
def tsk() -> TSK:
    """Wide rules, so that the command depends visibly on the in-range distances."""
    rng = np.random.default_rng(2)
    return TSK(rng.uniform(0.0, 4.0, (10, 4)), rng.uniform(1.5, 4.0, (10, 4)), rng.uniform(-3.0, 3.0, 10))


@pytest.fixture(scope="module")
def images(net) -> torch.Tensor:
    frames = np.random.default_rng(5).integers(0, 256, (2, SIZE, SIZE, 3), dtype=np.uint8)
    return as_image_batch(frames, net)  # float64 like the net


def steer_of(net, tsk, x):
    regression, logits = net(x)
    return tsk.output(combine_eq9(regression, logits, net.cfg))


def test_trace_records_the_branch_eq9_took(net, tsk, images):
    tr = chain_trace(net, tsk, images)
    assert tr.in_range[:, [0, 2]].all() and not tr.in_range[:, [1, 3]].any()
    np.testing.assert_array_equal(tr.distances[:, [1, 3]], 10.0)
    assert tr.gradient_flows[:, [0, 2]].all() and not tr.gradient_flows[:, [1, 3]].any()
    np.testing.assert_allclose(tr.steer, tsk.output(tr.distances))
    np.testing.assert_allclose(tr.input_gradient, tsk.input_gradient(tr.distances))


def test_chain_gradient_equals_autograd_and_finite_differences(net, tsk, images):
    e = ChainGradient(net, tsk, sky_rows=2).attribute(images)
    x = images.clone().requires_grad_()
    (g,) = torch.autograd.grad(steer_of(net, tsk, x).sum(), x)
    expected = g.sum(dim=1).numpy()  # (N, H, W)
    np.testing.assert_allclose(e.saliency.maps[:, 0, 2:], expected[:, 2:], rtol=1e-9, atol=1e-12)
    assert np.isnan(e.saliency.maps[:, :, :2]).all()
    assert np.abs(expected).max() > 1e-4
    eps = 1e-6
    for n, r, c in [(0, 5, 7), (1, 9, 3), (0, 14, 14)]:
        bump = torch.zeros_like(images)
        bump[n, :, r, c] = eps  # brighten the pixel in all channels
        with torch.no_grad():
            fd = (steer_of(net, tsk, images + bump) - steer_of(net, tsk, images - bump))[n] / (2 * eps)
        assert float(fd) == pytest.approx(expected[n, r, c], rel=1e-5, abs=1e-9)


def test_gradient_flows_only_through_in_range_sectors(net, tsk, images):
    e = ChainGradient(net, tsk).attribute(images)
    assert e.sector_maps is not None and e.sector_maps.outputs == ("S1", "S2", "S3", "S4")
    np.testing.assert_allclose(e.sector_maps.maps.sum(axis=1), e.saliency.maps[:, 0], rtol=1e-9, atol=1e-12)
    assert np.all(e.sector_maps.maps[:, [1, 3]] == 0)  # the sentinel branch
    assert np.abs(e.sector_maps.maps[:, [0, 2]]).max() > 0
    x = images.clone().requires_grad_()
    d = SteeringChain(net, tsk).distances(x)
    (g_out,) = torch.autograd.grad(d[:, 1].sum(), x)
    assert torch.all(g_out == 0)
    assert "eq. 9" in e.note


def test_chain_occlusion_equals_a_hand_loop(net, tsk, images):
    window, stride = 4, 3
    e = ChainOcclusion(net, tsk).attribute(images, stride=stride, window=window, perturbations_per_eval=7)
    with torch.no_grad():
        y0 = steer_of(net, tsk, images)
        total = torch.zeros(2, SIZE, SIZE, dtype=torch.float64)
        count = torch.zeros(SIZE, SIZE, dtype=torch.float64)
        for r in range(0, math.ceil((SIZE - window) / stride) * stride + 1, stride):
            for c in range(0, math.ceil((SIZE - window) / stride) * stride + 1, stride):
                xp = images.clone()
                xp[:, :, r : r + window, c : c + window] = 0.0
                total[:, r : r + window, c : c + window] += (y0 - steer_of(net, tsk, xp))[:, None, None]
                count[r : r + window, c : c + window] += 1
    expected = (total / count).numpy()
    # Captum divides by its patch counts in float32, whatever the dtype of the model
    np.testing.assert_allclose(e.saliency.maps[:, 0], expected, rtol=1e-6, atol=1e-12)
    assert np.abs(expected).max() > 1e-6
    assert e.sector_maps is None and e.saliency.head == "steer"


def test_flip_search_flips_and_nothing_closer_does():
    rng = np.random.default_rng(11)
    tsk = TSK.uniform(rng)
    x = rng.uniform(0.0, 10.0, (25, 4))
    s = decision_sensitivity(tsk, x)
    np.testing.assert_allclose(s.gradient, tsk.input_gradient(x))
    y0 = np.sign(tsk.output(x))
    dense = np.linspace(0.0, 10.0, 20001)
    found = 0
    for t in range(len(x)):
        for j in range(4):
            probe = np.repeat(x[t][None], len(dense), axis=0)
            probe[:, j] = dense
            opposite = y0[t] * tsk.output(probe) < 0
            change = dense - x[t, j]
            d = s.flip_delta[t, j]
            if np.isnan(d):
                assert not opposite.any()
                assert smallest_flip(tsk, x[t], j) is None
                continue
            found += 1
            flipped = x[t].copy()
            flipped[j] += d
            assert y0[t] * tsk.output(flipped) < 0
            short = x[t].copy()
            short[j] += d - np.sign(d) * 1e-6
            assert y0[t] * tsk.output(short) > 0
            assert not np.any(opposite & (np.abs(change) < abs(d) - 1e-3))
            assert 0.0 <= s.flip_value[t, j] <= 10.0
            assert smallest_flip(tsk, x[t], j) == pytest.approx(d, abs=1e-8)
    assert found >= 10  # the test exercises real flips


def test_flip_search_rejects_bad_arguments():
    tsk = TSK.uniform(np.random.default_rng(0))
    with pytest.raises(ValueError, match="search_range"):
        decision_sensitivity(tsk, np.ones((1, 4)), search_range=(5.0, 1.0))
    with pytest.raises(ValueError, match="input_index"):
        smallest_flip(tsk, np.ones(4), 4)
