import numpy as np
import pytest

from sim2d.batch import BatchSim, start_poses
from sim2d.config import FailureConfig, RobotConfig, SimConfig
from sim2d.follower import scripted_steer
from sim2d.raycast import numba_available
from sim2d.robot import body_velocity, wheel_speeds
from sim2d.world import load_world


def _run(world, poses, steps, steer_fn, config=None):
    sim = BatchSim(world, poses, config)
    obs, out = sim.last, [sim.poses.copy()]
    for t in range(steps):
        obs = sim.step(steer_fn(obs, t))
        out.append(obs.poses.copy())
    return np.array(out), obs


def _noisy(seed):
    rng = np.random.default_rng(seed)
    return lambda obs, t: scripted_steer(obs.lidar.sectors) + rng.normal(0, 0.8, len(obs.poses))


def test_batched_equals_single_runs():
    world = load_world("unseen_l")
    poses = start_poses(world, 6)
    steer = np.random.default_rng(0).normal(0, 1.5, (300, 6))
    batched, bobs = _run(world, poses, 300, lambda o, t: steer[t] + scripted_steer(o.lidar.sectors))
    for i in range(6):
        single, sobs = _run(
            world, poses[i : i + 1], 300, lambda o, t, i=i: steer[t, i] + scripted_steer(o.lidar.sectors)
        )
        assert np.array_equal(single[:, 0], batched[:, i])
        assert sobs.steps[0] == bobs.steps[i]
    assert len(set(bobs.steps.tolist())) > 1  # some failed, at different times


def test_same_seed_same_trajectory():
    world = load_world("train")
    a, _ = _run(world, start_poses(world, 4), 200, _noisy(5))
    b, _ = _run(world, start_poses(world, 4), 200, _noisy(5))
    c, _ = _run(world, start_poses(world, 4), 200, _noisy(6))
    assert np.array_equal(a, b) and not np.array_equal(a, c)


def test_kinematics_match_the_unicycle_model():
    cfg = RobotConfig()
    world = load_world("train")
    sim = BatchSim(
        world,
        np.array([[1.0, 1.0, 0.0]]),
        SimConfig(failure=FailureConfig(collision_distance=0, lost_distance=99)),
    )
    steer = 0.5
    v, w = (float(x[0]) for x in body_velocity(*wheel_speeds(np.array([steer]), cfg), cfg))
    for _ in range(20):
        sim.step(np.array([steer]))
    t = 20 * cfg.control_period
    # closed-form arc of a unicycle with constant v, w
    x = 1.0 + v / w * np.sin(w * t)
    y = 1.0 + v / w * (1 - np.cos(w * t))
    assert np.allclose(sim.poses[0], [x, y, w * t], atol=1e-9)


def test_no_tunnelling_at_top_speed():
    world = load_world("train")
    fast = RobotConfig(base_wheel_speed=RobotConfig().max_wheel_speed)
    cfg = SimConfig(robot=fast, failure=FailureConfig(collision_distance=0.0, lost_distance=99.0))
    # aim at the block and at the outer walls, head on and at a slant
    poses = np.array([[3.5, 1.0, np.pi / 2], [4.0, 6.5, -np.pi / 2 + 0.3], [1.0, 1.0, np.pi + 0.6], [7.0, 4.0, 0.1]])
    sim = BatchSim(world, poses, cfg)
    touched = np.zeros(4, dtype=bool)
    for _ in range(400):
        obs = sim.step(np.zeros(4))
        touched |= obs.failure.collision
        clearance = world.clearance(obs.poses[:, :2])
        assert np.all(clearance > fast.radius - 0.02)
    assert touched.all()


def test_failure_thresholds():
    world = load_world("train")
    # 0.8 m below the block, heading 45 degrees into it: fails by collision after about 22 steps
    sim = BatchSim(world, np.array([[4.0, 2.4, np.pi / 4], [4.0, 1.0, -np.pi / 2]]))
    obs = sim.last
    assert obs.alive[0] and not obs.alive[1]
    for _ in range(40):
        obs = sim.step(np.zeros(2))
    assert obs.failure.collision[0] and not obs.failure.lost_wall[0] and not obs.alive[0]
    # it stopped where the closest sector first read less than 0.5 m, about 0.8 * sqrt(2) - 0.5 m on
    assert 15 <= obs.steps[0] <= 30
    assert obs.steps[1] == 0
    frozen = obs.poses[0].copy()
    obs = sim.step(np.zeros(2))
    assert np.array_equal(obs.poses[0], frozen)  # a failed robot stays put
    assert obs.failure.lost_wall[1]  # facing away from the block: S1 sees nothing near


@pytest.mark.skipif(not numba_available(), reason="no numba")
def test_numba_and_numpy_casters_give_the_same_trajectories():
    """The compiled caster is the numpy reference's equal: same readings, so the same steps, contacts and
    failures, bit for bit (robots driven into walls at a slant included)."""
    for name, cfg in (("unseen_hex", None), ("train", SimConfig(failure=FailureConfig(collision_distance=0.0)))):
        world = load_world(name)
        poses = start_poses(world, 8) + np.random.default_rng(1).normal(0, 0.1, (8, 3))
        runs = []
        for backend in ("numpy", "numba"):
            sim = BatchSim(world, poses, cfg, backend=backend)
            assert sim.sensors.backend == backend
            rng = np.random.default_rng(2)
            rows, obs = [], sim.last
            for _ in range(300):
                obs = sim.step(scripted_steer(obs.lidar.sectors) + rng.normal(0, 1.0, 8))
                rows.append(np.concatenate([obs.poses.ravel(), obs.lidar.ranges.ravel(), obs.aux.ravel(), obs.alive]))
            runs.append(np.array(rows))
        np.testing.assert_array_equal(runs[0], runs[1])
        assert not runs[0][-1, -8:].all()  # some failed on the way


def test_a_subset_steps_as_it_would_in_the_full_batch():
    world = load_world("train")
    sim = BatchSim(world, start_poses(world, 6))
    steer = np.linspace(-1.5, 1.5, 6)
    for _ in range(20):
        sim.step(steer)
    keep = np.array([4, 1, 5])
    sub = sim.subset(keep)
    assert np.array_equal(sub.poses, sim.poses[keep])
    assert np.array_equal(sub.last.lidar.ranges, sim.last.lidar.ranges[keep])
    for _ in range(30):
        a, b = sim.step(steer), sub.step(steer[keep])
        assert np.array_equal(b.poses, a.poses[keep])
        assert np.array_equal(b.lidar.sectors, a.lidar.sectors[keep]) and np.array_equal(b.aux, a.aux[keep])
        assert np.array_equal(b.alive, a.alive[keep]) and np.array_equal(b.failure.any, a.failure.any[keep])
