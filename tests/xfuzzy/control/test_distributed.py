"""Dask scale-out: a LocalCluster of 2 worker processes gives exactly the local results."""

import json

import numpy as np
import pytest

distributed = pytest.importorskip("distributed")

from sim2d import load_world  # noqa: E402
from xfuzzy.cli import main  # noqa: E402
from xfuzzy.control.distributed import DistributedProblem, SourceSpec, sweep  # noqa: E402
from xfuzzy.control.rollout import RolloutConfig, WallFollowProblem  # noqa: E402
from xfuzzy.control.train import UNIT_NORMALIZATION  # noqa: E402
from xfuzzy.fuzzy import ParticleBounds  # noqa: E402
from xfuzzy.optim import MOVBPSO, PSOConfig  # noqa: E402


@pytest.fixture(scope="module")
def client():
    cluster = distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None)
    c = distributed.Client(cluster)
    yield c
    c.close()
    cluster.close()


def test_swarm_evaluated_on_the_cluster_equals_local(client):
    world = load_world("train")
    cfg = RolloutConfig(max_steps=150, n_starts=2)
    x = ParticleBounds().sample(np.random.default_rng(1), 9)
    local = WallFollowProblem(world, config=cfg)(x)
    remote = DistributedProblem(world, client, SourceSpec("lidar"), cfg, chunks=3)(x)
    assert np.array_equal(local, remote)
    assert len(client.nthreads()) == 2


def test_movbpso_on_the_cluster_ends_where_the_local_run_does(client):
    world = load_world("train")
    cfg = RolloutConfig(max_steps=120, n_starts=1)
    lo, hi = ParticleBounds().arrays()
    pso = PSOConfig(n_particles=8, n_generations=3)
    a = MOVBPSO(WallFollowProblem(world, config=cfg), lo, hi, pso, seed=7, normalization=UNIT_NORMALIZATION).run()
    b = MOVBPSO(
        DistributedProblem(world, client, config=cfg), lo, hi, pso, seed=7, normalization=UNIT_NORMALIZATION
    ).run()
    assert np.array_equal(a.archive.positions, b.archive.positions)
    assert np.array_equal(a.history.s_metric, b.history.s_metric)


def test_sweep_locally_and_on_the_cluster_agree(client, tmp_path):
    settings = {"particles": 6, "generations": 2, "steps": 100, "starts": 1, "eval_steps": 150, "cnn": None}
    local = sweep([0, 1], ["train"], ["lidar"], tmp_path / "local", settings)
    remote = sweep([0, 1], ["train"], ["lidar"], tmp_path / "remote", settings, client=client)
    drop = lambda rows: [{k: v for k, v in r.items() if k != "folder"} for r in rows]  # noqa: E731
    assert drop(local) == drop(remote) and len(local) == 2


def test_sweep_command_writes_a_table(tmp_path):
    rc = main(
        [
            "sweep",
            "--seeds",
            "0",
            "--worlds",
            "train",
            "unseen_hex",
            "--particles",
            "4",
            "--generations",
            "1",
            "--steps",
            "80",
            "--eval-steps",
            "100",
            "--out",
            str(tmp_path / "s"),
            "--quiet",
        ]
    )
    assert rc == 0
    rows = json.loads((tmp_path / "s" / "sweep.json").read_text())["rows"]
    assert [(r["seed"], r["world"]) for r in rows] == [(0, "train"), (0, "unseen_hex")]
    assert "| seed |" in (tmp_path / "s" / "sweep.md").read_text()


def test_hybrid_swarm_on_the_cluster_loads_its_own_cnn_and_equals_local(client, tmp_path):
    import torch

    from sim2d import CameraConfig
    from xfuzzy.bundle import save_bundle
    from xfuzzy.vision.models import CNNConfig, DistanceCNN

    net = DistanceCNN(CNNConfig(), generator=torch.Generator().manual_seed(3))
    net.camera = CameraConfig()
    save_bundle(net, tmp_path / "cnn")
    spec = SourceSpec("cnn", str(tmp_path / "cnn"))
    world = load_world("train")
    cfg = RolloutConfig(max_steps=40, n_starts=1)
    x = ParticleBounds().sample(np.random.default_rng(2), 4)
    local = WallFollowProblem(world, spec.build(), cfg)(x)
    remote = DistributedProblem(world, client, spec, cfg, chunks=2)(x)
    assert np.array_equal(local, remote)
