"""Differential-drive kinematics of the Pioneer-2-like robot (one definition for 1 or N robots)."""

from __future__ import annotations

import numpy as np

from sim2d.config import RobotConfig


def wheel_speeds(steer: np.ndarray, cfg: RobotConfig) -> tuple[np.ndarray, np.ndarray]:
    """Left and right wheel speeds (rad/s) for a steering command (yaw rate, rad/s; positive = left).

    The lab controller's mapping: ``base -/+ (half_axle / wheel_radius) * steer``, each wheel then
    clipped to the motor limit, so a large command saturates rather than reversing the robot.

    >>> l, r = wheel_speeds(np.array([0.0, 1.0]), RobotConfig())
    >>> l.round(3).tolist(), r.round(3).tolist()
    ([4.0, 2.328], [4.0, 5.24])
    """
    steer = np.asarray(steer, dtype=float)
    k = cfg.steer_gain
    left = np.clip(cfg.base_wheel_speed - k * steer, -cfg.max_wheel_speed, cfg.max_wheel_speed)
    right = np.clip(cfg.base_wheel_speed + k * steer, -cfg.max_wheel_speed, cfg.max_wheel_speed)
    return left, right


def body_velocity(left: np.ndarray, right: np.ndarray, cfg: RobotConfig) -> tuple[np.ndarray, np.ndarray]:
    """Forward speed (m/s) and yaw rate (rad/s) of the body for given wheel speeds (rad/s)."""
    v = cfg.wheel_radius * (left + right) / 2
    omega = cfg.wheel_radius * (right - left) / (2 * cfg.half_axle)
    return v, omega
