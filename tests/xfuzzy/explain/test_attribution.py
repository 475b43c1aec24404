"""The Captum methods of xfuzzy.explain.attribution, the method registry and the randomisation test."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from scipy.stats import spearmanr

from xfuzzy.explain.attribution import (
    DEFAULT_METHODS,
    METHODS,
    CNNAttribution,
    explain_methods,
    last_conv_layer,
    parse_methods,
)
from xfuzzy.explain.sanity import cascade, randomisation_test, spearman_rows
from xfuzzy.vision.models import CNNConfig, DistanceCNN

SIZE = 16


@pytest.fixture(scope="module")
def images() -> torch.Tensor:
    return torch.rand(3, 3, SIZE, SIZE, generator=torch.Generator().manual_seed(2))


@pytest.fixture(scope="module")
def net(images: torch.Tensor) -> DistanceCNN:
    """A small network whose outputs depend on the pixels (a too small one has every ReLU dead on these
    images: every gradient map is 0 and every check of one passes vacuously)."""
    model = DistanceCNN(CNNConfig(image_size=SIZE, filters=8, hidden=32), generator=torch.Generator().manual_seed(0))
    x = images.clone().requires_grad_(True)
    reg, logits = model(x)
    assert logits is not None
    for out in (reg, logits):
        (grad,) = torch.autograd.grad(out[:, 0].sum(), x, retain_graph=True)
        assert grad.abs().amax(dim=(1, 2, 3)).min() > 0
    return model


def test_parse_methods() -> None:
    assert parse_methods("occlusion,smoothgrad") == DEFAULT_METHODS
    assert parse_methods(" IG, integrated_gradients ,layergradcam") == ("ig", "gradcam")
    assert parse_methods("all") == tuple(METHODS)
    with pytest.raises(ValueError, match="unknown method 'lime'"):
        parse_methods("ig,lime")
    with pytest.raises(ValueError, match="at least one"):
        parse_methods(" , ")


def test_saliency_is_the_absolute_gradient(net: DistanceCNN, images: torch.Tensor) -> None:
    m = CNNAttribution(net, sky_rows=2).attribute(images, "saliency", head="regression", targets=[1])
    x = images.clone().requires_grad_(True)
    net(x)[0][:, 1].sum().backward()
    assert x.grad is not None
    expected = x.grad.abs().amax(dim=1).numpy()
    np.testing.assert_allclose(m.maps[:, 0, 2:], expected[:, 2:], rtol=1e-5, atol=1e-8)
    assert np.isnan(m.maps[:, :, :2]).all()


def test_integrated_gradients_are_complete(net: DistanceCNN, images: torch.Tensor) -> None:
    m = CNNAttribution(net).attribute(images, "ig", head="classification", ig_steps=64)
    with torch.no_grad():
        p = torch.sigmoid(-net(images)[1]) - torch.sigmoid(-net(torch.zeros_like(images))[1])
    np.testing.assert_allclose(m.maps.sum(axis=(2, 3)), p.numpy(), atol=2e-3)


def test_gradcam_on_the_last_conv_upsampled(net: DistanceCNN, images: torch.Tensor) -> None:
    layer = last_conv_layer(net)
    assert isinstance(layer, torch.nn.ReLU) and layer is list(net.trunk)[7]
    m = CNNAttribution(net).attribute(images, "gradcam", head="regression", targets=[0])
    # By hand: ReLU(sum_c mean(dy/dA_c) A_c) on the 1 x 1 ... feature map, upsampled.
    feats: list[torch.Tensor] = []
    handle = layer.register_forward_hook(lambda _m, _i, out: feats.append(out))
    x = images.clone()
    y = net(x)[0][:, 0]
    handle.remove()
    (grad,) = torch.autograd.grad(y.sum(), feats[0])
    cam = torch.relu((grad.mean(dim=(2, 3), keepdim=True) * feats[0]).sum(dim=1, keepdim=True))
    up = torch.nn.functional.interpolate(cam, size=(SIZE, SIZE), mode="bilinear", align_corners=False)
    np.testing.assert_allclose(m.maps[:, 0], up[:, 0].detach().numpy(), rtol=1e-5, atol=1e-7)
    assert (m.maps >= 0).all()


def test_explain_methods_gives_every_method_and_head(net: DistanceCNN, images: torch.Tensor) -> None:
    out = explain_methods(net, images[:2], "all", sky_rows=2, seed=3)
    assert list(out) == list(METHODS)
    for name, heads in out.items():
        assert set(heads) == {"regression", "classification"}
        for head, m in heads.items():
            assert m.method == name and m.head == head
            assert m.maps.shape[:1] == (2,) and m.maps.shape[2:] == (SIZE, SIZE)
            assert np.isnan(m.maps[:, :, :2]).all() and np.isfinite(m.maps[:, :, 2:]).all()
    a = explain_methods(net, images[:2], ["gradientshap"], seed=3)["gradientshap"]["regression"].maps
    b = explain_methods(net, images[:2], ["gradientshap"], seed=3)["gradientshap"]["regression"].maps
    np.testing.assert_array_equal(a, b)  # seeded


def test_gradientshap_is_seeded_whatever_numpys_global_state(net: DistanceCNN, images: torch.Tensor) -> None:
    """Captum draws GradientShap's points on the path from numpy's global generator: seeded, and restored."""
    np.random.seed(1)  # noqa: NPY002
    a = explain_methods(net, images[:2], ["gradientshap"], seed=3)["gradientshap"]["regression"].maps
    after = np.random.get_state()[1].copy()  # noqa: NPY002
    np.random.seed(2)  # noqa: NPY002
    expected_next = np.random.random()  # noqa: NPY002
    np.random.seed(2)  # noqa: NPY002
    b = explain_methods(net, images[:2], ["gradientshap"], seed=3)["gradientshap"]["regression"].maps
    assert np.abs(a).max() > 0
    np.testing.assert_array_equal(a, b)
    assert np.random.random() == expected_next  # noqa: NPY002 - the caller's numpy state is left as it was
    np.random.seed(1)  # noqa: NPY002
    assert np.array_equal(np.random.get_state()[1], after)  # noqa: NPY002
    c = explain_methods(net, images[:2], ["gradientshap"], seed=4)["gradientshap"]["regression"].maps
    assert not np.array_equal(a, c)  # the seed matters


@pytest.mark.parametrize("method", list(METHODS))
def test_channels_last_gives_the_same_maps(net: DistanceCNN, images: torch.Tensor, method: str) -> None:
    """The fast path (channels-last copies of the network and images) computes the same maps, and leaves
    the caller's network as it was."""
    weights = [p.detach().clone() for p in net.parameters()]
    fast = explain_methods(net, images, [method], sky_rows=2, seed=5)[method]
    plain = explain_methods(net, images, [method], sky_rows=2, seed=5, channels_last=False)[method]
    for head in fast:
        scale = np.nanmax(np.abs(plain[head].maps))
        np.testing.assert_allclose(fast[head].maps, plain[head].maps, rtol=0, atol=1e-5 * scale)
    for p, q in zip(weights, net.parameters(), strict=True):
        assert torch.equal(p, q) and q.is_contiguous()


