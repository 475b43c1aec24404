"""Tests of the .fll/.fis exports; pyfuzzylite (an independent engine) is the reference."""

from __future__ import annotations

import math
import re
from typing import Any

import numpy as np
import pytest

from xfuzzy.fuzzy import ParticleBounds
from xfuzzy.fuzzy.export import gaussian_sigma, to_fis, to_fll
from xfuzzy.fuzzy.fll_read import from_fll
from xfuzzy.fuzzy.tsk import TSK

WIDE = ParticleBounds(centres=(-1.0, 8.0), widths=(0.1, 2.0), consequents=(-3.0, 3.0))


def random_tsk(seed: int, shoulders: bool = False, bounds: ParticleBounds = WIDE) -> TSK:
    return TSK.uniform(np.random.default_rng(seed), bounds=bounds, shoulders=shoulders)


def random_inputs(seed: int, tsk: TSK, n: int = 3000) -> np.ndarray:
    rng = np.random.default_rng(seed)
    x = rng.uniform(-1.0, 11.0, (n, tsk.n_inputs))
    x[:200] = 10.0  # the out-of-range sentinel on every sector
    x[200:400] = tsk.centres[rng.integers(0, tsk.n_rules, 200)]  # exactly at the centres (shoulder edges)
    x[400:600] = rng.uniform(0.0, 5.0, (200, tsk.n_inputs))  # where the rules live
    return x


def fuzzylite_engine(text: str) -> Any:
    fl = pytest.importorskip("fuzzylite")
    engine = fl.FllImporter().from_string(text)
    errors: list[str] = []
    assert engine.is_ready(errors), errors
    return engine


