"""Scale-out on Dask distributed: the swarm's fitness evaluations and whole sweeps on a cluster.

A PSO generation evaluates P controllers; :class:`DistributedProblem` splits them into chunks and
runs one rollout task per chunk on the cluster's workers. Every controller's episode is independent
of the others in its batch (``tests/xfuzzy/control/test_rollout.py`` checks that a swarm rollout
equals one controller at a time), so the objectives, and therefore the whole run with the same seed,
equal the local run exactly. For the hybrid controller each worker loads its own copy of the CNN from
the bundle path (the path must be readable on the workers: a shared or copied folder).

:func:`sweep` trains and evaluates one controller per (seed, world, input kind) and collects a results
table; with a client, each combination is one task on the cluster.

Only our own processes exchange tasks (Dask serialises them); nothing is ever loaded from a file
but JSON and safetensors.
"""

from __future__ import annotations

import functools
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from sim2d import CameraConfig, SimConfig, World
from xfuzzy.control.rollout import InputSource, LidarInput, RolloutConfig, WallFollowProblem


@dataclass(frozen=True)
class SourceSpec:
    """How a worker builds the input source: ``kind`` "lidar", or "cnn" with the CNN bundle's path."""

    kind: str = "lidar"
    cnn_bundle: str | None = None

    def build(self) -> InputSource:
        if self.kind == "lidar":
            return LidarInput()
        if self.kind == "cnn" and self.cnn_bundle:
            return self._cnn()[0]
        raise ValueError(f"source: expected kind 'lidar', or 'cnn' with a bundle path; got {self}")

    def sim(self) -> SimConfig:
        """The simulation settings of this source's rollouts: a CNN's own camera renders its frames."""
        return SimConfig(camera=self._cnn()[1]) if self.kind == "cnn" and self.cnn_bundle else SimConfig()

    def _cnn(self) -> tuple[InputSource, CameraConfig]:
        assert self.cnn_bundle is not None
        return _cnn_source(self.cnn_bundle, Path(self.cnn_bundle, "weights.safetensors").stat().st_mtime_ns)


@functools.lru_cache(maxsize=4)
def _cnn_source(path: str, mtime_ns: int) -> tuple[InputSource, CameraConfig]:
    """One CNN per worker process and bundle version (loaded once, reused by every task), and its camera."""
    from xfuzzy.bundle import load_bundle
    from xfuzzy.control.hybrid import HybridController

    del mtime_ns  # part of the cache key only
    net = load_bundle(path, kind="cnn")
    camera = net.camera or CameraConfig()
    probe = HybridController(cnn=net, fnn=None, camera=camera)  # type: ignore[arg-type]
    return probe.source(), camera


def _evaluate_chunk(
    world: dict[str, Any],
    particles: np.ndarray,
    config: RolloutConfig,
    spec: SourceSpec,
    shoulders: bool,
    input_range: tuple[float, float] | None = None,
) -> np.ndarray:
    """Runs on a worker: the (pressure-scaled) normalised objectives (k, 3) of k particles."""
    problem = WallFollowProblem(
        World.from_dict(world), spec.build(), config, shoulders=shoulders, input_range=input_range
    )
    return problem(particles)


class DistributedProblem:
    """:class:`WallFollowProblem` whose rollouts run as chunks on a Dask cluster.

    Args:
        world: the training world.
        client: a ``distributed.Client``.
        spec: the input source the workers build.
        config: rollout settings.
        chunks: tasks per generation (default: one per worker thread).
        shoulders: TSK shoulders flag.
        input_range: the TSK input universe (see :class:`WallFollowProblem`).
    """

    def __init__(
        self,
        world: World,
        client: Any,
        spec: SourceSpec | None = None,
        config: RolloutConfig | None = None,
        chunks: int | None = None,
        shoulders: bool = False,
        input_range: tuple[float, float] | None = None,
    ) -> None:
        self.world = world.to_dict()
        self.client = client
        self.spec = spec or SourceSpec()
        self.config = config or RolloutConfig()
        self.chunks = chunks or max(1, sum(client.nthreads().values()))
        self.shoulders = shoulders
        self.input_range = input_range
        self.evaluations = 0

    def __call__(self, particles: np.ndarray) -> np.ndarray:
        parts = [p for p in np.array_split(np.atleast_2d(particles), self.chunks) if len(p)]
        futures = [
            self.client.submit(
                _evaluate_chunk, self.world, p, self.config, self.spec, self.shoulders, self.input_range, pure=False
            )
            for p in parts
        ]
        out = np.concatenate(self.client.gather(futures), axis=0)
        self.evaluations += len(particles) * (self.config.n_starts + self.config.random_starts)
        return out


