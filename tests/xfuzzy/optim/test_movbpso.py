"""MO-VBPSO: convergence on ZDT1/DTLZ2 by hypervolume, update rules, determinism and resume."""

import math
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from pymoo.problems import get_problem

from xfuzzy.optim import GenerationInfo, PSOConfig, PSOResult, negated
from xfuzzy.optim.indicators import Normalization, s_metric
from xfuzzy.optim.movbpso import MOVBPSO, ObjectiveFn, reflect, vibration_amplitude, vibration_perturbation

# phi = 4.6 gives chi = 0.469: on ZDT1/DTLZ2 this converges far faster than Clerc's phi = 4.1
# (chi = 0.7298, the lab default), which needs many more generations on these problems.
BENCHMARK = PSOConfig(phi1=2.3, phi2=2.3)


def pymoo_objectives(name: str, **kwargs: int) -> tuple[ObjectiveFn, np.ndarray, np.ndarray, Normalization, float]:
    """A pymoo benchmark as (maximised objective function, bounds, normalisation, true front HV)."""
    problem = get_problem(name, **kwargs)
    n_obj = problem.n_obj
    norm = Normalization.of_minimization(lower=np.zeros(n_obj), upper=np.ones(n_obj))
    true_hv = s_metric(-problem.pareto_front(), norm)
    fn = negated(lambda x: problem.evaluate(x, return_values_of=["F"]))
    return fn, problem.xl, problem.xu, norm, true_hv


def sphere_pair(x: np.ndarray) -> np.ndarray:
    """Two maximised objectives (P, 2): be near 0.2 and near 0.8 in every dimension."""
    return np.column_stack([-((x - 0.2) ** 2).sum(axis=1), -((x - 0.8) ** 2).sum(axis=1)])


SMALL = PSOConfig(n_particles=12, n_generations=15, archive_capacity=20)
SMALL_NORM = Normalization(lower=(-4.0, -4.0), upper=(0.0, 0.0))


def small_run(seed: int = 0, config: PSOConfig = SMALL, **run_kwargs: Any) -> PSOResult:
    pso = MOVBPSO(sphere_pair, np.full(4, -1.0), np.full(4, 2.0), config, seed=seed, normalization=SMALL_NORM)
    return pso.run(**run_kwargs)


def assert_same_result(a: PSOResult, b: PSOResult) -> None:
    np.testing.assert_array_equal(a.archive.positions, b.archive.positions)
    np.testing.assert_array_equal(a.archive.objectives, b.archive.objectives)
    for name in ("s_metric", "archive_size", "best_objectives", "best_fitness", "n_evaluations"):
        assert np.array_equal(getattr(a.history, name), getattr(b.history, name)), name
    np.testing.assert_array_equal(a.positions, b.positions)
    np.testing.assert_array_equal(a.best_position, b.best_position)


# ------------------------------------------------------------------------------- convergence


def test_zdt1_reaches_the_true_fronts_hypervolume() -> None:
    fn, lower, upper, norm, true_hv = pymoo_objectives("zdt1")  # 30 variables
    config = replace(BENCHMARK, n_generations=300)  # 15,050 evaluations
    result = MOVBPSO(fn, lower, upper, config, seed=0, normalization=norm).run()
    ratio = result.history.s_metric[-1] / true_hv
    assert ratio >= 0.9, ratio  # measured: 0.961
    assert result.history.s_metric[-1] == pytest.approx(s_metric(result.archive.objectives, norm))


def test_dtlz2_reaches_the_true_fronts_hypervolume() -> None:
    fn, lower, upper, norm, true_hv = pymoo_objectives("dtlz2", n_var=12, n_obj=3)
    config = replace(BENCHMARK, n_generations=200)  # 10,050 evaluations
    result = MOVBPSO(fn, lower, upper, config, seed=0, normalization=norm).run()
    ratio = result.history.s_metric[-1] / true_hv
    assert ratio >= 0.85, ratio  # measured: 0.935
    assert len(result.archive) == config.archive_capacity


