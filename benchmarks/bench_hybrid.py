"""The hybrid loop (camera -> CNN -> fuzzy -> physics) against the CNN alone, idle and beside a busy process.

A swarm of controllers (32 by default) drives one batch of robots; every control step renders the
running robots' cameras (64x64) and runs the Table I CNN on them as one batch, through
:class:`~xfuzzy.vision.inference.DistanceEstimator` (inference mode, channels-last, bf16 where the
CPU has it) and the glibc allocator setting of the CLI. So that every step has a full batch of 32,
the controllers are the longest-surviving particle of a short lidar training run (or ``--fnn``),
and by default they steer on the lidar's S1..S4 while the camera and the CNN still run on every
robot at every step (``--drive cnn`` steers on the CNN's output instead; with the untrained
default net the robots then fail within a few steps). The CNN's cost does not depend on its weights.

In one process, for each thread setting (torch's default, all cores; and ``threads="auto"``, the
library's :class:`~xfuzzy.vision.inference.ThreadPolicy`), first on the machine as it is and then
with one busy Python process started beside it:

- the CNN alone at the loop's batch size (32), before and after the loop (images/s, mean of both);
- the loop: robot-steps/s; the CNN's share of the step and everything else (rendering,
  simulation, fuzzy inference, bookkeeping); the CNN's rate inside the loop against alone.

Targets (issue 17): not the CNN <= 15% of the step; the CNN inside the loop >= 85% of its rate
alone; with the busy process the loop at most 2.5x slower than without. Other engineers' jobs may
share the cores during a run: each target is a ratio of figures measured here, in one run.

    python benchmarks/bench_hybrid.py [--particles 32] [--steps 300] [--cnn RUN/cnn_multitask] [--fnn BUNDLE]
"""

from __future__ import annotations

import argparse
import subprocess
import sys
import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from dataclasses import dataclass

import numpy as np
import torch

from sim2d import BatchSim, CameraConfig, Observation, World, load_world
from sim2d.camera import Camera
from xfuzzy.bundle import load_bundle
from xfuzzy.control.hybrid import CNNInput
from xfuzzy.control.rollout import RolloutConfig, WallFollowProblem, rollout
from xfuzzy.fuzzy import ParticleBounds
from xfuzzy.fuzzy.tsk import TSK
from xfuzzy.optim import MOVBPSO, PSOConfig
from xfuzzy.vision.inference import DistanceEstimator, configure_allocator
from xfuzzy.vision.models import CNNConfig, DistanceCNN


class Timed:
    """Wraps a callable and adds up its wall time."""

    def __init__(self, fn: Callable[[np.ndarray], np.ndarray]) -> None:
        self.fn, self.seconds = fn, 0.0

    def __call__(self, images: np.ndarray) -> np.ndarray:
        t0 = time.perf_counter()
        out = self.fn(images)
        self.seconds += time.perf_counter() - t0
        return out


class LidarDriven(CNNInput):
    """Renders and runs the CNN on every running robot like :class:`CNNInput`, then steers on the lidar."""

    def __call__(self, sim: BatchSim, obs: Observation, running: np.ndarray) -> np.ndarray:
        super().__call__(sim, obs, running)
        return np.asarray(obs.lidar.left)


@contextmanager
def timed_render(clock: dict[str, float]) -> Iterator[None]:
    original = Camera.render

    def render(self: Camera, poses: np.ndarray, out: np.ndarray | None = None) -> np.ndarray:
        t0 = time.perf_counter()
        img = original(self, poses, out)
        clock["render"] += time.perf_counter() - t0
        return img

    Camera.render = render  # type: ignore[method-assign]
    try:
        yield
    finally:
        Camera.render = original  # type: ignore[method-assign]


@contextmanager
def busy_process(on: bool) -> Iterator[None]:
    """A competing process that keeps one core busy (a pure Python loop) while the body runs."""
    if not on:
        yield
        return
    proc = subprocess.Popen([sys.executable, "-c", "while True: pass"])
    time.sleep(0.3)  # let it get going
    try:
        yield
    finally:
        proc.kill()
        proc.wait()


@dataclass
class Figures:
    alone: float  # images/s, CNN alone at the loop's batch
    loop: float  # robot-steps/s
    cnn_share: float
    render_share: float
    in_loop: float  # images/s inside the loop

    @property
    def not_cnn(self) -> float:
        return 1.0 - self.cnn_share


def alone_rate(est: DistanceEstimator, frames: np.ndarray, calls: int) -> float:
    """Images/s of ``calls`` passes over one batch (mean rate, after two warm-up passes)."""
    est(frames)
    est(frames)
    t0 = time.perf_counter()
    for _ in range(calls):
        est(frames)
    return calls * len(frames) / (time.perf_counter() - t0)


