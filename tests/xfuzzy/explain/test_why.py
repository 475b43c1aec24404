"""Each decision in words: the rule shares sum to the command the robot was sent, the raw firings are
pyfuzzylite's activations, and the sentence says the numbers it was made from."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from sim2d import load_world
from xfuzzy.bundle import save_bundle
from xfuzzy.control.rollout import RolloutConfig, rollout
from xfuzzy.explain.load import load_controller
from xfuzzy.explain.why import MAX_NAMED, NAMED_PULL, decision, parse_sentence, rule_words, why_at
from xfuzzy.fuzzy.export import to_fll
from xfuzzy.fuzzy.tsk import TSK

from ..fuzzy.test_export import fuzzylite_engine, fuzzylite_evaluate


def _controller(seed: int = 3) -> TSK:
    rng = np.random.default_rng(seed)
    return TSK(rng.uniform(0, 3, (10, 4)), rng.uniform(0.3, 1.5, (10, 4)), rng.uniform(-2, 2, 10), input_range=(0, 3))


def test_the_shares_sum_to_the_recorded_command_at_every_step_of_a_run() -> None:
    tsk = _controller()
    res = rollout(tsk, load_world("train"), config=RolloutConfig(max_steps=150, n_starts=2), record=True)
    assert res.sensor is not None and res.steer is not None
    checked = 0
    for k in range(2):
        for t in range(int(res.steps[0, k])):
            d = decision(tsk, res.sensor[t, k])
            assert abs(float(d.contributions.sum()) - float(res.steer[t, k])) <= 1e-9
            assert abs(d.command - float(res.steer[t, k])) <= 1e-9
            assert d.normalised.sum() == pytest.approx(1.0, abs=1e-12)
            checked += 1
    assert checked > 50


def test_raw_firings_are_pyfuzzylites_activations_and_the_command_its_output() -> None:
    tsk = _controller(5)
    engine = fuzzylite_engine(to_fll(tsk))
    x = np.random.default_rng(0).uniform(0.0, 3.5, (40, 4))
    y_ref, phi_ref = fuzzylite_evaluate(engine, x)
    for k in range(len(x)):
        d = decision(tsk, x[k])
        np.testing.assert_allclose(d.firing, phi_ref[k], rtol=1e-9, atol=1e-300)
        assert d.command == pytest.approx(float(y_ref[k]), abs=1e-9)


def test_the_sentence_names_the_rules_and_percentages_of_the_data() -> None:
    tsk = _controller(7)
    rng = np.random.default_rng(2)
    for x in rng.uniform(0.0, 3.0, (60, 4)):
        d = decision(tsk, x)
        data = d.to_dict()
        said = parse_sentence(data["sentence"])
        assert said == {int(k): v for k, v in data["named"].items()}
        pull = np.array([r["pull"] for r in data["rules"]])
        named = list(said)
        # the largest pulls, in order, until 90% of it or three rules
        assert named == [int(i) + 1 for i in np.argsort(-pull, kind="stable")[: len(named)]]
        assert len(named) == MAX_NAMED or pull[[n - 1 for n in named]].sum() >= NAMED_PULL
        for n in named:
            assert said[n] == round(100 * pull[n - 1])
            assert f"rule {n} ({rule_words(tsk)[n - 1]})" in data["sentence"]
        turn = "left" if d.command > 0 else "right"
        assert data["sentence"].startswith(f"turns {turn} at {abs(d.command):.2f} rad/s") or abs(d.command) < 0.005
        assert f"rule {d.strongest + 1}, fires at {d.firing[d.strongest]:.2f}" in data["sentence"]


def test_a_rule_base_that_pulls_one_way_is_said_so() -> None:
    tsk = TSK([[0.5], [2.5]], [[1.0], [1.0]], [-1.0, -0.5], input_names=("S1",), input_range=(0, 3))
    d = decision(tsk, [0.5])
    assert d.sentence().startswith("turns right at ")
    assert sum(parse_sentence(d.sentence()).values()) in (99, 100, 101)
    far = "S1 High: the wall falls away (convex corner, or too far out)"
    assert rule_words(tsk) == ["S1 Short: too close to the wall", far]


def test_why_at_refuses_starts_and_steps_it_cannot_reach(tmp_path: Path) -> None:
    save_bundle(_controller(), tmp_path / "tsk")
    loaded = load_controller(tmp_path / "tsk")
    world = load_world("train")
    with pytest.raises(ValueError, match=r"--start 99: 'train' has start poses 0 to"):
        why_at(loaded, world, 99, 0)
    with pytest.raises(ValueError, match=r"--step 2000: an episode has steps 0 to 1999"):
        why_at(loaded, world, 0, 2000)
    crash = TSK([[1.0]] * 2, [[1.0]] * 2, [3.0, 3.0], input_names=("S1",))  # spins left into trouble
    one = TSK(np.repeat(crash.centres, 4, axis=1), np.repeat(crash.widths, 4, axis=1), crash.consequents)
    save_bundle(one, tmp_path / "spin")
    spin = load_controller(tmp_path / "spin")
    res = rollout(one, world, config=RolloutConfig(max_steps=2000, n_starts=1), record=True)
    last = int(res.steps[0, 0])  # steps survived: the decision at step `last` was the one before the end
    assert last < 1999
    with pytest.raises(ValueError, match=rf"after step {last} \(the last step\)"):
        why_at(spin, world, 0, last + 1)
    assert why_at(spin, world, 0, last)["step"] == last


def test_xfuzzy_why_refuses_bad_input_in_one_line_and_writes_nothing(tmp_path: Path) -> None:
    save_bundle(_controller(), tmp_path / "tsk")
    for args, said in [
        (["--step", "2500"], "--step 2500: an episode has steps 0 to 1999"),
        (["--step", "3", "--start", "40"], "--start 40: 'train' has start poses 0 to"),
        (["--step", "-1"], "--step: expected 0 or more, got -1"),
        (["--step", "3", "--world", "nowhere"], "nowhere"),
    ]:
        out = tmp_path / "out"
        cmd = [sys.executable, "-m", "xfuzzy.cli", "why", str(tmp_path / "tsk"), *args, "--out", str(out)]
        res = subprocess.run(cmd, capture_output=True, text=True, timeout=120, check=False)
        errors = [line for line in res.stderr.splitlines() if line.startswith("xfuzzy why: error: ")]
        assert res.returncode == 2 and len(errors) == 1 and "Traceback" not in res.stderr, res.stderr
        assert said in errors[0] and res.stderr.strip().endswith(errors[0]), res.stderr  # argparse adds its usage
        assert not out.exists()
    out = tmp_path / "ok"
    cmd = [sys.executable, "-m", "xfuzzy.cli", "why", str(tmp_path / "tsk"), "--step", "0", "--out", str(out)]
    res = subprocess.run(cmd, capture_output=True, text=True, timeout=120, check=False)
    assert res.returncode == 0, res.stderr
    assert json.loads((out / "why.json").read_text())["check"] <= 1e-9