def test_single_objective_mode_finds_the_minimum_of_a_shifted_sphere() -> None:
    optimum = np.array([1.0, -2.0, 0.5, 3.0, -0.7])
    config = PSOConfig(n_particles=30, n_generations=300, mode="single")  # the lab defaults
    pso = MOVBPSO(
        negated(lambda x: ((x - optimum) ** 2).sum(axis=1)), np.full(5, -5.0), np.full(5, 5.0), config, seed=3
    )
    result = pso.run()
    np.testing.assert_allclose(result.best_position, optimum, atol=1e-3)
    assert result.best_fitness == pytest.approx(0.0, abs=1e-6)
    # the one-objective archive holds the best point found
    np.testing.assert_array_equal(result.archive.positions, result.best_position[None, :])
    assert np.all(np.diff(result.history.best_fitness) >= 0)


def test_single_objective_mode_uses_the_given_scalar_fitness() -> None:
    config = PSOConfig(n_particles=20, n_generations=200, mode="single")
    weights = np.array([1.0, 0.0])  # only the first objective counts: converge to 0.2
    pso = MOVBPSO(sphere_pair, np.full(3, -1.0), np.full(3, 2.0), config, seed=1, scalarize=lambda f: f @ weights)
    np.testing.assert_allclose(pso.run().best_position, 0.2, atol=1e-3)


# ------------------------------------------------------------------------------- update rules


def test_constriction_factor_of_the_defaults() -> None:
    config = PSOConfig()
    assert config.phi == pytest.approx(4.1)
    assert config.chi == pytest.approx(0.729843788, abs=1e-9)  # Clerc and Kennedy 2002
    phi = config.phi
    assert config.chi == pytest.approx(2.0 / abs(2.0 - phi - math.sqrt(phi**2 - 4.0 * phi)))


def test_vibration_amplitude_decays_to_the_floor() -> None:
    n_generations = 50
    amplitude = np.array([vibration_amplitude(t, n_generations) for t in range(4 * n_generations)])
    assert amplitude[0] == 1.0
    assert np.all(np.diff(amplitude) <= 0)
    assert amplitude[n_generations] == pytest.approx(math.exp(-1.0))
    assert amplitude[-1] == 0.1
    t_floor = n_generations * math.sqrt(math.log(10.0))  # exp(-t^2/T^2) = 0.1
    assert np.all(amplitude[np.arange(amplitude.size) > t_floor] == 0.1)
    assert vibration_amplitude(10, 20, floor=0.5) == pytest.approx(max(math.exp(-0.25), 0.5))


def test_vibration_perturbation_spans_the_scaled_spread() -> None:
    spread = np.array([1.0, 4.0])
    r = vibration_perturbation(np.array([[0.0, 1.0], [1.0, 0.5]]), spread, amplitude=0.5, scale=0.8)
    np.testing.assert_allclose(r, [[-0.4, 1.6], [0.4, 0.0]])
    u = np.random.default_rng(0).random((10_000, 2))
    r = vibration_perturbation(u, spread, amplitude=0.3)
    assert np.all(np.abs(r) <= 0.3 * 0.8 * spread)
    assert np.all(np.abs(r.mean(axis=0)) <= 0.01 * spread)


def test_vibration_in_a_run_follows_swarm_spread_and_decay() -> None:
    # p = g = 1: the velocity before the clamp is exactly r, so |v| <= amplitude * 0.8 * spread
    config = replace(SMALL, n_particles=40, vibration_probability=1.0, vibration_weight=1.0, velocity_clamp=10.0)
    previous: list[np.ndarray] = []
    ratios: list[float] = []

    def check(info: GenerationInfo) -> None:
        if previous:
            spread = previous[-1].max(axis=0) - previous[-1].min(axis=0)  # (D,)
            bound = vibration_amplitude(info.generation, config.n_generations) * config.vibration_scale * spread
            assert np.all(np.abs(info.velocities) <= bound + 1e-12)
            ratios.append(float(np.max(np.abs(info.velocities) / bound)))
        previous.append(info.positions)

    small_run(config=config, callback=check)
    assert len(ratios) == config.n_generations
    assert min(ratios) > 0.9  # the bound is reached: u spans [0, 1] over 40 x 4 draws


