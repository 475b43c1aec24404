"""A hand-written wall follower on the lidar sectors: the reference behaviour of the sim2d demo.

It is not the learned controller; it exists so that the world can be checked (and data collected)
before anything is trained.
"""

from __future__ import annotations

import numpy as np


def scripted_steer(sectors: np.ndarray, target: float = 0.8, gain: float = 2.0) -> np.ndarray:
    """Steering (rad/s, positive = left) that keeps the wall on the left at ``target`` metres.

    Args:
        sectors: (N, 8) lidar sector values (out of range reads the sentinel).
        target: wall distance to hold, m.
        gain: yaw rate per metre of distance error.

    >>> scripted_steer(np.array([[0.8, 0.85, 2.0, 10, 10, 10, 10, 10]])).round(2).tolist()
    [0.0]
    """
    sectors = np.atleast_2d(sectors)
    side = np.minimum(sectors[:, 0], sectors[:, 1])  # S1 (70-90 deg), S2 (50-70 deg)
    ahead = np.minimum.reduce([sectors[:, 2] * 0.6, sectors[:, 3], sectors[:, 4]])
    steer = np.clip(gain * (side - target), -2.0, 1.4)
    return np.where(ahead < 1.1, -2.0, steer)