def test_integrated_gradients_in_internal_batches_are_the_same(net: DistanceCNN, images: torch.Tensor) -> None:
    """internal_batch_size changes how many path points go through the network at once, not the sum."""
    attr = CNNAttribution(net)
    one = attr.attribute(images, "ig", head="regression", internal_batch_size=len(images))  # one step a pass
    many = attr.attribute(images, "ig", head="regression", internal_batch_size=10_000)  # every step at once
    np.testing.assert_allclose(one.maps, many.maps, rtol=1e-5, atol=1e-7)


def test_spearman_rows_matches_scipy() -> None:
    rng = np.random.default_rng(0)
    a, b = rng.random((4, 30)), rng.random((4, 30))
    b[1] = np.round(b[1], 1)  # ties
    expected = [spearmanr(a[i], b[i]).statistic for i in range(4)]
    np.testing.assert_allclose(spearman_rows(a, b), expected, rtol=1e-12)


def test_randomisation_cascade(net: DistanceCNN, images: torch.Tensor) -> None:
    before = [p.detach().clone() for p in net.parameters()]
    res = randomisation_test(net, images[:2], ["saliency", "gradcam"], sky_rows=2, seed=0)
    assert res.steps == ("trained", *[name for name, _ in cascade(net)])
    for p, q in zip(before, net.parameters(), strict=True):
        assert torch.equal(p, q)  # the model itself is untouched
    for m in ("saliency", "gradcam"):
        for h in ("regression", "classification"):
            c = res.correlation[m][h]
            assert c.shape == (len(res.steps), 2, 4)
            assert (c[0] == 1).all()
            assert np.nanmax(np.abs(c)) <= 1 + 1e-12
    d = res.to_dict()
    assert d["steps"][0] == "trained" and set(d["methods"]) == {"saliency", "gradcam"}
