"""Paper-scale FNN training time: the lidar baseline and the hybrid (CNN in the loop), from measured survival.

The paper preset's budget (``xfuzzy.pipeline.PRESETS["paper"]``): 50 particles x 200 generations,
episodes of 2000 steps from 1 + 1 random start poses in each of the preset's training worlds
(train and train_cross: 200 robots per swarm evaluation), candidates verified over 2000 steps. An
episode ends when its robot fails, so the work of a generation is its robot-steps, which grow as
the swarm learns to survive.

For each of the lidar baseline and the hybrid (``--cnn``, a trained CNN bundle; default the demo
run's ``runs/demo/cnn_multitask`` where it exists), this trains the first ``--generations``
generations (default 20) of that budget in this process, through the library's ``train_fnn``
(:class:`~xfuzzy.vision.inference.DistanceEstimator` with ``threads="auto"`` for the hybrid), and
counts the robot-steps of every generation. It prints the rate (robot-steps/s), the survival
profile, and the paper-scale time extrapolated from it: the measured generations, then the
remaining ones at the mean robot-steps of the last five measured (the bound at full survival is
printed beside it), plus the measured selection and verification time. Survival need not grow
with the generations (for the lidar baseline, seed 0, it went up and down between 6% and 16% of
full survival over the first 20). ``--full-lidar`` also runs ``xfuzzy
train-fnn`` at the whole paper budget end to end as a user would (a subprocess) and prints its
wall time, its CPU time and the archive's final s-metric; the command trains in one world, so it
runs the same 200 robots there (1 + 3 random starts in train).

The baseline, measured in the same run before and after the profiles (the better of the two kept): the
bare simulator at the same number of robots, every one alive for every step (``bench_scaling.py``'s
spinning robots: physics, lidar, auxiliary beams and the failure check, no controller). Each profile
prints its robot-steps/s as a share of that rate (what the controller, the CNN and the optimiser cost
on top of the world), and with both profiles the hybrid's rate over the lidar baseline's.

Other engineers' jobs may share the cores during a run; the lines say how loaded the machine was
(load average) before and after each part.

    python benchmarks/bench_paper_scale.py [--generations 20] [--cnn RUN/cnn_multitask] [--full-lidar]
    python benchmarks/bench_paper_scale.py --generations 200 --no-hybrid   # the whole lidar run in process
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np
from bench_scaling import throughput  # the script's folder is on the path

from sim2d import BatchSim, Observation, World, load_world
from xfuzzy.bundle import load_bundle
from xfuzzy.control.hybrid import CNNInput
from xfuzzy.control.rollout import InputSource, LidarInput
from xfuzzy.control.train import train_fnn
from xfuzzy.optim.state import GenerationInfo
from xfuzzy.pipeline import PRESETS, FNNStage
from xfuzzy.vision.inference import DistanceEstimator, configure_allocator

DEFAULT_CNN = Path("runs/demo/cnn_multitask")


class Counting:
    """An input source that passes through to ``inner`` and counts robot-steps (running robots per call)."""

    def __init__(self, inner: InputSource) -> None:
        self.inner, self.name, self.robot_steps = inner, inner.name, 0

    def __call__(self, sim: BatchSim, obs: Observation, running: np.ndarray) -> np.ndarray:
        self.robot_steps += int(np.count_nonzero(running))
        return self.inner(sim, obs, running)


@dataclass
class Profile:
    seconds: list[float]  # per evaluated generation (0 = the initial swarm)
    robot_steps: list[int]
    total: float  # the whole train_fnn call, selection and verification included
    cpu: float  # CPU seconds of this process over the call (all threads)
    s_metric: float
    robots: int  # robots per swarm evaluation
    steps: int

    @property
    def train(self) -> float:
        return sum(self.seconds)

    @property
    def rate(self) -> float:
        return sum(self.robot_steps) / self.train

    def extrapolate(self, generations: int) -> tuple[float, float]:
        """Minutes of the whole run of ``generations`` (+ the initial swarm): at the last five
        generations' survival, and at full survival."""
        n = generations + 1 - len(self.robot_steps)
        level = float(np.mean(self.robot_steps[-5:]))
        rest = self.total - self.train  # selection, verification, writing
        at_profile = (sum(self.robot_steps) + n * level) / self.rate + rest
        full = (generations + 1) * self.robots * self.steps / self.rate + rest
        return at_profile / 60, full / 60


def load() -> str:
    return "load average " + "/".join(f"{x:.1f}" for x in os.getloadavg())


def profile(worlds: list[World], source: InputSource, stage: FNNStage, generations: int, seed: int) -> Profile:
    counting = Counting(source)
    marks: list[tuple[float, int]] = []
    cpu0 = time.process_time()
    t0 = time.perf_counter()

    def progress(info: GenerationInfo) -> None:
        marks.append((time.perf_counter() - t0, counting.robot_steps))

    cfg = replace(stage, generations=generations).config(seed)
    with tempfile.TemporaryDirectory() as tmp:
        summary = train_fnn(
            load_world("train"), Path(tmp) / "run", config=cfg, source=counting, seed=seed, progress=progress
        )
    total = time.perf_counter() - t0
    cpu = time.process_time() - cpu0
    times = [0.0] + [m[0] for m in marks]
    steps = [0] + [m[1] for m in marks]
    return Profile(
        seconds=list(np.diff(times)),
        robot_steps=[int(x) for x in np.diff(steps)],
        total=total,
        cpu=cpu,
        s_metric=float(summary["final_s_metric"]),
        robots=stage.particles * (stage.starts + stage.random_starts) * len(worlds),
        steps=stage.steps,
    )


