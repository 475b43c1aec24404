"""Faithfulness on a tiny CNN trained here on rendered images: deletion by saliency beats random order."""

from __future__ import annotations

import json

import numpy as np
import pytest
import torch

from sim2d import BatchSim, CameraConfig, SimConfig, load_world, start_poses
from sim2d.follower import scripted_steer
from xfuzzy.explain.captum_metrics import infidelity_scores
from xfuzzy.explain.faithfulness import deletion_curves, evaluate_faithfulness
from xfuzzy.explain.saliency import CNNOcclusion, CNNSmoothGrad, as_image_batch, sky_rows_from_camera
from xfuzzy.vision.models import CNNConfig, DistanceCNN


@pytest.fixture(scope="module")
def data():
    """About 300 32x32 frames with lidar S1..S4 from noisy scripted drives, and the sky rows."""
    world = load_world("train")
    n = 16
    rng = np.random.default_rng(0)
    poses = start_poses(world, n) + rng.normal(0.0, [0.05, 0.05, 0.3], (n, 3))
    sim = BatchSim(world, poses, SimConfig(camera=CameraConfig(width=32, height=32)))
    obs, frames, sectors, alive = sim.last, [], [], []
    for t in range(200):
        steer = scripted_steer(obs.lidar.sectors) + rng.normal(0.0, 0.6, n)
        obs = sim.step(steer)
        if t % 10 == 0:
            frames.append(sim.render())
            sectors.append(obs.lidar.left.copy())
            alive.append(obs.alive.copy())
    keep = np.concatenate(alive)
    return np.concatenate(frames)[keep], np.concatenate(sectors)[keep], sky_rows_from_camera(sim.camera)


@pytest.fixture(scope="module")
def trained(data):
    frames, sectors, _ = data
    x = as_image_batch(frames)
    target = torch.as_tensor(np.minimum(sectors, 3.0), dtype=torch.float32)
    in_range = torch.as_tensor(sectors < 10.0, dtype=torch.float32)
    net = DistanceCNN(CNNConfig(image_size=32, filters=8, hidden=32), generator=torch.Generator().manual_seed(0))
    opt = torch.optim.Adam(net.parameters(), lr=3e-3)
    gen = torch.Generator().manual_seed(1)
    for _ in range(250):
        idx = torch.randint(0, len(x) - 16, (64,), generator=gen)  # the last 16 frames are held out
        reg, logits = net(x[idx])
        loss = torch.nn.functional.mse_loss(reg, target[idx])
        loss = loss + 0.5 * torch.nn.functional.binary_cross_entropy_with_logits(logits, in_range[idx])
        opt.zero_grad()
        loss.backward()
        opt.step()
    with torch.no_grad():
        err = (net(x[-16:])[0] - target[-16:]).abs().mean()
    assert float(err) < float((target[-16:] - target[:-16].mean(0)).abs().mean())  # it learned something
    return net


def test_deletion_by_saliency_beats_random_order(data, trained):
    frames, _, sky = data
    test = frames[-8:]
    occ = CNNOcclusion(trained, sky_rows=sky)
    sg = CNNSmoothGrad(trained, sky_rows=sky)
    state = torch.get_rng_state()
    for explainer, maps in (
        (occ, occ.attribute(test, head="regression", targets=[0, 1], stride=2, perturbations_per_eval=64)),
        (sg, sg.attribute(test, head="regression", targets=[0, 1])),
        (occ, occ.attribute(test, head="classification", targets=[1], stride=2, perturbations_per_eval=64)),
    ):
        report = evaluate_faithfulness(explainer, test, maps, sensitivity=False, n_perturb_samples=16)
        summary = report.summary()
        for name, row in summary["outputs"].items():
            assert row["deletion_auc_saliency"] > row["deletion_auc_random"], (maps.method, maps.head, name, row)
            assert 0.0 <= row["infidelity_relative"] <= 1.0 + 1e-9
            assert row["infidelity_vs_uniform"] < 1.0, (maps.method, maps.head, name, row)
        json.dumps(report.to_dict(), allow_nan=False)
        json.dumps(summary, allow_nan=False)
    assert torch.equal(state, torch.get_rng_state())


def test_sensitivity_runs_and_is_seeded(data, trained):
    frames, _, sky = data
    test = frames[-2:]
    sg = CNNSmoothGrad(trained, sky_rows=sky)
    maps = sg.attribute(test, head="classification", targets=[1])
    kwargs = dict(sensitivity_samples=2, n_perturb_samples=4, fractions=[0.0, 0.5, 1.0])
    a = evaluate_faithfulness(sg, test, maps, **kwargs).summary()
    b = evaluate_faithfulness(sg, test, maps, **kwargs).summary()
    assert a == b
    assert a["outputs"]["S2"]["sensitivity_max"] >= 0.0


def test_deletion_and_infidelity_on_a_known_function():
    """g = weighted sum of channel-0 pixels: the weights are a perfect map, their reverse is not."""
    weights = torch.linspace(0.0, 1.0, 16).reshape(1, 4, 4)

    def g(x, ref):
        return (x[:, 0] * weights).sum(dim=(1, 2))

    x = torch.rand(3, 3, 4, 4, generator=torch.Generator().manual_seed(0))
    perfect = (weights * x[:, 0]).numpy()  # exact attribution of a linear function at baseline 0
    d = deletion_curves(g, x, perfect, n_random=4)
    assert np.all(d.faster)
    np.testing.assert_allclose(d.saliency[:, -1], g(x, None).numpy(), rtol=1e-6)  # all deleted
    ref = torch.zeros(3, 4)
    # the map is spread as map / 3 over the channels and the noise is equal in every channel
    _, rel, vs_uniform = infidelity_scores(g, x, ref, weights.expand(3, 4, 4).numpy() * 3, perturbation="noise")
    assert np.all(rel < 1e-6) and np.all(vs_uniform < 1e-4)
