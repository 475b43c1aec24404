"""Following share and contour coverage against values worked out by hand on a square block."""

from __future__ import annotations

import json

import numpy as np
import pytest

from sim2d import World
from sim2d.config import LidarConfig
from sim2d.sensors import read_lidar
from sim2d.world import WORLDS_DIR
from xfuzzy.control.following import contour_coverage, following_share, perimeter_points


def square_world() -> World:
    """The train world's arena with one 2 x 2 m block at (3, 3)-(5, 5)."""
    d = json.loads((WORLDS_DIR / "train.json").read_text())
    d["obstacles"] = [{"name": "square", "polygon": [[3, 3], [5, 3], [5, 5], [3, 5]]}]
    d["start_poses"] = [{"x": 4.0, "y": 2.0, "heading_deg": 0.0}]
    return World.from_dict(d)


def test_following_share_counts_the_band_inclusively() -> None:
    assert following_share(np.array([0.39, 0.4, 0.8, 1.2, 1.21, 3.0, 10.0, 0.9])) == pytest.approx(4 / 8)
    assert following_share(np.array([])) == 0.0
    assert following_share(np.array([2.0, 2.0]), band=(1.5, 2.5)) == 1.0


def test_a_straight_pass_1_m_below_the_block_covers_its_bottom_face_and_the_corners_ends() -> None:
    world = square_world()
    pts = perimeter_points(world)
    assert len(pts) == 160  # 8 m of perimeter every 5 cm
    x = np.linspace(3.0, 5.0, 401)
    path = np.column_stack([x, np.full_like(x, 2.0)])  # 1 m below the bottom face, from corner to corner
    # the bottom face (2 m) is within 1.2 m; of each side face the first 0.2 m (sqrt(1 + 0.2^2) > 1.2 beyond)
    assert contour_coverage(world, path) == pytest.approx((2.0 + 0.2 + 0.2) / 8.0, abs=0.05 / 8 * 2)
    # the same pass 1.3 m below the block reaches nothing; a full lap 1 m out reaches everything
    assert contour_coverage(world, path - [0.0, 0.3]) == 0.0
    t = np.linspace(0, 2 * np.pi, 2000)
    lap = np.column_stack([4 + 2.0 * np.cos(t), 4 + 2.0 * np.sin(t)])  # 1 m from the faces' middles
    assert contour_coverage(world, lap) == 1.0


def test_the_lidar_s1_of_a_robot_beside_the_face_reads_its_distance() -> None:
    """What the following share reads: S1, the side-most left sector, of a robot heading +x at y = 2.2,
    the block's bottom face on its left 0.8 m away."""
    world = square_world()
    poses = np.array([[3.6, 2.2, 0.0], [4.0, 2.2, 0.0], [4.4, 2.2, 0.0]])
    s1 = read_lidar(poses, world.segments, LidarConfig()).sectors[:, 0]
    np.testing.assert_allclose(s1, 0.8, atol=0.02)
    assert following_share(s1) == 1.0