def measure(swarm: TSK, world: World, est: DistanceEstimator, frames: np.ndarray, steps: int, drive: str) -> Figures:
    before = alone_rate(est, frames, steps // 2)
    timed = Timed(est)
    source = LidarDriven(timed) if drive == "lidar" else CNNInput(timed)
    clock = {"render": 0.0}
    with timed_render(clock):
        t0 = time.perf_counter()
        res = rollout(swarm, world, source, RolloutConfig(max_steps=steps, n_starts=1))
        total = time.perf_counter() - t0
    after = alone_rate(est, frames, steps // 2)
    robot_steps = int(res.steps.sum()) + int((res.steps < steps).sum())
    return Figures(
        alone=(before + after) / 2,
        loop=robot_steps / total,
        cnn_share=timed.seconds / total,
        render_share=clock["render"] / total,
        in_loop=source.frames / timed.seconds,
    )


def survivor_swarm(world: World, particles: int, steps: int) -> TSK:
    """The longest-surviving particle of a short lidar training run, replicated ``particles`` times."""
    fn = WallFollowProblem(world, config=RolloutConfig(max_steps=steps, n_starts=1))
    lo, hi = ParticleBounds().arrays()
    pso = MOVBPSO(fn, lo, hi, PSOConfig(n_particles=32, n_generations=8), seed=0).run()
    res = rollout(TSK.from_particles(pso.positions), world, config=RolloutConfig(max_steps=steps, n_starts=1))
    best = int(np.argmax(res.steps[:, 0]))
    return TSK.from_particles(np.repeat(pso.positions[best : best + 1], particles, axis=0))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--particles", type=int, default=32, help="controllers = robots = the CNN's batch (default 32)")
    ap.add_argument("--steps", type=int, default=200)
    ap.add_argument("--cnn", help="a trained cnn bundle (default: an untrained Table I net; the cost is the same)")
    ap.add_argument("--fnn", help="a lidar controller bundle replicated over the swarm (default: a short training run)")
    ap.add_argument("--drive", choices=("lidar", "cnn"), default="lidar", help="what the controllers steer on")
    ap.add_argument("--no-busy", action="store_true", help="skip the runs beside a busy process")
    ap.add_argument("--repeats", type=int, default=2, help="interleaved rounds; each figure is the best round's")
    args = ap.parse_args()
    configure_allocator()
    world = load_world("train")
    if args.cnn:
        net = load_bundle(args.cnn, kind="cnn")
    else:
        net = DistanceCNN(CNNConfig(), generator=torch.Generator().manual_seed(0))
        net.camera = CameraConfig()
    if args.fnn:
        swarm = TSK.stack([load_bundle(args.fnn, kind="tsk")] * args.particles)
    else:
        swarm = survivor_swarm(world, args.particles, args.steps)
    sim = BatchSim(world, np.tile([[s.x, s.y, s.theta] for s in world.start_poses[:1]], (args.particles, 1)))
    rng = np.random.default_rng(0)
    sim.poses = sim.poses + np.c_[rng.normal(0, 0.05, (args.particles, 2)), rng.normal(0, 0.3, args.particles)]
    frames = sim.render()
    default_threads = torch.get_num_threads()
    settings = {f"torch default ({default_threads} threads)": None, 'threads="auto"': "auto"}
    ests = {name: DistanceEstimator(net, threads=policy) for name, policy in settings.items()}
    for est in ests.values():  # compile the kernels and warm the CNN's primitives
        measure(swarm, world, est, frames, 20, args.drive)
    print(
        f"hybrid loop: {args.particles} controllers x {args.steps} steps, CNN path {ests[next(iter(ests))].path}, "
        f"drive {args.drive}, {default_threads} torch threads by default, best of {args.repeats} interleaved rounds"
    )
    runs: dict[tuple[str, bool], list[Figures]] = {}
    for _ in range(args.repeats):
        for busy in (False, True) if not args.no_busy else (False,):
            with busy_process(busy):
                for name, est in ests.items():
                    runs.setdefault((name, busy), []).append(measure(swarm, world, est, frames, args.steps, args.drive))
    best = {key: max(figs, key=lambda f: f.loop) for key, figs in runs.items()}
    for (name, busy), fig in best.items():
        print(
            f"  {'busy process' if busy else 'as it is    '} | {name:26s}: {fig.loop:6.0f} robot-steps/s "
            f"(rounds: {', '.join(f'{f.loop:.0f}' for f in runs[name, busy])}), not the CNN {fig.not_cnn:5.1%} "
            f"(rendering {fig.render_share:4.1%}), CNN {fig.in_loop:5.0f} img/s in the loop vs {fig.alone:5.0f} alone "
            f"= {fig.in_loop / fig.alone:5.1%}"
        )
    policy = ests['threads="auto"'].threads
    print(f'  threads="auto" ended on {policy.current} threads ({policy.probes} probes, {policy.switches} switches)')
    auto, torch_default = 'threads="auto"', next(iter(settings))
    idle = best[auto, False]
    print("targets (ratios of this run; other jobs may have shared the cores):")
    print(f'  not the CNN, threads="auto"     : {idle.not_cnn:6.1%}  (target <= 15%)')
    print(f"  CNN in the loop / alone (batch {args.particles}): {idle.in_loop / idle.alone:6.1%}  (target >= 85%)")
    if not args.no_busy:
        fastest_idle = max(best[torch_default, False].loop, idle.loop)
        slow_default = best[torch_default, False].loop / best[torch_default, True].loop
        print(
            f"  slowdown beside a busy process  : torch default {slow_default:4.1f}x; "
            f'threads="auto" {fastest_idle / best[auto, True].loop:4.1f}x against the faster setting without it '
            "(target <= 2.5x)"
        )


if __name__ == "__main__":
    main()
