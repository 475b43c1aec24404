"""How robots are driven while a CNN data set is recorded (the policies of ``xfuzzy.vision.dataset``).

One policy per episode, drawn with :class:`CollectSettings`' shares:

- ``follow``: start 0.55-1.5 m from a wall with the wall on the left (heading +-20 degrees off the
  tangent) and run the scripted wall follower (``sim2d.follower.scripted_steer``, a target distance
  drawn per episode) with correlated steering noise;
- ``restart``: a random free pose anywhere in the arena at any heading, then a wander: a constant
  turn drawn per episode plus the noise, turning right only when a wall is close ahead (so far
  walls and out-of-range sectors are seen from every side);
- ``drift``: like ``follow``, then from a random step on it stops following and drifts away from the
  wall (a steady right turn or a straight line), so every sector is out of range in part of the data;
- ``controller``: like ``follow``'s start, then a given controller drives (:class:`ControllerDriver`:
  the lidar baseline or a hybrid, with a little correlated noise): data aggregation in the manner of
  DAgger (Ross et al. 2011), the frames where the controllers themselves go, labelled by the
  simulator. A hybrid driver's CNN sees the world in its own look, whatever look is recorded.

Each episode may be drawn in another look (``appearance``: the share of episodes drawn from
``ranges``, :mod:`sim2d.appearance`); the others show the world file's own colours.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any, Final, Protocol

import numpy as np

from sim2d import Observation
from sim2d.appearance import AppearanceRanges, Look
from sim2d.batch import BatchSim
from sim2d.camera import Camera
from sim2d.config import CameraConfig, FailureConfig, SimConfig
from sim2d.follower import scripted_steer
from sim2d.world import World, load_world

MODES: Final = ("follow", "restart", "drift", "controller")


class Driver(Protocol):
    """A controller that steers robots of a batch while a data set is recorded."""

    name: str
    identity: str  # what a resumed collection must match (e.g. a hash of the bundle's files)

    def __call__(self, sim: BatchSim, obs: Observation, running: np.ndarray) -> np.ndarray:
        """Steering commands (N,) rad/s for the robots of ``sim`` (rows not ``running``: anything)."""
        ...


def as_worlds(world: World | str | Sequence[World | str]) -> tuple[World, ...]:
    """One or several worlds (objects or shipped names) as a tuple of distinct worlds with walls."""
    items = [world] if isinstance(world, World | str) else list(world)
    worlds = tuple(w if isinstance(w, World) else load_world(w) for w in items)
    if not worlds:
        raise ValueError("world: expected at least one world")
    for w in worlds:
        if len(w.segments) == 0:
            raise ValueError(f"world {w.name!r}: has no walls to follow")
    if len({w.name for w in worlds}) != len(worlds):
        raise ValueError(f"world: expected distinct worlds, got {[w.name for w in worlds]}")
    return worlds


class _View:
    """What an input source reads of a batch besides the observation: its camera (here the driver's own)."""

    def __init__(self, camera: Camera) -> None:
        self.camera = camera


class ControllerDriver:
    """A fuzzy controller with its input source as a :class:`Driver`.

    Args:
        tsk: the rule base (anything with ``output(inputs (N, 4)) -> (N,)``).
        source: its inputs: ``source(sim, obs, running) -> (N, 4)`` (``xfuzzy.control.rollout``).
        name: how the manifest calls it.
        identity: a fingerprint of the controller (default: a hash of the rule base's parameters).
        camera: the camera its source sees through (a hybrid's own; default: the data set's camera).
    """

    def __init__(
        self, tsk: Any, source: Any, name: str, identity: str | None = None, camera: CameraConfig | None = None
    ) -> None:
        import hashlib

        self.tsk, self.source, self.name, self.camera = tsk, source, name, camera
        self.identity = identity or hashlib.sha256(np.asarray(tsk.to_particles(), np.float64).tobytes()).hexdigest()
        self._views: dict[int, _View] = {}

    def __call__(self, sim: BatchSim, obs: Observation, running: np.ndarray) -> np.ndarray:
        view: Any = sim
        if self.camera is not None and self.camera != sim.config.camera:
            view = self._views.setdefault(id(sim.world), _View(Camera(sim.world, self.camera)))
        x = np.where(running[:, None], self.source(view, obs, running), 0.0)
        return np.asarray(self.tsk.output(x), dtype=np.float64).reshape(len(running))


@dataclass(frozen=True)
class CollectSettings:
    """How the robots are driven while the data set is recorded (see the module docstring)."""

    robots: int = 64  # robots driven in lockstep; one part = this many episodes
    episode_steps: int = 240  # control steps per episode (12 s at 20 Hz)
    record_every: int = 4  # keep one frame every this many control steps (about 8 cm apart)
    follow: float = 0.4  # share of episodes of each policy (normalised to sum 1)
    restart: float = 0.3
    drift: float = 0.3
    controller: float = 0.0  # share driven by the given controllers (needs drivers)
    steer_noise: float = 0.5  # rad/s, standard deviation of the correlated steering noise
    controller_noise: float = 0.15  # rad/s, the same for controller-driven episodes
    noise_correlation: float = 0.9  # AR(1) coefficient of the noise from one step to the next
    target_range: tuple[float, float] = (0.6, 1.3)  # m, wall distance the follower holds, per episode
    start_clearance: tuple[float, float] = (0.55, 1.5)  # m, wall distance of follow/drift starts
    free_clearance: float = 0.55  # m, least wall distance of a restart pose (collision is at 0.5)
    heading_noise_deg: float = 20.0  # spread of follow/drift start headings about the wall tangent
    split: tuple[float, float, float] = (0.8, 0.1, 0.1)  # train / val / test shares of the frames
    appearance: float = 0.0  # share of episodes drawn in a random look (0: the world file's own)
    ranges: AppearanceRanges = field(default_factory=AppearanceRanges)

    def validate(self, drivers: int = 0) -> None:
        """Raise a one-line ValueError on a setting out of its range (``drivers``: how many are given)."""
        if self.robots < 1 or self.episode_steps < 1 or self.record_every < 1:
            raise ValueError("robots, episode_steps and record_every: expected positive integers")
        shares = (self.follow, self.restart, self.drift, self.controller)
        if min(shares) < 0 or sum(shares) <= 0:
            raise ValueError(
                f"follow/restart/drift/controller: expected non-negative shares with a positive sum, got {shares}"
            )
        if self.controller > 0 and drivers == 0:
            raise ValueError("controller: a positive share needs at least one controller to drive")
        if drivers and self.controller <= 0:
            raise ValueError("controller: controllers were given but their share is 0")
        if len(self.split) != 3 or min(self.split) < 0 or not math.isclose(sum(self.split), 1.0):
            raise ValueError(f"split: expected three non-negative shares summing to 1, got {self.split}")
        if self.split[0] <= 0:
            raise ValueError("split: the train share must be positive")
        if not 0 <= self.noise_correlation < 1 or self.steer_noise < 0 or self.controller_noise < 0:
            raise ValueError("noise_correlation must be in [0, 1) and steer_noise, controller_noise non-negative")
        lo, hi = self.start_clearance
        if not 0.5 < lo < hi:
            raise ValueError(f"start_clearance: expected 0.5 < low < high (m), got {self.start_clearance}")
        if self.free_clearance <= 0.5:
            raise ValueError(
                f"free_clearance: expected more than the 0.5 m collision distance, got {self.free_clearance}"
            )
        if not 0 < self.target_range[0] <= self.target_range[1]:
            raise ValueError(f"target_range: expected 0 < low <= high (m), got {self.target_range}")
        if not 0.0 <= self.appearance <= 1.0:
            raise ValueError(f"appearance: expected a share in [0, 1], got {self.appearance}")

    def with_controller_share(self, share: float) -> CollectSettings:
        """These settings with ``share`` of the episodes driven by the given controllers and the scripted
        policies keeping their proportions in the rest."""
        rest = (1.0 - share) / max(self.follow + self.restart + self.drift, 1e-12)
        return dataclasses.replace(
            self, follow=self.follow * rest, restart=self.restart * rest, drift=self.drift * rest, controller=share
        )

    def to_dict(self) -> dict[str, Any]:
        out = {k: list(v) if isinstance(v, tuple) else v for k, v in dataclasses.asdict(self).items()}
        out["ranges"] = self.ranges.to_dict()
        return out


def _nearest_wall_points(world: World, points: np.ndarray) -> np.ndarray:
    """The closest point (P, 2) on any wall segment to each of the points (P, 2)."""
    seg = world.segments  # (S, 4)
    a, d = seg[None, :, :2], seg[None, :, 2:] - seg[None, :, :2]  # (1, S, 2)
    t = np.clip(np.sum((points[:, None, :] - a) * d, axis=2) / np.sum(d * d, axis=2), 0.0, 1.0)  # (P, S)
    q = a + t[..., None] * d  # (P, S, 2)
    nearest = np.argmin(np.sum((points[:, None, :] - q) ** 2, axis=2), axis=1)
    return q[np.arange(len(points)), nearest]


def _sample_points(world: World, rng: np.random.Generator, n: int, lo: float, hi: float) -> np.ndarray:
    """``n`` points (n, 2) in free space whose wall clearance lies in [lo, hi] m (rejection sampling)."""
    x0, y0, x1, y1 = world.bounds
    out: list[np.ndarray] = []
    have = 0
    for _ in range(1000):
        cand = rng.uniform((x0, y0), (x1, y1), size=(4096, 2))
        c = world.clearance(cand)
        ok = cand[(c >= lo) & (c <= hi)]
        out.append(ok)
        have += len(ok)
        if have >= n:
            return np.concatenate(out)[:n]
    raise ValueError(f"world {world.name!r}: no free space with wall clearance in [{lo}, {hi}] m")


def _start_poses(world: World, modes: np.ndarray, rng: np.random.Generator, s: CollectSettings) -> np.ndarray:
    """Start poses (R, 3) for the episodes' policies ``modes`` (R,)."""
    r = len(modes)
    near = _sample_points(world, rng, r, *s.start_clearance)
    wall = _nearest_wall_points(world, near) - near  # (R, 2) towards the wall
    along = np.arctan2(wall[:, 1], wall[:, 0]) - np.pi / 2  # the wall on the left
    along += rng.normal(0.0, np.deg2rad(s.heading_noise_deg), r)
    free = _sample_points(world, rng, r, s.free_clearance, math.inf)
    free_heading = rng.uniform(-np.pi, np.pi, r)
    restart = modes == MODES.index("restart")
    xy = np.where(restart[:, None], free, near)
    heading = np.where(restart, free_heading, along)
    return np.column_stack([xy, np.angle(np.exp(1j * heading))])


class _Renderer:
    """Renders each robot in its episode's look: the world's own camera for most, one per other look."""

    def __init__(self, sim: BatchSim, looks: Sequence[Look | None], camera: CameraConfig) -> None:
        self.sim = sim
        own = Look.of(sim.world, camera).to_array()
        self.arrays = np.stack([own if k is None else k.to_array() for k in looks])  # (R, 15)
        self.cameras = {i: Camera(*k.apply(sim.world, camera)) for i, k in enumerate(looks) if k is not None}

    def render(self, poses: np.ndarray, robots: np.ndarray) -> np.ndarray:
        """Images (M, H, W, 3) of the robots ``robots`` (M,) at ``poses`` (M, 3)."""
        custom = np.array([int(i) in self.cameras for i in robots], dtype=bool)
        if not custom.any():
            return np.ascontiguousarray(self.sim.camera.render(poses))
        cfg = self.sim.camera.cfg
        out = np.empty((len(robots), cfg.height, cfg.width, 3), dtype=np.uint8)
        if (~custom).any():
            out[~custom] = self.sim.camera.render(poses[~custom])
        for j in np.flatnonzero(custom):
            out[j] = self.cameras[int(robots[j])].render(poses[j : j + 1])[0]
        return out


# long: one episode loop over the part's random stream, its draws in the order a resume replays
def collect_part(
    world: World,
    part: int,
    seed: int,
    s: CollectSettings,
    camera: CameraConfig,
    drivers: Sequence[Driver] = (),
) -> dict[str, np.ndarray]:
    """Drive one part (``s.robots`` episodes) and return its frames; a pure function of its arguments."""
    rng = np.random.default_rng(np.random.SeedSequence(seed, spawn_key=(0, part)))
    r = s.robots
    shares = np.array([s.follow, s.restart, s.drift, s.controller], dtype=float)
    modes = rng.choice(len(MODES), size=r, p=shares / shares.sum()).astype(np.uint8)
    poses = _start_poses(world, modes, rng, s)
    targets, drift_start, drift_bias, noise_scale, wander_bias = _policy_draws(rng, s, modes)
    drifting = modes == MODES.index("drift")
    wandering = modes == MODES.index("restart")
    controlled = modes == MODES.index("controller")
    driver = np.where(controlled, np.arange(r) % max(len(drivers), 1), -1).astype(np.int16)
    # looks come from their own stream, so a share of 0 leaves every other draw as it was
    look_rng = np.random.default_rng(np.random.SeedSequence(seed, spawn_key=(3, part)))
    looks = [s.ranges.sample(look_rng) if look_rng.random() < s.appearance else None for _ in range(r)]

    cfg = SimConfig(camera=camera, failure=FailureConfig(lost_distance=math.inf))
    sim = BatchSim(world, poses, cfg)
    renderer = _Renderer(sim, looks, camera)
    obs = sim.last
    keys = ("images", "distances", "in_range", "poses", "step", "robot")
    frames: dict[str, list[np.ndarray]] = {k: [] for k in keys}

    def record(mask: np.ndarray, t: int) -> None:
        if not mask.any():
            return
        robots = np.flatnonzero(mask)
        frames["images"].append(renderer.render(obs.poses[mask], robots))
        frames["distances"].append(obs.lidar.left[mask].astype(np.float32))
        frames["in_range"].append(obs.lidar.in_range[mask, :4].copy())
        frames["poses"].append(obs.poses[mask].copy())
        frames["step"].append(np.full(len(robots), t, dtype=np.int32))
        frames["robot"].append(robots)

    record(obs.alive, 0)
    noise = np.zeros(r)
    rho = s.noise_correlation
    for t in range(1, s.episode_steps):
        before = obs.alive
        if not before.any():
            break
        noise = rho * noise + math.sqrt(1 - rho * rho) * noise_scale * rng.standard_normal(r)
        follow = scripted_steer(obs.lidar.sectors, target=targets)  # type: ignore[arg-type]  # (R,) elementwise
        ahead = np.minimum.reduce([obs.lidar.sectors[:, 2] * 0.6, obs.lidar.sectors[:, 3], obs.lidar.sectors[:, 4]])
        wander = np.where(ahead < 1.1, -2.0, wander_bias)  # the follower's own "wall ahead" test
        steer = np.where(drifting & (t >= drift_start), drift_bias, np.where(wandering, wander, follow))
        for d, drive in enumerate(drivers):
            mine = before & (driver == d)
            if mine.any():
                steer = np.where(mine, drive(sim, obs, mine), steer)
        obs = sim.step(steer + noise)
        if t % s.record_every == 0:
            record(before, t)  # a robot that failed on this step is kept once, then it is frozen

    robot = np.concatenate(frames.pop("robot"))
    out = {k: np.concatenate(v) for k, v in frames.items()}
    order = np.lexsort((out["step"], robot))  # episode-major order
    robot = robot[order]
    per_robot: dict[str, np.ndarray] = {"mode": modes, "look": renderer.arrays.astype(np.float32), "driver": driver}
    out = {k: v[order] for k, v in out.items()} | {k: v[robot] for k, v in per_robot.items()}
    return {**out, "episode": (part * r + robot).astype(np.int64)}


def _policy_draws(rng: np.random.Generator, s: CollectSettings, modes: np.ndarray) -> tuple[np.ndarray, ...]:
    """Each robot's policy parameters, drawn in this order from the part's stream: target wall
    distance (m), drift start (step) and bias (rad/s), steering-noise scale and wander bias (rad/s)."""
    r = len(modes)
    targets = rng.uniform(*s.target_range, r)  # (R,) m
    drift_start = rng.integers(0, max(s.episode_steps // 2, 1), r)  # (R,) step
    drift_bias = np.where(rng.random(r) < 0.5, rng.uniform(-0.6, -0.15, r), rng.uniform(-0.05, 0.05, r))
    noise_scale = np.where(modes == MODES.index("restart"), 1.5, 1.0) * s.steer_noise
    noise_scale = np.where(modes == MODES.index("controller"), s.controller_noise, noise_scale)
    wander_bias = rng.uniform(-0.8, 0.8, r)  # (R,) rad/s
    return targets, drift_start, drift_bias, noise_scale, wander_bias
