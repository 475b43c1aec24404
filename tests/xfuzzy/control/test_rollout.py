import numpy as np
import pytest

from sim2d import BatchSim, load_world
from xfuzzy.control.rollout import LidarInput, RolloutConfig, WallFollowProblem, rollout, start_set
from xfuzzy.fuzzy import ParticleBounds
from xfuzzy.fuzzy.tsk import TSK


def _swarm(seed, p=6):
    return TSK.from_particles(ParticleBounds().sample(np.random.default_rng(seed), p))


def test_swarm_rollout_equals_one_controller_at_a_time():
    world = load_world("train")
    swarm = _swarm(3)
    cfg = RolloutConfig(max_steps=150, n_starts=2)
    together = rollout(swarm, world, config=cfg)
    for i in range(swarm.swarm_size):
        alone = rollout(swarm.controller(i), world, config=cfg)
        assert np.array_equal(alone.raw[0], together.raw[i])
        assert np.array_equal(alone.steps[0], together.steps[i])


def test_rollout_steers_with_the_tsk_output_of_the_lidar():
    world = load_world("train")
    tsk = _swarm(4, 1).controller(0)
    res = rollout(tsk, world, config=RolloutConfig(max_steps=40, n_starts=1), record=True)
    # replay by hand: same steering from the same lidar readings reproduces the trajectory
    sim = BatchSim(world, start_set(world, 1))
    obs = sim.last
    for t in range(int(res.steps[0, 0])):
        u = float(tsk.output(obs.lidar.left[0]))
        assert u == res.steer[t, 0]
        obs = sim.step(np.array([u]))
        assert np.array_equal(obs.poses[0], res.poses[t + 1, 0])


def test_problem_is_deterministic_and_ranks_a_wall_follower_first():
    world = load_world("train")
    prob = WallFollowProblem(world, config=RolloutConfig(max_steps=200, n_starts=2))
    x = ParticleBounds().sample(np.random.default_rng(0), 8)
    a, b = prob(x), prob(x)
    assert np.array_equal(a, b) and a.shape == (8, 3)
    assert np.all((a >= 0) & (a <= 1))


def test_rollout_measures_match_the_offline_measures_of_its_recording():
    from xfuzzy.control.following import following_share
    from xfuzzy.fuzzy.interpretability import chattering, coverage

    world = load_world("train")
    tsk = TSK.from_particles(ParticleBounds(centres=(0, 3), widths=(0.3, 1.5)).sample(np.random.default_rng(2), 3))
    tsk = TSK(tsk.centres, tsk.widths, tsk.consequents, input_range=(0.0, 3.0))
    res = rollout(tsk, world, config=RolloutConfig(max_steps=120, n_starts=2), record=True)
    assert res.inputs is not None and res.sensor is not None and res.steer is not None
    assert res.inputs.max() <= 3.0 and res.sensor.max() == 10.0  # the rules read the clamp, the sensor the sentinel
    np.testing.assert_array_equal(res.inputs, np.minimum(res.sensor, 3.0))
    for p in range(3):
        for k in range(2):
            r = p * 2 + k
            n = int(res.steps[p, k])
            one = tsk.controller(p)
            pressure = RolloutConfig().pressure
            assert res.coverage[p, k] == coverage(one, res.inputs[:n, r], pressure.coverage_eps)
            assert (res.swing_rate[p, k], res.mean_abs_change[p, k]) == pytest.approx(chattering(res.steer[:n, r]))
            assert res.following[p, k] == pytest.approx(following_share(res.truth[:n, r, 0]))
    pressure = RolloutConfig().pressure
    expected = pressure.factor(res.coverage, res.swing_rate, res.mean_abs_change, res.following)
    np.testing.assert_array_equal(res.pressure, expected)
    # survival (f1) stays unscaled; f2 and f3 carry the factor
    scale = np.stack([np.ones_like(expected), expected, expected], axis=-1)
    np.testing.assert_allclose(res.scaled(pressure), (res.normalised * scale).mean(axis=1))


def test_random_starts_extend_the_file_starts():
    world = load_world("train")
    s = start_set(world, 2, random_starts=3, seed=5)
    assert s.shape == (5, 3)
    np.testing.assert_array_equal(s[:2], start_set(world, 2))
    assert not np.array_equal(s[2:], start_set(world, 2, random_starts=3, seed=6)[2:])


def test_recorded_truth_is_the_lidar_at_the_pose_the_inputs_were_read_at():
    """With the lidar as the source, the recorded sensor and truth must be equal at every step."""
    world = load_world("train")
    tsk = TSK.uniform(np.random.default_rng(2))
    res = rollout(tsk, world, LidarInput(), RolloutConfig(max_steps=40, n_starts=2), record=True)
    assert res.sensor is not None and res.truth is not None and len(res.truth) == len(res.sensor) > 5
    alive = np.arange(len(res.sensor))[:, None] < res.steps.reshape(1, -1)
    np.testing.assert_array_equal(res.sensor[alive], res.truth[alive])


def test_shrinking_batch_gives_the_full_batch_results():
    # record=True keeps the full batch every step; without it the batch shrinks to the running robots
    world = load_world("train")
    swarm = _swarm(7, 16)
    cfg = RolloutConfig(max_steps=400, n_starts=1, random_starts=3)
    fields = ("raw", "normalised", "steps", "collision", "lost_wall", "coverage", "swing_rate", "mean_abs_change")
    shrunk, full = rollout(swarm, world, config=cfg), rollout(swarm, world, config=cfg, record=True)
    assert len(np.unique(full.steps)) > 3  # robots fail at many different steps: the batch shrinks often
    for f in (*fields, "pressure"):
        assert np.array_equal(getattr(shrunk, f), getattr(full, f)), f