def test_reflect_puts_components_on_the_bound_and_reverses_them() -> None:
    x, v = reflect(np.array([[2.5, -1.5, 0.0]]), np.array([[1.0, -2.0, 0.3]]), np.full(3, -1.0), np.full(3, 2.0))
    np.testing.assert_array_equal(x, [[2.0, -1.0, 0.0]])
    np.testing.assert_array_equal(v, [[-1.0, 2.0, 0.3]])


def test_bounds_and_velocity_clamp_hold_at_every_generation() -> None:
    lower, upper = np.array([-1.0, 0.0, 5.0]), np.array([1.0, 0.5, 9.0])
    config = PSOConfig(n_particles=30, n_generations=40, initial_velocity=0.5)
    # optima outside the box: particles keep hitting the bounds
    fn = negated(lambda x: np.column_stack([((x - 10.0) ** 2).sum(1), ((x + 10.0) ** 2).sum(1)]))
    max_velocity = config.velocity_clamp * (upper - lower)
    hits = {"lower": 0, "upper": 0}
    previous: list[np.ndarray] = []

    def check(info: GenerationInfo) -> None:
        x, v = info.positions, info.velocities
        assert np.all((x >= lower) & (x <= upper))
        assert np.all(np.abs(v) <= max_velocity)
        if previous:
            # reflection: a component put on a bound moves back inside next, unless its step
            # happened to land exactly on the bound (clamped steps make that common)
            outward = ((x == lower) & (v < 0)) | ((x == upper) & (v > 0))
            np.testing.assert_array_equal((previous[-1] + v)[outward], x[outward])
            hits["lower"] += int(np.sum((x == lower) & (v > 0)))
            hits["upper"] += int(np.sum((x == upper) & (v < 0)))
        previous.append(x)

    MOVBPSO(fn, lower, upper, config, seed=5).run(callback=check)
    assert hits["lower"] > 100 and hits["upper"] > 100


def test_history_has_one_row_per_generation() -> None:
    result = small_run()
    t = SMALL.n_generations
    assert len(result.history) == t + 1
    np.testing.assert_array_equal(result.history.n_evaluations, SMALL.n_particles * np.arange(1, t + 2))
    assert result.history.best_objectives.shape == (t + 1, 2)
    assert np.all(np.diff(result.history.best_objectives, axis=0) >= 0)
    assert result.history.archive_size[-1] == len(result.archive)
    assert result.history.s_metric[-1] > result.history.s_metric[0] > 0
    no_norm = MOVBPSO(sphere_pair, [-1.0], [2.0], SMALL, seed=0).run()
    assert np.all(np.isnan(no_norm.history.s_metric))


def test_initial_positions_seed_the_first_particles() -> None:
    start = np.array([[0.2, 0.2, 0.2, 0.2], [0.8, 0.8, 0.8, 0.8]])
    seen: dict[int, np.ndarray] = {}

    def keep(info: GenerationInfo) -> None:
        seen[info.generation] = info.positions

    pso = MOVBPSO(sphere_pair, np.full(4, -1.0), np.full(4, 2.0), SMALL, seed=0, initial_positions=start)
    pso.run(callback=keep)
    np.testing.assert_array_equal(seen[0][:2], start)
    with pytest.raises(ValueError, match="inside"):
        MOVBPSO(sphere_pair, np.full(4, -1.0), np.full(4, 2.0), SMALL, initial_positions=start + 5.0)
    with pytest.raises(ValueError, match="shape"):
        MOVBPSO(sphere_pair, np.full(4, -1.0), np.full(4, 2.0), SMALL, initial_positions=np.zeros((2, 3)))


