"""sim2d: a 2D world with a Pioneer-2-like robot, a lidar, an auxiliary sensor and a camera.

>>> import sim2d
>>> sim2d.load_world("train").name
'train'
"""

from gymnasium.envs.registration import register

from sim2d.batch import BatchSim, Observation, start_poses
from sim2d.camera import Camera
from sim2d.config import (
    SENTINEL,
    AuxSensorConfig,
    CameraConfig,
    FailureConfig,
    LidarConfig,
    RobotConfig,
    SimConfig,
)
from sim2d.world import World, WorldError, available_worlds, load_world

register(id="sim2d/WallFollow-v0", entry_point="sim2d.env:WallFollowEnv", max_episode_steps=None)

__all__ = [
    "SENTINEL",
    "AuxSensorConfig",
    "BatchSim",
    "Camera",
    "CameraConfig",
    "FailureConfig",
    "LidarConfig",
    "Observation",
    "RobotConfig",
    "SimConfig",
    "World",
    "WorldError",
    "available_worlds",
    "load_world",
    "start_poses",
]
