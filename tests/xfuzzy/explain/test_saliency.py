"""CNN saliency maps against independent references: hand loops over patches, manual SmoothGrad."""

from __future__ import annotations

import copy
import json
import math
from collections.abc import Callable

import numpy as np
import pytest
import torch
from captum.attr import Occlusion
from torch import nn

from sim2d import BatchSim, load_world, start_poses
from sim2d.follower import scripted_steer
from xfuzzy.explain import incremental
from xfuzzy.explain.saliency import (
    CNNOcclusion,
    CNNSmoothGrad,
    as_image_batch,
    occlusion_patches,
    resolve_excluded_rows,
    sky_rows_from_camera,
    sky_rows_from_images,
)
from xfuzzy.vision.models import CNNConfig, DistanceCNN

SIZE = 16


def small_net(seed: int = 1, multitask: bool = True, size: int = SIZE, gain: float = 3.0) -> DistanceCNN:
    """A small net whose outputs visibly depend on the patches: PyTorch's default Conv2d/Linear draw
    (Kaiming-uniform, a = sqrt 5, uniform biases) from a seeded generator, times ``gain``. The engines
    compared here must agree whatever the weights; this draw keeps the outputs at a few units, so
    that fp32 rounding stays below the tolerances."""
    net = DistanceCNN(CNNConfig(image_size=size, filters=8, hidden=16, multitask=multitask))
    generator = torch.Generator().manual_seed(seed)
    with torch.no_grad():
        for m in net.modules():
            if isinstance(m, nn.Conv2d | nn.Linear):
                nn.init.kaiming_uniform_(m.weight, a=math.sqrt(5), generator=generator)
                bound = 1 / math.sqrt(m.weight[0].numel())
                nn.init.uniform_(m.bias, -bound, bound, generator=generator)
        for p in net.parameters():
            p.mul_(gain)
    return net


@pytest.fixture(scope="module")
def net() -> DistanceCNN:
    return small_net()


@pytest.fixture(scope="module")
def frames() -> np.ndarray:
    return np.random.default_rng(0).integers(0, 256, (2, SIZE, SIZE, 3), dtype=np.uint8)


def hand_occlusion(
    value: Callable[[torch.Tensor], torch.Tensor], x: torch.Tensor, window: int, stride: int
) -> torch.Tensor:
    """Mean over the patches covering each pixel of value(x with the patch black): (N, K, H, W)."""
    _, _, h, w = x.shape
    total, count = None, torch.zeros(h, w, dtype=torch.float64)
    rows = [i * stride for i in range(math.ceil((h - window) / stride) + 1)]
    cols = [j * stride for j in range(math.ceil((w - window) / stride) + 1)]
    with torch.no_grad():
        for r in rows:
            for c in cols:
                xp = x.clone()
                xp[:, :, r : r + window, c : c + window] = 0.0
                v = value(xp).double()  # (N, K)
                patch = torch.zeros(h, w, dtype=torch.float64)
                patch[r : r + window, c : c + window] = 1.0
                contrib = v[:, :, None, None] * patch
                total = contrib if total is None else total + contrib
                count += patch
    assert total is not None
    return total / count


@pytest.mark.parametrize("stride", [2, 3])
def test_regression_occlusion_is_the_squared_change_averaged_over_patches(net, frames, stride):
    x = as_image_batch(frames)
    with torch.no_grad():
        reg0, _ = net(x)
    expected = hand_occlusion(lambda xp: (net(xp)[0] - reg0) ** 2, x, 4, stride).numpy()
    m = CNNOcclusion(net).attribute(frames, head="regression", stride=stride)
    assert m.outputs == ("S1", "S2", "S3", "S4", "mean")
    np.testing.assert_allclose(m.maps[:, :4], expected, atol=1e-6, rtol=1e-5)
    np.testing.assert_allclose(m.maps[:, 4], expected.mean(axis=1), atol=1e-6, rtol=1e-5)
    assert expected.max() > 1e-3  # the test would be empty on a constant network
    assert np.all(m.offset == 0)


