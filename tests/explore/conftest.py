"""Tiny bundles for the explorer's tests and a running explorer per bundle kind (a free local port).

The lidar bundle is the three hand-written rules of tutorial 2 (they follow the wall for a few hundred
steps, so play has a trajectory to show); the hybrid is an untrained small CNN (its regression head
biased into the lidar's range, so eq. 9 reads distances that change with the frame) on a 32 x 32
camera, with the same rules.
"""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pytest
import torch

from sim2d import Camera, CameraConfig, load_world
from xfuzzy.bundle import save_bundle
from xfuzzy.control.hybrid import HybridController
from xfuzzy.explain.load import load_controller
from xfuzzy.explore.server import ExploreServer, running
from xfuzzy.explore.state import Explorer
from xfuzzy.fuzzy.tsk import TSK
from xfuzzy.vision.models import CNNConfig, DistanceCNN

#: A pose beside the block of the train world, facing along it (the wall on the left).
POSE = (6.3, 3.76, float(np.pi / 2))


def hand_rules() -> TSK:
    centres = np.array([[0.4, 1.0, 1.5, 3.0], [1.6, 1.0, 1.5, 3.0], [0.8, 0.9, 0.6, 3.0]])
    widths = np.array([[0.5, 5.0, 5.0, 5.0], [0.6, 5.0, 5.0, 5.0], [5.0, 5.0, 0.5, 5.0]])
    return TSK(centres=centres, widths=widths, consequents=np.array([-1.2, 1.2, -2.5]), input_range=(0.0, 3.0))


def tiny_net(camera: CameraConfig) -> DistanceCNN:
    net = DistanceCNN(
        CNNConfig(image_size=camera.width, filters=4, hidden=8), generator=torch.Generator().manual_seed(0)
    )
    with torch.no_grad():  # untrained, but reading in-range distances that depend on the frame
        net.regression.weight.mul_(100.0)
        assert net.classifier is not None
        net.classifier.bias.fill_(3.0)
        frame = Camera(load_world("train"), camera).render(np.array([POSE]))
        reading = net(torch.from_numpy(frame).permute(0, 3, 1, 2).float() / 255)[0][0]
        net.regression.bias.add_(torch.tensor([0.8, 1.0, 1.5, 2.5]) - reading)  # about these at POSE
    net.camera = camera
    return net


@pytest.fixture(scope="session")
def bundles(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """tsk/ (lidar rules), hybrid/ (a tiny CNN on a 32 x 32 camera + the same rules), cnn/ (not a controller)."""
    root = tmp_path_factory.mktemp("explore_bundles")
    camera = CameraConfig(width=32, height=32)
    net = tiny_net(camera)
    save_bundle(hand_rules(), root / "tsk")
    save_bundle(net, root / "cnn")
    save_bundle(HybridController(cnn=net, fnn=hand_rules(), camera=camera), root / "hybrid")
    return root


@pytest.fixture(scope="session")
def explorers(bundles: Path) -> dict[str, Explorer]:
    world = load_world("train")
    return {kind: Explorer(load_controller(bundles / kind), world) for kind in ("tsk", "hybrid")}


@pytest.fixture(scope="module")
def servers(explorers: dict[str, Explorer]) -> Iterator[dict[str, ExploreServer]]:
    """One running server per bundle kind, each on a free port of 127.0.0.1, stopped after the module."""
    before = torch.get_num_threads()
    torch.set_num_threads(1)  # as xfuzzy explore runs (many one-frame passes)
    try:
        with running(explorers["tsk"]) as lidar, running(explorers["hybrid"]) as hybrid:
            yield {"tsk": lidar, "hybrid": hybrid}
    finally:
        torch.set_num_threads(before)
