"""The s-metric (hypervolume) of a set of maximised objective vectors, under a fixed normalisation.

The paper's s-metric is the hypervolume (Lebesgue measure) dominated by the archive. Its value
depends entirely on the normalisation and the reference point, so both are fixed here, once:

1. every objective is **maximised** (the project's sign convention; negate a minimisation problem
   before it reaches the optimiser, see :meth:`Normalization.of_minimization`);
2. objective ``j`` is mapped to ``x_j = (f_j - lower_j) / (upper_j - lower_j)`` with per-objective
   bounds fixed by the *problem* (never by the current archive, so that numbers from different
   generations, runs and algorithms compare);
3. the maximisation is turned into a minimisation ``z_j = 1 - x_j``;
4. the hypervolume of the ``z`` points is measured by ``moocore.hypervolume`` against the reference
   point ``(1.1, ..., 1.1)`` (:data:`REFERENCE_POINT`). The margin of 0.1 lets points on the lower
   bound of one objective still contribute.

Values are not clipped: a point worse than ``lower - 0.1 * (upper - lower)`` in some objective
contributes nothing, and a point beyond ``upper`` counts in full (its bounds were too tight).
The largest value reachable inside the bounds is ``1.1**M``; the smallest is 0.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import moocore
import numpy as np
from numpy.typing import ArrayLike, NDArray

REFERENCE_POINT = 1.1
"""Reference coordinate, in every objective, of the normalised minimisation problem."""


@dataclass(frozen=True)
class Normalization:
    """Fixed per-objective bounds of maximised objectives, mapping them onto [0, 1].

    Args:
        lower: worst value of each objective that still counts (maps to 0), length M.
        upper: best value of each objective (maps to 1), length M; every ``upper > lower``.

    >>> norm = Normalization(lower=(0.0, 10.0), upper=(2.0, 20.0))
    >>> norm.normalize(np.array([[1.0, 20.0]]))
    array([[0.5, 1. ]])
    """

    lower: tuple[float, ...]
    upper: tuple[float, ...]

    def __init__(self, lower: Sequence[float] | NDArray[np.floating], upper: Sequence[float] | NDArray[np.floating]):
        low = tuple(float(v) for v in np.asarray(lower, dtype=float).ravel())
        up = tuple(float(v) for v in np.asarray(upper, dtype=float).ravel())
        if len(low) != len(up) or len(low) == 0:
            raise ValueError(
                f"Normalization: lower and upper need the same non-zero length, got {len(low)} and {len(up)}"
            )
        if not all(np.isfinite(low + up)):
            raise ValueError("Normalization: lower and upper must be finite")
        if not all(u > lo for lo, u in zip(low, up, strict=True)):
            raise ValueError(f"Normalization: need upper > lower in every objective, got lower={low}, upper={up}")
        object.__setattr__(self, "lower", low)
        object.__setattr__(self, "upper", up)

    @classmethod
    def of_minimization(
        cls, lower: Sequence[float] | NDArray[np.floating], upper: Sequence[float] | NDArray[np.floating]
    ) -> Normalization:
        """Bounds for a minimisation problem that is maximised by negating its objectives.

        Args:
            lower: best (ideal) value of each minimised objective.
            upper: worst value that still counts (e.g. the nadir point) of each minimised objective.

        >>> Normalization.of_minimization(lower=[0.0, 0.0], upper=[1.0, 4.0])
        Normalization(lower=(-1.0, -4.0), upper=(0.0, 0.0))
        """
        # + 0.0 turns -0.0 into 0.0
        return cls(lower=0.0 - np.asarray(upper, dtype=float), upper=0.0 - np.asarray(lower, dtype=float))

    @property
    def n_objectives(self) -> int:
        """Number of objectives M."""
        return len(self.lower)

    def normalize(self, objectives: ArrayLike) -> NDArray[np.float64]:
        """Map maximised objectives (P, M) to [0, 1] (1 = best); values outside the bounds are kept."""
        f = _as_objectives(objectives, self.n_objectives)  # (P, M)
        low = np.asarray(self.lower)
        return (f - low) / (np.asarray(self.upper) - low)


def _as_objectives(objectives: ArrayLike, n_objectives: int) -> NDArray[np.float64]:
    f = np.asarray(objectives, dtype=float)
    if f.ndim == 1 and f.size == 0:
        f = f.reshape(0, n_objectives)
    if f.ndim != 2 or f.shape[1] != n_objectives:
        raise ValueError(f"objectives must have shape (P, {n_objectives}), got {f.shape}")
    if not np.all(np.isfinite(f)):
        raise ValueError("objectives must be finite")
    return f


def to_minimization(objectives: ArrayLike, normalization: Normalization) -> NDArray[np.float64]:
    """The points (P, M) whose hypervolume is the s-metric: ``1 - normalised`` objectives."""
    return 1.0 - normalization.normalize(objectives)


def s_metric(objectives: ArrayLike, normalization: Normalization) -> float:
    """Hypervolume of maximised objectives (P, M) under a fixed normalisation (0 for an empty set).

    Args:
        objectives: objective vectors, all maximised, shape (P, M); dominated points are allowed
            and do not change the value.
        normalization: the problem's fixed bounds.

    >>> norm = Normalization(lower=(0.0, 0.0), upper=(1.0, 1.0))
    >>> s_metric([[1.0, 1.0]], norm)  # the ideal point dominates the whole box
    1.21
    >>> round(s_metric([[1.0, 0.0], [0.0, 1.0]], norm), 6)
    0.21
    """
    z = to_minimization(objectives, normalization)  # (P, M)
    if z.shape[0] == 0:
        return 0.0
    ref = np.full(normalization.n_objectives, REFERENCE_POINT)
    return float(moocore.hypervolume(z, ref=ref))