def fuzzylite_evaluate(engine: Any, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Return pyfuzzylite's (output (B,), activation degree of each rule (B, R))."""
    for j, variable in enumerate(engine.input_variables):
        variable.value = x[:, j]
    engine.process()
    y = np.asarray(engine.output_variables[0].value, dtype=np.float64)
    activation = np.stack([np.asarray(r.activation_degree) for r in engine.rule_blocks[0].rules], axis=-1)
    return y, activation


@pytest.mark.parametrize("shoulders", [False, True])
def test_pyfuzzylite_matches_output_and_rule_activations(shoulders: bool) -> None:
    worst_output = worst_firing = 0.0
    compared = 0
    for seed in range(5):
        tsk = random_tsk(seed, shoulders)
        engine = fuzzylite_engine(to_fll(tsk))
        x = random_inputs(100 + seed, tsk)
        y_ref, phi_ref = fuzzylite_evaluate(engine, x)
        ours = tsk.infer(x)
        worst_firing = max(worst_firing, float(np.abs(phi_ref - ours.firing_strengths).max()))
        ok = phi_ref.sum(-1) > 1e-200  # skip points where fuzzylite's own sum underflows
        compared += int(ok.sum())
        worst_output = max(worst_output, float(np.abs(y_ref[ok] - ours.output[ok]).max()))
    print(f"pyfuzzylite vs xfuzzy, shoulders={shoulders}: {compared} points, max |dy| = {worst_output:.3g}, "
          f"max |dPhi| = {worst_firing:.3g}")  # fmt: skip
    assert compared > 10_000
    assert worst_firing <= 1e-12
    assert worst_output <= 1e-12


def test_pyfuzzylite_reads_the_structure_we_mean() -> None:
    fl = pytest.importorskip("fuzzylite")
    tsk = random_tsk(7)
    engine = fuzzylite_engine(to_fll(tsk, name="wall_follower"))
    assert engine.name == "wall_follower"
    assert [v.name for v in engine.input_variables] == list(tsk.input_names)
    (output,) = engine.output_variables
    assert output.name == "steer" and output.aggregation is None
    assert isinstance(output.defuzzifier, fl.WeightedAverage)
    assert [t.value for t in output.terms] == tsk.consequents.tolist()
    (block,) = engine.rule_blocks
    assert isinstance(block.conjunction, fl.AlgebraicProduct) and isinstance(block.activation, fl.General)
    assert len(block.rules) == tsk.n_rules
    term = engine.input_variables[2].terms[4]
    assert isinstance(term, fl.Gaussian)
    assert term.mean == tsk.centres[4, 2] and term.standard_deviation == tsk.widths[4, 2] / math.sqrt(2)


@pytest.mark.parametrize("shoulders", [False, True])
def test_fll_round_trip_is_exact(shoulders: bool) -> None:
    for seed in range(10):
        tsk = random_tsk(seed, shoulders)
        text = to_fll(tsk)
        back = from_fll(text)
        assert back == tsk  # bit-for-bit arrays, names and shoulders
        assert to_fll(back) == text
    named = TSK([[0.1, 0.2]], [[0.3, 0.4]], [0.5], input_names=("side", "front"), output_name="yaw")
    assert from_fll(to_fll(named)) == named


def test_fll_text_form() -> None:
    tsk = TSK([[0.5, 2.0], [-1.0, 4.5]], [[1.0, 0.5], [0.3, 2.0]], [-0.3, 1.25])
    lines = to_fll(tsk).splitlines()
    assert lines[0] == "Engine: xfuzzy_tsk"
    assert "  term: r2 Gaussian -1.0 0.21213203435596423  # m=-1.0 s=0.3" in lines
    assert "  term: r2 Constant 1.25" in lines
    assert "  rule: if S1 is r2 and S2 is r2 then steer is r2" in lines
    assert "  # IF S1 is VS(-1.00, 0.30) AND S2 is H(4.50, 2.00) THEN steer = 1.25" in lines
    assert "  defuzzifier: WeightedAverage TakagiSugeno" in lines
    shouldered = to_fll(TSK(tsk.centres, tsk.widths, tsk.consequents, shoulders=True)).splitlines()
    assert "  term: r1 GaussianProduct -inf 0.7071067811865475 0.5 0.7071067811865475  # m=0.5 s=1.0" in shouldered
    assert "  term: r1 GaussianProduct 2.0 0.35355339059327373 inf 0.35355339059327373  # m=2.0 s=0.5" in shouldered


def test_fll_without_width_comments_reads_sigma_times_sqrt2() -> None:
    tsk = random_tsk(3)
    text = re.sub(r"\s*#.*", "", to_fll(tsk))
    back = from_fll(text)
    np.testing.assert_array_equal(back.centres, tsk.centres)
    np.testing.assert_allclose(back.widths, tsk.widths, rtol=4e-16)
    np.testing.assert_array_equal(back.consequents, tsk.consequents)


@pytest.mark.parametrize(
    ("old", "new", "message"),
    [
        ("aggregation: none", "aggregation: Maximum", "aggregation"),
        ("conjunction: AlgebraicProduct", "conjunction: Minimum", "conjunction"),
        ("activation: General", "activation: First", "activation"),
        ("defuzzifier: WeightedAverage TakagiSugeno", "defuzzifier: Centroid", "defuzzifier"),
        ("then steer is r1", "then steer is r1 with 0.5", "weights"),
        ("if S1 is r1 and S2 is r1", "if S1 is r1 or S2 is r1", "antecedent"),
        ("if S1 is r1 and S2 is r1", "if S1 is r1 and S1 is r1", "antecedent"),
        ("term: r1 Gaussian 0.5", "term: r1 Triangle 0.5", "Gaussian"),
        ("term: r1 Constant -0.3", "term: r1 Linear -0.3", "Linear. term with 3 coefficients"),  # first order: n + 1
    ],
)
def test_fll_reader_refuses_what_is_not_this_tsk(old: str, new: str, message: str) -> None:
    text = to_fll(TSK([[0.5, 2.0]], [[1.0, 0.5]], [-0.3]))
    assert old in text
    with pytest.raises(ValueError, match=message):
        from_fll(text.replace(old, new, 1))


def test_fll_reader_refuses_misplaced_shoulders() -> None:
    tsk = TSK([[0.5, 2.0, 1.0]], [[1.0, 0.5, 0.7]], [-0.3], shoulders=True)
    text = to_fll(tsk)
    # move the "above" shoulder of S2 (largest centre) onto S3
    text = text.replace("r1 GaussianProduct 2.0 0.35355339059327373 inf", "r1 Gaussian 2.0 0.35355339059327373  #")
    sigma = repr(gaussian_sigma(0.7))
    assert f"r1 Gaussian 1.0 {sigma}" in text
    text = text.replace(f"r1 Gaussian 1.0 {sigma}", f"r1 GaussianProduct 1.0 {sigma} inf {sigma}")
    with pytest.raises(ValueError, match="largest centre"):
        from_fll(text)


def test_export_refuses_swarms_and_keyword_names() -> None:
    swarm = TSK.uniform(np.random.default_rng(0), swarm_size=2)
    with pytest.raises(ValueError, match="one controller"):
        to_fll(swarm)
    with pytest.raises(ValueError, match="keyword"):
        to_fll(TSK([[0.0]], [[1.0]], [0.0], input_names=("very",)))


# -- MATLAB .fis, checked with MATLAB's own membership formulas -----------------------------------


def _fis_sections(text: str) -> dict[str, dict[str, str]]:
    sections: dict[str, dict[str, str]] = {}
    current = ""
    for line in text.splitlines():
        if line.startswith("["):
            current = line.strip("[]")
            sections[current] = {}
        elif "=" in line:
            key, value = line.split("=", 1)
            sections[current][key] = value
        elif line.strip():
            sections[current][f"rule{len(sections[current]) + 1}"] = line
    return sections


def _matlab_mf(kind: str, p: list[float], x: np.ndarray) -> np.ndarray:
    # MATLAB: gaussmf(x, [sig c]) = exp(-(x-c)^2 / (2 sig^2)); gauss2mf(x, [sig1 c1 sig2 c2]) is the
    # left curve below c1, 1 between c1 and c2, the right curve above c2
    if kind == "gaussmf":
        return np.exp(-((x - p[1]) ** 2) / (2 * p[0] ** 2))
    with np.errstate(invalid="ignore"):
        left = np.where(x <= p[1], np.exp(-((x - p[1]) ** 2) / (2 * p[0] ** 2)), 1.0)
        right = np.where(x >= p[3], np.exp(-((x - p[3]) ** 2) / (2 * p[2] ** 2)), 1.0)
    return left * right


@pytest.mark.parametrize("shoulders", [False, True])
def test_fis_evaluates_like_the_tsk(shoulders: bool) -> None:
    tsk = random_tsk(21, shoulders)
    sections = _fis_sections(to_fis(tsk))
    system = sections["System"]
    assert system["Type"] == "'sugeno'" and system["AndMethod"] == "'prod'" and system["DefuzzMethod"] == "'wtaver'"
    assert int(system["NumRules"]) == tsk.n_rules and int(system["NumInputs"]) == tsk.n_inputs
    x = random_inputs(22, tsk, 1000)
    phi = np.ones((len(x), tsk.n_rules))
    for j in range(tsk.n_inputs):
        for i in range(tsk.n_rules):
            _, kind, params = re.fullmatch(
                r"'(\w+)':'(\w+)',\[(.*)\]", sections[f"Input{j + 1}"][f"MF{i + 1}"]
            ).groups()  # type: ignore[union-attr]
            p = [float(v) for v in params.split()]
            if kind == "gaussmf":
                assert p == [gaussian_sigma(tsk.widths[i, j]), tsk.centres[i, j]]
            phi[:, i] *= _matlab_mf(kind, p, x[:, j])
    consequents = [float(sections["Output1"][f"MF{i + 1}"].split("[")[1].rstrip("]")) for i in range(tsk.n_rules)]
    assert consequents == tsk.consequents.tolist()
    rules = [v for k, v in sections["Rules"].items() if k.startswith("rule")]
    assert rules[3] == "4 4 4 4, 4 (1) : 1"
    ok = phi.sum(-1) > 1e-200
    y = (phi @ np.asarray(consequents)) / phi.sum(-1)
    np.testing.assert_allclose(y[ok], tsk.output(x)[ok], rtol=0, atol=1e-12)
    np.testing.assert_allclose(phi, tsk.firing_strengths(x), rtol=0, atol=1e-12)


def test_where_every_firing_underflows_pyfuzzylite_fails_and_the_file_says_so() -> None:
    """Narrow widths, inputs far from every rule: every Phi_i underflows in float64. pyfuzzylite's weighted
    average is then 0/0 (nan) while xfuzzy's log-space eq. 3 stays exact; the exported description warns."""
    tsk = TSK(centres=[[0.5, 0.5], [1.0, 1.0]], widths=[[0.05, 0.05], [0.05, 0.05]], consequents=[1.0, -1.0])
    text = to_fll(tsk)
    assert "underflows" in text.splitlines()[1] and "nan" in text.splitlines()[1]
    engine = fuzzylite_engine(text)
    x = np.array([[9.0, 9.0], [9.0, 0.5], [6.0, 7.0]])
    y_ref, phi_ref = fuzzylite_evaluate(engine, x)
    assert (phi_ref == 0.0).all()  # every firing strength underflowed in pyfuzzylite too
    assert np.isnan(y_ref).all()
    ours = tsk.output(x)
    assert np.isfinite(ours).all()
    # the exact limit: the rule with the larger log-firing wins (rule 2's centre 1.0 is nearer to 9 and 6, 7)
    log_phi = tsk.log_firing_strengths(x)
    assert (ours == np.where(log_phi[:, 1] > log_phi[:, 0], -1.0, 1.0)).all()
