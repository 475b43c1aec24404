"""A bounded external archive of non-dominated solutions, for multi-objective PSO.

All objectives are **maximised**. ``a`` dominates ``b`` when ``a >= b`` in every objective and
``a > b`` in at least one. The archive keeps

- only mutually non-dominated points, without duplicates in objective space (of two points with
  equal objectives the one already archived, or the first inserted, stays);
- at most ``capacity`` of them: when over capacity the most crowded point (smallest crowding
  distance, Deb et al. 2002) is removed and the distances recomputed, one point at a time. The
  boundary points of each objective have an infinite distance, so the extremes are kept.

Leaders are drawn by a binary tournament on crowding distance: of two archive members drawn
uniformly at random (with replacement), the less crowded one wins; ties go to the first draw.
"""

from __future__ import annotations

import moocore
import numpy as np
from numpy.typing import ArrayLike, NDArray


def dominates(a: ArrayLike, b: ArrayLike) -> NDArray[np.bool_]:
    """Whether ``a`` Pareto-dominates ``b`` (maximisation), row by row; shapes broadcast over (..., M).

    >>> dominates([[2.0, 1.0], [1.0, 1.0]], [1.0, 1.0])
    array([ True, False])
    """
    a_ = np.asarray(a, dtype=float)
    b_ = np.asarray(b, dtype=float)
    return np.all(a_ >= b_, axis=-1) & np.any(a_ > b_, axis=-1)


def crowding_distance(objectives: ArrayLike) -> NDArray[np.float64]:
    """Crowding distance (P,) of the points (P, M): boundary points get ``inf``.

    For each objective the points are sorted, and each inner point adds the gap between its two
    neighbours divided by the objective's range (an objective with zero range adds nothing). The
    sum is divided by M, as in pymoo.

    >>> crowding_distance([[0.0, 3.0], [1.0, 2.0], [3.0, 0.0]])
    array([inf, 1., inf])
    """
    f = np.asarray(objectives, dtype=float)  # (P, M)
    n_points, n_obj = f.shape
    distance = np.zeros(n_points)
    if n_points <= 2:
        return np.full(n_points, np.inf)
    for j in range(n_obj):
        order = np.argsort(f[:, j], kind="stable")  # (P,)
        column = f[order, j]
        span = column[-1] - column[0]
        distance[order[0]] = distance[order[-1]] = np.inf
        if span > 0:
            distance[order[1:-1]] += (column[2:] - column[:-2]) / span
    return distance / n_obj


class Archive:
    """Bounded set of non-dominated (position, objectives) pairs, all objectives maximised.

    Args:
        capacity: largest number of members kept (>= 1).
        n_dimensions: length D of a position.
        n_objectives: number M of objectives.

    >>> archive = Archive(capacity=10, n_dimensions=1, n_objectives=2)
    >>> archive.insert(np.array([[0.0], [1.0], [2.0]]), np.array([[1.0, 0.0], [0.0, 1.0], [0.0, 0.5]]))
    >>> archive.objectives
    array([[1., 0.],
           [0., 1.]])
    >>> len(archive)
    2
    """

    def __init__(self, capacity: int, n_dimensions: int, n_objectives: int):
        if capacity < 1:
            raise ValueError(f"Archive: capacity must be >= 1, got {capacity}")
        self.capacity = int(capacity)
        self.positions = np.empty((0, n_dimensions))  # (K, D)
        self.objectives = np.empty((0, n_objectives))  # (K, M)

    def __len__(self) -> int:
        return int(self.objectives.shape[0])

    @property
    def n_dimensions(self) -> int:
        """Length D of a position."""
        return int(self.positions.shape[1])

    @property
    def n_objectives(self) -> int:
        """Number M of objectives."""
        return int(self.objectives.shape[1])

    def insert(self, positions: ArrayLike, objectives: ArrayLike) -> None:
        """Add candidates (P, D) with objectives (P, M), keep the non-dominated ones, truncate.

        Args:
            positions: candidate positions, shape (P, D).
            objectives: their maximised objectives, shape (P, M), finite.
        """
        x = np.asarray(positions, dtype=float).reshape(-1, self.n_dimensions)  # (P, D)
        f = np.asarray(objectives, dtype=float).reshape(-1, self.n_objectives)  # (P, M)
        if x.shape[0] != f.shape[0]:
            raise ValueError(f"Archive.insert: {x.shape[0]} positions but {f.shape[0]} objective rows")
        if not np.all(np.isfinite(f)):
            raise ValueError("Archive.insert: objectives must be finite")
        all_x = np.concatenate([self.positions, x])  # (K + P, D)
        all_f = np.concatenate([self.objectives, f])  # (K + P, M)
        # keep_weakly=False also drops all but the first of equal points: archived members come first
        keep = moocore.is_nondominated(all_f, maximise=True, keep_weakly=False)
        self.positions, self.objectives = all_x[keep], all_f[keep]
        self._truncate()

    def _truncate(self) -> None:
        while len(self) > self.capacity:
            most_crowded = int(np.argmin(crowding_distance(self.objectives)))
            self.positions = np.delete(self.positions, most_crowded, axis=0)
            self.objectives = np.delete(self.objectives, most_crowded, axis=0)

    def crowding_distance(self) -> NDArray[np.float64]:
        """Crowding distance (K,) of the members."""
        return crowding_distance(self.objectives)

    def select_leaders(self, rng: np.random.Generator, n: int) -> NDArray[np.intp]:
        """Indices (n,) of members chosen by binary tournaments on crowding distance.

        Args:
            rng: the caller's generator (two integer draws of size n).
            n: number of leaders, one per particle.
        """
        if len(self) == 0:
            raise ValueError("Archive.select_leaders: the archive is empty")
        first = rng.integers(0, len(self), size=n)  # (n,)
        second = rng.integers(0, len(self), size=n)  # (n,)
        distance = self.crowding_distance()  # (K,)
        return np.where(distance[second] > distance[first], second, first)

    def leaders(self, rng: np.random.Generator, n: int) -> NDArray[np.float64]:
        """Positions (n, D) of leaders chosen by :meth:`select_leaders`."""
        return self.positions[self.select_leaders(rng, n)]

    def copy(self) -> Archive:
        """An independent copy."""
        other = Archive(self.capacity, self.n_dimensions, self.n_objectives)
        other.positions, other.objectives = self.positions.copy(), self.objectives.copy()
        return other
