"""MO-VBPSO against pymoo's NSGA-II and MOPSO-CD at the same number of evaluations (ZDT1, DTLZ2).

Every algorithm gets the same evaluation budget (P * (T + 1), default 50 * 201 = 10,050); every
final set is measured by the project's s-metric (xfuzzy.optim.indicators: objectives mapped to
[0, 1] by the ideal (0) and nadir (1) of the true front, reference point 1.1) and divided by the
s-metric of pymoo's ``problem.pareto_front()``. The median over the seeds is printed, with the
ratio of each algorithm's median to NSGA-II's in the same run.

The final sets differ in size: NSGA-II returns its population (P points), the two swarms their
archives (up to ``--archive-capacity``, default 100), and more points cover more hypervolume. Run
with ``--archive-capacity 50`` for equal set sizes.

From the repository root (the project installed, or PYTHONPATH=.):

    .venv/bin/python benchmarks/bench_optimizers_zdt.py            # 5 seeds, about 30 s
    .venv/bin/python benchmarks/bench_optimizers_zdt.py --seeds 2 --generations 50   # quick look
"""

from __future__ import annotations

import argparse
import time
from collections.abc import Callable
from dataclasses import dataclass, replace

import numpy as np
from pymoo.algorithms.moo.mopso_cd import MOPSO_CD
from pymoo.algorithms.moo.nsga2 import NSGA2
from pymoo.core.problem import Problem
from pymoo.optimize import minimize
from pymoo.problems import get_problem

from xfuzzy.optim import MOVBPSO, PSOConfig, negated
from xfuzzy.optim.indicators import Normalization, s_metric


@dataclass(frozen=True)
class Outcome:
    """One run: s-metric ratio to the true front, evaluations used, final set size, seconds."""

    ratio: float
    n_evaluations: int
    n_points: int
    seconds: float


def problems() -> dict[str, Problem]:
    """The benchmark problems, all minimised in pymoo."""
    return {
        "ZDT1 (30 vars)": get_problem("zdt1"),
        "DTLZ2 (12 vars, 3 obj)": get_problem("dtlz2", n_var=12, n_obj=3),
    }


def run_movbpso(problem: Problem, norm: Normalization, config: PSOConfig, seed: int) -> tuple[np.ndarray, int]:
    """MO-VBPSO on the negated problem; returns the archive's minimised objectives and evaluations."""
    fn = negated(lambda x: problem.evaluate(x, return_values_of=["F"]))
    result = MOVBPSO(fn, problem.xl, problem.xu, config, seed=seed, normalization=norm).run()
    return -result.archive.objectives, int(result.history.n_evaluations[-1])


def run_pymoo(problem: Problem, algorithm: object, n_evaluations: int, seed: int) -> tuple[np.ndarray, int]:
    """A pymoo algorithm stopped at the evaluation budget; returns its final minimised set."""
    result = minimize(problem, algorithm, ("n_eval", n_evaluations), seed=seed, verbose=False)
    return np.atleast_2d(result.F), int(result.algorithm.evaluator.n_eval)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, default=5, help="runs per algorithm and problem (default 5)")
    parser.add_argument("--particles", type=int, default=50, help="swarm / population size (default 50)")
    parser.add_argument("--generations", type=int, default=200, help="MO-VBPSO generations T (default 200)")
    parser.add_argument("--archive-capacity", type=int, default=100, help="swarm archives (default 100)")
    args = parser.parse_args()

    default = PSOConfig(
        n_particles=args.particles, n_generations=args.generations, archive_capacity=args.archive_capacity
    )
    tuned = replace(default, phi1=2.3, phi2=2.3)
    budget = default.n_evaluations
    contenders: dict[str, Callable[[Problem, Normalization, int], tuple[np.ndarray, int]]] = {
        "MO-VBPSO (defaults, chi=0.730)": lambda p, n, s: run_movbpso(p, n, default, s),
        "MO-VBPSO (phi1=phi2=2.3, chi=0.469)": lambda p, n, s: run_movbpso(p, n, tuned, s),
        "NSGA-II (pymoo)": lambda p, n, s: run_pymoo(p, NSGA2(pop_size=args.particles), budget, s),
        "MOPSO-CD (pymoo)": lambda p, n, s: run_pymoo(
            p, MOPSO_CD(pop_size=args.particles, archive_size=args.archive_capacity, seed=s), budget, s
        ),
    }
    print(f"budget: {budget} evaluations ({args.particles} x {args.generations + 1}), median of {args.seeds} seeds")
    for name, problem in problems().items():
        norm = Normalization.of_minimization(lower=np.zeros(problem.n_obj), upper=np.ones(problem.n_obj))
        true_hv = s_metric(-problem.pareto_front(), norm)
        print(f"\n{name}: true-front s-metric {true_hv:.4f}")
        medians: dict[str, float] = {}
        for label, run in contenders.items():
            outcomes = []
            for seed in range(args.seeds):
                start = time.perf_counter()
                front, n_eval = run(problem, norm, seed)
                seconds = time.perf_counter() - start
                outcomes.append(Outcome(s_metric(-front, norm) / true_hv, n_eval, len(front), seconds))
            ratios = np.array([o.ratio for o in outcomes])
            medians[label] = float(np.median(ratios))
            print(
                f"  {label:38s} HV ratio median {medians[label]:.4f} (min {ratios.min():.4f}, "
                f"max {ratios.max():.4f})  evals {outcomes[0].n_evaluations}  "
                f"points {int(np.median([o.n_points for o in outcomes]))}  "
                f"{np.median([o.seconds for o in outcomes]):.2f} s/run"
            )
        reference = medians["NSGA-II (pymoo)"]
        for label, value in medians.items():
            print(f"  {label:38s} / NSGA-II = {value / reference:.3f}")


if __name__ == "__main__":
    main()
