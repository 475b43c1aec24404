"""Interpretability measures against hand-computed values, and the input universe (lock-range) against
pyfuzzylite and torch autograd."""

import math

import numpy as np
import pytest
import torch

from xfuzzy.fuzzy.export import to_fll
from xfuzzy.fuzzy.fll_read import from_fll
from xfuzzy.fuzzy.interpretability import (
    EpisodeMeasures,
    chattering,
    coverage,
    distinguishability,
    measure,
    rules_used,
    strongest_rule_shares,
)
from xfuzzy.fuzzy.labels import LabelScale, label_by_mass, rule_table
from xfuzzy.fuzzy.tsk import TSK


def two_rules(**kw) -> TSK:
    return TSK(centres=[[0.0, 1.0], [2.0, 2.0]], widths=[[1.0, 1.0], [0.5, 0.5]], consequents=[1.0, -1.0], **kw)


def test_coverage_counts_inputs_whose_strongest_raw_firing_reaches_eps():
    tsk = two_rules()
    # rule 1 at (0, 1): Phi = 1; at (1, 1): exp(-1) = 0.368; rule 2 at (2, 2): 1; far away: tiny
    x = np.array([[0.0, 1.0], [1.0, 1.0], [2.0, 2.0], [6.0, 6.0]])
    assert coverage(tsk, x, 0.1) == 0.75
    assert coverage(tsk, x, 0.5) == 0.5
    assert coverage(tsk, x, 1.0) == 0.5  # exactly 1 at a rule's centre
    assert coverage(tsk, np.zeros((0, 2)), 0.1) == 1.0


def test_rules_used_and_shares():
    tsk = two_rules()
    x = np.array([[0.0, 1.0]] * 99 + [[2.0, 2.0]])
    assert strongest_rule_shares(tsk, x).tolist() == [0.99, 0.01]
    assert rules_used(tsk, x) == 2
    assert rules_used(tsk, x, share=0.02) == 1


def test_near_identical_membership_functions_are_indistinguishable_and_shared_ones_count_once():
    tsk = TSK(
        centres=[[0.5, 0.5], [0.51, 2.5], [2.9, 1.0]],
        widths=[[0.4, 0.4], [0.4, 0.4], [0.3, 0.3]],
        consequents=[1.0, 0.0, -1.0],
        input_range=(0.0, 3.0),
    )
    d = distinguishability(tsk)
    assert d["per_input"]["S1"] > 0.95
    assert d["pairs"]["S1"] == [1, 2]
    # S2: centres 0.5, 2.5, 1.0 -> the closest pair is 0.5 / 1.0 (widths 0.4 / 0.3): partial overlap
    assert 0.05 < d["per_input"]["S2"] < 0.6
    assert d["max"] == d["per_input"]["S1"]
    # rules 1 and 2 sharing one term of S1 (as a simplification leaves them): S1 has two terms, far apart
    shared_centres = tsk.centres.copy()
    shared_centres[1, 0] = 0.5
    shared = TSK(shared_centres, tsk.widths, tsk.consequents, input_range=(0.0, 3.0))
    assert distinguishability(shared)["per_input"]["S1"] < 0.01


def test_jaccard_of_far_apart_functions_is_zero_and_of_flat_shoulders_is_one():
    far = TSK(centres=[[0.0], [30.0]], widths=[[0.3], [0.3]], consequents=[0.0, 1.0])
    assert distinguishability(far)["max"] < 1e-12
    # with shoulders "both" a one-input rule base has mu = 1 everywhere: one "any value" term, nothing to tell apart
    flat = TSK(centres=[[0.0], [2.0]], widths=[[0.3], [0.3]], consequents=[0.0, 1.0], shoulders=True)
    assert distinguishability(flat)["max"] == 0.0


def test_chattering_of_an_alternating_command():
    assert chattering([-1.0, 1.0] * 10) == (1.0, 2.0)
    assert chattering([0.05, -0.05] * 10) == (0.0, pytest.approx(0.1))  # inside the band: no swing
    # a slow sweep from -0.5 to +0.5 and back through the band: two swings over 8 changes
    rate, change = chattering([-0.5, -0.2, 0.0, 0.2, 0.5, 0.2, 0.0, -0.2, -0.5])
    assert rate == 2 / 8 and change == pytest.approx(2.0 / 8)
    assert chattering([0.3]) == (0.0, 0.0)


def test_episode_measures_batched_equal_one_robot_at_a_time():
    rng = np.random.default_rng(0)
    steer = rng.normal(0, 0.3, (50, 4))
    strongest = np.log(rng.uniform(0.01, 1.0, (50, 4)))
    running = np.ones((50, 4), dtype=bool)
    running[30:, 2] = False  # robot 2 fails after 30 steps
    batch = EpisodeMeasures(4)
    for t in range(50):
        batch.add(steer[t], strongest[t], running[t])
    for k in range(4):
        one = EpisodeMeasures(1)
        for t in range(50):
            if running[t, k]:
                one.add(steer[t, k : k + 1], strongest[t, k : k + 1], np.array([True]))
        assert one.coverage()[0] == batch.coverage()[k]
        assert one.swing_rate()[0] == batch.swing_rate()[k]
        assert one.mean_abs_change()[0] == pytest.approx(batch.mean_abs_change()[k])
    assert batch.steps.tolist() == [50, 50, 30, 50]


