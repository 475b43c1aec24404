"""Evaluation in generated worlds: the block coverage by hand on two square blocks, and the row's
sums against its own per-world rows on two short evaluations."""

from __future__ import annotations

import json

import numpy as np
import pytest

from sim2d import World
from sim2d.generate import random_world
from sim2d.world import WORLDS_DIR
from xfuzzy.control.evaluate import EvalConfig
from xfuzzy.control.generated import EVALUATION_SEED, block_coverage, evaluate_generated, evaluation_worlds
from xfuzzy.control.rollout import LidarInput
from xfuzzy.fuzzy.tsk import TSK


def two_blocks() -> World:
    """The train world's arena with two 2 x 2 m blocks, at (2, 3)-(4, 5) and (6, 3)-(8, 5)."""
    d = json.loads((WORLDS_DIR / "train.json").read_text())
    d["bounds"] = [0, 0, 10, 8]
    d["obstacles"] = [
        {"name": "a", "polygon": [[2, 3], [4, 3], [4, 5], [2, 5]]},
        {"name": "b", "polygon": [[6, 3], [8, 3], [8, 5], [6, 5]]},
    ]
    d["start_poses"] = [{"x": 3.0, "y": 2.0, "heading_deg": 0.0}]
    return World.from_dict(d)


def test_block_coverage_counts_the_block_the_run_started_beside() -> None:
    world = two_blocks()
    t = np.linspace(0, 2 * np.pi, 2000)
    lap_a = np.column_stack([3 + 2.0 * np.cos(t), 4 + 2.0 * np.sin(t)])  # 1 m off the middles of a's faces
    assert block_coverage(world, lap_a) == 1.0  # the whole of a; b's perimeter does not count
    # a pass 1 m below a's bottom face, started there: the face and 0.2 m of each side face
    x = np.linspace(2.0, 4.0, 401)
    assert block_coverage(world, np.column_stack([x, np.full_like(x, 2.0)])) == pytest.approx(2.4 / 8, abs=0.02)
    # started at (8, 2), 1 m below b's corner (8, 3), then the same pass below a: of b only what (8, 2)
    # reaches, 0.66 m of the bottom face (sqrt(1.2^2 - 1)) and 0.2 m of the right face
    below_a = np.vstack([[[8.0, 2.0]], np.column_stack([x, np.full_like(x, 2.0)])])
    assert block_coverage(world, below_a) == pytest.approx((np.sqrt(1.2**2 - 1.0) + 0.2) / 8, abs=0.02)
    assert block_coverage(world, np.column_stack([x + 3.0, np.full_like(x, 0.5)])) == 0.0
    assert block_coverage(world, np.zeros((0, 2))) == 0.0


def test_the_row_adds_up_its_worlds() -> None:
    worlds = evaluation_worlds(2)
    assert [w.name for w in worlds] == [f"random_{EVALUATION_SEED}", f"random_{EVALUATION_SEED + 1}"]
    assert worlds[0].to_dict() == random_world(EVALUATION_SEED).to_dict()
    rng = np.random.default_rng(0)
    tsk = TSK(
        centres=rng.uniform(0.2, 2.8, (4, 4)),
        widths=np.full((4, 4), 0.8),
        consequents=[0.3, -0.3, 0.1, -0.1],
        input_range=(0.0, 3.0),
    )
    row = evaluate_generated(tsk, LidarInput(), EvalConfig(max_steps=60), worlds)
    per = row["per_world"]
    assert row["worlds"] == 2 and row["starts"] == 4 == sum(w["starts"] for w in per)
    assert row["survived"] == sum(w["survived"] for w in per) and row["followed"] <= row["survived"]
    assert row["block_coverage"] == pytest.approx(np.mean([w["block_coverage"] for w in per]))
    worst = row["worst_world"]
    assert worst["survived"] / worst["starts"] == min(w["survived"] / w["starts"] for w in per)
    assert all(0.0 <= w["block_coverage"] <= 1.0 for w in per)
    with pytest.raises(ValueError, match="at least 1"):
        evaluation_worlds(0)