@pytest.mark.parametrize("stride", [2, 4])
def test_classification_occlusion_is_the_in_range_probability_with_the_patch(net, frames, stride):
    x = as_image_batch(frames)
    expected = hand_occlusion(lambda xp: torch.sigmoid(net(xp)[1]), x, 4, stride).numpy()
    m = CNNOcclusion(net).attribute(frames, head="classification", stride=stride, perturbations_per_eval=5)
    np.testing.assert_allclose(m.maps, expected, atol=1e-6, rtol=1e-5)
    assert np.ptp(expected) > 1e-3
    with torch.no_grad():
        p0 = torch.sigmoid(net(x)[1]).numpy()
    np.testing.assert_allclose(m.offset, p0, atol=1e-7)
    if stride == 4:  # one patch per pixel: constant on each 4x4 block
        block = m.maps[:, :, :4, :4]
        np.testing.assert_allclose(block, block[:, :, :1, :1] * np.ones_like(block), atol=1e-7)


def test_fast_path_gives_the_baseline_maps(net, frames):
    occ = CNNOcclusion(net, sky_rows=3)
    fast = occ.attribute_all(frames, stride=1)
    for head in ("regression", "classification"):
        base = occ.attribute(frames, head=head, stride=1)
        assert fast[head].outputs == base.outputs
        np.testing.assert_allclose(fast[head].maps, base.maps, atol=1e-6, rtol=2e-6, equal_nan=True)
        np.testing.assert_array_equal(np.isnan(fast[head].maps), np.isnan(base.maps))


def captum_all_outputs(net: DistanceCNN, x: torch.Tensor, window: int, stride: int) -> np.ndarray:
    """Captum's own Occlusion of all 8 outputs in one call: (N, 8, H, W) maps as the paper defines them."""
    with torch.no_grad():
        reg0, logits0 = net(x)

    def forward(images: torch.Tensor, reference: torch.Tensor) -> torch.Tensor:
        reg, logits = net(images)
        return torch.cat([-((reg - reference) ** 2), -torch.sigmoid(logits)], dim=1)

    attr = Occlusion(forward).attribute(
        x,
        sliding_window_shapes=(3, window, window),
        strides=(3, stride, stride),
        baselines=0.0,
        target=None,
        additional_forward_args=(reg0,),
        perturbations_per_eval=64,
    )  # (N * 8, 3, H, W), image-major
    n, _, h, w = x.shape
    maps = attr[:, 0].reshape(n, 8, h, w).double()
    maps[:, 4:] += torch.sigmoid(logits0).double()[:, :, None, None]  # in-range probability with the patch
    return maps.numpy()


def test_incremental_occlusion_equals_captum_at_stride_1_for_all_8_outputs():
    size = 32  # windowed feature maps at three of the four convolutions (16, 8 and 4 pixels a side)
    net = small_net(seed=4, size=size, gain=2.5)  # outputs of a few units, like distances in metres
    assert next(net.parameters()).dtype == torch.float32
    x = torch.rand(2, 3, size, size, generator=torch.Generator().manual_seed(5))
    expected = captum_all_outputs(net, x, 4, 1)
    maps = CNNOcclusion(net).attribute_all(x, stride=1)
    got = np.concatenate([maps["regression"].maps[:, :4], maps["classification"].maps], axis=1)
    np.testing.assert_allclose(got, expected, atol=1e-6, rtol=0)
    np.testing.assert_allclose(maps["regression"].maps[:, 4], expected[:, :4].mean(axis=1), atol=1e-6, rtol=0)
    assert expected[:, :4].max() > 1e-2 and np.ptp(expected[:, 4:]) > 0.1  # the maps are not flat
    # And to the exact maps (float64 network, hand loop over the patches).
    net64 = copy.deepcopy(net).double()
    x64 = x.double()
    with torch.no_grad():
        reg0 = net64(x64)[0]
        exact_reg = hand_occlusion(lambda xp: (net64(xp)[0] - reg0) ** 2, x64, 4, 1)
        exact_cls = hand_occlusion(lambda xp: torch.sigmoid(net64(xp)[1]), x64, 4, 1)
    exact = torch.cat([exact_reg, exact_cls], dim=1).numpy()
    np.testing.assert_allclose(got, exact, atol=1e-6, rtol=0)
    np.testing.assert_allclose(expected, exact, atol=1e-6, rtol=0)  # Captum's fp32 rounding stays below 1e-6 too


