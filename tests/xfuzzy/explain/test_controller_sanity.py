"""The sanity check of the whole controller: randomising a part changes the explanations, and a
"randomisation" that changes nothing is reported as such (the check can fail)."""

from __future__ import annotations

import numpy as np
import pytest
import torch

import xfuzzy.explain.controller_sanity as cs
from sim2d import Camera, CameraConfig, load_world
from xfuzzy.explain.controller_sanity import controller_sanity, randomised_consequents, randomised_network
from xfuzzy.explain.why import decision
from xfuzzy.fuzzy.tsk import TSK
from xfuzzy.vision.models import CNNConfig, DistanceCNN


def _controller() -> TSK:
    rng = np.random.default_rng(2)
    return TSK(rng.uniform(0, 3, (10, 4)), rng.uniform(0.3, 1.5, (10, 4)), rng.uniform(-2, 2, 10), input_range=(0, 3))


def test_randomised_consequents_keep_the_firing_and_so_the_strongest_rule() -> None:
    tsk = _controller()
    other = randomised_consequents(tsk, seed=1)
    assert np.array_equal(other.centres, tsk.centres) and np.array_equal(other.widths, tsk.widths)
    assert not np.array_equal(other.consequents, tsk.consequents) and np.all(np.abs(other.consequents) <= 3)
    x = np.random.default_rng(0).uniform(0, 3, (50, 4))
    np.testing.assert_array_equal(other.firing_strengths(x), tsk.firing_strengths(x))
    assert all(decision(other, v).strongest == decision(tsk, v).strongest for v in x)
    assert randomised_consequents(tsk, seed=1) == other  # seeded


def test_the_explanations_follow_randomised_consequents() -> None:
    x = np.random.default_rng(0).uniform(0.3, 3, (40, 4))
    data = controller_sanity(_controller(), x)
    m = data["consequents"]
    assert data["decisions"] == 40 and "cnn" not in data
    assert m["sentence_changed"] >= 0.9 and m["pull_distance"] > 0.1
    assert "the explanations follow the controller" in data["sentence"]


def test_a_randomisation_that_changes_nothing_is_flagged(monkeypatch) -> None:
    monkeypatch.setattr(cs, "randomised_consequents", lambda tsk, seed=0: tsk)
    data = controller_sanity(_controller(), np.random.default_rng(0).uniform(0.3, 3, (20, 4)))
    m = data["consequents"]
    assert m["sentence_changed"] == 0 and m["leading_rule_changed"] == 0 and m["pull_distance"] == 0
    assert m["command_correlation"] == pytest.approx(1.0)
    assert "barely changed" in data["sentence"]


def test_a_hybrids_check_randomises_the_cnn_and_compares_the_chain_saliency() -> None:
    net = DistanceCNN(CNNConfig(image_size=32, filters=4, hidden=8), generator=torch.Generator().manual_seed(0))
    other = randomised_network(net, seed=0)
    assert not torch.equal(next(net.parameters()), next(other.parameters()))
    camera = CameraConfig(width=32, height=32)
    a = np.linspace(0, 2 * np.pi, 6, endpoint=False)
    poses = np.column_stack([4 + 2.6 * np.cos(a), 4 + 2.2 * np.sin(a), a + np.pi / 2])
    frames = Camera(load_world("train"), camera).render(poses)
    data = controller_sanity(_controller(), np.zeros((6, 4)), net=net, frames=frames, sky=8, saliency_frames=3)
    for part in ("consequents", "cnn"):
        assert -1.0 <= data[part]["saliency_rho"] <= 1.0
    assert "randomising the CNN" in data["sentence"]
    with pytest.raises(ValueError, match="frames"):
        controller_sanity(_controller(), np.zeros((6, 4)), net=net)
