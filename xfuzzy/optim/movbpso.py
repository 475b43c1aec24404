"""MO-VBPSO: a multi-objective particle swarm with a decaying "vibration", as we reconstruct it.

The paper names "Multi-Objective Vibration-Based PSO" (its ref. [16]) but gives no equations and no
public text of the method could be found. What follows is **our reading of the method**: a
constriction-factor MOPSO with an external crowding-distance archive, plus the vibration operator of
the authors' lab's group-PSO draft. It knows nothing about robots: it maximises any function that
maps a batch of particles (P, D) to objectives (P, M).

Sign convention: every objective is **maximised**. Wrap a minimisation problem with
:func:`negated` (and give its bounds with :meth:`Normalization.of_minimization`); the archive then
holds the negated objectives.

One generation ``t = 1 .. T`` (``T = config.n_generations``), after an initial evaluation at t = 0:

1. leaders: per particle an archive member drawn by a binary crowding tournament (mode "multi"),
   or the swarm's best personal best (mode "single");
2. constriction update (Clerc and Kennedy 2002), ``r1, r2 ~ U(0, 1)`` per particle and dimension::

       v <- chi * (v + phi1 * r1 * (pbest - x) + phi2 * r2 * (leader - x))
       chi = 2 / |2 - phi - sqrt(phi^2 - 4 phi)|,  phi = phi1 + phi2 > 4

3. vibration, with probability ``p`` per particle (lab draft)::

       v <- (1 - g) * v + g * r
       r = max(exp(-t^2 / T^2), floor) * scale * (2 * u * delta - delta),  u ~ U(0, 1) per dimension

   where ``delta`` is the swarm's spread per dimension (max - min of the positions). Within the
   run the amplitude decays from 1 to exp(-1) ~ 0.37; the floor (0.1) only acts past t = 1.52 T;
4. clamp ``|v| <= velocity_clamp * (upper - lower)`` per dimension; move ``x <- x + v``; a component
   that leaves the box is put on the bound and its velocity negated (reflection);
5. evaluate; personal bests: in mode "multi" the new point replaces pbest if it dominates it, is
   dropped if dominated, otherwise one of the two is kept at random; in mode "single" it replaces
   pbest if its scalar fitness is larger;
6. the new points enter the archive (kept in both modes, for the s-metric history).

All randomness comes from one ``numpy.random.Generator`` made from ``seed``. Checkpoints are one
``.npz`` file (arrays plus a JSON header, never pickle) written atomically after each generation; a
run resumed from generation k ends exactly where an uninterrupted one does.
"""

from __future__ import annotations

import hashlib
import json
import math
import os
from collections.abc import Callable
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any, Literal

import numpy as np
from numpy.typing import ArrayLike, NDArray

from xfuzzy.optim.archive import Archive, dominates
from xfuzzy.optim.indicators import Normalization, s_metric

FloatArray = NDArray[np.float64]
ObjectiveFn = Callable[[FloatArray], ArrayLike]
"""Maps positions (P, D) to maximised objectives (P, M) (or (P,) when M = 1)."""
Scalarize = Callable[[FloatArray], FloatArray]
"""Maps maximised objectives (P, M) to a scalar fitness (P,), larger is better."""

CHECKPOINT_FORMAT = "xfuzzy.optim.movbpso/checkpoint"
CHECKPOINT_VERSION = 1
MODES = ("multi", "single")


def constriction(phi: float) -> float:
    """Clerc's constriction factor ``2 / |2 - phi - sqrt(phi^2 - 4 phi)|`` for ``phi > 4``.

    >>> round(constriction(4.1), 4)
    0.7298
    """
    if phi <= 4.0:
        raise ValueError(f"constriction: phi = phi1 + phi2 must be > 4, got {phi}")
    return 2.0 / abs(2.0 - phi - math.sqrt(phi * phi - 4.0 * phi))


