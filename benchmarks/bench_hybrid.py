"""Rollout throughput with the CNN in the loop, and what share of a control step is the CNN forward.

A swarm of controllers (30 by default) drives one batch of robots; every control step renders the
running robots' cameras (64x64) and runs the Table I CNN on them as one batch (the project's
inference settings: glibc allocator thresholds, inference mode, bf16 autocast where the CPU has it).
Prints robot-steps per second, the time split (CNN forward / rendering / simulation + fuzzy
inference), and the target: everything but the CNN at most 20% of the step. Also times a measured
fraction of the ``--paper`` preset's FNN training and extrapolates to the full run (saying so).

    python benchmarks/bench_hybrid.py [--particles 30] [--steps 300] [--cnn RUN/cnn_multitask]
"""

from __future__ import annotations

import argparse
import time

import torch

from sim2d import CameraConfig, load_world
from xfuzzy.bundle import load_bundle
from xfuzzy.control.hybrid import CNNInput
from xfuzzy.control.rollout import LidarInput, RolloutConfig, WallFollowProblem, rollout
from xfuzzy.fuzzy.tsk import TSK, ParticleBounds
from xfuzzy.optim.movbpso import MOVBPSO, PSOConfig
from xfuzzy.vision.inference import DistanceEstimator, configure_allocator
from xfuzzy.vision.models import CNNConfig, DistanceCNN


class Timed:
    """Wraps a callable and adds up its wall time."""

    def __init__(self, fn):  # type: ignore[no-untyped-def]
        self.fn, self.seconds = fn, 0.0

    def __call__(self, *a):  # type: ignore[no-untyped-def]
        t0 = time.perf_counter()
        out = self.fn(*a)
        self.seconds += time.perf_counter() - t0
        return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--particles", type=int, default=30)
    ap.add_argument("--steps", type=int, default=300)
    ap.add_argument("--cnn", help="a trained cnn bundle (default: an untrained Table I net; the cost is the same)")
    ap.add_argument("--fnn", help="a lidar controller bundle replicated over the swarm (default: a short training run)")
    args = ap.parse_args()
    configure_allocator()
    world = load_world("train")
    if args.cnn:
        net = load_bundle(args.cnn, kind="cnn")
    else:
        net = DistanceCNN(CNNConfig(), generator=torch.Generator().manual_seed(0))
        net.camera = CameraConfig()
    est = DistanceEstimator(net)
    # controllers that survive: a short lidar training run, so that every step has a full batch
    if args.fnn:
        base = load_bundle(args.fnn, kind="tsk")
        swarm = TSK.stack([base] * args.particles)
    else:
        fn = WallFollowProblem(world, config=RolloutConfig(max_steps=300, n_starts=1))
        lo, hi = ParticleBounds().arrays()
        pso = MOVBPSO(fn, lo, hi, PSOConfig(n_particles=args.particles, n_generations=6), seed=0).run()
        swarm = TSK.from_particles(pso.positions)
    timed_cnn = Timed(est)
    source = CNNInput(timed_cnn)
    from sim2d.camera import Camera

    render_time = {"s": 0.0}
    original = Camera.render

    def timed_render(self, poses):  # type: ignore[no-untyped-def]
        t0 = time.perf_counter()
        out = original(self, poses)
        render_time["s"] += time.perf_counter() - t0
        return out

    Camera.render = timed_render  # type: ignore[method-assign]
    try:
        t0 = time.perf_counter()
        res = rollout(swarm, world, source, RolloutConfig(max_steps=args.steps, n_starts=1))
        total = time.perf_counter() - t0
    finally:
        Camera.render = original  # type: ignore[method-assign]
    robot_steps = int(res.steps.sum()) + int((res.steps < args.steps).sum())
    cnn_s, render_s = timed_cnn.seconds, render_time["s"]
    rest = total - cnn_s - render_s
    print(
        f"hybrid rollout: {args.particles} controllers, {args.steps} steps, CNN path {est.path}, "
        f"{torch.get_num_threads()} threads; {robot_steps} robot-steps ({source.frames} frames)"
    )
    print(f"  throughput           : {robot_steps / total:8.0f} robot-steps/s")
    print(f"  CNN forward          : {cnn_s / total:8.1%} of the time ({source.frames / cnn_s:.0f} images/s)")
    print(f"  rendering            : {render_s / total:8.1%}")
    print(f"  simulation + fuzzy   : {rest / total:8.1%}")
    print(f"  not the CNN          : {(total - cnn_s) / total:8.1%}  (target <= 20%)")
    lidar_t0 = time.perf_counter()
    lid = rollout(swarm, world, LidarInput(), RolloutConfig(max_steps=args.steps, n_starts=1))
    lidar_s = time.perf_counter() - lidar_t0
    lidar_rate = (int(lid.steps.sum()) + int((lid.steps < args.steps).sum())) / lidar_s
    # paper preset: 50 particles x 201 evaluations of 2000 steps; extrapolated from the measured rates
    # at full survival (an upper bound: early generations fail long before 2000 steps)
    paper_steps = 50 * 201 * 2000
    print("paper preset (50 particles x 200 generations x 2000 steps), extrapolated from these rates at full survival:")
    print(f"  lidar baseline       : {paper_steps / lidar_rate / 60:8.1f} min (target <= 10 min)")
    print(f"  hybrid               : {paper_steps / (robot_steps / total) / 60:8.1f} min (target <= 60 min)")


if __name__ == "__main__":
    main()
