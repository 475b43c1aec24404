"""Every CLI flag that sets a config field has that field's default (typed once, in the config)."""

import argparse
import dataclasses

import pytest

from xfuzzy.cli import build_parser
from xfuzzy.cli.evaluate import SweepSettings
from xfuzzy.control.evaluate import EvalConfig
from xfuzzy.control.rollout import RolloutConfig
from xfuzzy.control.train import FNNTrainConfig
from xfuzzy.optim import PSOConfig
from xfuzzy.vision.config import CNNTrainConfig
from xfuzzy.vision.driving import CollectSettings

#: (command, argparse dest, config class, field)
FLAGS = [
    ("train-fnn", "particles", PSOConfig, "n_particles"),
    ("train-fnn", "generations", PSOConfig, "n_generations"),
    ("train-fnn", "steps", RolloutConfig, "max_steps"),
    ("train-fnn", "starts", RolloutConfig, "n_starts"),
    ("train-fnn", "random_starts", RolloutConfig, "random_starts"),
    ("train-fnn", "verify_steps", FNNTrainConfig, "verify_steps"),
    ("train-fnn", "input_mode", FNNTrainConfig, "input_mode"),
    ("sweep", "particles", SweepSettings, "particles"),
    ("sweep", "generations", SweepSettings, "generations"),
    ("sweep", "steps", SweepSettings, "steps"),
    ("sweep", "starts", SweepSettings, "starts"),
    ("sweep", "eval_steps", EvalConfig, "max_steps"),
    ("evaluate", "steps", EvalConfig, "max_steps"),
    ("evaluate", "starts", EvalConfig, "n_starts"),
    ("evaluate", "held_out", EvalConfig, "held_out"),
    ("collect", "robots", CollectSettings, "robots"),
    ("collect", "episode_steps", CollectSettings, "episode_steps"),
    ("collect", "appearance", CollectSettings, "appearance"),
    ("train-cnn", "kind", CNNTrainConfig, "kind"),
    ("train-cnn", "epochs", CNNTrainConfig, "epochs"),
    ("train-cnn", "batch_size", CNNTrainConfig, "batch_size"),
    ("train-cnn", "lr", CNNTrainConfig, "lr"),
]


def _actions(command: str) -> dict[str, argparse.Action]:
    sub = next(a for a in build_parser()._actions if isinstance(a, argparse._SubParsersAction))
    return {a.dest: a for a in sub.choices[command]._actions}


@pytest.mark.parametrize(("command", "dest", "config", "name"), FLAGS, ids=[f"{c} {d}" for c, d, _, _ in FLAGS])
def test_cli_default_is_the_config_default(command, dest, config, name):
    action = _actions(command)[dest]
    field = {f.name: f for f in dataclasses.fields(config)}[name]
    assert action.default == field.default
    assert f"(default {field.default})" in (action.help or "")


def test_the_defaults_reach_the_configs():
    args = build_parser().parse_args(["train-fnn", "--out", "x"])
    assert (args.particles, args.generations) == (PSOConfig().n_particles, PSOConfig().n_generations)
    assert (args.steps, args.verify_steps) == (RolloutConfig().max_steps, FNNTrainConfig().verify_steps)
