import warnings

import gymnasium as gym
import numpy as np
from gymnasium.utils.env_checker import check_env

import sim2d  # noqa: F401  (registers the environment)
from sim2d.env import WallFollowEnv


def test_env_checker_passes_without_warnings():
    env = gym.make("sim2d/WallFollow-v0", render_mode="rgb_array").unwrapped
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        check_env(env)
    assert [str(w.message) for w in caught] == []


def _episode(seed, steps=80):
    env = WallFollowEnv("train")
    obs, _ = env.reset(seed=seed)
    env.action_space.seed(seed)
    out = [obs["lidar"]]
    for _ in range(steps):
        obs, _, term, _, info = env.step(env.action_space.sample() * 0.3)
        out.append(obs["lidar"])
        if term:
            break
    return np.array(out), info["pose"]


def test_same_seed_same_episode():
    a, pa = _episode(11)
    b, pb = _episode(11)
    assert np.array_equal(a, b) and np.array_equal(pa, pb)


def test_top_view_and_pose_option():
    env = WallFollowEnv("unseen_l", render_mode="rgb_array")
    obs, info = env.reset(options={"pose": (3.9, 1.2, 0.0)})
    assert np.allclose(info["pose"], [3.9, 1.2, 0.0])
    frame = env.render()
    assert frame.shape == (300, 360, 3) and frame.dtype == np.uint8
    assert obs["camera"].shape == (64, 64, 3)


def test_truncated_after_max_steps():
    env = WallFollowEnv("train", max_steps=3)
    env.reset(seed=0)  # a start pose of the world file
    ends = [env.step(np.zeros(1, dtype=np.float32))[2:4] for _ in range(3)]
    assert ends == [(False, False), (False, False), (False, True)]
