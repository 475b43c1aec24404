"""A Dask worker killed mid-run (SIGKILL while it runs a task) changes nothing: the scheduler reruns its
tasks on the other worker (the nanny restarts the dead one), and every task is a pure function of its
arguments, so a training run and a sweep end exactly where undisturbed ones do (issue 13, defect 6)."""

from __future__ import annotations

import json
import os
import signal
import threading
import time

import numpy as np
import pytest

distributed = pytest.importorskip("distributed")

from sim2d import load_world  # noqa: E402
from xfuzzy.cli import main  # noqa: E402
from xfuzzy.control.distributed import DistributedProblem, sweep  # noqa: E402
from xfuzzy.control.rollout import RolloutConfig, WallFollowProblem  # noqa: E402
from xfuzzy.control.train import UNIT_NORMALIZATION  # noqa: E402
from xfuzzy.fuzzy import ParticleBounds  # noqa: E402
from xfuzzy.optim import MOVBPSO, PSOConfig  # noqa: E402


@pytest.fixture
def client():
    """A fresh 2-worker cluster per test (a test kills one of its workers)."""
    with distributed.Client(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None) as c:
        yield c


class WorkerKiller(threading.Thread):
    """Once started, waits until a worker is running a task and kills its process with SIGKILL."""

    def __init__(self, client, timeout: float = 120.0) -> None:
        super().__init__(daemon=True)
        self.client = client
        self.pids = client.run(os.getpid)  # worker address -> pid, asked before any task runs
        self.timeout = timeout
        self.killed: str | None = None

    def run(self) -> None:
        deadline = time.monotonic() + self.timeout
        while time.monotonic() < deadline and self.killed is None:
            busy = [w for w, tasks in self.client.processing().items() if tasks and w in self.pids]
            if busy:
                os.kill(self.pids[busy[0]], signal.SIGKILL)
                self.killed = busy[0]
            time.sleep(0.005)


def _swarm_run(problem, callback=None):
    lo, hi = ParticleBounds().arrays()
    pso = PSOConfig(n_particles=8, n_generations=3)
    return MOVBPSO(problem, lo, hi, pso, seed=3, normalization=UNIT_NORMALIZATION).run(callback=callback)


def test_training_on_the_cluster_survives_a_lost_worker(client):
    world, cfg = load_world("train"), RolloutConfig(max_steps=200, n_starts=2)
    local = _swarm_run(WallFollowProblem(world, config=cfg))
    killer = WorkerKiller(client)

    def start_killing(info):  # after generation 1: the worker dies during a later generation's tasks
        if info.generation == 1:
            killer.start()

    remote = _swarm_run(DistributedProblem(world, client, config=cfg, chunks=4), start_killing)
    killer.join(timeout=1)
    assert killer.killed is not None, "no worker was busy to be killed"
    assert killer.killed not in client.scheduler_info()["workers"]  # the scheduler saw it go
    np.testing.assert_array_equal(remote.archive.positions, local.archive.positions)
    np.testing.assert_array_equal(remote.history.s_metric, local.history.s_metric)


def test_sweep_on_the_cluster_survives_a_lost_worker(client, tmp_path):
    settings = {"particles": 6, "generations": 2, "steps": 100, "starts": 1, "eval_steps": 150, "cnn": None}
    local = sweep([0, 1, 2], ["train"], ["lidar"], tmp_path / "local", settings)
    killer = WorkerKiller(client)
    killer.start()
    remote = sweep([0, 1, 2], ["train"], ["lidar"], tmp_path / "remote", settings, client=client)
    killer.join(timeout=1)
    assert killer.killed is not None, "no worker was busy to be killed"
    drop = lambda rows: [{k: v for k, v in r.items() if k != "folder"} for r in rows]  # noqa: E731
    assert drop(remote) == drop(local)


def test_train_fnn_command_on_a_scheduler_survives_a_lost_worker(client, tmp_path):
    flags = ["--particles", "6", "--generations", "3", "--steps", "150", "--verify-steps", "150", "--quiet"]
    assert main(["train-fnn", *flags, "--out", str(tmp_path / "local")]) == 0
    killer = WorkerKiller(client)
    killer.start()
    address = client.scheduler.address
    assert main(["train-fnn", *flags, "--scheduler", address, "--out", str(tmp_path / "remote")]) == 0
    killer.join(timeout=1)
    assert killer.killed is not None, "no worker was busy to be killed"
    chosen = [json.loads((tmp_path / run / "training.json").read_text())["chosen"] for run in ("local", "remote")]
    for name in ("archive.npz", "history.json", "bundle/weights.safetensors", "bundle/rules.fll"):
        assert (tmp_path / "remote" / name).read_bytes() == (tmp_path / "local" / name).read_bytes(), (name, chosen)
