"""The external archive: non-dominance against a brute-force check, crowding against pymoo."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays
from pymoo.operators.survival.rank_and_crowding.metrics import calc_crowding_distance

from xfuzzy.optim.archive import Archive, crowding_distance, dominates


def brute_force_dominated(objectives: np.ndarray) -> np.ndarray:
    """(K,) True where some other row dominates the row (maximisation), by double loop."""
    k = objectives.shape[0]
    out = np.zeros(k, dtype=bool)
    for i in range(k):
        for j in range(k):
            a, b = objectives[j], objectives[i]
            if all(a >= b) and any(a > b):
                out[i] = True
    return out


def brute_force_front(objectives: np.ndarray) -> set[tuple[float, ...]]:
    unique = np.unique(objectives, axis=0)
    return {tuple(row) for row in unique[~brute_force_dominated(unique)]}


# small integer grids make ties, duplicates and dominance frequent
batches = st.integers(min_value=2, max_value=3).flatmap(
    lambda m: st.lists(
        arrays(np.float64, st.tuples(st.integers(1, 12), st.just(m)), elements=st.integers(0, 5).map(float)),
        min_size=1,
        max_size=5,
    )
)


@settings(max_examples=150, deadline=None)
@given(batches=batches)
def test_unbounded_archive_is_exactly_the_brute_force_front(batches: list[np.ndarray]) -> None:
    m = batches[0].shape[1]
    archive = Archive(capacity=10_000, n_dimensions=m, n_objectives=m)
    seen = np.empty((0, m))
    for batch in batches:
        archive.insert(batch, batch)  # position == objectives: tells whether rows stay paired
        seen = np.vstack([seen, batch])
        assert {tuple(row) for row in archive.objectives} == brute_force_front(seen)
        assert len(np.unique(archive.objectives, axis=0)) == len(archive)  # no duplicates
        np.testing.assert_array_equal(archive.positions, archive.objectives)


@settings(max_examples=150, deadline=None)
@given(batches=batches, capacity=st.integers(1, 6))
def test_bounded_archive_never_holds_a_dominated_point(batches: list[np.ndarray], capacity: int) -> None:
    m = batches[0].shape[1]
    archive = Archive(capacity=capacity, n_dimensions=m, n_objectives=m)
    for batch in batches:
        archive.insert(batch, batch)
        assert 1 <= len(archive) <= capacity
        assert not brute_force_dominated(archive.objectives).any()
        assert len(np.unique(archive.objectives, axis=0)) == len(archive)
        np.testing.assert_array_equal(archive.positions, archive.objectives)


def test_crowding_distance_matches_pymoo() -> None:
    rng = np.random.default_rng(0)
    for n_objectives in (2, 3, 5):
        objectives = rng.normal(size=(25, n_objectives))
        np.testing.assert_allclose(crowding_distance(objectives), calc_crowding_distance(objectives))


def test_crowding_distance_of_tiny_sets_is_infinite() -> None:
    assert crowding_distance(np.empty((0, 2))).shape == (0,)
    assert np.all(np.isinf(crowding_distance([[0.0, 1.0], [1.0, 0.0]])))


def test_truncation_keeps_the_extremes_and_removes_the_most_crowded() -> None:
    f1 = np.array([0.0, 0.5, 0.52, 1.0])
    line = np.column_stack([f1, 1.0 - f1])  # all mutually non-dominated
    archive = Archive(capacity=3, n_dimensions=1, n_objectives=2)
    archive.insert(f1[:, None], line)
    # neighbours of 0.52 span 0.5, those of 0.5 span 0.52: 0.52 is the most crowded
    assert sorted(archive.positions.ravel().tolist()) == [0.0, 0.5, 1.0]


@pytest.mark.parametrize("n_objectives", [2, 3])
def test_truncation_keeps_the_extremes_of_a_large_front(n_objectives: int) -> None:
    rng = np.random.default_rng(n_objectives)
    direction = np.abs(rng.normal(size=(400, n_objectives)))
    front = direction / np.linalg.norm(direction, axis=1, keepdims=True)  # a sphere: non-dominated
    archive = Archive(capacity=20, n_dimensions=n_objectives, n_objectives=n_objectives)
    for chunk in np.array_split(front, 8):
        archive.insert(chunk, chunk)
    assert len(archive) == 20
    np.testing.assert_array_equal(archive.objectives.max(axis=0), front.max(axis=0))
    np.testing.assert_array_equal(archive.objectives.min(axis=0), front.min(axis=0))


def test_truncation_spreads_points_along_a_line() -> None:
    f1 = np.linspace(0.0, 1.0, 101)
    archive = Archive(capacity=11, n_dimensions=1, n_objectives=2)
    archive.insert(f1[:, None], np.column_stack([f1, 1.0 - f1]))
    gaps = np.diff(np.sort(archive.positions.ravel()))
    assert gaps.min() >= 0.05 and gaps.max() <= 0.2  # evenly 0.1 would be perfect


def test_equal_objectives_keep_the_member_already_archived() -> None:
    archive = Archive(capacity=5, n_dimensions=1, n_objectives=2)
    archive.insert([[1.0]], [[1.0, 2.0]])
    archive.insert([[7.0], [8.0]], [[1.0, 2.0], [1.0, 2.0]])
    np.testing.assert_array_equal(archive.positions, [[1.0]])


def test_leader_tournament_picks_the_less_crowded_of_two_uniform_draws() -> None:
    f1 = np.array([0.0, 0.1, 0.11, 0.12, 0.13, 0.6, 1.0])
    archive = Archive(capacity=10, n_dimensions=1, n_objectives=2)
    archive.insert(f1[:, None], np.column_stack([f1, 1.0 - f1]))
    distance = archive.crowding_distance()
    chosen = archive.select_leaders(np.random.default_rng(11), 5000)
    replay = np.random.default_rng(11)  # the same two draws, replayed
    first, second = replay.integers(0, len(archive), 5000), replay.integers(0, len(archive), 5000)
    assert np.all((chosen == first) | (chosen == second))
    np.testing.assert_array_equal(distance[chosen], np.maximum(distance[first], distance[second]))
    counts = np.bincount(chosen, minlength=len(archive))
    assert counts[5] > 3 * counts[2]  # the isolated 0.6 beats the crowded 0.11
    np.testing.assert_array_equal(archive.leaders(np.random.default_rng(11), 5000), archive.positions[chosen])


def test_errors_are_raised() -> None:
    archive = Archive(capacity=3, n_dimensions=2, n_objectives=2)
    with pytest.raises(ValueError, match="empty"):
        archive.select_leaders(np.random.default_rng(0), 1)
    with pytest.raises(ValueError, match="positions"):
        archive.insert(np.zeros((2, 2)), np.zeros((3, 2)))
    with pytest.raises(ValueError, match="finite"):
        archive.insert(np.zeros((1, 2)), [[np.nan, 0.0]])
    with pytest.raises(ValueError, match="capacity"):
        Archive(capacity=0, n_dimensions=1, n_objectives=1)


def test_dominates_is_strict_pareto_dominance() -> None:
    assert dominates([1.0, 1.0], [1.0, 0.0])
    assert not dominates([1.0, 1.0], [1.0, 1.0])
    assert not dominates([2.0, 0.0], [0.0, 2.0])


def test_copy_is_independent() -> None:
    archive = Archive(capacity=3, n_dimensions=1, n_objectives=1)
    archive.insert([[0.0]], [[1.0]])
    other = archive.copy()
    archive.insert([[1.0]], [[2.0]])
    np.testing.assert_array_equal(other.objectives, [[1.0]])
    np.testing.assert_array_equal(archive.objectives, [[2.0]])
