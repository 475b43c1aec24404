# %% [markdown]
# # 1. The world and its sensors
#
# A robot that follows walls needs a world with walls. `sim2d` is a small 2D world: a flat floor with
# square tiles, white polygon obstacles, and a Pioneer-2-like robot with a 180-degree lidar, an
# auxiliary training sensor and a camera. In this tutorial we build a world, drive the robot, and look
# at what each sensor reports.
#
# Run it as a script (`python tutorials/t1_world_and_sensors.py`) or open it as a notebook with
# jupytext. Figures go to `runs/tutorials/t1/`.

# %%
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent) if "__file__" in globals() else "tutorials")
import gymnasium as gym
import numpy as np
from _common import out_dir, size

import sim2d
from sim2d.follower import scripted_steer
from sim2d.plots import frame_grid, trajectory_figure

out = out_dir("t1")

# %% [markdown]
# ## A world from a file
# Worlds are JSON files in metres. `load_world` takes a shipped name or a path, and checks everything:
# a polygon that crosses itself, or a start pose inside a wall, is an error naming the field.

# %%
world = sim2d.load_world("train")
print(world.name, "bounds", world.bounds, "obstacles", [o.name for o in world.obstacles])
print("wall segments:", world.segments.shape, "start poses:", len(world.start_poses))

# %% [markdown]
# ## The lidar and its sectors
# The lidar casts 180 beams over the front half-plane, beam 0 pointing left. The controller does not
# read beams: it reads **sectors**, the closest beam of a group. S1 (beams 0-19, 70-90 degrees left) is
# the side-most. A sector with no wall within 3 m reads the sentinel 10 ("out of range").

# %%
sim = sim2d.BatchSim(world, sim2d.start_poses(world, 1))
obs = sim.last
print("S1..S8:", np.round(obs.lidar.sectors[0], 2))
print("in range:", obs.lidar.in_range[0])
print("auxiliary SN1..SN4:", np.round(obs.aux[0], 3), "(two mirrored pairs about the left perpendicular)")

# %% [markdown]
# When the robot runs parallel to a straight wall, SN1/SN3 and SN2/SN4 are both 1: that is what the
# smoothness objective f2 rewards later.

# %% [markdown]
# ## Driving
# The steering command is a yaw rate (rad/s, positive turns left). A hand-written rule keeps S1 near
# 0.8 m and turns right when a wall comes up ahead. `BatchSim` steps many robots at once; here, one per
# start pose.

# %%
n = len(world.start_poses)
sim = sim2d.BatchSim(world, sim2d.start_poses(world, n))
obs, poses = sim.last, [sim.poses.copy()]
for _ in range(size(150, 1500)):
    obs = sim.step(scripted_steer(obs.lidar.sectors))
    poses.append(obs.poses.copy())
poses = np.array(poses)
print("steps survived:", obs.steps, "failed:", ~obs.alive)
trajectory_figure(world, {f"start {i}": poses[:, i] for i in range(n)}, out / "trajectory.png")

# %% [markdown]
# ## The camera
# The camera is a small software renderer: one ray per image column finds the wall, whose height
# falls off with distance; each wall face is shaded by its angle to a light, so corners show; the floor
# tiles are drawn by inverse projection, so the squares shrink towards the horizon. It is aimed 45
# degrees to the left, the quarter S1..S4 measure.

# %%
frames = sim.camera.render(poses[:: max(len(poses) // 8, 1), 0][:8])
frame_grid(frames, out / "frames.png", columns=8, title="what the camera sees")
print("frames:", frames.shape, frames.dtype, "- the top", sim.camera.always_sky_rows(0.35), "rows are always sky")

# %% [markdown]
# ## Gymnasium
# The same world is a gymnasium environment, for anyone who wants to try reinforcement learning.

# %%
env = gym.make("sim2d/WallFollow-v0", render_mode="rgb_array")
o, info = env.reset(seed=0)
o, reward, terminated, truncated, info = env.step(np.array([0.0], dtype=np.float32))
print(sorted(o), "reward", round(reward, 3), "top view", env.render().shape)
