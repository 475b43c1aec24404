"""The s-metric against pymoo's independent hypervolume, under the documented normalisation."""

import numpy as np
import pytest
from pymoo.indicators.hv import HV

from xfuzzy.optim.indicators import REFERENCE_POINT, Normalization, s_metric, to_minimization


def pymoo_hv(minimised: np.ndarray) -> float:
    """pymoo's hypervolume of already normalised minimisation points, reference 1.1 everywhere."""
    return float(HV(ref_point=np.full(minimised.shape[1], 1.1))(minimised))


@pytest.mark.parametrize("n_objectives", [2, 3, 4])
def test_s_metric_equals_pymoo_hv_on_the_same_normalised_data(n_objectives: int) -> None:
    rng = np.random.default_rng(n_objectives)
    lower = rng.uniform(-5.0, 0.0, n_objectives)
    upper = lower + rng.uniform(1.0, 10.0, n_objectives)
    # maximised objectives, some slightly outside the bounds on either side
    objectives = rng.uniform(lower - 0.2 * (upper - lower), upper + 0.05 * (upper - lower), (40, n_objectives))
    minimised = 1.0 - (objectives - lower) / (upper - lower)  # the documented mapping, written out again
    value = s_metric(objectives, Normalization(lower, upper))
    assert value == pytest.approx(pymoo_hv(minimised), rel=1e-12)
    assert value > 0


def test_minimization_bounds_match_pymoo_on_the_original_problem() -> None:
    rng = np.random.default_rng(7)
    ideal, nadir = np.array([0.0, 1.0]), np.array([2.0, 5.0])
    minimised_objectives = rng.uniform(ideal, nadir, (30, 2))  # a minimisation problem's values
    norm = Normalization.of_minimization(lower=ideal, upper=nadir)
    expected = pymoo_hv((minimised_objectives - ideal) / (nadir - ideal))
    assert s_metric(-minimised_objectives, norm) == pytest.approx(expected, rel=1e-12)


def test_known_values_of_the_box() -> None:
    norm = Normalization(lower=(0.0, 0.0, 0.0), upper=(1.0, 2.0, 4.0))
    assert REFERENCE_POINT == 1.1
    assert s_metric([[1.0, 2.0, 4.0]], norm) == pytest.approx(1.1**3)  # the ideal point
    assert s_metric([[0.0, 0.0, 0.0]], norm) == pytest.approx(0.1**3)  # the lower bounds
    assert s_metric(np.empty((0, 3)), norm) == 0.0
    assert s_metric([[-1.0, 1.0, 1.0]], norm) == 0.0  # beyond the reference point: contributes nothing


def test_dominated_points_do_not_change_the_value_and_adding_points_never_lowers_it() -> None:
    norm = Normalization(lower=(0.0, 0.0), upper=(1.0, 1.0))
    front = np.array([[1.0, 0.2], [0.6, 0.6], [0.1, 0.9]])
    dominated = front * 0.5
    base = s_metric(front, norm)
    assert s_metric(np.vstack([front, dominated]), norm) == pytest.approx(base)
    assert s_metric(np.vstack([front, [[0.9, 0.5]]]), norm) > base


def test_normalisation_is_fixed_by_the_bounds_not_by_the_data() -> None:
    rng = np.random.default_rng(3)
    objectives = rng.uniform(0.0, 1.0, (20, 2))
    norm = Normalization(lower=(0.0, 0.0), upper=(1.0, 1.0))
    # an affine change of units, applied to both data and bounds, leaves the value unchanged
    scale, shift = np.array([3.0, 0.5]), np.array([-2.0, 10.0])
    moved = Normalization(lower=shift, upper=scale + shift)
    assert s_metric(objectives * scale + shift, moved) == pytest.approx(s_metric(objectives, norm))
    # the value of a subset does not depend on which other points were measured before
    assert s_metric(objectives[:5], norm) == pytest.approx(pymoo_hv(1.0 - objectives[:5]))


def test_to_minimization_and_normalize() -> None:
    norm = Normalization(lower=(-1.0, 0.0), upper=(1.0, 10.0))
    np.testing.assert_allclose(norm.normalize([[0.0, 10.0]]), [[0.5, 1.0]])
    np.testing.assert_allclose(to_minimization([[0.0, 10.0]], norm), [[0.5, 0.0]])


@pytest.mark.parametrize(
    ("lower", "upper"),
    [((0.0, 1.0), (1.0, 1.0)), ((0.0,), (1.0, 2.0)), ((), ()), ((0.0, np.nan), (1.0, 2.0))],
)
def test_bad_bounds_are_refused(lower: tuple[float, ...], upper: tuple[float, ...]) -> None:
    with pytest.raises(ValueError, match="Normalization"):
        Normalization(lower, upper)


def test_bad_objective_shapes_are_refused() -> None:
    norm = Normalization(lower=(0.0, 0.0), upper=(1.0, 1.0))
    with pytest.raises(ValueError, match="shape"):
        s_metric([[0.5, 0.5, 0.5]], norm)
    with pytest.raises(ValueError, match="finite"):
        s_metric([[np.inf, 0.5]], norm)
