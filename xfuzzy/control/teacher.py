"""The map-aware teacher: a look-ahead wall follower that knows where the walls are (privileged).

A controller reads four distances; the teacher reads the world. At each step it tries every
candidate arc, a constant steering command held for :attr:`TeacherConfig.horizon` control steps,
from the robot's pose, and takes the one whose side sector S1 stays nearest
:attr:`TeacherConfig.target` without the robot's centre coming within :attr:`TeacherConfig.clearance`
of a wall and without S1 passing :attr:`TeacherConfig.lost` (cost: the mean squared S1 error, plus
penalties for a collision, earlier ones dearer, and for losing the wall, plus ``effort * u^2``). The
label is refined between the best arc and its neighbours (the minimum of a parabola through their
costs), so it is continuous. Where no single arc is free (a pocket's dead end, a tight concave
corner), pairs of arcs are searched: one for :attr:`TeacherConfig.split` steps, another to
:attr:`TeacherConfig.fallback_horizon`. Where every pair collides too, the state is *doomed*: the
teacher still steers (the best arc) but its label carries no information and a learner drops it.

This is "learning by cheating" (Chen et al. 2019): the teacher may read the map because it only
ever teaches; no controller, bundle or input source holds a :class:`Teacher` or its field. The arcs
are driven on exact circular arcs (the simulator's free motion, ``sim2d.physics``) and scored on the
world's :class:`sim2d.distance_field.DistanceField` (``teacher_kernels``), so one label costs a few
thousand table look-ups rather than a few thousand ray casts (``benchmarks/bench_teacher.py``).

>>> from sim2d import load_world
>>> from sim2d.starts import wall_poses
>>> teacher = Teacher(load_world("train"))
>>> steer, doomed = teacher.label(wall_poses(load_world("train"), 3, seed=0))
>>> steer.shape, bool(doomed.any())
((3,), False)
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field, replace

import numpy as np

from sim2d import BatchSim, SimConfig, World
from sim2d.distance_field import DistanceField
from sim2d.robot import body_velocity, wheel_speeds
from xfuzzy.control import teacher_kernels as kernels
from xfuzzy.control.evaluate import EvalConfig, EvaluationSummary, summarise
from xfuzzy.control.following import FOLLOWING_BAND
from xfuzzy.control.objectives import ObjectiveAccumulator, normalise
from xfuzzy.control.rollout import RolloutConfig, RolloutResult, start_set
from xfuzzy.fuzzy.interpretability import EpisodeMeasures

#: What a teacher's evaluation names as its inputs (``metrics.json``'s ``inputs``).
TEACHER_INPUTS = "teacher (the map)"


@dataclass(frozen=True)
class TeacherConfig:
    """The teacher's look-ahead (module doc). Distances in metres, commands in rad/s."""

    target: float = 0.8  # the S1 it holds: the middle of the following band 0.4-1.2 m
    steer_min: float = -2.0  # the hardest right turn tried (the wheels saturate at about -1.37)
    steer_max: float = 1.4  # the hardest left turn tried
    arcs: int = 18  # candidate commands, evenly spaced from steer_min to steer_max
    horizon: int = 40  # control steps an arc is driven (2 s at 20 Hz)
    every: int = 8  # S1 is read every this many steps along an arc
    s1_beams: tuple[int, ...] = (0, 10, 19)  # the lidar beams that stand for S1 (of its beams 0-19)
    clearance: float = 0.55  # the robot's centre closer than this to a wall collides (failure: 0.5)
    lost: float = 2.3  # S1 beyond this loses the wall (failure: 2.5)
    effort: float = 0.05  # cost per (rad/s)^2 of the arc's command
    collide_cost: float = 100.0
    lost_cost: float = 50.0
    escape: int = 30  # steps one of the escape arcs must stay free from an arc's end (0: no check)
    escape_steer: tuple[float, ...] = (-2.0, 0.0, 1.4)  # the escape arcs' commands
    trap_cost: float = 80.0  # added where every escape arc from an arc's end collides: dearer than losing the wall
    split: int = 16  # the first arc of a pair is held this many steps
    fallback_horizon: int = 60  # steps a pair of arcs is driven (3 s)
    resolution: float = 0.02  # the distance field's cell

    def __post_init__(self) -> None:
        checks = {
            "arcs": self.arcs >= 3,
            "horizon": self.horizon >= 1,
            "every": 1 <= self.every <= self.horizon,
            "split": 1 <= self.split < self.fallback_horizon,
            "fallback_horizon": self.fallback_horizon >= self.horizon,
            "steer_max": self.steer_min < self.steer_max,
            "clearance": 0 < self.clearance < self.target,
            "lost": self.target < self.lost,
            "resolution": 0 < self.resolution <= 0.1,
            "s1_beams": len(self.s1_beams) >= 1,
        }
        for name, ok in checks.items():
            if not ok:
                raise ValueError(f"TeacherConfig.{name}: {getattr(self, name)!r} is out of range")
        if not 0 <= self.escape <= self.fallback_horizon:
            raise ValueError(f"TeacherConfig.escape: {self.escape!r} is out of range")
        for name in ("effort", "collide_cost", "lost_cost", "trap_cost"):
            if not (math.isfinite(getattr(self, name)) and getattr(self, name) >= 0):
                raise ValueError(f"TeacherConfig.{name}: expected a finite non-negative number")

    @property
    def commands(self) -> np.ndarray:
        """(arcs,) the candidate steering commands, rad/s."""
        return np.linspace(self.steer_min, self.steer_max, self.arcs)


