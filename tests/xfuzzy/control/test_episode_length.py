"""The episode length is set where it is used, and a setting an evaluation would ignore is refused."""

import dataclasses

import numpy as np
import pytest

from sim2d import FailureConfig, load_world
from sim2d.config import EPISODE_STEPS
from xfuzzy.control.evaluate import EvalConfig, evaluate
from xfuzzy.control.rollout import LidarInput, RolloutConfig
from xfuzzy.control.train import FNNTrainConfig
from xfuzzy.fuzzy.tsk import TSK


def test_one_default_episode_length():
    assert RolloutConfig().max_steps == EvalConfig().max_steps == FNNTrainConfig().verify_steps == EPISODE_STEPS
    assert "max_steps" not in {f.name for f in dataclasses.fields(FailureConfig)}  # not a failure setting


@pytest.mark.parametrize("field", ["max_steps", "n_starts", "random_starts", "start_seed"])
def test_evaluation_refuses_rollout_settings_it_would_ignore(field):
    with pytest.raises(ValueError, match=f"EvalConfig.rollout: .*{field}"):
        EvalConfig(max_steps=50, rollout=RolloutConfig(**{field: 7}))


def test_evaluation_takes_its_length_from_max_steps():
    assert EvalConfig(max_steps=7, rollout=RolloutConfig(max_steps=7)).max_steps == 7  # the same value: fine
    tsk = TSK.uniform(np.random.default_rng(0))
    summary, res = evaluate(tsk, load_world("train"), LidarInput(), EvalConfig(max_steps=5, n_starts=1))
    assert summary["max_steps"] == 5 and int(res.steps.max()) <= 5 and len(res.poses) <= 6