@dataclass(frozen=True)
class PSOConfig:
    """Settings of MO-VBPSO; the defaults follow the lab controller where it gives a value.

    Measured on ZDT1 and DTLZ2 (benchmarks/bench_optimizers_zdt.py, 10,050 evaluations): Clerc's
    phi1 = phi2 = 2.05 (chi = 0.730) keeps the swarm too energetic to converge (HV ratio 0.17 and
    0.72), phi1 = phi2 = 2.3 (chi = 0.469) reaches 0.92 and 0.93; 2.5 (chi = 0.382) collapses early
    on ZDT1.

    >>> config = PSOConfig(n_particles=20)
    >>> round(config.chi, 4), config.n_evaluations
    (0.7298, 4020)
    """

    n_particles: int = 50  # P, swarm size (one simulator episode per particle and generation)
    n_generations: int = 200  # T, update steps after the initial evaluation
    phi1: float = 2.05  # cognitive acceleration (towards pbest)
    phi2: float = 2.05  # social acceleration (towards the leader)
    velocity_clamp: float = 0.5  # |v_d| <= velocity_clamp * (upper_d - lower_d)
    initial_velocity: float = 0.0  # v0 ~ U(-a, a) * range with a = initial_velocity; 0: v0 = 0
    archive_capacity: int = 100  # most non-dominated points kept
    vibration_probability: float = 0.1  # p, chance per particle and generation to vibrate
    vibration_weight: float = 0.5  # g in v <- (1 - g) v + g r (our choice: the draft gives none)
    vibration_floor: float = 0.1  # lowest amplitude factor max(exp(-t^2/T^2), floor)
    vibration_scale: float = 0.8  # r spans scale * [-delta, delta]
    mode: Literal["multi", "single"] = "multi"  # archive leaders, or classic gbest on a scalar fitness

    def __post_init__(self) -> None:
        checks = {
            "n_particles": self.n_particles >= 1,
            "n_generations": self.n_generations >= 0,
            "phi1": self.phi1 >= 0,
            "phi2": self.phi2 >= 0,
            "velocity_clamp": self.velocity_clamp > 0,
            "initial_velocity": self.initial_velocity >= 0,
            "archive_capacity": self.archive_capacity >= 1,
            "vibration_probability": 0 <= self.vibration_probability <= 1,
            "vibration_weight": 0 <= self.vibration_weight <= 1,
            "vibration_floor": 0 <= self.vibration_floor <= 1,
            "vibration_scale": self.vibration_scale >= 0,
            "mode": self.mode in MODES,
        }
        for name, ok in checks.items():
            if not ok:
                raise ValueError(f"PSOConfig.{name}: invalid value {getattr(self, name)!r}")
        if self.phi <= 4:
            raise ValueError(f"PSOConfig: phi1 + phi2 must be > 4 for the constriction factor, got {self.phi}")

    @property
    def phi(self) -> float:
        """Total acceleration phi1 + phi2."""
        return self.phi1 + self.phi2

    @property
    def chi(self) -> float:
        """Constriction factor of phi (about 0.7298 for the defaults)."""
        return constriction(self.phi)

    @property
    def n_evaluations(self) -> int:
        """Objective evaluations of a full run: P * (T + 1)."""
        return self.n_particles * (self.n_generations + 1)


def vibration_amplitude(generation: int, n_generations: int, floor: float = 0.1) -> float:
    """Amplitude factor ``max(exp(-t^2 / T^2), floor)`` of the vibration at generation t.

    Args:
        generation: t, 0 at the initial evaluation.
        n_generations: T, the run's number of generations (>= 1 for any decay).
        floor: the smallest factor, default 0.1.

    >>> vibration_amplitude(0, 100), round(vibration_amplitude(100, 100), 4), vibration_amplitude(300, 100)
    (1.0, 0.3679, 0.1)
    """
    if n_generations <= 0:
        return 1.0
    return max(math.exp(-((generation / n_generations) ** 2)), floor)


def vibration_perturbation(uniform: FloatArray, spread: FloatArray, amplitude: float, scale: float = 0.8) -> FloatArray:
    """The random velocity ``r = amplitude * scale * (2 u delta - delta)`` (P, D), in ±amplitude*scale*delta.

    Args:
        uniform: u ~ U(0, 1), shape (P, D).
        spread: delta, the swarm's spread per dimension, shape (D,).
        amplitude: factor from :func:`vibration_amplitude`.
        scale: default 0.8.

    >>> vibration_perturbation(np.array([[0.0, 0.5, 1.0]]), np.array([1.0, 1.0, 2.0]), 0.5)
    array([[-0.4,  0. ,  0.8]])
    """
    return amplitude * scale * (2.0 * uniform * spread - spread)


