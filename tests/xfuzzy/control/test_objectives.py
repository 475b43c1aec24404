import numpy as np
import pytest

from xfuzzy.control.objectives import ObjectiveAccumulator, ObjectiveConfig, normalise, step_terms


def test_terms_match_the_paper_by_hand():
    aux = np.array([[1.2, 0.9, 1.0, 1.0], [1.0, 0.8, 1.0, 0.8]])
    a, b = step_terms(aux, ObjectiveConfig(guard=False))
    # (1.2/1.0 + 0.9/1.0)/2 - 1 = 0.05 ; |0.9 - 0.8| = 0.1
    assert a[0] == pytest.approx(1 / 0.05) and b[0] == pytest.approx(1 / 0.1)
    assert np.isinf(a[1]) and np.isinf(b[1])  # exactly parallel, exactly on target: the paper divides by 0
    g1, g2 = step_terms(aux, ObjectiveConfig(guard=True, eps_smooth=0.1, eps_close=0.2))
    assert g1.tolist() == pytest.approx([10.0, 10.0]) and g2.tolist() == pytest.approx([5.0, 5.0])


def test_accumulator_multiplies_by_survival_time():
    cfg = ObjectiveConfig(guard=True)
    acc = ObjectiveAccumulator(2, cfg)
    aux = np.array([[1.2, 0.9, 1.0, 1.0], [1.2, 0.9, 1.0, 1.0]])
    for t in range(10):
        acc.add(aux, np.array([True, t < 4]))
    raw = acc.raw()
    a, b = step_terms(aux[:1], cfg)
    assert raw[:, 0].tolist() == [10, 4]
    assert raw[0, 1] == pytest.approx(10 * 10 * a[0]) and raw[1, 1] == pytest.approx(4 * 4 * a[0])
    assert raw[1, 2] == pytest.approx(16 * b[0])
    n = normalise(raw, 10, cfg)
    assert np.all((0 <= n) & (n <= 1)) and n[0, 0] == 1.0
    perfect = ObjectiveAccumulator(1, cfg)
    for _ in range(10):
        perfect.add(np.array([[1.0, 0.8, 1.0, 0.8]]), np.array([True]))
    assert perfect.normalised(10)[0].tolist() == pytest.approx([1.0, 1.0, 1.0])


def test_interpretability_pressure_by_hand():
    from xfuzzy.control.objectives import InterpretabilityPressure

    p = InterpretabilityPressure(coverage_target=0.8, swing_target=0.05, change_target=0.2)
    f = p.factor(np.array([0.8, 0.4, 1.0, 1.0]), np.array([0.0, 0.05, 0.1, 0.0]), np.array([0.2, 0.0, 0.0, 0.8]))
    assert f.tolist() == pytest.approx([1.0, 0.5, 0.5, 0.25])
    off = InterpretabilityPressure(enabled=False)
    assert off.factor(np.array([0.0]), np.array([1.0]), np.array([9.0])).tolist() == [1.0]
    with pytest.raises(ValueError):
        InterpretabilityPressure(coverage_target=0.0)
