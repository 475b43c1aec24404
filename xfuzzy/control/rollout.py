"""Rollouts: a swarm of TSK controllers driving one batch of robots, and the wall-following problem.

P controllers x K start poses run as P * K robots of one :class:`sim2d.BatchSim` in lockstep: every
control step reads the inputs of all running robots at once (the lidar here, the CNN for the hybrid
controller: the input source is pluggable), evaluates the whole swarm's rule bases as one array
operation, and steps the simulation. A rollout ends when every robot has failed or after
``max_steps``.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Protocol

import numpy as np

from sim2d import BatchSim, Observation, SimConfig, World
from sim2d.config import EPISODE_STEPS
from sim2d.starts import wall_poses
from xfuzzy.control.following import FOLLOWING_BAND
from xfuzzy.control.objectives import InterpretabilityPressure, ObjectiveAccumulator, ObjectiveConfig, normalise
from xfuzzy.fuzzy.interpretability import EpisodeMeasures
from xfuzzy.fuzzy.tsk import TSK


class InputSource(Protocol):
    """Where the controller's four inputs S1..S4 come from."""

    name: str

    def __call__(self, sim: BatchSim, obs: Observation, running: np.ndarray) -> np.ndarray:
        """Inputs (N, 4) in metres for the N robots of ``sim`` (rows of robots not ``running`` may be anything)."""
        ...


class LidarInput:
    """The lidar's left sectors S1..S4 (the baseline controller)."""

    name = "lidar"

    def __call__(self, sim: BatchSim, obs: Observation, running: np.ndarray) -> np.ndarray:
        return np.asarray(obs.lidar.left)


@dataclass(frozen=True)
class RolloutConfig:
    """How each controller is tried."""

    max_steps: int = EPISODE_STEPS  # control steps of an episode
    n_starts: int = 1  # start poses per controller, taken in order from the world's list (cycling)
    random_starts: int = 0  # more start poses beside the walls, drawn from start_seed (sim2d.starts)
    start_seed: int = 0  # seed of the random start poses (held-out evaluations use other seeds)
    objectives: ObjectiveConfig = field(default_factory=ObjectiveConfig)
    sim: SimConfig = field(default_factory=SimConfig)
    pressure: InterpretabilityPressure = field(default_factory=InterpretabilityPressure)


@dataclass
class RolloutResult:
    """Outcome of P controllers x K starts.

    Attributes:
        raw: (P, K, 3) f1, f2, f3 of eqs. 10-12 (guarded unless the config says otherwise).
        normalised: (P, K, 3) in [0, 1].
        steps: (P, K) steps survived.
        collision: (P, K) the robot failed by hitting a wall (too close to one, or touched it).
        lost_wall: (P, K) the robot failed by losing the wall (S1 beyond the threshold or out of range);
            both False: it survived.
        coverage: (P, K) share of each episode's decisions whose strongest rule fired at least
            ``config.pressure.coverage_eps``.
        swing_rate: (P, K) chattering of each episode's command: its swings across the swing band
            (from one side to the other) per step change.
        mean_abs_change: (P, K) chattering of each episode's command: mean ``|u_t - u_{t-1}|`` per step
            change, rad/s.
        following: (P, K) share of each episode's decisions taken with the lidar's S1 in the
            following band (``control/following``).
        rule_counts: (P, K, R) the decisions of each episode on which each rule was the strongest.
        pressure: (P, K) the interpretability factor of each episode (1 when the pressure is off),
            without the rule-ownership factor, which pools a controller's episodes
            (:meth:`ownership`).
        poses: (T + 1, P * K, 3) trajectories, when recorded.
        inputs: (T, P * K, 4) controller inputs as the rules read them (clamped to the controller's
            input universe), when recorded.
        sensor: (T, P * K, 4) the input source's readings before the clamp (the CNN's eq. 9 output
            with its sentinel, or the lidar), when recorded.
        truth: (T, P * K, 4) the lidar's S1..S4 at the same steps and poses as ``sensor``, when recorded.
        steer: (T, P * K) steering commands, when recorded.
    """

    raw: np.ndarray
    normalised: np.ndarray
    steps: np.ndarray
    collision: np.ndarray
    lost_wall: np.ndarray
    coverage: np.ndarray
    swing_rate: np.ndarray
    mean_abs_change: np.ndarray
    following: np.ndarray
    rule_counts: np.ndarray
    pressure: np.ndarray
    poses: np.ndarray | None = None
    inputs: np.ndarray | None = None
    sensor: np.ndarray | None = None
    truth: np.ndarray | None = None
    steer: np.ndarray | None = None

    @property
    def mean_normalised(self) -> np.ndarray:
        """(P, 3) objectives averaged over the start poses."""
        return np.asarray(self.normalised.mean(axis=1))

    def owning(self, share: float) -> np.ndarray:
        """(P,) how many rules were the strongest on at least ``share`` of each controller's decisions,
        pooled over all its episodes."""
        counts = self.rule_counts.sum(axis=1)  # (P, R)
        return np.sum(counts / np.maximum(counts.sum(axis=1, keepdims=True), 1) >= share, axis=1)

    def scaled(self, pressure: InterpretabilityPressure) -> np.ndarray:
        """(P, 3) objectives scaled by each episode's interpretability factor, averaged over the starts,
        then by the controller's rule-ownership factor over all its episodes
        (:meth:`InterpretabilityPressure.ownership_factor`)."""
        own = pressure.ownership_factor(self.owning(pressure.owning_share))
        factor = self.pressure[..., None] * own[:, None, None]  # (P, K, 1)
        if not pressure.scale_survival:  # f1 stays the plain survival (InterpretabilityPressure)
            factor = np.concatenate([np.ones_like(factor), factor, factor], axis=-1)
        return np.asarray((self.normalised * factor).mean(axis=1))


