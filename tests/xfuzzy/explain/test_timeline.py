"""The decision timeline of a short drive: consistent with the chain, the rules and the saliency."""

from __future__ import annotations

import json

import numpy as np
import pytest
import torch

from sim2d import BatchSim, CameraConfig, SimConfig, load_world, start_poses
from sim2d.follower import scripted_steer
from xfuzzy.explain.chain import ChainOcclusion, SteeringChain
from xfuzzy.explain.rules import firing_trace
from xfuzzy.explain.saliency import as_image_batch, sky_rows_from_camera
from xfuzzy.explain.timeline import decision_timeline
from xfuzzy.fuzzy.tsk import TSK
from xfuzzy.vision.models import CNNConfig, DistanceCNN


@pytest.fixture(scope="module")
def drive():
    """A 25-step scripted drive with a 32x32 camera: frames, lidar, poses, sky rows."""
    world = load_world("train")
    sim = BatchSim(world, start_poses(world, 1), SimConfig(camera=CameraConfig(width=32, height=32)))
    obs = sim.last
    frames, lidar, poses = [], [], []
    for _ in range(25):
        frames.append(sim.render()[0])
        lidar.append(obs.lidar.sectors[0])
        poses.append(obs.poses[0])
        obs = sim.step(scripted_steer(obs.lidar.sectors))
    return np.array(frames), np.array(lidar), np.array(poses), sky_rows_from_camera(sim.camera)


def test_timeline_is_consistent(drive):
    frames, lidar, poses, sky = drive
    net = DistanceCNN(CNNConfig(image_size=32, filters=8, hidden=16), generator=torch.Generator().manual_seed(0))
    tsk = TSK.uniform(np.random.default_rng(1))
    tl = decision_timeline(net, tsk, frames, lidar=lidar, poses=poses, every=10, stride=4, sky_rows=sky)
    t = len(frames)
    assert len(tl) == t and tl.frames.shape == (t, 32, 32, 3)
    np.testing.assert_array_equal(tl.lidar, lidar[:, :4])
    np.testing.assert_array_equal(tl.saliency_steps, [0, 10, 20])
    with torch.no_grad():
        chain = SteeringChain(net, tsk)
        x = as_image_batch(frames, net)
        np.testing.assert_allclose(tl.cnn_distances, chain.distances(x).double().numpy())
        np.testing.assert_allclose(tl.steer, chain(x).double().numpy(), rtol=1e-5, atol=1e-6)
    fuzzy = firing_trace(tsk, tl.cnn_distances)
    np.testing.assert_array_equal(tl.normalised_firing_strengths, fuzzy.normalised_firing_strengths)
    np.testing.assert_array_equal(tl.membership_degrees, fuzzy.membership_degrees)
    np.testing.assert_allclose(tl.steer, fuzzy.outputs)
    np.testing.assert_allclose(tl.sensitivity, tsk.input_gradient(tl.cnn_distances))
    direct = ChainOcclusion(net, tsk, sky_rows=sky).attribute(frames[[10]], stride=4).saliency.maps[0, 0]
    np.testing.assert_allclose(tl.saliency[1], direct, equal_nan=True, rtol=1e-6, atol=1e-9)
    assert sky.any() and np.isnan(tl.saliency[:, sky]).all() and np.isfinite(tl.saliency[:, ~sky]).all()
    data = tl.to_dict()
    assert "frames" not in data and len(data["steer"]) == t
    json.dumps(data, allow_nan=False)
    assert len(tl.to_dict(include_frames=True)["frames"]) == t


def test_timeline_rejects_bad_input(drive):
    frames, lidar, _, _ = drive
    net = DistanceCNN(CNNConfig(image_size=32, filters=8, hidden=16))
    tsk = TSK.uniform(np.random.default_rng(1))
    with pytest.raises(ValueError, match="method"):
        decision_timeline(net, tsk, frames, method="lime")
    with pytest.raises(ValueError, match="lidar"):
        decision_timeline(net, tsk, frames, lidar=lidar[:3])
    with pytest.raises(ValueError, match="frames"):
        decision_timeline(net, tsk, frames.astype(np.float32))
