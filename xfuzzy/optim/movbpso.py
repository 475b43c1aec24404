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
import math
import os
from collections.abc import Callable
from dataclasses import asdict
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

# the operators and state live in their own modules; importing them from here keeps working. The
# settings are imported from xfuzzy.optim (``from xfuzzy.optim import PSOConfig``), by that route only.
from xfuzzy.fsio import write_npz_atomic
from xfuzzy.optim.archive import Archive, dominates
from xfuzzy.optim.config import MODES as MODES
from xfuzzy.optim.config import PSOConfig
from xfuzzy.optim.config import constriction as constriction
from xfuzzy.optim.indicators import Normalization, s_metric
from xfuzzy.optim.operators import FloatArray as FloatArray
from xfuzzy.optim.operators import ObjectiveFn as ObjectiveFn
from xfuzzy.optim.operators import Scalarize as Scalarize
from xfuzzy.optim.operators import negated as negated
from xfuzzy.optim.operators import normalized_sum as normalized_sum
from xfuzzy.optim.operators import reflect as reflect
from xfuzzy.optim.operators import vibration_amplitude as vibration_amplitude
from xfuzzy.optim.operators import vibration_perturbation as vibration_perturbation
from xfuzzy.optim.state import CHECKPOINT_FORMAT as CHECKPOINT_FORMAT
from xfuzzy.optim.state import CHECKPOINT_VERSION as CHECKPOINT_VERSION
from xfuzzy.optim.state import GenerationInfo as GenerationInfo
from xfuzzy.optim.state import History as History
from xfuzzy.optim.state import PSOResult as PSOResult
from xfuzzy.optim.state import SwarmState as SwarmState
from xfuzzy.optim.state import load_checkpoint, save_checkpoint

write_npz_atomically = write_npz_atomic  # the old name of xfuzzy.fsio.write_npz_atomic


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
        more: Callable[[PSOResult, int], int] | None = None,
    ) -> PSOResult:
        """Run all generations and return the archive and history.

        Args:
            callback: called after every generation (0..T), after the checkpoint is written, with a
                :class:`GenerationInfo`; an exception from it stops the run (the checkpoint stays).
            checkpoint: path of the ``.npz`` checkpoint, rewritten atomically after each
                generation; default None (no checkpoint).
            resume: continue from ``checkpoint`` (which must exist and come from the same config,
                seed, bounds, normalisation and initial positions) instead of starting afresh.
            more: asked, once the swarm has run ``config.n_generations`` and again after every
                extension, with the result so far and the generation reached: how many generations
                to run on (0: stop). It must be a function of its arguments alone (a resumed run asks
                it at the generation it resumed from, so that run ends where an uninterrupted one does).
                Past ``n_generations`` the vibration keeps decaying towards its floor.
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
        target = self.config.n_generations
        while True:
            while state.generation < target:
                self._step(state, rng)
                self._finish_generation(state, rng, callback, checkpoint)
            extra = 0 if more is None else int(more(self._result(state), state.generation))
            if extra <= 0:
                return self._result(state)
            target = state.generation + extra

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
        save_checkpoint(path, self._identity(), state, rng)

    def _load_checkpoint(self, path: Path, rng: np.random.Generator) -> SwarmState:
        return load_checkpoint(path, self._identity(), self.config.archive_capacity, rng)