def start_set(
    world: World, n_starts: int, random_starts: int = 0, seed: int = 0, sim: SimConfig | None = None
) -> np.ndarray:
    """The first ``n_starts`` start poses of a world (cycling), then ``random_starts`` drawn from ``seed``
    beside its walls (:func:`sim2d.starts.wall_poses`): (n_starts + random_starts, 3)."""
    if n_starts < 1:
        raise ValueError(f"n_starts: expected at least 1, got {n_starts}")
    p = np.array([[s.x, s.y, s.theta] for s in world.start_poses])
    fixed = p[np.arange(n_starts) % len(p)]
    if random_starts <= 0:
        return fixed
    return np.concatenate([fixed, wall_poses(world, random_starts, seed, config=sim)])


def _start_poses(world: World, cfg: RolloutConfig, starts: np.ndarray | None) -> np.ndarray:
    """The explicit ``starts`` (K, 3), or else the configured start poses of ``world`` (:func:`start_set`)."""
    if starts is not None:
        return np.asarray(starts, dtype=float).reshape(-1, 3)
    return start_set(world, cfg.n_starts, cfg.random_starts, cfg.start_seed, cfg.sim)


# long: the signature and the docstring give each of its 6 parameters a line (19 lines); the body is 45
def rollout(
    controllers: TSK,
    world: World,
    source: InputSource | None = None,
    config: RolloutConfig | None = None,
    *,
    starts: np.ndarray | None = None,
    record: bool = False,
) -> RolloutResult:
    """Run every controller of a swarm (or one controller) from every start pose.

    Args:
        controllers: a TSK swarm (P rule bases) or a single TSK (P = 1).
        world: the world to drive in.
        source: the input source, default :class:`LidarInput`.
        config: episode length, start poses, objective and simulation settings.
        starts: explicit start poses (K, 3), instead of the world's first ``config.n_starts``.
        record: keep trajectories, inputs and steering of every step.
    """
    cfg = config or RolloutConfig()
    source = source or LidarInput()
    swarm = controllers if controllers.is_swarm else TSK.stack([controllers])
    p = swarm.swarm_size or 1
    k_starts = _start_poses(world, cfg, starts)
    k = len(k_starts)
    sim = BatchSim(world, np.tile(k_starts, (p, 1)), cfg.sim)  # robot i runs controller i // K
    acc = ObjectiveAccumulator(p * k, cfg.objectives)
    measures = EpisodeMeasures(p * k, cfg.pressure.coverage_eps, n_rules=swarm.n_rules)
    obs = sim.last
    traj, ins, raw_ins, truth, steers = [obs.poses.copy()], [], [], [], []
    batch = _Batch(sim, swarm, k)
    for _ in range(cfg.max_steps):
        running = obs.alive
        live = int(np.count_nonzero(running))
        if not live:
            break
        if not record and len(batch.act) >= 8 and 2 * live <= len(batch.act):
            obs = batch.shrink(obs)
            running = obs.alive
        x = source(batch.sim, obs, running)  # (robots in the batch, 4)
        if not np.all(np.isfinite(x[running])):
            raise ValueError(f"input source '{source.name}' returned non-finite distances")
        x = np.where(running[:, None], x, 0.0)
        steer, strongest, rule, own = batch.decide(x)
        s1 = batch.full_side(obs.lidar.left[:, 0])  # the lidar's S1 (the truth) at the decision
        if record:  # the lidar at the pose the inputs were read at (not after the step)
            truth.append(obs.lidar.left.copy())
        obs = batch.step(own, running)
        acc.add(batch.aux, batch.alive)  # a step counts when the robot is still running after it
        lo, hi = FOLLOWING_BAND
        measures.add(steer, strongest, batch.alive, rule, (s1 >= lo) & (s1 <= hi))  # so does its decision
        if record:
            traj.append(obs.poses.copy())
            raw_ins.append(x)
            ins.append(swarm.clamp_inputs(x))
            steers.append(steer)
    res = _result(cfg, p, k, acc, measures, *batch.finish(obs))
    if record:
        res.poses = np.array(traj)
        res.inputs = np.array(ins).reshape(-1, p * k, 4)
        res.sensor = np.array(raw_ins).reshape(-1, p * k, 4)
        res.truth = np.array(truth).reshape(-1, p * k, 4)
        res.steer = np.array(steers).reshape(-1, p * k)
    return res


