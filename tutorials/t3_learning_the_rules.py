# %% [markdown]
# # 3. Learning the rules: MO-VBPSO on the lidar baseline
#
# Writing rules by hand works for three rules; the paper learns ten, with 90 numbers (4 centres, 4
# widths and a consequent per rule). The learner is a multi-objective particle swarm, MO-VBPSO: each
# particle is a rule base, each generation every particle drives an episode, and three objectives,
# all maximised, score it:
#
# - f1, the steps survived;
# - f2, smoothness: large when the robot runs parallel to the wall;
# - f3, closeness: large when it keeps the target distance.
#
# No single controller is best at all three, so the swarm keeps an **archive** of non-dominated
# controllers (the Pareto front). Its size is measured by the **s-metric** (hypervolume).

# %%
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent) if "__file__" in globals() else "tutorials")
import json

import numpy as np
from _common import out_dir, size

import sim2d
from xfuzzy.bundle import load_bundle
from xfuzzy.control.evaluate import EvalConfig, evaluate
from xfuzzy.control.rollout import LidarInput, RolloutConfig
from xfuzzy.control.train import FNNTrainConfig, train_fnn
from xfuzzy.fuzzy.labels import rule_table
from xfuzzy.optim import PSOConfig

out = out_dir("t3")
world = sim2d.load_world("train")

# %% [markdown]
# ## Train
# Small numbers here (the paper's scale is 50 particles x 200 generations x 2000 steps: `xfuzzy
# train-fnn` with its defaults). The whole swarm drives as one batch of robots.

# %%
config = FNNTrainConfig(
    pso=PSOConfig(n_particles=size(10, 24), n_generations=size(3, 12)),
    rollout=RolloutConfig(max_steps=size(200, 1000), n_starts=2),
    verify_steps=size(300, 2000),
)
summary = train_fnn(world, out / "baseline", config=config, seed=1)
print(
    f"{summary['episode_evaluations']} episodes in {summary['train_seconds']:.1f} s, s-metric "
    f"{summary['final_s_metric']:.3f}, archive of {summary['archive_size']}"
)

# %% [markdown]
# ## The Pareto front and the s-metric
# Training writes numbers; `reports.training.training_figures` draws them: `s_metric.png` shows the
# hypervolume growing per generation, `pareto.png` the final archive, with
# the controller we keep starred. The rule for keeping one: rank by survival, then smoothness +
# closeness, and take the first that survives a full episode from every start pose.

# %%
from reports.training import training_figures  # noqa: E402  (learning code writes numbers; this draws them)
from xfuzzy.control.train import OBJECTIVE_NAMES  # noqa: E402

training_figures(out / "baseline", OBJECTIVE_NAMES)
history = json.loads((out / "baseline" / "history.json").read_text())
print("s-metric per generation:", np.round(history["s_metric"], 3))
print("chosen:", summary["chosen"])

# %% [markdown]
# ## Read the learned rules
# The saved bundle holds the rules (also as FuzzyLite `rules.fll`). Reading the table: which rules
# turn left (positive consequent), and on which distances do they fire?

# %%
tsk = load_bundle(out / "baseline" / "bundle")
print(rule_table(tsk).to_text())
metrics, _ = evaluate(tsk, world, LidarInput(), EvalConfig(max_steps=size(300, 2000)))
print(
    f"survived {metrics['survived']}/{metrics['starts']}, {metrics['mean']['distance_along_wall']:.1f} m along the wall"
)

# %% [markdown]
# ## What deep RL would give you instead
# A wall follower today is often trained with deep reinforcement learning. `benchmarks/bench_ppo.py`
# (install the extra first: `pip install -e '.[rl]'`, stable-baselines3) trains PPO on the same
# simulator (`gymnasium.make("sim2d/WallFollow-v0")`, lidar sectors S1..S4 in, steering out) for
# exactly as many robot-steps as the default preset's MO-VBPSO baseline, and drives both from the same
# starts. Measured once (seed 0, README "The baseline a user would pick instead"): PPO survives the
# concave corner of `unseen_l` that a fuzzy controller trained in `train` alone never passes, but it
# swings its steering 3-25 times as often, trains about 30 times longer on this machine, and what it
# learned is a neural network (two hidden layers of 64 units), not the ten lines you just read.
# Questions for class: which of the table's rules would you change by hand to pass a concave corner
# (hint: S4 reads the wall ahead), and how would you check the change with `evaluate` on `unseen_l`?
