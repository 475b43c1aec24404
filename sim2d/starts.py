"""Seeded random start poses for wall following: beside an obstacle's wall, the wall on the left.

A world file lists a few hand-placed start poses. Training on those alone, and then evaluating on
those same poses, says nothing about the starts a controller never saw; :func:`wall_poses` draws as
many more as wanted from a seed: a point at a random position along a random obstacle edge (edges
drawn in proportion to their length), moved out along the edge's outward normal by a clearance drawn
from ``clearance``, the heading along the edge (the obstacle on the left, as in the world files) plus
Gaussian noise. A pose is kept only if a robot placed there has not failed (no collision, S1 within
the lost-the-wall distance), its clearance from every wall, outer walls included, is at least the
smallest drawn clearance, and no wall lies within ``ahead`` metres straight ahead. Different seeds
give disjoint-in-practice sets (a held-out set is just another seed).

>>> from sim2d.world import load_world
>>> poses = wall_poses(load_world("train"), 5, seed=0)
>>> poses.shape, bool((poses == wall_poses(load_world("train"), 5, seed=0)).all())
((5, 3), True)
"""

from __future__ import annotations

import numpy as np

from sim2d.batch import BatchSim
from sim2d.config import SimConfig
from sim2d.geometry import polygon_edges
from sim2d.world import World

#: The default of ``wall_poses(ahead=)``: about three seconds of driving at the base speed.
AHEAD_CLEARANCE = 1.2


def wall_poses(
    world: World,
    n: int,
    seed: int,
    *,
    clearance: tuple[float, float] = (0.6, 1.1),
    heading_noise_deg: float = 10.0,
    ahead: float = AHEAD_CLEARANCE,
    config: SimConfig | None = None,
) -> np.ndarray:
    """Return ``n`` start poses (n, 3) beside the obstacles' walls, drawn from ``seed`` (module doc).

    Args:
        world: a world with at least one obstacle.
        n: how many poses.
        seed: the seed of the draw.
        clearance: (lo, hi) m, the distance from the wall's line the poses are drawn at.
        heading_noise_deg: standard deviation of the heading about the wall's direction, degrees.
        ahead: m, the nearest wall the lidar's two middle sectors (S4, S5: 20 degrees either side of
            the heading) may read: a pose facing a wall closer than this (at a concave corner) leaves
            no time to turn and is a test of luck, not of wall following.
        config: the sensors and failure thresholds a pose must pass (default :class:`SimConfig`).
    """
    if n < 0:
        raise ValueError(f"n: expected at least 0, got {n}")
    if not world.obstacles:
        raise ValueError(f"world {world.name!r}: random wall starts need at least one obstacle")
    lo, hi = clearance
    if not 0 < lo <= hi:
        raise ValueError(f"clearance: expected 0 < lo <= hi, got {clearance}")
    cfg = config or SimConfig()
    edges = np.concatenate([polygon_edges(o.polygon) for o in world.obstacles])  # (E, 4), CCW polygons
    a, d = edges[:, :2], edges[:, 2:] - edges[:, :2]
    length = np.linalg.norm(d, axis=1)
    rng = np.random.default_rng(seed)
    kept: list[np.ndarray] = []
    have = 0
    for _ in range(200):
        m = max(64, 4 * (n - have))
        e = rng.choice(len(edges), size=m, p=length / length.sum())
        t = rng.uniform(0.1, 0.9, m)
        unit = d[e] / length[e, None]
        outward = np.stack([unit[:, 1], -unit[:, 0]], axis=1)  # right of a CCW edge: outside the obstacle
        dist = rng.uniform(lo, hi, m)
        xy = a[e] + t[:, None] * d[e] + dist[:, None] * outward
        # the robot drives along the edge with the obstacle on its left: the edge's own direction
        heading = np.arctan2(unit[:, 1], unit[:, 0]) + rng.normal(0.0, np.deg2rad(heading_noise_deg), m)
        ok = world.clearance(xy) >= lo * 0.999
        poses = np.column_stack([xy, np.angle(np.exp(1j * heading))])[ok]
        if len(poses):
            first = BatchSim(world, poses, cfg).last
            poses = poses[first.alive & (first.lidar.sectors[:, 3:5].min(axis=1) >= ahead)]
        kept.append(poses)
        have += len(poses)
        if have >= n:
            return np.concatenate(kept)[:n]
    raise ValueError(f"world {world.name!r}: found only {have} of {n} valid start poses beside its walls")
