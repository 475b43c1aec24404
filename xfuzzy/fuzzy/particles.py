"""A TSK controller as an MO-VBPSO particle: the layout of the vector and the box it lives in.

A controller of R rules over n inputs is a vector of length ``R * (2n + 1)`` (90 for R = 10, n = 4);
for each rule in turn: its n centres, then its n widths, then its consequent. A first-order rule base
(``order=1``) holds its n + 1 consequent coefficients there instead (the constant, then one slope per
input): ``R * (3n + 1)``, 130 for R = 10, n = 4.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

FloatArray = NDArray[np.float64]


def particle_length(n_rules: int = 10, n_inputs: int = 4, order: int = 0) -> int:
    """Return the length of one particle: ``n_rules * (2 * n_inputs + 1)`` (first order: ``3n + 1`` a rule).

    >>> particle_length(10, 4), particle_length(10, 4, order=1)
    (90, 130)
    """
    return n_rules * _per_rule(n_inputs, order)


def _per_rule(n_inputs: int, order: int) -> int:
    if order not in (0, 1):
        raise ValueError(f"order: expected 0 (constant consequents) or 1 (first order), got {order!r}")
    return 2 * n_inputs + 1 + order * n_inputs


def particles_to_parameters(
    particles: ArrayLike, n_inputs: int = 4, order: int = 0
) -> tuple[FloatArray, FloatArray, FloatArray]:
    """Split particles (..., R*(2n+1)) into centres (..., R, n), widths (..., R, n), consequents (..., R)
    (first order: particles (..., R*(3n+1)) and consequents (..., R, n + 1)).

    For each rule in turn a particle holds its n centres, its n widths, then its consequent.

    >>> m, s, a = particles_to_parameters(np.arange(9.0), n_inputs=4)
    >>> m, s, a
    (array([[0., 1., 2., 3.]]), array([[4., 5., 6., 7.]]), array([8.]))
    >>> particles_to_parameters(np.arange(13.0), n_inputs=4, order=1)[2]
    array([[ 8.,  9., 10., 11., 12.]])
    """
    x = np.asarray(particles, dtype=np.float64)
    per_rule = _per_rule(n_inputs, order)
    if x.ndim == 0 or x.shape[-1] % per_rule != 0 or x.shape[-1] == 0:
        raise ValueError(
            f"a particle must have R * {per_rule} entries for n_inputs={n_inputs} and order {order}; "
            f"got shape {x.shape}"
        )
    rules = x.reshape(*x.shape[:-1], x.shape[-1] // per_rule, per_rule)  # (..., R, per_rule)
    consequents = rules[..., 2 * n_inputs] if order == 0 else rules[..., 2 * n_inputs :]
    return rules[..., :n_inputs].copy(), rules[..., n_inputs : 2 * n_inputs].copy(), consequents.copy()


def parameters_to_particles(centres: ArrayLike, widths: ArrayLike, consequents: ArrayLike) -> FloatArray:
    """Join centres (..., R, n), widths (..., R, n), consequents (..., R) or, first order, (..., R, n + 1)
    into particles (..., R*(2n+1)) or (..., R*(3n+1)).

    The inverse of :func:`particles_to_parameters`.

    >>> parameters_to_particles([[0.0, 1.0]], [[2.0, 3.0]], [4.0])
    array([0., 1., 2., 3., 4.])
    """
    m = np.asarray(centres, dtype=np.float64)
    s = np.asarray(widths, dtype=np.float64)
    a = np.asarray(consequents, dtype=np.float64)
    first = a.shape == (*m.shape[:-1], m.shape[-1] + 1) if m.ndim >= 2 else False
    if m.ndim < 2 or s.shape != m.shape or not (first or a.shape == m.shape[:-1]):
        raise ValueError(
            "expected centres and widths (..., R, n) and consequents (..., R) or (..., R, n + 1); "
            f"got {m.shape}, {s.shape}, {a.shape}"
        )
    rules = np.concatenate([m, s, a if first else a[..., None]], axis=-1)  # (..., R, per_rule)
    return rules.reshape(*m.shape[:-2], -1)


@dataclass(frozen=True)
class SearchBox:
    """How far a search from a given rule base may move each of its parameters (a box around it).

    >>> lo, hi = box_around([[1.0]], [[0.5]], [[0.2, -0.4]], SearchBox())
    >>> lo.round(3).tolist(), hi.round(3).tolist()
    ([0.7, 0.333, -0.3, -0.7], [1.3, 0.75, 0.7, -0.1])
    """

    centres: float = 0.3  # m either side of each centre
    widths: float = 1.5  # each width may shrink or grow by this factor
    consequents: float = 0.5  # rad/s either side of each constant
    slopes: float = 0.3  # rad/s per m either side of each first-order slope

    def __post_init__(self) -> None:
        for name in ("centres", "consequents", "slopes"):
            if not (math.isfinite(getattr(self, name)) and getattr(self, name) > 0):
                raise ValueError(f"SearchBox.{name} must be a positive number; got {getattr(self, name)!r}")
        if not (math.isfinite(self.widths) and self.widths > 1):
            raise ValueError(f"SearchBox.widths must be a factor above 1; got {self.widths!r}")


def box_around(
    centres: ArrayLike, widths: ArrayLike, consequents: ArrayLike, box: SearchBox
) -> tuple[FloatArray, FloatArray]:
    """The lower and upper bounds (D,) of a search around one rule base, in the particle layout."""
    m, s, a = (np.asarray(v, dtype=np.float64) for v in (centres, widths, consequents))
    span = np.full(a.shape, box.consequents)
    if a.ndim == m.ndim:  # first order: the constant, then the slopes
        span[..., 1:] = box.slopes
    lower = parameters_to_particles(m - box.centres, s / box.widths, a - span)
    upper = parameters_to_particles(m + box.centres, s * box.widths, a + span)
    return lower, upper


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
