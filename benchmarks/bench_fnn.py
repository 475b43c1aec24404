"""The lidar wall-following problem: MO-VBPSO vs pymoo NSGA-II and MOPSO-CD, and rollout throughput.

1. Optimisers at the same number of episode evaluations (particles x (generations + 1)), median
   over seeds, by the hypervolume of the final non-dominated set in the fixed unit normalisation
   (``xfuzzy.optim.indicators``). Prints each algorithm's median and the ratio MO-VBPSO / NSGA-II
   (target >= 1.0).
2. Rollout throughput of a swarm of 50 lidar controllers as one batch vs the same controllers one
   robot at a time (robot-steps per second and their ratio).

    python benchmarks/bench_fnn.py [--seeds 5] [--particles 20] [--generations 10] [--steps 500]
"""

from __future__ import annotations

import argparse
import time

import numpy as np
from pymoo.algorithms.moo.mopso_cd import MOPSO_CD
from pymoo.algorithms.moo.nsga2 import NSGA2
from pymoo.core.problem import Problem
from pymoo.optimize import minimize

from sim2d import load_world
from xfuzzy.control.rollout import RolloutConfig, WallFollowProblem, rollout
from xfuzzy.control.train import UNIT_NORMALIZATION
from xfuzzy.fuzzy import ParticleBounds
from xfuzzy.fuzzy.tsk import TSK
from xfuzzy.optim import MOVBPSO, PSOConfig
from xfuzzy.optim.archive import Archive
from xfuzzy.optim.indicators import s_metric


class _PymooWallFollow(Problem):
    def __init__(self, fn: WallFollowProblem, lower: np.ndarray, upper: np.ndarray) -> None:
        super().__init__(n_var=len(lower), n_obj=3, xl=lower, xu=upper)
        self.fn = fn

    def _evaluate(self, x, out, *args, **kwargs):  # type: ignore[no-untyped-def]
        out["F"] = -self.fn(x)  # pymoo minimises


def front_hv(objectives: np.ndarray) -> float:
    archive = Archive(capacity=10_000, n_dimensions=1, n_objectives=3)
    archive.insert(np.zeros((len(objectives), 1)), objectives)
    return s_metric(archive.objectives, UNIT_NORMALIZATION)


def compare(args: argparse.Namespace) -> None:
    world = load_world("train")
    lower, upper = ParticleBounds().arrays()
    rcfg = RolloutConfig(max_steps=args.steps, n_starts=args.starts)
    evals = args.particles * (args.generations + 1)
    results: dict[str, list[float]] = {"MO-VBPSO": [], "NSGA-II": [], "MOPSO-CD": []}
    for seed in range(args.seeds):
        fn = WallFollowProblem(world, config=rcfg)
        cfg = PSOConfig(n_particles=args.particles, n_generations=args.generations)
        res = MOVBPSO(fn, lower, upper, cfg, seed=seed, normalization=UNIT_NORMALIZATION).run()
        results["MO-VBPSO"].append(front_hv(res.archive.objectives))
        for name, algo in [
            ("NSGA-II", NSGA2(pop_size=args.particles)),
            ("MOPSO-CD", MOPSO_CD(pop_size=args.particles, archive_size=100)),
        ]:
            problem = _PymooWallFollow(WallFollowProblem(world, config=rcfg), lower, upper)
            out = minimize(problem, algo, ("n_eval", evals), seed=seed, verbose=False)
            results[name].append(front_hv(-np.atleast_2d(out.F)))
        print(f"  seed {seed}: " + ", ".join(f"{k} {v[-1]:.4f}" for k, v in results.items()), flush=True)
    med = {k: float(np.median(v)) for k, v in results.items()}
    print(
        f"wall following, {evals} episode evaluations each ({args.particles} x {args.generations + 1}), "
        f"{args.steps} steps x {args.starts} starts, median of {args.seeds} seeds:"
    )
    for k, v in med.items():
        print(f"  {k:9s} hypervolume {v:.4f}")
    print(f"  ratio MO-VBPSO / NSGA-II  = {med['MO-VBPSO'] / med['NSGA-II']:.3f}  (target >= 1.0)")
    print(f"  ratio MO-VBPSO / MOPSO-CD = {med['MO-VBPSO'] / med['MOPSO-CD']:.3f}")


def throughput(args: argparse.Namespace) -> None:
    world = load_world("train")
    # controllers from a short training run, so that robots survive and the timing covers full steps
    fn = WallFollowProblem(world, config=RolloutConfig(max_steps=300, n_starts=1))
    lower, upper = ParticleBounds().arrays()
    res = MOVBPSO(fn, lower, upper, PSOConfig(n_particles=50, n_generations=5), seed=0).run()
    swarm = TSK.from_particles(res.positions)
    cfg = RolloutConfig(max_steps=args.steps, n_starts=1)
    t0 = time.perf_counter()
    together = rollout(swarm, world, config=cfg)
    t_batch = time.perf_counter() - t0
    steps = int(together.steps.sum())
    k = 10  # one at a time for a sample of the swarm, then scaled
    t0 = time.perf_counter()
    alone_steps = 0
    for i in range(k):
        alone_steps += int(rollout(swarm.controller(i), world, config=cfg).steps.sum())
    t_alone = time.perf_counter() - t0
    rb, ra = steps / t_batch, alone_steps / t_alone
    print(f"rollout of a swarm of 50 lidar controllers, {args.steps} steps ({steps} robot-steps survived):")
    print(f"  one batch        : {rb:9.0f} robot-steps/s")
    print(f"  one at a time    : {ra:9.0f} robot-steps/s  ({k} controllers)")
    print(f"  ratio            : {rb / ra:9.1f}x")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=5)
    ap.add_argument("--particles", type=int, default=20)
    ap.add_argument("--generations", type=int, default=10)
    ap.add_argument("--steps", type=int, default=500)
    ap.add_argument("--starts", type=int, default=2)
    ap.add_argument("--only", choices=["compare", "throughput"])
    args = ap.parse_args()
    if args.only != "throughput":
        compare(args)
    if args.only != "compare":
        throughput(args)


if __name__ == "__main__":
    main()
