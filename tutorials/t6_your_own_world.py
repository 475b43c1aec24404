# %% [markdown]
# # 6. Your own world
#
# A world is a JSON file. Here we write one (a T-shaped obstacle with two concave corners), check that
# it loads, and see how a controller trained elsewhere copes with it.

# %%
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent) if "__file__" in globals() else "tutorials")
import json

from _common import out_dir, size

import sim2d
from sim2d.plots import trajectory_figure
from xfuzzy.bundle import load_bundle
from xfuzzy.control.evaluate import EvalConfig, evaluate
from xfuzzy.control.rollout import LidarInput, RolloutConfig
from xfuzzy.control.train import FNNTrainConfig, train_fnn
from xfuzzy.optim import PSOConfig

out = out_dir("t6")

# %% [markdown]
# ## Write the file
# Metres; polygons in any orientation; start poses with the wall on the left. Everything is checked
# when it loads.

# %%
tee = [[3.0, 2.0], [4.5, 2.0], [4.5, 4.0], [6.5, 4.0], [6.5, 5.2], [1.0, 5.2], [1.0, 4.0], [3.0, 4.0]]
world_file = {
    "name": "tee",
    "bounds": [0, 0, 8, 7.5],
    "outer_walls": True,
    "wall_height": 0.4,
    "obstacles": [{"name": "tee", "polygon": tee}],
    "floor": {"tile_size": 0.5, "colors": [[184, 150, 110], [112, 86, 60]]},
    "sky_color": [140, 190, 235],
    "start_poses": [{"x": 3.6, "y": 1.2, "heading_deg": 0.0}, {"x": 3.5, "y": 6.0, "heading_deg": 180.0}],
}
path = out / "tee.json"
path.write_text(json.dumps(world_file, indent=2))
world = sim2d.load_world(path)
print("loaded", world.name, "with", len(world.segments), "wall segments")

# %% [markdown]
# A mistake gets one line naming the file and the field:

# %%
bad = dict(world_file, start_poses=[{"x": 3.5, "y": 3.0, "heading_deg": 0.0}])
(out / "bad.json").write_text(json.dumps(bad))
try:
    sim2d.load_world(out / "bad.json")
except sim2d.WorldError as e:
    print(e)

# %% [markdown]
# ## Generalisation
# Train a lidar controller in the training world, then drive it here. Concave corners (a wall ahead
# while the side wall continues) are what the training world never shows.

# %%
config = FNNTrainConfig(
    pso=PSOConfig(n_particles=size(8, 24), n_generations=size(2, 12)),
    rollout=RolloutConfig(max_steps=size(150, 1000), n_starts=2),
    verify_steps=size(200, 2000),
)
train_fnn(sim2d.load_world("train"), out / "baseline", config=config, seed=2)


tsk = load_bundle(out / "baseline" / "bundle")
metrics, run = evaluate(tsk, world, LidarInput(), EvalConfig(max_steps=size(300, 2000)))
print(f"in '{world.name}': survived {metrics['survived']}/{metrics['starts']}, collisions {metrics['collisions']}")
trajectory_figure(
    world,
    {f"start {k}": run.poses[: int(run.steps[0, k]) + 1, k] for k in range(run.steps.shape[1])},
    out / "tee.png",
    title="a controller trained elsewhere, in your world",
)
