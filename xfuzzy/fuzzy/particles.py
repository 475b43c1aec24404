"""A TSK controller as an MO-VBPSO particle: the layout of the vector and the box it lives in.

A controller of R rules over n inputs is a vector of length ``R * (2n + 1)`` (90 for R = 10, n = 4);
for each rule in turn: its n centres, then its n widths, then its consequent.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

FloatArray = NDArray[np.float64]


def particle_length(n_rules: int = 10, n_inputs: int = 4) -> int:
    """Return the length of one particle: ``n_rules * (2 * n_inputs + 1)``.

    >>> particle_length(10, 4)
    90
    """
    return n_rules * (2 * n_inputs + 1)


def particles_to_parameters(particles: ArrayLike, n_inputs: int = 4) -> tuple[FloatArray, FloatArray, FloatArray]:
    """Split particles (..., R*(2n+1)) into centres (..., R, n), widths (..., R, n), consequents (..., R).

    For each rule in turn a particle holds its n centres, its n widths, then its consequent.

    >>> m, s, a = particles_to_parameters(np.arange(9.0), n_inputs=4)
    >>> m, s, a
    (array([[0., 1., 2., 3.]]), array([[4., 5., 6., 7.]]), array([8.]))
    """
    x = np.asarray(particles, dtype=np.float64)
    per_rule = 2 * n_inputs + 1
    if x.ndim == 0 or x.shape[-1] % per_rule != 0 or x.shape[-1] == 0:
        raise ValueError(
            f"a particle must have R * (2 * n_inputs + 1) = R * {per_rule} entries for n_inputs="
            f"{n_inputs}; got shape {x.shape}"
        )
    rules = x.reshape(*x.shape[:-1], x.shape[-1] // per_rule, per_rule)  # (..., R, 2n+1)
    return (
        rules[..., :n_inputs].copy(),
        rules[..., n_inputs : 2 * n_inputs].copy(),
        rules[..., 2 * n_inputs].copy(),
    )


def parameters_to_particles(centres: ArrayLike, widths: ArrayLike, consequents: ArrayLike) -> FloatArray:
    """Join centres (..., R, n), widths (..., R, n), consequents (..., R) into particles (..., R*(2n+1)).

    The inverse of :func:`particles_to_parameters`.

    >>> parameters_to_particles([[0.0, 1.0]], [[2.0, 3.0]], [4.0])
    array([0., 1., 2., 3., 4.])
    """
    m = np.asarray(centres, dtype=np.float64)
    s = np.asarray(widths, dtype=np.float64)
    a = np.asarray(consequents, dtype=np.float64)
    if m.ndim < 2 or s.shape != m.shape or a.shape != m.shape[:-1]:
        raise ValueError(
            f"expected centres and widths (..., R, n) and consequents (..., R); got {m.shape}, {s.shape}, {a.shape}"
        )
    rules = np.concatenate([m, s, a[..., None]], axis=-1)  # (..., R, 2n+1)
    return rules.reshape(*m.shape[:-2], -1)


@dataclass(frozen=True)
class ParticleBounds:
    """Box bounds of the trainable TSK parameters: the lab's (docs/method.md, "Input universe").

    >>> lo, hi = ParticleBounds().arrays(n_rules=1, n_inputs=2)
    >>> lo, hi
    (array([ 0. ,  0. ,  0.3,  0.3, -3. ]), array([5., 5., 1., 1., 3.]))
    """

    centres: tuple[float, float] = (0.0, 5.0)  # m, sector distances the rules can centre on
    widths: tuple[float, float] = (0.3, 1.0)  # m (another lab version uses (0.1, 2.0))
    consequents: tuple[float, float] = (-3.0, 3.0)  # rad/s yaw-rate command, positive turns left

    def __post_init__(self) -> None:
        for name in ("centres", "widths", "consequents"):
            lo, hi = getattr(self, name)
            if not (math.isfinite(lo) and math.isfinite(hi) and lo < hi):
                raise ValueError(f"ParticleBounds.{name} must be finite with low < high; got {(lo, hi)}")
        if self.widths[0] <= 0:
            raise ValueError(f"ParticleBounds.widths must be positive; got {self.widths}")

    def arrays(self, n_rules: int = 10, n_inputs: int = 4) -> tuple[FloatArray, FloatArray]:
        """Return the lower and upper bounds (D,) in the particle layout."""
        ones = np.ones((n_rules, n_inputs))
        lower = parameters_to_particles(
            ones * self.centres[0], ones * self.widths[0], np.full(n_rules, self.consequents[0])
        )
        upper = parameters_to_particles(
            ones * self.centres[1], ones * self.widths[1], np.full(n_rules, self.consequents[1])
        )
        return lower, upper

    def sample(self, rng: np.random.Generator, n_particles: int, n_rules: int = 10, n_inputs: int = 4) -> FloatArray:
        """Draw particles (n_particles, D) uniformly inside the bounds."""
        lower, upper = self.arrays(n_rules, n_inputs)
        return rng.uniform(lower, upper, size=(n_particles, lower.size))