@pytest.mark.parametrize(
    ("size", "window", "stride", "sky"),
    [
        (64, 2, 2, None),  # the last convolution is windowed too (3 of its 4 rows)
        (32, 5, 4, None),  # the last patch in each direction is cut off at the border
        (32, 4, 1, 10),  # patches over the sky rows only are skipped
        (16, 3, 3, 16),  # every row excluded
    ],
)
def test_incremental_engine_equals_the_captum_engine(size, window, stride, sky):
    net = small_net(seed=2, size=size)
    frames = np.random.default_rng(3).integers(0, 256, (2, size, size, 3), dtype=np.uint8)
    occ = CNNOcclusion(net, sky_rows=sky)
    fast = occ.attribute_all(frames, stride=stride, window=window, perturbations_per_eval=7)
    base = occ.attribute_all(frames, stride=stride, window=window, engine="captum")
    for head in ("regression", "classification"):
        assert fast[head].outputs == base[head].outputs and fast[head].params == base[head].params
        np.testing.assert_allclose(fast[head].maps, base[head].maps, atol=1e-6, rtol=0, equal_nan=True)
        np.testing.assert_array_equal(np.isnan(fast[head].maps), np.isnan(base[head].maps))
        np.testing.assert_allclose(fast[head].offset, base[head].offset, atol=1e-7)


def test_incremental_changes_are_the_network_on_the_patched_images_minus_on_the_image():
    net = small_net(seed=3, size=32)
    x = torch.rand(1, 3, 32, 32, generator=torch.Generator().manual_seed(0))
    stack = incremental.conv_stack(net.trunk)
    assert stack is not None and net.classifier is not None
    rows, cols = torch.tensor([0, 7, 29]), torch.tensor([1, 16, 30])  # the last ones cut at the border
    with torch.no_grad():
        reg0, logits0 = net(x)
        base, got = incremental.patched_changes(*stack, [net.regression, net.classifier], x, rows, cols, 4, chunk=4)
        torch.testing.assert_close(base, torch.cat([reg0, logits0], dim=1), atol=1e-6, rtol=0)
        for i, r in enumerate(rows.tolist()):
            for j, c in enumerate(cols.tolist()):
                xp = x.clone()
                xp[:, :, r : r + 4, c : c + 4] = 0.0
                reg, logits = net(xp)
                want = torch.cat([reg - reg0, logits - logits0], dim=1)
                torch.testing.assert_close(got[:, i, j], want, atol=1e-5, rtol=0)
                assert want.abs().max() > 1e-2


def test_incremental_changes_are_accurate_beyond_fp32_outputs():
    """The changes are propagated, not differenced: in fp32 they match a float64 net far below the outputs' rounding."""
    net = small_net(seed=6, size=32)
    with torch.no_grad():
        net.regression.bias.add_(1e4)  # outputs of 1e4: their fp32 rounding (~1e-3) would swamp a difference
    x = torch.rand(1, 3, 32, 32, generator=torch.Generator().manual_seed(1))
    rows, cols = incremental.patch_starts(32, 4, 4), incremental.patch_starts(32, 4, 4)
    with torch.no_grad():
        stack = incremental.conv_stack(net.trunk)
        assert stack is not None and net.classifier is not None
        _, got = incremental.patched_changes(*stack, [net.regression, net.classifier], x, rows, cols, 4)
        net64 = copy.deepcopy(net).double()
        stack64 = incremental.conv_stack(net64.trunk)
        assert stack64 is not None and net64.classifier is not None
        _, want = incremental.patched_changes(*stack64, [net64.regression, net64.classifier], x.double(), rows, cols, 4)
    assert got.dtype == torch.float32
    np.testing.assert_allclose(got.double().numpy(), want.numpy(), atol=2e-5, rtol=0)
    assert want[..., :4].abs().max() > 0.1


def test_other_trunks_are_not_taken_for_a_conv_stack():
    conv = nn.Conv2d(3, 4, 3, padding=1)
    assert incremental.conv_stack(nn.Sequential(conv, nn.ReLU(), nn.Flatten())) is not None
    assert incremental.conv_stack(nn.Sequential(nn.Flatten())) is None
    assert incremental.conv_stack(nn.Sequential(nn.Conv2d(4, 4, 3, groups=2), nn.ReLU())) is None
    assert incremental.conv_stack(nn.Sequential(nn.Conv2d(4, 4, 3, padding="same"), nn.ReLU())) is None
    assert incremental.conv_stack(conv) is None
    assert incremental.conv_stack(nn.Sequential(conv, nn.ReLU(), nn.Flatten(), nn.Sigmoid())) is None
    assert incremental.conv_stack(nn.Sequential(conv, nn.ReLU(), nn.Flatten(start_dim=2))) is None
    with pytest.raises(ValueError, match="engine"):
        CNNOcclusion(small_net()).attribute_all(np.zeros((1, SIZE, SIZE, 3), np.uint8), engine="loop")