def arc_poses(commands: np.ndarray, steps: int, sim: SimConfig) -> np.ndarray:
    """(U, steps, 3) each command's pose after 1..steps control steps, relative to the start pose
    (x forward, y left, heading change): the exact circular arc the simulator drives when free."""
    left, right = wheel_speeds(np.asarray(commands, dtype=float), sim.robot)
    v, w = body_velocity(left, right, sim.robot)
    t = np.arange(1, steps + 1) * sim.robot.control_period
    th = w[:, None] * t[None, :]
    with np.errstate(divide="ignore", invalid="ignore"):
        r = np.where(w[:, None] != 0, v[:, None] / w[:, None], 0.0)
        x = np.where(w[:, None] != 0, r * np.sin(th), v[:, None] * t[None, :])
        y = np.where(w[:, None] != 0, r * (1 - np.cos(th)), 0.0)
    return np.ascontiguousarray(np.stack([x, y, th], axis=-1))


class Teacher:
    """The teacher of one world (module doc).

    Args:
        world: the world, walls and all (the teacher's privilege).
        config: the look-ahead, default :class:`TeacherConfig`.
        sim: the robot and lidar it plans for (default :class:`sim2d.SimConfig`).
    """

    def __init__(self, world: World, config: TeacherConfig | None = None, sim: SimConfig | None = None) -> None:
        if not world.obstacles and not world.outer_walls:
            raise ValueError(f"world {world.name!r}: the teacher follows walls, and this world has none")
        self.world = world
        self.config = cfg = config or TeacherConfig()
        self.sim = sim or SimConfig()
        n_beams = self.sim.lidar.sector_edges[1]
        if any(not (0 <= b < n_beams) for b in cfg.s1_beams):
            raise ValueError(f"TeacherConfig.s1_beams: expected beams of S1 (0..{n_beams - 1}), got {cfg.s1_beams}")
        self.field = DistanceField(world, cfg.resolution)
        self._grid = np.array([self.field.x0, self.field.y0, self.field.inv_resolution])
        self._steer = cfg.commands
        self._order = np.argsort(np.abs(self._steer), kind="stable")  # the straight arc first, then outwards
        self._rel = arc_poses(self._steer, cfg.fallback_horizon, self.sim)
        self._escapes = arc_poses(np.asarray(cfg.escape_steer, dtype=float), max(cfg.escape, 1), self.sim)
        self._beams = np.ascontiguousarray(self.sim.lidar.beam_angles[list(cfg.s1_beams)])
        self._settings = np.array(
            [
                cfg.target,
                cfg.clearance,
                cfg.lost,
                min(self.sim.lidar.max_range, cfg.lost + 0.2),  # a beam's march stops past losing the wall
                cfg.every,
                cfg.horizon,
                cfg.split,
                cfg.fallback_horizon,
                cfg.effort,
                cfg.collide_cost,
                cfg.lost_cost,
                cfg.escape,
                cfg.trap_cost,
                # the field changes by at most sqrt(2) x the distance moved (bilinear in each cell,
                # each node within one cell side of its neighbours): the step a clear pose stays clear
                math.sqrt(2) * self.sim.robot.max_speed * self.sim.robot.control_period,
            ]
        )

    def label(self, poses: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The teacher's command (N,) at each pose (N, 3), and (N,) bool where the state is doomed."""
        p = np.ascontiguousarray(np.asarray(poses, dtype=float).reshape(-1, 3))
        if not np.isfinite(p).all():
            raise ValueError("poses: expected finite (N, 3) poses")
        labels = np.empty(len(p))
        doomed = np.zeros(len(p), dtype=np.int64)
        u = len(self._steer)
        kernels.plan(
            self.field.values, self._grid, p, self._steer, self._order, self._rel, self._escapes, self._beams,
            self._settings, np.empty(u), np.empty(u), labels, doomed, np.zeros(u, dtype=np.bool_),
        )  # fmt: skip
        return labels, doomed.astype(bool)


@dataclass
class TeacherRun:
    """A teacher's drive from K starts: the rollout's result (recorded) and each step's doomed flags."""

    result: RolloutResult
    doomed: np.ndarray = field(default_factory=lambda: np.zeros((0, 0), dtype=bool))  # (T, K)


def drive(teacher: Teacher, starts: np.ndarray, config: RolloutConfig | None = None) -> TeacherRun:
    """The teacher drives from each start (K, 3) for ``config.max_steps``; every step recorded.

    The result has the fields of a rule base's recorded rollout (``xfuzzy.control.rollout``): f1..f3,
    failures, swings, the following share, poses, the lidar's S1..S4 (as ``inputs``, ``sensor`` and
    ``truth``) and the commands; a teacher has no rules, so ``coverage`` is NaN and ``rule_counts``
    has no columns.
    """
    cfg = config or RolloutConfig()
    k0 = np.asarray(starts, dtype=float).reshape(-1, 3)
    k = len(k0)
    sim = BatchSim(teacher.world, k0, cfg.sim)
    acc = ObjectiveAccumulator(k, cfg.objectives)
    measures = EpisodeMeasures(k)
    obs = sim.last
    poses, sectors, steers, doomed = [obs.poses.copy()], [], [], []
    lo, hi = FOLLOWING_BAND
    for _ in range(cfg.max_steps):
        running = obs.alive
        if not running.any():
            break
        run = np.flatnonzero(running)  # a failed robot has stopped: no label for it
        steer, bad = np.zeros(k), np.zeros(k, dtype=bool)
        steer[run], bad[run] = teacher.label(obs.poses[run])
        s1 = obs.lidar.left[:, 0]
        sectors.append(obs.lidar.left.copy())
        obs = sim.step(steer)
        acc.add(obs.aux, obs.alive)
        measures.add(steer, np.zeros(k), obs.alive, None, (s1 >= lo) & (s1 <= hi))
        poses.append(obs.poses.copy())
        steers.append(steer)
        doomed.append(bad)
    raw = acc.raw()[None]
    nan = np.full((1, k), np.nan)
    res = RolloutResult(
        raw=raw,
        normalised=normalise(raw, cfg.max_steps, cfg.objectives),
        steps=acc.steps[None],
        collision=obs.failure.collision[None].copy(),
        lost_wall=obs.failure.lost_wall[None].copy(),
        coverage=nan,
        swing_rate=measures.swing_rate()[None],
        mean_abs_change=measures.mean_abs_change()[None],
        following=measures.following_share()[None],
        rule_counts=np.zeros((1, k, 0), dtype=np.int64),
        pressure=np.ones((1, k)),
        poses=np.array(poses),
        inputs=np.array(sectors).reshape(-1, k, 4),
        sensor=np.array(sectors).reshape(-1, k, 4),
        truth=np.array(sectors).reshape(-1, k, 4),
        steer=np.array(steers).reshape(-1, k),
    )
    return TeacherRun(res, np.array(doomed).reshape(-1, k))


def evaluate_teacher(teacher: Teacher, config: EvalConfig | None = None) -> tuple[EvaluationSummary, RolloutResult]:
    """The teacher evaluated in its world as a controller is (``xfuzzy.control.evaluate.evaluate``): the
    same starts (the world file's, then ``held_out`` from ``held_out_seed``) and the same
    ``metrics.json``, with no rules to measure (``coverage_*`` and ``interpretability`` None) and
    ``teacher``: its settings and the share of its decisions taken in a doomed state."""
    cfg = config or EvalConfig()
    world = teacher.world
    n_file = cfg.n_starts or len(world.start_poses)
    starts = start_set(world, n_file, cfg.held_out, cfg.held_out_seed, cfg.rollout.sim)
    run = drive(teacher, starts, replace(cfg.rollout, max_steps=cfg.max_steps))
    summary = summarise(world, TEACHER_INPUTS, None, starts, n_file, cfg, run.result)
    decided = int(run.result.steps.sum())
    summary["teacher"] = {
        "config": asdict(teacher.config),
        "doomed_share": float(run.doomed.sum() / max(decided, 1)),
    }
    return summary, run.result
