"""N robots in one world stepping in lockstep: physics, lidar, auxiliary sensor, failure, camera.

A single robot is ``BatchSim(world, poses[None])``: there is one code path. A robot that fails
stops (its pose freezes) and stays failed until :meth:`BatchSim.reset`.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from sim2d.camera import Camera
from sim2d.config import SimConfig
from sim2d.physics import RobotSpace
from sim2d.robot import body_velocity, wheel_speeds
from sim2d.sensors import Failure, LidarReading, Sensors, check_failure
from sim2d.world import World


@dataclass(frozen=True)
class Observation:
    """What the N robots sense at their current poses."""

    poses: np.ndarray  # (N, 3) x, y (m), heading (rad)
    lidar: LidarReading
    aux: np.ndarray  # (N, 4) SN1..SN4, m
    failure: Failure
    alive: np.ndarray  # (N,) still running after this observation
    steps: np.ndarray  # (N,) control steps survived so far


def start_poses(world: World, n: int) -> np.ndarray:
    """``n`` poses (n, 3) cycling through the world's start poses."""
    p = np.array([[s.x, s.y, s.theta] for s in world.start_poses])
    return p[np.arange(n) % len(p)]


class BatchSim:
    """N independent robots in one world, advanced together by :meth:`step`.

    Args:
        world: the world.
        poses: (N, 3) start poses.
        config: robot, sensor, failure and camera settings.
        backend: the ray caster of the lidar and auxiliary sensor ("numpy", the reference, or "numba";
            default :func:`sim2d.raycast.default_backend`). Both give the same readings.

    >>> from sim2d.world import load_world
    >>> w = load_world("train")
    >>> sim = BatchSim(w, start_poses(w, 3))
    >>> obs = sim.step(np.zeros(3))
    >>> obs.lidar.sectors.shape, bool(obs.alive.all())
    ((3, 8), True)
    """

    def __init__(
        self, world: World, poses: np.ndarray, config: SimConfig | None = None, *, backend: str | None = None
    ) -> None:
        self.world = world
        self.config = config or SimConfig()
        self.sensors = Sensors(world.segments, self.config.lidar, self.config.aux, backend)
        self._camera: Camera | None = None
        self.reset(poses)

    @property
    def n(self) -> int:
        return self.space.n

    @property
    def camera(self) -> Camera:
        """The camera renderer for this world (built on first use)."""
        if self._camera is None:
            self._camera = Camera(self.world, self.config.camera)
        return self._camera

    def reset(self, poses: np.ndarray) -> Observation:
        """Put N robots at ``poses`` (N, 3) and return what they sense there."""
        poses = np.asarray(poses, dtype=float).reshape(-1, 3)
        self.space = RobotSpace(self.world, poses, self.config.robot)
        self.alive = np.ones(len(poses), dtype=bool)
        self.steps = np.zeros(len(poses), dtype=np.int64)
        self.poses = self.space.state()
        self.last = self._observe(np.zeros(len(poses), dtype=bool))
        return self.last

    def _observe(self, contact: np.ndarray, previous: Observation | None = None) -> Observation:
        """Sense at the current poses. Robots that had already failed keep their last readings
        (they do not move), so only the running ones are ray cast."""
        cfg = self.config
        sensors = self.sensors
        if previous is None or self.alive.all():
            lidar = sensors.lidar(self.poses)
            aux = sensors.aux(self.poses)
        else:
            run = np.flatnonzero(self.alive)
            fresh = sensors.lidar(self.poses[run])
            ranges, sectors = previous.lidar.ranges.copy(), previous.lidar.sectors.copy()
            in_range = previous.lidar.in_range.copy()
            ranges[run], sectors[run], in_range[run] = fresh.ranges, fresh.sectors, fresh.in_range
            lidar = LidarReading(ranges, sectors, in_range)
            aux = previous.aux.copy()
            aux[run] = sensors.aux(self.poses[run])
        failure = check_failure(lidar.sectors, contact, cfg.failure)
        if previous is not None:  # a failed robot stays failed for the reason it failed
            done = ~self.alive
            failure = Failure(
                np.where(done, previous.failure.collision, failure.collision),
                np.where(done, previous.failure.lost_wall, failure.lost_wall),
            )
        self.alive &= ~failure.any
        return Observation(self.poses, lidar, aux, failure, self.alive.copy(), self.steps.copy())

    def step(self, steer: np.ndarray) -> Observation:
        """Apply one steering command per robot (yaw rate, rad/s, positive = left) for one control period.

        Robots that have already failed do not move; the others count one more step survived.
        """
        if not (type(steer) is np.ndarray and steer.dtype == np.float64 and steer.shape == (self.n,)):
            steer = np.broadcast_to(np.asarray(steer, dtype=float), (self.n,))
        if not np.isfinite(steer).all():
            raise ValueError("steer: every steering command must be finite")
        left, right = wheel_speeds(steer, self.config.robot)
        v, w = body_velocity(left, right, self.config.robot)
        moving = self.alive
        self.poses = self.space.step(np.where(moving, v, 0.0), np.where(moving, w, 0.0))
        self.steps += moving
        self.last = self._observe(self.space.contact & moving, self.last)
        return self.last

    def subset(self, index: np.ndarray) -> BatchSim:
        """The robots ``index`` (indices into this batch) as a batch of their own, in the same state.

        Their poses, step counts, running flags and last observation are copied; they then step and
        sense exactly as they would have here (robots do not interact, and a running robot touches
        no wall, so its body carries no contact state to lose). A rollout shrinks its batch with this
        as robots fail, so that the physics, the sensors and the camera work only on the running ones.
        """
        idx = np.asarray(index, dtype=np.intp).reshape(-1)
        sub = BatchSim.__new__(BatchSim)
        sub.world, sub.config, sub.sensors = self.world, self.config, self.sensors
        sub._camera = self._camera
        sub.space = RobotSpace(self.world, self.poses[idx], self.config.robot)
        sub.alive = self.alive[idx].copy()
        sub.steps = self.steps[idx].copy()
        sub.poses = sub.space.state()
        last = self.last
        lidar = LidarReading(last.lidar.ranges[idx], last.lidar.sectors[idx], last.lidar.in_range[idx])
        failure = Failure(last.failure.collision[idx], last.failure.lost_wall[idx])
        sub.last = Observation(sub.poses, lidar, last.aux[idx], failure, sub.alive.copy(), sub.steps.copy())
        return sub

    def render(self) -> np.ndarray:
        """Camera images of every robot at its current pose, (N, H, W, 3) uint8."""
        return self.camera.render(self.poses)