def _result(
    cfg: RolloutConfig,
    p: int,
    k: int,
    acc: ObjectiveAccumulator,
    measures: EpisodeMeasures,
    collision: np.ndarray,
    lost_wall: np.ndarray,
) -> RolloutResult:
    """The (P, K) result of a finished rollout from its accumulators (without recordings)."""
    raw = acc.raw().reshape(p, k, 3)
    cov, swing, change, following = (
        v.reshape(p, k)
        for v in (measures.coverage(), measures.swing_rate(), measures.mean_abs_change(), measures.following_share())
    )
    return RolloutResult(
        raw=raw,
        normalised=normalise(raw, cfg.max_steps, cfg.objectives),
        steps=acc.steps.reshape(p, k),
        collision=collision.reshape(p, k),
        lost_wall=lost_wall.reshape(p, k),
        coverage=cov,
        swing_rate=swing,
        mean_abs_change=change,
        following=following,
        rule_counts=measures.rule_counts.reshape(p, k, -1),
        pressure=cfg.pressure.factor(cov, swing, change, following),
    )


class _Batch:
    """The robots of a rollout still simulated, and what the full batch of N = P * K keeps of them.

    Once at most half the robots of the batch still run (and nothing is recorded), the batch shrinks
    to the running ones (:meth:`shrink`, ``BatchSim.subset``; ``act`` holds their indices in the full
    batch, ``ctl`` their rule bases, one per robot): physics, sensors, camera and rules then work on
    those alone, with the same numbers. The full-batch arrays (``aux``, ``alive``, the failure flags)
    keep every robot; robots that left the batch have stopped running.
    """

    def __init__(self, sim: BatchSim, swarm: TSK, k: int) -> None:
        obs = sim.last
        self.sim, self.swarm, self.k, self.n = sim, swarm, k, len(obs.alive)
        self.act = np.arange(self.n)
        self.ctl = swarm
        self.aux, self.alive = obs.aux.copy(), obs.alive.copy()
        self.collision, self.lost_wall = obs.failure.collision.copy(), obs.failure.lost_wall.copy()
        self.steer_all, self.strongest_all = np.zeros(self.n), np.zeros(self.n)
        self.rule_all = np.zeros(self.n, dtype=np.int64)

    @property
    def full(self) -> bool:
        return len(self.act) == self.n

    def shrink(self, obs: Observation) -> Observation:
        """Keep only the robots running in ``obs``; return their observation."""
        self.collision[self.act], self.lost_wall[self.act] = obs.failure.collision, obs.failure.lost_wall  # final
        self.aux, self.alive = self.aux.copy(), self.alive.copy()
        keep = np.flatnonzero(obs.alive)
        self.sim, self.act = self.sim.subset(keep), self.act[keep]
        owner = self.act // self.k
        s = self.swarm
        self.ctl = TSK(
            s.centres[owner],
            s.widths[owner],
            s.consequents[owner],
            s.input_names,
            s.output_name,
            s.shoulders,
            s.input_range,
        )
        return self.sim.last

    def decide(self, x: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """(steering, strongest firing, strongest rule) of all N robots for the inputs ``x`` of the
        batch's, and the batch's own steering."""
        if self.full:
            out, strongest, rule = self.swarm.decide(x.reshape(self.n // self.k, self.k, -1))
            steer = np.asarray(out).reshape(self.n)
            return steer, np.asarray(strongest).reshape(self.n), np.asarray(rule).reshape(self.n), steer
        out, strongest, rule = self.ctl.decide(x[:, None, :])
        self.steer_all[self.act], self.strongest_all[self.act] = np.asarray(out)[:, 0], np.asarray(strongest)[:, 0]
        self.rule_all[self.act] = np.asarray(rule)[:, 0]
        return self.steer_all, self.strongest_all, self.rule_all, self.steer_all[self.act]

    def full_side(self, values: np.ndarray) -> np.ndarray:
        """Per-robot ``values`` of the batch's robots as an (N,) array of the full batch (0 elsewhere)."""
        if self.full:
            return np.asarray(values)
        out = np.zeros(self.n)
        out[self.act] = values
        return out

    def step(self, steer: np.ndarray, running: np.ndarray) -> Observation:
        """One control step of the batch (robots not ``running`` get 0); the full-batch arrays follow."""
        obs = self.sim.step(np.where(running, steer, 0.0))
        if self.full:
            self.aux, self.alive = obs.aux, obs.alive
        else:  # robots that left the batch keep their last readings and stay stopped
            self.aux[self.act], self.alive[:] = obs.aux, False
            self.alive[self.act] = obs.alive
        return obs

    def finish(self, obs: Observation) -> tuple[np.ndarray, np.ndarray]:
        """The (N,) collision and lost-the-wall flags at the end."""
        self.collision[self.act], self.lost_wall[self.act] = obs.failure.collision, obs.failure.lost_wall
        return self.collision, self.lost_wall


def as_worlds(world: World | Sequence[World]) -> tuple[World, ...]:
    """One world or several, as a non-empty tuple of worlds with distinct names."""
    worlds = (world,) if isinstance(world, World) else tuple(world)
    if not worlds:
        raise ValueError("worlds: expected at least one training world")
    names = [w.name for w in worlds]
    if len(set(names)) != len(names):
        raise ValueError(f"worlds: expected distinct worlds, got {names}")
    return worlds


def merge_results(results: Sequence[RolloutResult]) -> RolloutResult:
    """Results of the same P controllers in several worlds as one result over all their starts
    (K = the sum of the worlds' starts, in order); recordings are not merged (their lengths differ)."""
    if len(results) == 1:
        return results[0]
    names = (
        "raw",
        "normalised",
        "steps",
        "collision",
        "lost_wall",
        "coverage",
        "swing_rate",
        "mean_abs_change",
        "following",
        "rule_counts",
        "pressure",
    )
    merged = {n: np.concatenate([getattr(r, n) for r in results], axis=1) for n in names}
    return RolloutResult(**merged)


class WallFollowProblem:
    """The objective function MO-VBPSO maximises: particles (P, 90) -> normalised f1..f3 (P, 3).

    Each particle is a 10-rule TSK (layout of :meth:`TSK.from_particles`) reading its inputs clamped
    to ``input_range``; its objectives are the mean over the configured start poses of each episode's
    normalised objectives times its interpretability factor (``config.pressure``). With several
    training worlds every world gives the configured start poses (its own file starts and random
    starts) and the mean runs over all of them.
    Deterministic: the same particles give the same values.
    """

    def __init__(
        self,
        world: World | Sequence[World],
        source: InputSource | None = None,
        config: RolloutConfig | None = None,
        shoulders: bool = False,
        input_range: tuple[float, float] | None = None,
        order: int = 0,
    ) -> None:
        self.worlds = as_worlds(world)
        self.order = order  # 1: the particles hold first-order rules (xfuzzy.fuzzy.particles)
        self.world = self.worlds[0]
        self.source = source or LidarInput()
        self.config = config or RolloutConfig()
        self.shoulders = shoulders
        self.input_range = input_range
        self.evaluations = 0

    def __call__(self, particles: np.ndarray) -> np.ndarray:
        swarm = TSK.from_particles(
            np.atleast_2d(particles), shoulders=self.shoulders, input_range=self.input_range, order=self.order
        )
        res = merge_results([rollout(swarm, w, self.source, self.config) for w in self.worlds])
        self.evaluations += len(particles) * (self.config.n_starts + self.config.random_starts) * len(self.worlds)
        return res.scaled(self.config.pressure)
