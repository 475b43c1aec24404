"""Teaching a rule base by DAgger from the map-aware teacher."""

from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pytest

from sim2d import load_world
from xfuzzy.bundle import load_bundle
from xfuzzy.control.distill import DistillConfig, distill, fit_rules
from xfuzzy.control.evaluate import EvalConfig, evaluate
from xfuzzy.control.rollout import LidarInput

SMALL = DistillConfig(iterations=2, steps=600)


def test_first_order_rules_fit_a_linear_teacher_exactly_and_constants_a_constant_one() -> None:
    """The normalised firing strengths sum to 1, so first-order rules can say any linear law exactly,
    and constant rules any constant: least squares must find it, whatever the clusters."""
    rng = np.random.default_rng(0)
    x = rng.uniform(0.0, 3.0, (3000, 4))
    linear = 0.4 - 0.9 * (x[:, 0] - 0.8) + 0.2 * x[:, 3]
    tsk = fit_rules(x, linear, DistillConfig(rules=8, ridge=1e-9))
    assert tsk.order == 1
    np.testing.assert_allclose(tsk.output(x), linear, atol=1e-5)
    zero = fit_rules(x, np.full(len(x), -0.7), DistillConfig(rules=5, order=0, ridge=1e-12))
    assert zero.order == 0
    np.testing.assert_allclose(zero.output(x), -0.7, atol=1e-6)
    with pytest.raises(ValueError, match="cannot place 8 rules"):
        fit_rules(x[:5], linear[:5], DistillConfig(rules=8))


def test_a_taught_controller_takes_the_concave_corners_and_the_teaching_is_deterministic() -> None:
    world = load_world("train_cross")
    taught = distill([world], config=SMALL)
    again = distill([world], config=SMALL)
    assert taught.tsk == again.tsk
    assert [r["driver"] for r in taught.rounds] == ["teacher", "student", "student"]
    assert taught.rounds[-1]["labelled"] > 1000 and len(taught.labels) == len(taught.inputs)
    assert taught.rounds[-1]["rms"] < 0.3
    # its concave corners from the file's starts and held-out ones (another seed than the teaching's);
    # a world never trained in is the experiment's to measure (one small world's teaching is not enough)
    summary, _ = evaluate(taught.tsk, world, LidarInput(), EvalConfig(max_steps=1200, held_out=4))
    assert summary["followed"] == summary["starts"], (summary["followed"], summary["starts"])


def test_bad_settings_are_refused() -> None:
    with pytest.raises(ValueError, match=r"DistillConfig\.order"):
        DistillConfig(order=2)
    with pytest.raises(ValueError, match=r"DistillConfig\.widths"):
        DistillConfig(widths=(0.5, 0.1))


def _xfuzzy(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, "-m", "xfuzzy.cli", *args], capture_output=True, text=True, timeout=600)


def test_train_fnn_teach_in_a_fresh_process(tmp_path) -> None:
    out = tmp_path / "taught"
    r = _xfuzzy(
        "train-fnn", "--teach", "--world", "train_cross", "--iterations", "0", "--rules", "6", "--out", str(out)
    )
    assert r.returncode == 0, r.stderr
    tsk = load_bundle(out / "bundle")
    assert tsk.first_order and tsk.n_rules == 6
    record = json.loads((out / "teaching.json").read_text())
    assert record["config"]["rules"] == 6 and [x["driver"] for x in record["rounds"]] == ["teacher"]
    assert "first-order TSK" in (out / "bundle" / "README.md").read_text()
    loose = _xfuzzy("train-fnn", "--rules", "6", "--out", str(tmp_path / "no"))
    assert loose.returncode == 2 and "--teach" in loose.stderr and not (tmp_path / "no").exists()


def test_the_swarm_searches_within_a_box_around_the_taught_rules(tmp_path) -> None:
    from xfuzzy.control.rollout import RolloutConfig
    from xfuzzy.control.train import FNNTrainConfig, train_fnn
    from xfuzzy.fuzzy.particles import SearchBox, box_around
    from xfuzzy.optim import PSOConfig

    world = load_world("train_cross")
    taught = distill([world], config=DistillConfig(rules=6, iterations=1, starts=4, steps=400)).tsk
    box = SearchBox()
    cfg = FNNTrainConfig(
        pso=PSOConfig(n_particles=6, n_generations=2),
        rollout=RolloutConfig(max_steps=200, n_starts=1, random_starts=1),
        verify_steps=300,
        verify_candidates=3,
        order=1,
        search_box=box,
    )
    summary = train_fnn(world, tmp_path / "searched", config=cfg, initial=taught, seed=1)
    chosen = load_bundle(tmp_path / "searched" / "bundle")
    assert chosen.first_order and chosen.n_rules == 6
    lower, upper = box_around(taught.centres, taught.widths, taught.consequents, box)
    p = chosen.to_particles()
    assert np.all(p >= lower - 1e-12) and np.all(p <= upper + 1e-12)
    record = summary["search"]
    assert record["kept"] in ("given", "searched") and 0.0 <= record["moved_max"] <= 1.0 + 1e-9
    assert (record["kept"] == "given") == np.array_equal(p, taught.to_particles())
    with pytest.raises(ValueError, match="search_box"):
        FNNTrainConfig(order=1)
