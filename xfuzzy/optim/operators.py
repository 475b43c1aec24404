"""The swarm's operators as plain functions of arrays: vibration, reflection at the bounds, fitness.

Each is one step of the generation described in :mod:`xfuzzy.optim.movbpso`; shapes are (P, D) for
particles and dimensions, (P, M) for objectives.
"""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np
from numpy.typing import ArrayLike, NDArray

from xfuzzy.optim.indicators import Normalization

FloatArray = NDArray[np.float64]
ObjectiveFn = Callable[[FloatArray], ArrayLike]
"""Maps positions (P, D) to maximised objectives (P, M) (or (P,) when M = 1)."""
Scalarize = Callable[[FloatArray], FloatArray]
"""Maps maximised objectives (P, M) to a scalar fitness (P,), larger is better."""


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


def reflect(
    positions: FloatArray, velocities: FloatArray, lower: FloatArray, upper: FloatArray
) -> tuple[FloatArray, FloatArray]:
    """Put components (P, D) outside [lower, upper] on the bound and negate their velocity.

    >>> reflect(np.array([[1.5, -0.2, 0.5]]), np.array([[0.7, -0.3, 0.1]]), np.zeros(3), np.ones(3))
    (array([[1. , 0. , 0.5]]), array([[-0.7,  0.3,  0.1]]))
    """
    outside = (positions < lower) | (positions > upper)  # (P, D)
    return np.clip(positions, lower, upper), np.where(outside, -velocities, velocities)