def bare_rate(world: World, robots: int, steps: int = 100, repeats: int = 3) -> float:
    """Robot-steps/s of the bare simulator: ``robots`` robots spinning in place (all alive), best of ``repeats``."""
    return throughput(world, robots, steps, None, repeats)


def report(name: str, p: Profile, full_generations: int, bare: float) -> None:
    survival = [s / (p.robots * p.steps) for s in p.robot_steps]
    at_profile, full = p.extrapolate(full_generations)
    print(
        f"{name}: {len(p.robot_steps) - 1} generations in {p.total:.1f} s ({p.train:.1f} s training, "
        f"{p.total - p.train:.1f} s selection and verification; {p.cpu:.1f} s of CPU), {p.rate:,.0f} robot-steps/s, "
        f"final s-metric {p.s_metric:.4f}"
    )
    print("  survival profile (robot-steps / full survival) per generation: " + " ".join(f"{s:.2f}" for s in survival))
    print(
        f"  {full_generations} generations extrapolated: {at_profile:.1f} min at the last five generations' survival, "
        f"{full:.1f} min at full survival (an upper bound)"
    )
    print(f"  ratio to the bare simulator at {p.robots} robots ({bare:,.0f} robot-steps/s): {p.rate / bare:.3f}")


def run_cli(stage: FNNStage, robots: int, seed: int) -> None:
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / "lidar"
        cmd = [sys.executable, "-m", "xfuzzy.cli", "train-fnn", "--quiet", "--seed", str(seed), "--out", str(out)]
        cmd += ["--particles", str(stage.particles), "--generations", str(stage.generations)]
        cmd += ["--steps", str(stage.steps), "--starts", str(stage.starts), "--verify-steps", str(stage.verify_steps)]
        cmd += ["--random-starts", str(robots // stage.particles - stage.starts)]
        print("xfuzzy train-fnn at the paper preset, end to end: " + " ".join(cmd[3:]) + f" ({load()})")
        cpu0 = resource.getrusage(resource.RUSAGE_CHILDREN)
        t0 = time.perf_counter()
        subprocess.run(cmd, check=True)
        wall = time.perf_counter() - t0
        cpu1 = resource.getrusage(resource.RUSAGE_CHILDREN)
        summary = json.loads((out / "training.json").read_text())
    cpu = (cpu1.ru_utime - cpu0.ru_utime) + (cpu1.ru_stime - cpu0.ru_stime)
    print(
        f"  {wall / 60:.2f} min wall ({summary['train_seconds'] / 60:.2f} min training), {cpu / 60:.2f} min of CPU "
        f"(the wall time on a core of its own, roughly), final s-metric {summary['final_s_metric']:.4f}, "
        f"archive {summary['archive_size']} ({load()}; target <= 5 min)"
    )


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--generations", type=int, default=20, help="generations trained and profiled (default 20)")
    ap.add_argument("--cnn", type=Path, help=f"the hybrid's CNN bundle (default {DEFAULT_CNN} where it exists)")
    ap.add_argument("--no-lidar", action="store_true", help="skip the lidar profile")
    ap.add_argument("--no-hybrid", action="store_true", help="skip the hybrid profile")
    ap.add_argument("--full-lidar", action="store_true", help="also run xfuzzy train-fnn at the whole paper budget")
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args()
    configure_allocator()
    paper = PRESETS["paper"]
    full = paper.baseline.generations
    worlds = [load_world(w) for w in paper.train_worlds]
    robots = paper.baseline.particles * (paper.baseline.starts + paper.baseline.random_starts) * len(worlds)
    print(
        f"paper preset: {paper.baseline.particles} particles x {full} generations x {paper.baseline.steps} steps, "
        f"{paper.baseline.starts} + {paper.baseline.random_starts} random starts in each of "
        f"{', '.join(paper.train_worlds)} "
        f"({robots} robots); profiling {args.generations} generations"
    )
    world = load_world("train")
    throughput(world, 2, 2, None)  # compile the caster, warm the caches
    bare = bare_rate(world, robots)
    print(f"[baseline] bare simulator, {robots} robots spinning in place: {bare:,.0f} robot-steps/s ({load()})")
    profiles: dict[str, Profile] = {}
    if not args.no_lidar:
        print(f"[lidar] {load()}")
        profiles["lidar"] = profile(worlds, LidarInput(), paper.baseline, args.generations, args.seed)
    if not args.no_hybrid:
        cnn = args.cnn or (DEFAULT_CNN if DEFAULT_CNN.is_dir() else None)
        if cnn is None:
            print(f"hybrid: skipped (no --cnn, and no {DEFAULT_CNN})")
        else:
            net = load_bundle(cnn, kind="cnn")
            source = CNNInput(DistanceEstimator(net, threads="auto"), name=f"cnn-{net.cfg.kind}")
            print(f"[hybrid, CNN {cnn}] {load()}")
            profiles["hybrid"] = profile(worlds, source, paper.hybrid, args.generations, args.seed)
    bare = max(bare, bare_rate(world, robots))  # again after the profiles: a burst of load hits one side less
    print(f"[baseline again] best bare simulator rate {bare:,.0f} robot-steps/s ({load()})")
    for key, name in (("lidar", "lidar baseline"), ("hybrid", "hybrid from scratch")):
        if key in profiles:
            report(name, profiles[key], full, bare)
    if len(profiles) == 2:
        print(f"ratio hybrid / lidar robot-steps/s: {profiles['hybrid'].rate / profiles['lidar'].rate:.3f}")
    print(f"[done] {load()}")
    if args.full_lidar:
        run_cli(paper.baseline, robots, args.seed)


if __name__ == "__main__":
    main()