def negated(objective_fn: ObjectiveFn) -> ObjectiveFn:
    """Turn a minimisation objective function into the maximised one this module expects.

    >>> negated(lambda x: x.sum(axis=1, keepdims=True))(np.ones((2, 3)))
    array([[-3.],
           [-3.]])
    """

    def maximised(positions: FloatArray) -> FloatArray:
        return -np.asarray(objective_fn(positions), dtype=float)

    return maximised


def normalized_sum(normalization: Normalization | None) -> Scalarize:
    """Default scalar fitness: the sum of the objectives mapped to [0, 1] (raw sum without bounds)."""

    def fitness(objectives: FloatArray) -> FloatArray:
        f = objectives if normalization is None else normalization.normalize(objectives)
        return np.asarray(f, dtype=float).sum(axis=1)

    return fitness


@dataclass
class History:
    """Per-generation record, one row per generation 0..t (generation 0 is the initial swarm).

    Attributes:
        s_metric: hypervolume of the archive under the run's normalisation (NaN without one), (G,).
        archive_size: archive members, (G,).
        best_objectives: best value of each objective found so far, (G, M).
        best_fitness: best scalar fitness found so far, (G,).
        n_evaluations: objective evaluations so far, (G,).
    """

    s_metric: FloatArray
    archive_size: NDArray[np.int64]
    best_objectives: FloatArray
    best_fitness: FloatArray
    n_evaluations: NDArray[np.int64]

    @classmethod
    def empty(cls, n_objectives: int) -> History:
        """A history with no generation yet."""
        return cls(
            s_metric=np.empty(0),
            archive_size=np.empty(0, dtype=np.int64),
            best_objectives=np.empty((0, n_objectives)),
            best_fitness=np.empty(0),
            n_evaluations=np.empty(0, dtype=np.int64),
        )

    def __len__(self) -> int:
        return int(self.s_metric.shape[0])

    def append(
        self,
        s_metric: float,
        archive_size: int,
        best_objectives: FloatArray,
        best_fitness: float,
        n_evaluations: int,
    ) -> None:
        """Add the row of one generation."""
        self.s_metric = np.append(self.s_metric, s_metric)
        self.archive_size = np.append(self.archive_size, np.int64(archive_size))
        self.best_objectives = np.vstack([self.best_objectives, best_objectives[None, :]])
        self.best_fitness = np.append(self.best_fitness, best_fitness)
        self.n_evaluations = np.append(self.n_evaluations, np.int64(n_evaluations))

    def copy(self) -> History:
        """An independent copy."""
        return History(**{name: value.copy() for name, value in asdict(self).items()})


@dataclass
class SwarmState:
    """Everything that evolves during a run (the generator's state aside)."""

    generation: int
    positions: FloatArray  # (P, D)
    velocities: FloatArray  # (P, D)
    objectives: FloatArray  # (P, M)
    pbest_positions: FloatArray  # (P, D)
    pbest_objectives: FloatArray  # (P, M)
    pbest_fitness: FloatArray  # (P,)
    archive: Archive
    history: History
    n_evaluations: int = 0


@dataclass(frozen=True)
class GenerationInfo:
    """What a callback sees after each generation (copies: changing them changes nothing)."""

    generation: int
    positions: FloatArray  # (P, D)
    velocities: FloatArray  # (P, D)
    objectives: FloatArray  # (P, M)
    archive: Archive
    history: History


@dataclass(frozen=True)
class PSOResult:
    """Outcome of a run.

    Attributes:
        archive: the final non-dominated set (positions (K, D), maximised objectives (K, M)).
        history: per-generation record (generations 0..T).
        best_position: mode "single": the global best; mode "multi": the archive member with the
            largest scalar fitness. Shape (D,).
        best_fitness: its scalar fitness.
        positions: the final swarm (P, D).
        pbest_positions, pbest_objectives: each particle's personal best (P, D) and its objectives (P, M).
    """

    archive: Archive
    history: History
    best_position: FloatArray
    best_fitness: float
    positions: FloatArray = field(repr=False)
    pbest_positions: FloatArray | None = field(default=None, repr=False)
    pbest_objectives: FloatArray | None = field(default=None, repr=False)


