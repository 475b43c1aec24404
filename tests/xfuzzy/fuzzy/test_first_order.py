"""First-order rules (u_i = a_i0 + sum_j a_ij S_j) against independent references: pyfuzzylite's Linear
terms, torch autograd, a direct evaluation of eq. 3; their files, bundles and words."""

from __future__ import annotations

import json

import numpy as np
import pytest

from xfuzzy.bundle import BundleError, load_bundle, save_bundle
from xfuzzy.fuzzy.export import to_fis, to_fll
from xfuzzy.fuzzy.fll_read import from_fll
from xfuzzy.fuzzy.labels import rule_table
from xfuzzy.fuzzy.particles import particle_length
from xfuzzy.fuzzy.tsk import TSK


def first_order(seed: int, rules: int = 6, input_range: tuple[float, float] | None = (0.0, 3.0)) -> TSK:
    rng = np.random.default_rng(seed)
    m = rng.uniform(0.2, 2.8, (rules, 4))
    s = rng.uniform(0.2, 1.2, (rules, 4))
    a = np.c_[rng.uniform(-1.5, 1.5, rules), rng.uniform(-1.0, 1.0, (rules, 4))]
    return TSK(m, s, a, input_range=input_range)


def test_the_output_is_eq3_over_the_rules_linear_commands() -> None:
    tsk = first_order(0, input_range=None)
    x = np.random.default_rng(1).uniform(0.0, 3.0, (500, 4))
    phi = np.exp(-(((x[:, None, :] - tsk.centres) / tsk.widths) ** 2).sum(-1))  # (B, R), eqs. 2 and 4
    u = tsk.consequents[:, 0] + x @ tsk.consequents[:, 1:].T  # (B, R)
    np.testing.assert_allclose(tsk.output(x), (phi * u).sum(1) / phi.sum(1), rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(tsk.rule_outputs(x), u, rtol=0, atol=1e-12)
    assert tsk.order == 1 and tsk.first_order
    assert TSK([[1.0]], [[1.0]], [0.5]).order == 0


def test_the_inputs_are_clamped_before_the_linear_part_too() -> None:
    tsk = first_order(2)
    x = np.array([[10.0, 10.0, 10.0, 10.0]])
    np.testing.assert_array_equal(tsk.output(x), tsk.output(np.full((1, 4), 3.0)))


def test_the_input_gradient_is_torchs() -> None:
    torch = pytest.importorskip("torch")
    tsk = first_order(3)
    x = np.random.default_rng(4).uniform(0.1, 2.9, (64, 4))  # inside the universe: the clamp is not flat there
    t = torch.tensor(x, requires_grad=True)
    tsk.output(t).sum().backward()
    assert t.grad is not None
    np.testing.assert_allclose(tsk.input_gradient(x), t.grad.numpy(), rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(tsk.output(torch.tensor(x)).numpy(), tsk.output(x), rtol=0, atol=1e-12)


def test_pyfuzzylite_reads_the_linear_terms_and_agrees() -> None:
    fl = pytest.importorskip("fuzzylite")
    for seed in range(3):
        tsk = first_order(10 + seed)
        text = to_fll(tsk)
        assert "Linear" in text and "Constant" not in text
        engine = fl.FllImporter().from_string(text)
        errors: list[str] = []
        assert engine.is_ready(errors), errors
        x = np.random.default_rng(seed).uniform(-0.5, 3.5, (400, 4))
        for j, variable in enumerate(engine.input_variables):
            variable.value = x[:, j]
        engine.process()
        ref = np.asarray(engine.output_variables[0].value, dtype=np.float64)
        np.testing.assert_allclose(tsk.output(x), ref, rtol=1e-9, atol=1e-9)
        assert from_fll(text) == tsk  # bit for bit


def test_the_fis_writes_linear_outputs_coefficients_first() -> None:
    tsk = first_order(5, rules=2)
    lines = [line for line in to_fis(tsk).splitlines() if "'linear'" in line]
    assert len(lines) == 2
    coeffs = [float(v) for v in lines[0].split("[")[1].rstrip("]").split()]
    np.testing.assert_array_equal(coeffs, [*tsk.consequents[0, 1:], tsk.consequents[0, 0]])


def test_an_fll_whose_linear_terms_have_the_wrong_length_is_one_error() -> None:
    text = to_fll(first_order(6, rules=2))
    lines = text.splitlines()
    k = next(i for i, line in enumerate(lines) if " Linear " in line)
    lines[k] = lines[k].rsplit(" ", 1)[0]  # one coefficient short
    with pytest.raises(ValueError, match="Linear' term with 5 coefficients") as err:
        from_fll("\n".join(lines))
    assert "\n" not in str(err.value)


def test_a_first_order_bundle_round_trips_and_an_order_mismatch_is_refused(tmp_path) -> None:
    tsk = first_order(7)
    folder = save_bundle(tsk, tmp_path / "fo")
    assert load_bundle(folder) == tsk
    model = json.loads((folder / "model.json").read_text())
    assert model["config"]["order"] == 1
    assert model["weights"]["tensors"]["consequents"]["shape"] == [6, 5]
    model["config"]["order"] = 0  # read as the paper's kind: the weights do not fit
    (folder / "model.json").write_text(json.dumps(model))
    with pytest.raises(BundleError, match="consequents"):
        load_bundle(folder)
    model["config"]["order"] = 2
    (folder / "model.json").write_text(json.dumps(model))
    with pytest.raises(BundleError, match=r"config\.order"):
        load_bundle(folder)


def test_the_rule_table_says_the_command_around_the_rules_centres() -> None:
    tsk = TSK([[0.8, 2.0]], [[0.4, 0.5]], [[-1.2 - 0.9 * 0.8 + 0.3 * 2.0, 0.9, -0.3]], input_range=(0.0, 3.0))
    row = rule_table(tsk).rows[0]
    assert row.command_text() == "-1.20 + 0.90 (S1 - 0.80) - 0.30 (S2 - 2.00)"
    assert row.consequent == pytest.approx(float(tsk.output([0.8, 2.0])))  # its command at its centre
    assert row.text().endswith("THEN steer = -1.20 + 0.90 (S1 - 0.80) - 0.30 (S2 - 2.00)")
    table = rule_table(tsk)
    assert type(table).from_dict(table.to_dict()) == table


def test_the_particle_layout_holds_every_coefficient() -> None:
    tsk = first_order(8)
    p = tsk.to_particles()
    assert p.shape == (particle_length(6, 4, order=1),) == (6 * 13,)
    assert TSK.from_particles(p, order=1, input_range=(0.0, 3.0)) == tsk


def test_each_rules_part_of_a_decision_is_its_weight_times_its_linear_command() -> None:
    from xfuzzy.explain.rules import check_weighted_sum, firing_trace
    from xfuzzy.explain.why import decision

    tsk = first_order(9)
    x = np.array([0.7, 1.3, 2.2, 2.9])
    d = decision(tsk, x)
    w = tsk.normalised_firing_strengths(x)
    u = tsk.consequents[:, 0] + tsk.consequents[:, 1:] @ x
    np.testing.assert_allclose(d.contributions, w * u, rtol=0, atol=1e-12)
    assert d.contributions.sum() == pytest.approx(float(tsk.output(x)), abs=1e-12)
    trace = firing_trace(tsk, np.random.default_rng(2).uniform(0, 3, (50, 4)))
    assert check_weighted_sum(tsk, trace).ok
    u_centre = tsk.consequents[:, 0] + (tsk.consequents[:, 1:] * tsk.centres).sum(1)
    np.testing.assert_allclose(trace.consequents, u_centre, rtol=0, atol=1e-12)


def test_refitted_first_order_consequents_reproduce_a_first_order_controller() -> None:
    from xfuzzy.fuzzy.simplify import refit_consequents

    target = first_order(11)
    start = TSK(target.centres, target.widths, np.zeros_like(target.consequents), input_range=target.input_range)
    x = np.random.default_rng(3).uniform(0.0, 3.0, (2000, 4))
    fitted = refit_consequents(start, x, target.output(x))
    np.testing.assert_allclose(fitted.output(x), target.output(x), atol=1e-6)
