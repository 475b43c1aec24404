"""The Table I network: layer shapes, parameter count (by hand), initialisation, eq. 9."""

from __future__ import annotations

import pytest
import torch

from xfuzzy.vision.models import CNNConfig, DistanceCNN, combine_eq9, flops_per_image, parameter_count


def expected_parameters(size: int, multitask: bool) -> int:
    """Table I counted by hand: 4 convs (4x4 kernels, 64 filters), Dense 256, one or two Dense 4 heads."""
    conv1 = 3 * 64 * 4 * 4 + 64  # RGB in
    conv = 64 * 64 * 4 * 4 + 64  # conv 2..4
    flat = 64 * (size // 16) ** 2  # four halvings: 64 -> 4 pixels a side
    dense = flat * 256 + 256
    head = 256 * 4 + 4
    return conv1 + 3 * conv + dense + head * (2 if multitask else 1)


@pytest.mark.parametrize("multitask", [True, False])
def test_parameter_count_matches_table_one(multitask: bool) -> None:
    net = DistanceCNN(CNNConfig(multitask=multitask))
    assert parameter_count(net) == expected_parameters(64, multitask)
    assert expected_parameters(64, True) == 464_392  # the number itself, for the record


def test_layer_shapes_halve_with_same_padding() -> None:
    net = DistanceCNN(CNNConfig())
    x = torch.zeros(5, 3, 64, 64)
    sizes = []
    for layer in net.trunk:
        x = layer(x)
        if isinstance(layer, torch.nn.Conv2d):
            sizes.append(tuple(x.shape[1:]))
            assert layer.kernel_size == (4, 4) and layer.stride == (2, 2)
    assert sizes == [(64, 32, 32), (64, 16, 16), (64, 8, 8), (64, 4, 4)]
    assert tuple(x.shape) == (5, 256)
    reg, logits = net(torch.zeros(5, 3, 64, 64))
    assert reg.shape == (5, 4) and logits is not None and logits.shape == (5, 4)
    reg, logits = DistanceCNN(CNNConfig(multitask=False))(torch.zeros(5, 3, 64, 64))
    assert reg.shape == (5, 4) and logits is None


def test_input_size_is_a_parameter() -> None:
    net = DistanceCNN(CNNConfig(image_size=32))
    assert net(torch.zeros(1, 3, 32, 32))[0].shape == (1, 4)
    assert parameter_count(net) == expected_parameters(32, True)
    with pytest.raises(ValueError, match="image_size"):
        DistanceCNN(CNNConfig(image_size=40))


def test_flops_count() -> None:
    # conv1 32*32 outputs x 64 x (3*16) MACs, conv2..4 16^2, 8^2, 4^2 x 64 x 64*16, dense 1024x256, 2 heads
    macs = 32 * 32 * 64 * 48 + (16 * 16 + 8 * 8 + 4 * 4) * 64 * 1024 + 1024 * 256 + 2 * 256 * 4
    assert flops_per_image(CNNConfig()) == 2 * macs


def test_initialisation_is_seeded_and_leaves_the_global_generator_alone() -> None:
    before = torch.random.get_rng_state()
    a = DistanceCNN(CNNConfig(), generator=torch.Generator().manual_seed(3))
    b = DistanceCNN(CNNConfig(), generator=torch.Generator().manual_seed(3))
    c = DistanceCNN(CNNConfig(), generator=torch.Generator().manual_seed(4))
    assert torch.equal(before, torch.random.get_rng_state())
    for (k, va), vb, vc in zip(a.state_dict().items(), b.state_dict().values(), c.state_dict().values(), strict=True):
        assert torch.equal(va, vb), k
        assert k.endswith(".bias") or not torch.equal(va, vc), k  # biases start at zero
    # Keras' default (the paper's framework): Glorot-uniform weights, bound sqrt(6 / (fan_in + fan_out)), zero biases
    layers = ((a.trunk[0], 3 * 16, 64 * 16), (a.trunk[2], 64 * 16, 64 * 16), (a.regression, 256, 4))
    for layer, fan_in, fan_out in layers:
        w = layer.weight.detach()
        bound = (6 / (fan_in + fan_out)) ** 0.5
        assert float(w.abs().max()) <= bound
        assert float(w.abs().max()) > 0.9 * bound  # uniform over the whole range, not a narrower scheme
        assert abs(float(w.var()) - bound**2 / 3) < 0.1 * bound**2 / 3
        assert not layer.bias.detach().any()


def test_eq9_combination() -> None:
    cfg = CNNConfig()
    reg = torch.tensor([[0.8, 2.5, 4.0, -0.1], [1.0, 3.2, 2.9, 7.0]])
    logits = torch.tensor([[2.0, -1.0, 3.0, 0.5], [-0.01, 0.01, 0.0, 1.0]])
    out = combine_eq9(reg, logits, cfg)
    # in range where logit >= 0 (p >= 0.5): regression clipped to [0, 3]; else the sentinel 10
    expected = torch.tensor([[0.8, 10.0, 3.0, 0.0], [10.0, 3.0, 2.9, 3.0]])
    torch.testing.assert_close(out, expected)
    # regression only: above the midpoint (3 + 10) / 2 = 6.5 means out of range, else clipped to [0, 3]
    assert cfg.regression_threshold == 6.5
    torch.testing.assert_close(combine_eq9(reg, None, cfg), torch.tensor([[0.8, 2.5, 3.0, 0.0], [1.0, 3.0, 2.9, 10.0]]))
    net = DistanceCNN(CNNConfig(image_size=16))
    x = torch.rand(3, 3, 16, 16, generator=torch.Generator().manual_seed(0))
    r, lg = net(x)
    torch.testing.assert_close(net.distances(x), combine_eq9(r, lg, net.cfg))
    torch.testing.assert_close(net.in_range_probability(x), torch.sigmoid(lg))
    with pytest.raises(ValueError, match="regression-only"):
        DistanceCNN(CNNConfig(image_size=16, multitask=False)).in_range_probability(x)
