"""Tests of the TSK controller against hand-computed values, loops, torch autograd and finite differences."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch
from hypothesis import given, settings
from hypothesis import strategies as st

from xfuzzy.fuzzy import ParticleBounds, particle_length
from xfuzzy.fuzzy.kernels import shoulder_masks
from xfuzzy.fuzzy.particles import parameters_to_particles, particles_to_parameters
from xfuzzy.fuzzy.tsk import TSK


def two_rule_example(shoulders: bool = False) -> TSK:
    # rule 1: m = (0, 1), s = (1, 2), a = 2;  rule 2: m = (1, 0), s = (0.5, 1), a = -1
    return TSK(
        centres=[[0.0, 1.0], [1.0, 0.0]],
        widths=[[1.0, 2.0], [0.5, 1.0]],
        consequents=[2.0, -1.0],
        input_names=("left", "front"),
        shoulders=shoulders,
    )


def random_tsk(seed: int, swarm_size: int | None = None, shoulders: bool = False) -> TSK:
    bounds = ParticleBounds(centres=(-1.0, 8.0), widths=(0.1, 2.0))
    return TSK.uniform(np.random.default_rng(seed), swarm_size=swarm_size, bounds=bounds, shoulders=shoulders)


# -- hand-computed values -----------------------------------------------------------------------


def test_two_rule_example_by_hand() -> None:
    tsk = two_rule_example()
    # d = (1, 1): mu = (exp(-1), 1) and (1, exp(-1)); both rules fire exp(-1): y = (2 - 1) / 2
    inf = tsk.infer([1.0, 1.0])
    np.testing.assert_allclose(inf.membership_degrees, [[math.exp(-1), 1.0], [1.0, math.exp(-1)]], rtol=1e-15)
    np.testing.assert_allclose(inf.firing_strengths, [math.exp(-1), math.exp(-1)], rtol=1e-15)
    np.testing.assert_allclose(inf.normalised_firing_strengths, [0.5, 0.5], rtol=1e-15)
    assert inf.output == pytest.approx(0.5, abs=1e-15)
    # d = (0, 0): Phi1 = 1 * exp(-(1/2)^2), Phi2 = exp(-(1/0.5)^2) * 1
    p1, p2 = math.exp(-0.25), math.exp(-4.0)
    assert tsk.output([0.0, 0.0]) == pytest.approx((2 * p1 - p2) / (p1 + p2), abs=1e-15)
    np.testing.assert_allclose(tsk.firing_strengths([0.0, 0.0]), [p1, p2], rtol=1e-15)
    np.testing.assert_allclose(tsk.log_firing_strengths([0.0, 0.0]), [-0.25, -4.0], rtol=1e-15)


def test_shoulders_by_hand() -> None:
    tsk = two_rule_example(shoulders=True)
    # rule 1: input 1 has the smallest centre (0): mu = 1 below 0; input 2 the largest (1): mu = 1 above 1
    mu = tsk.membership_degrees([-1.0, 3.0])
    assert mu[0].tolist() == [1.0, 1.0]
    # rule 2: input 1 is the largest (1): flat above 1 only; input 2 (0) flat below 0 only
    assert mu[1] == pytest.approx([math.exp(-(((-1 - 1) / 0.5) ** 2)), math.exp(-(((3 - 0) / 1) ** 2))], rel=1e-15)
    # on the Gaussian side a shoulder is the plain Gaussian
    plain = two_rule_example()
    np.testing.assert_array_equal(tsk.membership_degrees([0.5, 0.5]), plain.membership_degrees([0.5, 0.5]))


def test_shoulders_are_per_rule_with_no_running_max() -> None:
    # rule 1 has a big centre (4) on input 1; rule 2's largest is input 2 (centre 2), and must get the
    # shoulder even though the lab code's running max (4, carried over from rule 1) would be bigger.
    tsk = TSK([[4.0, 0.0], [1.0, 2.0]], [[1.0, 1.0], [1.0, 1.0]], [0.0, 1.0], shoulders=True)
    above, below = shoulder_masks(tsk.centres)
    assert above.tolist() == [[True, False], [False, True]]
    assert below.tolist() == [[False, True], [True, False]]
    mu = tsk.membership_degrees([3.0, 9.0])
    assert mu[1, 1] == 1.0  # above rule 2's largest centre
    assert mu[1, 0] == pytest.approx(math.exp(-4.0), rel=1e-15)  # above its smallest: the Gaussian side
    assert mu[0, 0] == pytest.approx(math.exp(-1.0), rel=1e-15)  # below rule 1's largest centre


def test_one_input_with_shoulders_is_flat() -> None:
    tsk = TSK([[1.0], [3.0]], [[0.5], [0.5]], [1.0, -1.0], shoulders=True)
    np.testing.assert_array_equal(tsk.firing_strengths([[-5.0], [2.0], [40.0]]), np.ones((3, 2)))
    np.testing.assert_allclose(tsk.output([[-5.0], [2.0]]), [0.0, 0.0], atol=1e-15)


# -- one definition for single, batch and swarm -------------------------------------------------


@pytest.mark.parametrize("shoulders", [False, True])
def test_batch_equals_loop_over_single(shoulders: bool) -> None:
    tsk = random_tsk(1, shoulders=shoulders)
    x = np.random.default_rng(2).uniform(-1, 11, (64, 4))
    batch = tsk.infer(x)
    for b in range(len(x)):
        one = tsk.infer(x[b])
        assert one.output.shape == ()
        for name in ("membership_degrees", "firing_strengths", "normalised_firing_strengths", "output"):
            np.testing.assert_array_equal(getattr(batch, name)[b], getattr(one, name))


@pytest.mark.parametrize("shoulders", [False, True])
def test_swarm_equals_loop_over_controllers(shoulders: bool) -> None:
    swarm = random_tsk(3, swarm_size=7, shoulders=shoulders)
    x = np.random.default_rng(4).uniform(-1, 11, (7, 16, 4))  # (P, B, n)
    y = swarm.output(x)
    assert y.shape == (7, 16)
    mu = swarm.membership_degrees(x)
    assert mu.shape == (7, 16, 10, 4)
    lockstep = swarm.output(x[:, 0])  # (P, n): one input vector per controller
    for p in range(7):
        member = swarm.controller(p)
        np.testing.assert_array_equal(y[p], member.output(x[p]))
        np.testing.assert_array_equal(mu[p], member.membership_degrees(x[p]))
        assert lockstep[p] == member.output(x[p, 0])
    np.testing.assert_array_equal(swarm.input_gradient(x)[2], swarm.controller(2).input_gradient(x[2]))
    assert TSK.stack([swarm.controller(p) for p in range(7)]) == swarm


def test_swarm_rejects_inputs_without_the_particle_axis() -> None:
    swarm = random_tsk(3, swarm_size=7)
    with pytest.raises(ValueError, match=r"\(P, n\) or \(P, B, n\)"):
        swarm.output(np.zeros((5, 4)))
    with pytest.raises(ValueError, match="n=4"):
        random_tsk(1).output(np.zeros((5, 3)))


# -- torch path ---------------------------------------------------------------------------------


@pytest.mark.parametrize("shoulders", [False, True])
def test_torch_equals_numpy(shoulders: bool) -> None:
    swarm = random_tsk(5, swarm_size=4, shoulders=shoulders)
    x = np.random.default_rng(6).uniform(-1, 11, (4, 32, 4))
    ref = swarm.infer(x)
    got = swarm.infer(torch.tensor(x, dtype=torch.float64))
    for name in (
        "membership_degrees",
        "log_firing_strengths",
        "firing_strengths",
        "normalised_firing_strengths",
    ):
        t = getattr(got, name)
        assert isinstance(t, torch.Tensor) and t.dtype == torch.float64
        np.testing.assert_allclose(t.numpy(), getattr(ref, name), rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(got.output.numpy(), ref.output, rtol=0, atol=1e-12)


@pytest.mark.parametrize("shoulders", [False, True])
def test_autograd_gradient_equals_input_gradient(shoulders: bool) -> None:
    tsk = random_tsk(7, shoulders=shoulders)
    x = np.random.default_rng(8).uniform(-1, 9, (200, 4))
    xt = torch.tensor(x, requires_grad=True)
    tsk.output(xt).sum().backward()
    assert xt.grad is not None
    analytic = tsk.input_gradient(x)
    assert analytic.shape == x.shape
    np.testing.assert_allclose(xt.grad.numpy(), analytic, rtol=1e-10, atol=1e-12)


@pytest.mark.parametrize("shoulders", [False, True])
def test_input_gradient_equals_finite_differences(shoulders: bool) -> None:
    tsk = random_tsk(9, shoulders=shoulders)
    x = np.random.default_rng(10).uniform(0, 8, (100, 4))
    h = 1e-6
    numeric = np.stack(
        [(tsk.output(x + h * np.eye(4)[j]) - tsk.output(x - h * np.eye(4)[j])) / (2 * h) for j in range(4)],
        -1,
    )
    np.testing.assert_allclose(tsk.input_gradient(x), numeric, rtol=1e-5, atol=1e-6)


def test_torch_float32_far_inputs_stay_finite() -> None:
    tsk = random_tsk(11)
    x = torch.full((3, 4), 1e30, dtype=torch.float32, requires_grad=True)
    y = tsk.output(x)
    y.sum().backward()
    assert y.dtype == torch.float32 and torch.isfinite(y).all()
    assert x.grad is not None and torch.isfinite(x.grad).all()


# -- underflow and bad inputs ---------------------------------------------------------------------


def test_underflow_gives_the_exact_weighted_average() -> None:
    # x = 0, log Phi = -1000 and -1001: both firing strengths underflow, eq. 3 is still defined
    tsk = TSK([[math.sqrt(1000.0)], [math.sqrt(1001.0)]], [[1.0], [1.0]], [1.0, -2.0])
    inf = tsk.infer([0.0])
    assert inf.firing_strengths.tolist() == [0.0, 0.0]  # the naive sum Phi a / sum Phi would be 0/0
    w1 = 1.0 / (1.0 + math.exp(-1.0))
    np.testing.assert_allclose(inf.normalised_firing_strengths, [w1, 1 - w1], rtol=1e-12)
    assert inf.output == pytest.approx(w1 * 1.0 + (1 - w1) * -2.0, abs=1e-12)
    np.testing.assert_allclose(inf.log_firing_strengths, [-1000.0, -1001.0], rtol=1e-14)


def test_far_inputs_fall_back_to_the_rule_with_the_largest_log_firing() -> None:
    tsk = TSK([[0.0, 0.0], [1.0, 1.0]], [[0.01, 0.01], [0.01, 0.01]], [3.0, -3.0])
    for x in ([100.0, 100.0], [10.0, 10.0], [1e6, 1e6], [-1e6, -1e6]):
        y = tsk.output(x)
        assert y == (-3.0 if x[0] > 0 else 3.0)  # the nearer rule takes all the weight
        assert np.isfinite(tsk.input_gradient(x)).all()
    # far enough, float64 cannot tell the rules apart (and |z| is capped near 4.7e153): they share the
    # weight; the output stays finite and inside the consequents
    y = tsk.output(np.array([[1e300, 1e300], [1e308, -1e308], [-1e308, -1e308]]))
    assert np.isfinite(y).all() and (np.abs(y) <= 3.0).all()


@pytest.mark.parametrize("bad", [math.nan, math.inf, -math.inf])
def test_non_finite_inputs_raise(bad: float) -> None:
    tsk = random_tsk(12)
    x = np.ones((3, 4))
    x[1, 2] = bad
    for method in (tsk.output, tsk.infer, tsk.firing_strengths, tsk.input_gradient):
        with pytest.raises(ValueError, match=r"finite.*index \(1, 2\)"):
            method(x)
    with pytest.raises(ValueError, match="finite"):
        tsk.output(torch.tensor(x))


def test_invalid_parameters_raise() -> None:
    with pytest.raises(ValueError, match="positive"):
        TSK([[0.0]], [[0.0]], [1.0])
    with pytest.raises(ValueError, match="finite"):
        TSK([[math.nan]], [[1.0]], [1.0])
    with pytest.raises(ValueError, match="input names"):
        TSK([[0.0, 1.0]], [[1.0, 1.0]], [1.0], input_names=("a",))
    with pytest.raises(ValueError, match="identifiers"):
        TSK([[0.0]], [[1.0]], [1.0], input_names=("two words",))
    with pytest.raises(ValueError, match="consequents"):
        TSK([[0.0]], [[1.0]], [1.0, 2.0])


def test_parameters_are_read_only_copies() -> None:
    m = np.zeros((2, 4))
    tsk = TSK(m, np.ones((2, 4)), np.zeros(2))
    m[0, 0] = 5.0
    assert tsk.centres[0, 0] == 0.0
    with pytest.raises(ValueError):
        tsk.centres[0, 0] = 1.0


@settings(max_examples=40, deadline=None)
@given(
    seed=st.integers(0, 2**32 - 1),
    x=st.lists(st.floats(-1e6, 1e6, allow_nan=False), min_size=4, max_size=4),
)
def test_output_is_a_convex_combination_of_the_consequents(seed: int, x: list[float]) -> None:
    tsk = random_tsk(seed)
    inf = tsk.infer(x)
    w = inf.normalised_firing_strengths
    assert np.all(w >= 0) and w.sum() == pytest.approx(1.0, abs=1e-12)
    assert tsk.consequents.min() - 1e-12 <= inf.output <= tsk.consequents.max() + 1e-12


# -- particles and bounds -------------------------------------------------------------------------


def test_particle_layout_and_round_trip() -> None:
    assert particle_length() == 90
    rng = np.random.default_rng(13)
    particles = rng.uniform(0.3, 1.0, (5, 90))
    swarm = TSK.from_particles(particles)
    assert swarm.swarm_size == 5 and swarm.n_rules == 10 and swarm.n_inputs == 4
    # rule k occupies [9k, 9k + 9): 4 centres, 4 widths, 1 consequent
    p, k = 3, 6
    np.testing.assert_array_equal(swarm.centres[p, k], particles[p, 9 * k : 9 * k + 4])
    np.testing.assert_array_equal(swarm.widths[p, k], particles[p, 9 * k + 4 : 9 * k + 8])
    assert swarm.consequents[p, k] == particles[p, 9 * k + 8]
    np.testing.assert_array_equal(swarm.to_particles(), particles)
    single = TSK.from_particles(particles[1])
    np.testing.assert_array_equal(single.to_particles(), particles[1])
    m, s, a = particles_to_parameters(particles)
    np.testing.assert_array_equal(parameters_to_particles(m, s, a), particles)
    with pytest.raises(ValueError, match="R \\* 9"):
        particles_to_parameters(np.zeros(91))


def test_bounds_in_the_particle_layout() -> None:
    lower, upper = ParticleBounds().arrays()
    assert lower.shape == upper.shape == (90,)
    lo = TSK.from_particles(lower)
    hi = TSK.from_particles(upper)
    assert (lo.centres == 0).all() and (hi.centres == 5).all()
    assert (lo.widths == 0.3).all() and (hi.widths == 1).all()
    assert (lo.consequents == -3).all() and (hi.consequents == 3).all()
    x = ParticleBounds().sample(np.random.default_rng(14), 50)
    assert x.shape == (50, 90) and (x >= lower).all() and (x <= upper).all()
    a = ParticleBounds().sample(np.random.default_rng(14), 50)
    np.testing.assert_array_equal(a, x)  # same seed, same draw
    with pytest.raises(ValueError, match="positive"):
        ParticleBounds(widths=(0.0, 1.0))