class MOVBPSO:
    """Multi-objective vibration-based PSO (our reconstruction), maximising every objective.

    Args:
        objective_fn: maps positions (P, D) to maximised objectives (P, M); called once per
            generation with the whole swarm; must be deterministic for resumed runs to match.
        lower: lower bound of each dimension, (D,).
        upper: upper bound of each dimension, (D,), ``upper > lower``.
        config: settings, default ``PSOConfig()``.
        seed: seed of the run's one ``numpy.random.Generator``, default None (fresh entropy).
        normalization: fixed objective bounds for the s-metric history (and the default scalar
            fitness), default None (s-metric recorded as NaN).
        scalarize: scalar fitness (P, M) -> (P,) for mode "single" and for ``best_fitness``;
            default the sum of the normalised objectives.
        initial_positions: positions (K, D), K <= P, inside the bounds, given to the first K
            particles (e.g. a pretrained controller); default None (all uniform).

    >>> def two_targets(x):  # (P, 1) -> (P, 2): be near 0 and near 1
    ...     return np.hstack([-(x**2), -((x - 1.0) ** 2)])
    >>> config = PSOConfig(n_particles=10, n_generations=20)
    >>> result = MOVBPSO(two_targets, lower=[-2.0], upper=[2.0], config=config, seed=1).run()
    >>> int(result.history.n_evaluations[-1]), len(result.history)
    (210, 21)
    >>> bool(np.all(np.abs(result.archive.positions - 0.5) <= 0.6))
    True
    """

    def __init__(
        self,
        objective_fn: ObjectiveFn,
        lower: ArrayLike,
        upper: ArrayLike,
        config: PSOConfig | None = None,
        seed: int | None = None,
        normalization: Normalization | None = None,
        *,
        scalarize: Scalarize | None = None,
        initial_positions: ArrayLike | None = None,
    ):
        self.objective_fn = objective_fn
        self.lower = np.asarray(lower, dtype=float).ravel()  # (D,)
        self.upper = np.asarray(upper, dtype=float).ravel()  # (D,)
        if self.lower.shape != self.upper.shape or self.lower.size == 0:
            raise ValueError(
                "MOVBPSO: lower and upper need the same length >= 1, "
                f"got shapes {self.lower.shape} and {self.upper.shape}"
            )
        if not (
            np.all(np.isfinite(self.lower)) and np.all(np.isfinite(self.upper)) and np.all(self.upper > self.lower)
        ):
            raise ValueError("MOVBPSO: bounds must be finite with upper > lower in every dimension")
        self.config = PSOConfig() if config is None else config
        if seed is not None and (isinstance(seed, bool) or not isinstance(seed, int | np.integer)):
            raise ValueError(f"MOVBPSO: seed must be an int or None, got {seed!r}")
        self.seed = None if seed is None else int(seed)
        self.normalization = normalization
        self.scalarize = normalized_sum(normalization) if scalarize is None else scalarize
        self.initial_positions = self._check_initial_positions(initial_positions)

    @property
    def n_dimensions(self) -> int:
        """Number D of decision variables."""
        return int(self.lower.size)

    @property
    def max_velocity(self) -> FloatArray:
        """Velocity clamp per dimension (D,)."""
        return self.config.velocity_clamp * (self.upper - self.lower)

    def _check_initial_positions(self, initial_positions: ArrayLike | None) -> FloatArray | None:
        if initial_positions is None:
            return None
        x0 = np.asarray(initial_positions, dtype=float)
        x0 = x0.reshape(1, -1) if x0.ndim == 1 else x0
        if x0.ndim != 2 or x0.shape[1] != self.n_dimensions or x0.shape[0] > self.config.n_particles:
            raise ValueError(
                f"MOVBPSO: initial_positions must have shape (K, {self.n_dimensions}) with "
                f"K <= n_particles = {self.config.n_particles}, got {x0.shape}"
            )
        if np.any(x0 < self.lower) or np.any(x0 > self.upper) or not np.all(np.isfinite(x0)):
            raise ValueError("MOVBPSO: initial_positions must lie inside [lower, upper]")
        return x0.copy()

    # ----------------------------------------------------------------------------------- the run

    def run(
        self,
        callback: Callable[[GenerationInfo], object] | None = None,
        checkpoint: str | os.PathLike[str] | None = None,
        resume: bool = False,
    ) -> PSOResult:
        """Run all generations and return the archive and history.

        Args:
            callback: called after every generation (0..T), after the checkpoint is written, with a
                :class:`GenerationInfo`; an exception from it stops the run (the checkpoint stays).
            checkpoint: path of the ``.npz`` checkpoint, rewritten atomically after each
                generation; default None (no checkpoint).
            resume: continue from ``checkpoint`` (which must exist and come from the same config,
                seed, bounds, normalisation and initial positions) instead of starting afresh.
        """
        if resume and checkpoint is None:
            raise ValueError("MOVBPSO.run: resume=True needs a checkpoint path")
        rng = np.random.default_rng(self.seed)
        if resume:
            assert checkpoint is not None
            state = self._load_checkpoint(Path(checkpoint), rng)
        else:
            state = self._initialise(rng)
            self._finish_generation(state, rng, callback, checkpoint)
        while state.generation < self.config.n_generations:
            self._step(state, rng)
            self._finish_generation(state, rng, callback, checkpoint)
        return self._result(state)

    def _finish_generation(
        self,
        state: SwarmState,
        rng: np.random.Generator,
        callback: Callable[[GenerationInfo], object] | None,
        checkpoint: str | os.PathLike[str] | None,
    ) -> None:
        self._record(state)
        if checkpoint is not None:
            self._save_checkpoint(Path(checkpoint), state, rng)
        if callback is not None:
            callback(
                GenerationInfo(
                    generation=state.generation,
                    positions=state.positions.copy(),
                    velocities=state.velocities.copy(),
                    objectives=state.objectives.copy(),
                    archive=state.archive.copy(),
                    history=state.history.copy(),
                )
            )

    def _evaluate(self, positions: FloatArray, n_objectives: int | None) -> FloatArray:
        f = np.asarray(self.objective_fn(positions.copy()), dtype=float)
        f = f.reshape(-1, 1) if f.ndim == 1 else f
        n_particles = positions.shape[0]
        if f.ndim != 2 or f.shape[0] != n_particles or (n_objectives is not None and f.shape[1] != n_objectives):
            expected = f"({n_particles}, {'M' if n_objectives is None else n_objectives})"
            raise ValueError(f"MOVBPSO: objective_fn returned shape {f.shape}, expected {expected}")
        if not np.all(np.isfinite(f)):
            raise ValueError("MOVBPSO: objective_fn returned non-finite objectives")
        return f

    def _fitness(self, objectives: FloatArray) -> FloatArray:
        fitness = np.asarray(self.scalarize(objectives), dtype=float).ravel()  # (P,)
        if fitness.shape != (objectives.shape[0],):
            raise ValueError(f"MOVBPSO: scalarize returned shape {fitness.shape}, expected ({objectives.shape[0]},)")
        return fitness

    def _initialise(self, rng: np.random.Generator) -> SwarmState:
        n, d = self.config.n_particles, self.n_dimensions
        span = self.upper - self.lower  # (D,)
        positions = self.lower + rng.random((n, d)) * span  # (P, D)
        if self.initial_positions is not None:
            positions[: self.initial_positions.shape[0]] = self.initial_positions
        velocities = np.zeros((n, d))  # (P, D)
        if self.config.initial_velocity > 0:
            velocities = self.config.initial_velocity * span * (2.0 * rng.random((n, d)) - 1.0)
            velocities = np.clip(velocities, -self.max_velocity, self.max_velocity)
        objectives = self._evaluate(positions, None)  # (P, M)
        archive = Archive(self.config.archive_capacity, d, objectives.shape[1])
        archive.insert(positions, objectives)
        return SwarmState(
            generation=0,
            positions=positions,
            velocities=velocities,
            objectives=objectives,
            pbest_positions=positions.copy(),
            pbest_objectives=objectives.copy(),
            pbest_fitness=self._fitness(objectives),
            archive=archive,
            history=History.empty(objectives.shape[1]),
            n_evaluations=n,
        )

    def _leaders(self, state: SwarmState, rng: np.random.Generator) -> FloatArray:
        if self.config.mode == "single":
            best = int(np.argmax(state.pbest_fitness))
            return np.broadcast_to(state.pbest_positions[best], state.positions.shape)
        return state.archive.leaders(rng, self.config.n_particles)

    def _step(self, state: SwarmState, rng: np.random.Generator) -> None:
        cfg = self.config
        t = state.generation + 1
        x, v = state.positions, state.velocities  # (P, D)
        leaders = self._leaders(state, rng)  # (P, D)
        r1 = rng.random(x.shape)  # (P, D)
        r2 = rng.random(x.shape)  # (P, D)
        v = cfg.chi * (v + cfg.phi1 * r1 * (state.pbest_positions - x) + cfg.phi2 * r2 * (leaders - x))
        v = self._vibrate(v, x, t, rng)
        v = np.clip(v, -self.max_velocity, self.max_velocity)
        x, v = reflect(x + v, v, self.lower, self.upper)
        objectives = self._evaluate(x, state.archive.n_objectives)  # (P, M)
        self._update_personal_bests(state, x, objectives, rng)
        state.archive.insert(x, objectives)
        state.positions, state.velocities, state.objectives = x, v, objectives
        state.generation = t
        state.n_evaluations += cfg.n_particles

    def _vibrate(self, velocities: FloatArray, positions: FloatArray, t: int, rng: np.random.Generator) -> FloatArray:
        cfg = self.config
        vibrating = rng.random((positions.shape[0],)) < cfg.vibration_probability  # (P,)
        uniform = rng.random(positions.shape)  # (P, D), drawn always so the stream does not depend on p
        spread = positions.max(axis=0) - positions.min(axis=0)  # (D,)
        amplitude = vibration_amplitude(t, cfg.n_generations, cfg.vibration_floor)
        r = vibration_perturbation(uniform, spread, amplitude, cfg.vibration_scale)  # (P, D)
        g = cfg.vibration_weight
        return np.where(vibrating[:, None], (1.0 - g) * velocities + g * r, velocities)

    def _update_personal_bests(
        self, state: SwarmState, positions: FloatArray, objectives: FloatArray, rng: np.random.Generator
    ) -> None:
        fitness = self._fitness(objectives)  # (P,)
        if self.config.mode == "single":
            replace = fitness > state.pbest_fitness
        else:
            coin = rng.random((positions.shape[0],)) < 0.5  # (P,)
            new_wins = dominates(objectives, state.pbest_objectives)
            old_wins = dominates(state.pbest_objectives, objectives)
            replace = new_wins | (~old_wins & coin)
        state.pbest_positions = np.where(replace[:, None], positions, state.pbest_positions)
        state.pbest_objectives = np.where(replace[:, None], objectives, state.pbest_objectives)
        state.pbest_fitness = np.where(replace, fitness, state.pbest_fitness)

    def _record(self, state: SwarmState) -> None:
        history = state.history
        best = state.objectives.max(axis=0)  # (M,)
        best_fit = float(self._fitness(state.objectives).max())
        if len(history) > 0:
            best = np.maximum(best, history.best_objectives[-1])
            best_fit = max(best_fit, float(history.best_fitness[-1]))
        hv = math.nan if self.normalization is None else s_metric(state.archive.objectives, self.normalization)
        history.append(hv, len(state.archive), best, best_fit, state.n_evaluations)

    def _result(self, state: SwarmState) -> PSOResult:
        if self.config.mode == "single":
            index = int(np.argmax(state.pbest_fitness))
            best_position, best_fitness = state.pbest_positions[index], float(state.pbest_fitness[index])
        else:
            fitness = self._fitness(state.archive.objectives)
            index = int(np.argmax(fitness))
            best_position, best_fitness = state.archive.positions[index], float(fitness[index])
        return PSOResult(
            archive=state.archive,
            history=state.history,
            best_position=best_position.copy(),
            best_fitness=best_fitness,
            positions=state.positions.copy(),
            pbest_positions=state.pbest_positions.copy(),
            pbest_objectives=state.pbest_objectives.copy(),
        )

    # ----------------------------------------------------------------------------- checkpoints

    def _identity(self) -> dict[str, Any]:
        """What a checkpoint must share with this optimiser to be resumed by it."""
        norm = self.normalization
        x0 = self.initial_positions
        return {
            "config": asdict(self.config),
            "seed": self.seed,
            "n_dimensions": self.n_dimensions,
            "lower": self.lower.tolist(),
            "upper": self.upper.tolist(),
            "normalization": None if norm is None else {"lower": list(norm.lower), "upper": list(norm.upper)},
            "initial_positions_sha256": None if x0 is None else hashlib.sha256(x0.tobytes()).hexdigest(),
        }

    def _save_checkpoint(self, path: Path, state: SwarmState, rng: np.random.Generator) -> None:
        header = {
            "format": CHECKPOINT_FORMAT,
            "version": CHECKPOINT_VERSION,
            **self._identity(),
            "generation": state.generation,
            "n_evaluations": state.n_evaluations,
            "n_objectives": state.archive.n_objectives,
            "bit_generator_state": rng.bit_generator.state,
        }
        arrays = {
            "header": np.array(json.dumps(header)),
            "positions": state.positions,
            "velocities": state.velocities,
            "objectives": state.objectives,
            "pbest_positions": state.pbest_positions,
            "pbest_objectives": state.pbest_objectives,
            "pbest_fitness": state.pbest_fitness,
            "archive_positions": state.archive.positions,
            "archive_objectives": state.archive.objectives,
            **{f"history_{name}": value for name, value in asdict(state.history).items()},
        }
        write_npz_atomically(path, arrays)

    def _load_checkpoint(self, path: Path, rng: np.random.Generator) -> SwarmState:
        if not path.is_file():
            raise FileNotFoundError(f"MOVBPSO: no checkpoint to resume at {path}")
        with np.load(path, allow_pickle=False) as data:
            arrays = {name: data[name] for name in data.files}
        header = json.loads(str(arrays.pop("header")))
        if header.get("format") != CHECKPOINT_FORMAT or header.get("version") != CHECKPOINT_VERSION:
            raise ValueError(f"{path}: not a MO-VBPSO checkpoint of version {CHECKPOINT_VERSION}")
        for key, expected in self._identity().items():
            if header.get(key) != expected:
                raise ValueError(
                    f"{path}: checkpoint field {key!r} is {header.get(key)!r}, "
                    f"this optimiser has {expected!r}; "
                    "resume only with the same config, seed, bounds, normalisation and initial positions"
                )
        rng.bit_generator.state = header["bit_generator_state"]
        archive = Archive(self.config.archive_capacity, self.n_dimensions, int(header["n_objectives"]))
        archive.positions, archive.objectives = arrays["archive_positions"], arrays["archive_objectives"]
        history = History(**{name: arrays[f"history_{name}"] for name in History.__dataclass_fields__})
        return SwarmState(
            generation=int(header["generation"]),
            positions=arrays["positions"],
            velocities=arrays["velocities"],
            objectives=arrays["objectives"],
            pbest_positions=arrays["pbest_positions"],
            pbest_objectives=arrays["pbest_objectives"],
            pbest_fitness=arrays["pbest_fitness"],
            archive=archive,
            history=history,
            n_evaluations=int(header["n_evaluations"]),
        )