# ------------------------------------------------------------------------ determinism, resume


def test_same_seed_same_result_other_seed_differs() -> None:
    assert_same_result(small_run(seed=4), small_run(seed=4))
    other = small_run(seed=5)
    assert not np.array_equal(small_run(seed=4).history.s_metric, other.history.s_metric)


def test_vibration_is_wired_into_the_run() -> None:
    still = small_run(config=replace(SMALL, vibration_probability=0.0))
    assert not np.array_equal(small_run().positions, still.positions)


class Killed(RuntimeError):
    pass


@pytest.mark.parametrize("config", [SMALL, replace(SMALL, mode="single")], ids=["multi", "single"])
@pytest.mark.parametrize("kill_after", [0, 6])
def test_a_killed_and_resumed_run_ends_where_an_uninterrupted_one_does(
    tmp_path: Path, config: PSOConfig, kill_after: int
) -> None:
    uninterrupted = small_run(seed=9, config=config)
    path = tmp_path / "run" / "pso.npz"

    def kill(info: GenerationInfo) -> None:
        if info.generation == kill_after:
            raise Killed

    with pytest.raises(Killed):
        small_run(seed=9, config=config, callback=kill, checkpoint=path)
    assert [p.name for p in path.parent.iterdir()] == ["pso.npz"]  # no temp file left behind
    with np.load(path, allow_pickle=False) as data:  # plain arrays only
        assert all(data[name].dtype != object for name in data.files)

    resumed_generations: list[int] = []
    resumed = small_run(
        seed=9,
        config=config,
        checkpoint=path,
        resume=True,
        callback=lambda i: resumed_generations.append(i.generation),
    )
    assert resumed_generations == list(range(kill_after + 1, config.n_generations + 1))
    assert_same_result(resumed, uninterrupted)


def test_resuming_a_finished_run_returns_its_result(tmp_path: Path) -> None:
    path = tmp_path / "pso.npz"
    finished = small_run(checkpoint=path)
    assert_same_result(small_run(checkpoint=path, resume=True), finished)


def test_a_foreign_checkpoint_is_refused(tmp_path: Path) -> None:
    path = tmp_path / "pso.npz"
    small_run(seed=1, checkpoint=path)
    with pytest.raises(ValueError, match="'seed'"):
        small_run(seed=2, checkpoint=path, resume=True)
    with pytest.raises(ValueError, match="'config'"):
        small_run(seed=1, config=replace(SMALL, n_particles=13), checkpoint=path, resume=True)
    other_dimension = MOVBPSO(sphere_pair, np.full(3, -1.0), np.full(3, 2.0), SMALL, seed=1, normalization=SMALL_NORM)
    with pytest.raises(ValueError, match="'n_dimensions'"):
        other_dimension.run(checkpoint=path, resume=True)
    with pytest.raises(FileNotFoundError):
        small_run(checkpoint=tmp_path / "missing.npz", resume=True)
    with pytest.raises(ValueError, match="checkpoint path"):
        small_run(resume=True)


# ------------------------------------------------------------------------------------- errors


def test_invalid_settings_and_outputs_are_refused() -> None:
    with pytest.raises(ValueError, match="phi1"):
        PSOConfig(phi1=2.0, phi2=2.0)
    with pytest.raises(ValueError, match="mode"):
        PSOConfig(mode="both")  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="vibration_probability"):
        PSOConfig(vibration_probability=1.5)
    with pytest.raises(ValueError, match="upper > lower"):
        MOVBPSO(sphere_pair, [0.0, 1.0], [1.0, 1.0])
    with pytest.raises(ValueError, match="returned shape"):
        MOVBPSO(lambda x: np.zeros((x.shape[0] + 1, 2)), [0.0], [1.0], SMALL).run()
    with pytest.raises(ValueError, match="non-finite"):
        MOVBPSO(lambda x: np.full((x.shape[0], 2), np.nan), [0.0], [1.0], SMALL).run()