def sweep_one(seed: int, world: str, kind: str, out: str, settings: Mapping[str, Any]) -> dict[str, Any]:
    """Train one controller and evaluate it in its world; the row of the sweep's table."""
    from sim2d import load_world
    from xfuzzy.bundle import load_bundle
    from xfuzzy.control.evaluate import EvalConfig, evaluate
    from xfuzzy.control.train import FNNTrainConfig, train_fnn
    from xfuzzy.optim.config import PSOConfig

    w = load_world(world)
    spec = SourceSpec(kind, settings.get("cnn"))
    source, sim = spec.build(), spec.sim()
    cfg = FNNTrainConfig(
        pso=PSOConfig(n_particles=int(settings["particles"]), n_generations=int(settings["generations"])),
        rollout=RolloutConfig(max_steps=int(settings["steps"]), n_starts=int(settings.get("starts", 1)), sim=sim),
        verify_steps=int(settings["eval_steps"]),
    )
    folder = Path(out) / f"{kind}_{w.name}_s{seed}"
    summary = train_fnn(w, folder, config=cfg, source=source, seed=seed)
    tsk = load_bundle(folder / "bundle", kind="tsk")
    evaluation = EvalConfig(max_steps=int(settings["eval_steps"]), rollout=RolloutConfig(sim=sim))
    metrics, _ = evaluate(tsk, w, source, evaluation)
    return {
        "seed": seed,
        "world": w.name,
        "inputs": kind,
        "final_s_metric": summary["final_s_metric"],
        "survived": metrics["survived"],
        "starts": metrics["starts"],
        "mean_steps": metrics["mean"]["steps"],
        "distance_along_wall": metrics["mean"]["distance_along_wall"],
        "wall_distance": metrics["mean"]["wall_distance_mean"],
        "folder": str(folder),
    }


def sweep(
    seeds: Sequence[int],
    worlds: Sequence[str],
    kinds: Sequence[str],
    out: str | Path,
    settings: Mapping[str, Any],
    client: Any = None,
) -> list[dict[str, Any]]:
    """Rows (one per seed x world x kind, in that order) of training + evaluation, locally or on a cluster."""
    jobs = [(s, w, k) for s in seeds for w in worlds for k in kinds]
    if client is None:
        return [sweep_one(s, w, k, str(out), dict(settings)) for s, w, k in jobs]
    futures = [client.submit(sweep_one, s, w, k, str(out), dict(settings), pure=False) for s, w, k in jobs]
    return list(client.gather(futures))


def sweep_markdown(rows: Sequence[Mapping[str, Any]]) -> str:
    """The sweep's table as Markdown."""
    lines = [
        "| seed | world | inputs | s-metric | survived | mean steps | along wall (m) | wall distance (m) |",
        "| --- | --- | --- | --- | --- | --- | --- | --- |",
    ]
    for r in rows:
        lines.append(
            f"| {r['seed']} | {r['world']} | {r['inputs']} | {r['final_s_metric']:.4f} | {r['survived']}/{r['starts']} "
            f"| {r['mean_steps']:.0f} | {r['distance_along_wall']:.1f} | {r['wall_distance']:.2f} |"
        )
    return "\n".join(lines) + "\n"


def connect(scheduler: str | None, workers: int | None) -> Any:
    """A Dask client: to ``scheduler`` (an address), or a local cluster of ``workers`` processes, or None."""
    if scheduler is None and not workers:
        return None
    try:
        from distributed import Client, LocalCluster
    except ImportError:
        raise ValueError("--scheduler/--workers need Dask: pip install 'xfuzzy[cluster]'") from None
    if scheduler is not None:
        return Client(scheduler)
    cluster = LocalCluster(n_workers=workers, threads_per_worker=1, processes=True, dashboard_address=None)
    return Client(cluster)