def reflect(
    positions: FloatArray, velocities: FloatArray, lower: FloatArray, upper: FloatArray
) -> tuple[FloatArray, FloatArray]:
    """Put components (P, D) outside [lower, upper] on the bound and negate their velocity.

    >>> reflect(np.array([[1.5, -0.2, 0.5]]), np.array([[0.7, -0.3, 0.1]]), np.zeros(3), np.ones(3))
    (array([[1. , 0. , 0.5]]), array([[-0.7,  0.3,  0.1]]))
    """
    outside = (positions < lower) | (positions > upper)  # (P, D)
    return np.clip(positions, lower, upper), np.where(outside, -velocities, velocities)


def write_npz_atomically(path: str | os.PathLike[str], arrays: dict[str, NDArray[Any]]) -> None:
    """Write arrays to ``path`` (.npz) via a temp file in the same folder, fsync, then os.replace."""
    target = Path(path)
    target.parent.mkdir(parents=True, exist_ok=True)
    temp = target.with_name(f".{target.name}.tmp-{os.getpid()}")
    try:
        with open(temp, "wb") as handle:
            np.savez(handle, **arrays)  # type: ignore[arg-type]
            handle.flush()
            os.fsync(handle.fileno())
        os.replace(temp, target)
    finally:
        temp.unlink(missing_ok=True)
    if hasattr(os, "O_DIRECTORY"):  # make the rename itself durable (POSIX)
        directory = os.open(target.parent, os.O_RDONLY | os.O_DIRECTORY)
        try:
            os.fsync(directory)
        finally:
            os.close(directory)
