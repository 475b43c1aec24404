"""Seeded random start poses beside the walls (sim2d.starts)."""

import numpy as np
import pytest

from sim2d import BatchSim, load_world
from sim2d.starts import wall_poses


@pytest.mark.parametrize("name", ["train", "unseen_hex", "unseen_l"])
def test_poses_are_valid_wall_following_starts(name):
    world = load_world(name)
    poses = wall_poses(world, 40, seed=3)
    assert poses.shape == (40, 3)
    obs = BatchSim(world, poses).last
    assert obs.alive.all()  # no collision, S1 within the lost-the-wall distance
    assert (world.clearance(poses[:, :2]) >= 0.6 * 0.999).all()
    # the obstacle is on the left: the left side sector S1 sees a wall, the right side one mostly does not
    left, right = obs.lidar.sectors[:, 0], obs.lidar.sectors[:, 7]
    assert (left < 2.5).all() and np.mean(left < right) > 0.8


def test_same_seed_same_poses_other_seed_other_poses():
    world = load_world("train")
    a, b, c = wall_poses(world, 10, 0), wall_poses(world, 10, 0), wall_poses(world, 10, 1)
    np.testing.assert_array_equal(a, b)
    assert np.min(np.linalg.norm(a[:, None, :2] - c[None, :, :2], axis=2)) > 1e-6


def test_bad_requests_are_refused():
    world = load_world("train")
    with pytest.raises(ValueError, match="clearance"):
        wall_poses(world, 3, 0, clearance=(1.0, 0.5))
    empty = load_world("train").to_dict()
    empty["obstacles"] = []
    from sim2d import World

    with pytest.raises(ValueError, match="obstacle"):
        wall_poses(World.from_dict(empty), 3, 0)
