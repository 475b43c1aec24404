"""Wall following, measured: is the wall on the robot's side where following keeps it, and how much
of the obstacles' contour did the robot go round?

Surviving is not following: the failure rule (collision, or S1 beyond the lost-wall threshold) lets
a controller orbit 2 m off a block or hug the arena's outer wall instead. Two measures tell:

- **following share**: the share of a run's steps on which the lidar's S1 (the left side sector, the
  truth, not the CNN's estimate) reads the wall within :data:`FOLLOWING_BAND`, 0.4-1.2 m around the
  0.8 m that f3 rewards (``control/objectives``: 0.5 m is the collision threshold, measured from the
  robot's centre, so 0.4 m can only be touched by a sector's nearest beam at an angle);
- **contour coverage**: the share of the obstacles' perimeter (the blocks, not the arena's outer
  walls) that some point of the trajectory passed within :data:`CONTOUR_REACH` of, the perimeter
  sampled every :data:`CONTOUR_SPACING` metres. Distances are straight lines, so a point on the far
  face of a block thinner than 1.2 m counts as passed from the near face.

A run **follows the wall** when it survives and its following share is at least
:data:`FOLLOWING_TARGET`.
"""

from __future__ import annotations

import numpy as np

from sim2d import World

#: The S1 readings (m) that count as following the wall.
FOLLOWING_BAND = (0.4, 1.2)
#: A perimeter point counts as passed when the trajectory came within this distance (m).
CONTOUR_REACH = 1.2
#: Spacing of the perimeter samples (m).
CONTOUR_SPACING = 0.05
#: The following share at which a surviving run is said to follow the wall.
FOLLOWING_TARGET = 0.9


def following_share(s1: np.ndarray, band: tuple[float, float] = FOLLOWING_BAND) -> float:
    """The share of readings ``s1`` (T,) inside ``band`` (m); 0 for an empty run.

    >>> following_share(np.array([0.3, 0.8, 1.0, 2.0]))
    0.5
    """
    s = np.asarray(s1, dtype=np.float64).reshape(-1)
    if len(s) == 0:
        return 0.0
    lo, hi = band
    return float(np.mean((s >= lo) & (s <= hi)))


def polygon_points(polygon: np.ndarray, spacing: float = CONTOUR_SPACING) -> np.ndarray:
    """Points every ``spacing`` m along a closed polygon's edges (V, 2) -> (M, 2) (each edge's own
    samples, the first at its start vertex)."""
    poly = np.asarray(polygon, dtype=np.float64)
    pts = []
    for a, b in zip(poly, np.roll(poly, -1, axis=0), strict=True):
        n = max(1, int(np.ceil(np.linalg.norm(b - a) / spacing)))
        t = np.arange(n)[:, None] / n
        pts.append(a + t * (b - a))
    return np.concatenate(pts) if pts else np.zeros((0, 2))


def perimeter_points(world: World, spacing: float = CONTOUR_SPACING) -> np.ndarray:
    """Points every ``spacing`` m along every obstacle's polygon, (M, 2) (:func:`polygon_points`)."""
    pts = [polygon_points(np.asarray(ob.polygon), spacing) for ob in world.obstacles]
    return np.concatenate(pts) if pts else np.zeros((0, 2))


def contour_coverage(
    world: World, xy: np.ndarray, reach: float = CONTOUR_REACH, spacing: float = CONTOUR_SPACING
) -> float:
    """The share of the obstacles' perimeter within ``reach`` m of some point of ``xy`` (T, 2).

    A world without obstacles has nothing to go round: 0.
    """
    pts = perimeter_points(world, spacing)
    path = np.asarray(xy, dtype=np.float64).reshape(-1, 2)
    if len(pts) == 0 or len(path) == 0:
        return 0.0
    passed = np.zeros(len(pts), dtype=bool)
    r2 = reach * reach
    for i in range(0, len(path), 512):  # (512, M) distances at a time
        chunk = path[i : i + 512]
        d2 = ((chunk[:, None, :] - pts[None, :, :]) ** 2).sum(-1)
        passed |= (d2 <= r2).any(axis=0)
    return float(passed.mean())