def test_measure_pools_inputs_and_reports_the_worst_run():
    tsk = two_rules()
    report = measure(tsk, [[[0.0, 1.0]] * 3, [[6.0, 6.0]] * 1], [[1.0, -1.0, 1.0], [0.0]])
    assert report.coverage["0.1"] == 0.75 and report.steps == 4
    assert report.swing_rate_max == 1.0 and report.swing_rate_mean == 0.5


def test_input_range_clamps_like_lock_range():
    tsk = two_rules(input_range=(0.0, 3.0))
    assert float(tsk.output([10.0, 10.0])) == float(tsk.output([3.0, 3.0]))
    assert float(tsk.output([-4.0, 1.0])) == float(tsk.output([0.0, 1.0]))
    np.testing.assert_array_equal(tsk.clamp_inputs([[10.0, 2.5]]), [[3.0, 2.5]])
    # beyond the universe the command is flat: the analytic gradient is 0 and agrees with autograd
    x = torch.tensor([[10.0, 2.5], [1.2, 0.4], [-1.0, 3.5]], dtype=torch.float64, requires_grad=True)
    tsk.output(x).sum().backward()
    assert x.grad is not None
    np.testing.assert_allclose(tsk.input_gradient(x.detach().numpy()), x.grad.numpy(), atol=1e-12)
    assert x.grad[0, 0] == 0 and x.grad[2, 0] == 0 and x.grad[2, 1] == 0
    with pytest.raises(ValueError, match="input_range"):
        two_rules(input_range=(3.0, 0.0))


def test_fll_carries_the_universe_and_pyfuzzylite_recomputes_every_firing_from_it_alone():
    fl = pytest.importorskip("fuzzylite")
    rng = np.random.default_rng(1)
    tsk = TSK(rng.uniform(0, 3, (10, 4)), rng.uniform(0.3, 1.5, (10, 4)), rng.uniform(-3, 3, 10), input_range=(0, 3))
    text = to_fll(tsk)
    assert text.count("lock-range: true") == 4 and text.count("range: 0.0 3.0") == 4
    assert from_fll(text) == tsk
    engine = fl.FllImporter().from_string(text)
    # lidar-like inputs: in range below 3 m, or the sentinel 10 (which the rules read as 3 m)
    x = np.where(rng.uniform(size=(40, 4)) < 0.4, 10.0, rng.uniform(0.3, 2.99, (40, 4)))
    phi = tsk.firing_strengths(x)
    for k in range(len(x)):
        for j, name in enumerate(tsk.input_names):
            engine.input_variable(name).value = float(x[k, j])
        engine.process()
        fired = np.array([float(np.ravel(rule.activation_degree)[0]) for rule in engine.rule_block("rules").rules])
        np.testing.assert_allclose(fired, phi[k], rtol=1e-9, atol=1e-300)
        steer = float(np.ravel(engine.output_variable("steer").value)[0])
        assert steer == pytest.approx(float(tsk.output(x[k])), abs=1e-9)


def test_fll_refuses_a_universe_on_some_inputs_only():
    text = to_fll(two_rules(input_range=(0.0, 3.0)))
    first = text.index("lock-range: true")
    with pytest.raises(ValueError, match="lock-range"):
        from_fll(text[:first] + "lock-range: false" + text[first + len("lock-range: true") :])


def test_labels_by_mass_over_the_universe():
    scale = LabelScale.for_universe(0.0, 3.0)
    assert (scale.short_from, scale.medium_from, scale.high_from) == (0.0, 1.0, 2.0)
    # centred at 1.9 m (Medium) but held at 1 above it (a shoulder): its mass in [0, 3] lies in [2, 3]
    assert scale.label(1.9) == "M"
    assert label_by_mass(1.9, 0.3, scale, (0.0, 3.0), "above") == "H"
    # a plain Gaussian on equal intervals keeps its centre's label; on the top of the universe: High
    assert label_by_mass(0.95, 1.5, scale, (0.0, 3.0)) == "S"
    assert label_by_mass(3.0, 0.5, scale, (0.0, 3.0)) == "H"
    # the rule table of a clamped controller uses those labels (S2 has the largest centre: shoulder above)
    tsk = TSK([[0.5, 1.9]], [[0.3, 0.3]], [0.2], input_range=(0.0, 3.0), shoulders=True)
    assert rule_table(tsk).cells()[0][1:3] == ["S(0.50, 0.30) or below", "H(1.90, 0.30) or above"]


def test_mass_integral_matches_numerical_integration():
    scale = LabelScale()
    m, s = 1.7, 0.9
    grid = np.linspace(-10, 12, 200001)
    mu = np.exp(-(((grid - m) / s) ** 2))
    masses = {name: float(np.trapezoid(mu * ((grid >= a) & (grid < b)), grid)) for name, a, b in scale.intervals()}
    assert max(masses, key=lambda k: masses[k]) == label_by_mass(m, s, scale)
    assert masses["S"] == pytest.approx(s * math.sqrt(math.pi) / 2 * (math.erf((2 - m) / s) - math.erf(-m / s)), 1e-3)