def test_sky_rows_are_excluded_from_every_map(net, frames):
    rows = np.zeros(SIZE, dtype=bool)
    rows[:5] = True
    all_maps = [
        *CNNOcclusion(net, sky_rows=rows).attribute_all(frames, stride=4).values(),
        CNNOcclusion(net, sky_rows=5).attribute(frames, head="regression", stride=4),
        CNNSmoothGrad(net, sky_rows=rows).attribute(frames, head="classification"),
        CNNSmoothGrad(net, sky_rows=rows).attribute(frames, head="regression", targets=[1]),
    ]
    for m in all_maps:
        assert np.isnan(m.maps[:, :, :5]).all()
        assert np.isfinite(m.maps[:, :, 5:]).all()
        np.testing.assert_array_equal(m.excluded_rows, rows)
        assert m.excluded_mask.shape == (SIZE, SIZE) and m.excluded_mask[:5].all()
        json.dumps(m.to_dict(), allow_nan=False)


def manual_smoothgrad(fn, x, k, n, std, seed, absolute):
    """Captum's draw, written out: x repeated per sample, noise from torch.normal under the seed."""
    with torch.random.fork_rng(devices=[]):
        torch.manual_seed(seed)
        noise = torch.normal(0.0, torch.full((x.shape[0] * n, *x.shape[1:]), std))
    noisy = (x.repeat_interleave(n, dim=0) + noise).requires_grad_()
    (g,) = torch.autograd.grad(fn(noisy)[:, k].sum(), noisy)
    g = g.abs() if absolute else g
    return g.reshape(x.shape[0], n, *x.shape[1:]).mean(dim=1)  # (N, C, H, W)


@pytest.mark.parametrize(("head", "absolute"), [("classification", True), ("regression", False)])
def test_smoothgrad_is_the_average_gradient_over_the_same_noise(net, frames, head, absolute):
    x = as_image_batch(frames)
    fn = (lambda z: torch.sigmoid(-net(z)[1])) if head == "classification" else (lambda z: net(z)[0])
    m = CNNSmoothGrad(net).attribute(frames, head=head, seed=7, absolute=absolute, channels="max")
    for k in range(4):
        ref = manual_smoothgrad(fn, x, k, 10, math.sqrt(0.125), 7, absolute).amax(dim=1)
        np.testing.assert_allclose(m.maps[:, k], ref.numpy(), atol=1e-6, rtol=1e-5)
    assert m.params["nt_samples"] == 10 and m.params["stdev"] == pytest.approx(math.sqrt(0.125))


def test_smoothgrad_is_seeded_and_leaves_the_global_generator_alone(net, frames):
    sg = CNNSmoothGrad(net)
    state = torch.get_rng_state()
    a = sg.attribute(frames, targets=[0], seed=1)
    assert torch.equal(state, torch.get_rng_state())
    b = sg.attribute(frames, targets=[0], seed=1)
    c = sg.attribute(frames, targets=[0], seed=2)
    np.testing.assert_array_equal(a.maps, b.maps)
    assert not np.allclose(a.maps, c.maps)
    assert torch.equal(state, torch.get_rng_state())


def test_regression_only_network_has_no_classification_maps(frames):
    net = small_net(multitask=False)
    maps = CNNOcclusion(net).attribute_all(frames, stride=4)
    assert set(maps) == {"regression"}
    with pytest.raises(ValueError, match="multi-task"):
        CNNOcclusion(net).attribute(frames, head="classification")
    with pytest.raises(ValueError, match="stride"):
        CNNOcclusion(net).attribute(frames, stride=5, window=4)


def test_sky_rows_from_the_camera_never_change_in_a_run():
    world = load_world("train")
    sim = BatchSim(world, start_poses(world, 3))
    obs, frames = sim.last, []
    for t in range(120):
        obs = sim.step(scripted_steer(obs.lidar.sectors))
        if t % 8 == 0:
            frames.append(sim.render())
    imgs = np.concatenate(frames)
    from_camera = sky_rows_from_camera(sim.camera)
    from_data = sky_rows_from_images(imgs)
    assert from_camera.sum() >= 16 and from_camera[: from_camera.sum()].all()
    assert np.all(from_data[from_camera])  # the geometry's rows are constant in the data too
    assert not from_data[-8:].any()  # the floor changes


def test_helpers():
    assert occlusion_patches(16, 16, 4, 3) == 25
    with pytest.raises(ValueError, match="sky_rows"):
        resolve_excluded_rows(np.zeros(5, bool), 6)
