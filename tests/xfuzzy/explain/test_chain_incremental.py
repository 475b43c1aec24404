"""The incremental chain occlusion equals Captum's (ChainOcclusion) to float rounding."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from sim2d import Camera, CameraConfig, load_world
from xfuzzy.explain import chain_incremental, incremental
from xfuzzy.explain.chain import ChainOcclusion
from xfuzzy.explain.chain_incremental import chain_occlusion_maps
from xfuzzy.explain.maps import sky_rows_from_camera
from xfuzzy.fuzzy.tsk import TSK
from xfuzzy.vision.models import CNNConfig, DistanceCNN


def _net(multitask: bool) -> DistanceCNN:
    net = DistanceCNN(
        CNNConfig(image_size=32, filters=8, hidden=16, multitask=multitask), generator=torch.Generator().manual_seed(0)
    )
    with torch.no_grad():  # outputs of a few metres that move with the image: maps far from flat
        net.regression.weight.mul_(20.0)
        net.regression.bias.fill_(1.5)
        if net.classifier is not None:
            net.classifier.weight.mul_(20.0)
            net.classifier.bias.fill_(0.3)
    return net


@pytest.fixture(scope="module")
def frames() -> tuple[np.ndarray, np.ndarray]:
    camera = Camera(load_world("train"), CameraConfig(width=32, height=32))
    poses = np.array([[1.0, 1.0, 0.3], [6.5, 7.0, 0.0], [2.0, 6.0, -1.0]])
    return camera.render(poses), sky_rows_from_camera(camera)


@pytest.mark.parametrize("multitask", [True, False])
@pytest.mark.parametrize("stride", [4, 8, 2])
def test_equals_captum_chain_occlusion(frames, multitask, stride):
    images, sky = frames
    net, tsk = _net(multitask), TSK.uniform(np.random.default_rng(1), input_range=(0.0, 3.0))
    window = max(stride, 4)
    fast = chain_occlusion_maps(net, tsk, images, stride=stride, window=window, sky_rows=sky)
    slow = ChainOcclusion(net, tsk, sky).attribute(images, stride=stride, window=window).saliency.maps[:, 0]
    assert fast.shape == slow.shape == images.shape[:3]
    assert np.array_equal(np.isnan(fast), np.isnan(slow)) and np.isnan(fast[:, sky]).all()
    top = np.nanmax(np.abs(slow))
    assert top > 1e-3  # the map says something
    assert np.allclose(fast[:, ~sky], slow[:, ~sky], rtol=0, atol=1e-4 * top)


def test_falls_back_to_captum_for_other_networks(frames, monkeypatch):
    images, sky = frames
    net, tsk = _net(True), TSK.uniform(np.random.default_rng(1))
    monkeypatch.setattr(incremental, "conv_stack", lambda trunk: None)
    assert chain_incremental.incremental.conv_stack(net.trunk) is None
    fast = chain_occlusion_maps(net, tsk, images[:1], sky_rows=sky)
    slow = ChainOcclusion(net, tsk, sky).attribute(images[:1]).saliency.maps[:, 0]
    assert np.array_equal(fast, slow, equal_nan=True)


def test_refuses_a_swarm_and_a_bad_window(frames):
    images, _ = frames
    with pytest.raises(ValueError, match="swarm"):
        chain_occlusion_maps(_net(True), TSK.uniform(np.random.default_rng(0), swarm_size=2), images)
    with pytest.raises(ValueError, match="stride"):
        chain_occlusion_maps(_net(True), TSK.uniform(np.random.default_rng(0)), images, stride=8, window=4)
