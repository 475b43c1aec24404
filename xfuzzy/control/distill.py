"""A rule base taught by the map-aware teacher: DAgger into a TSK (``docs/method.md``, "Teach, then search").

The teacher (:mod:`xfuzzy.control.teacher`) drives first; then, for ``iterations`` rounds, the student
(the rule base fitted so far) drives and the teacher labels every state the student visits (DAgger:
Ross, Gordon and Bagnell 2011), so the student learns what to do in the situations its own mistakes
lead to. Each state is the four inputs as the student reads them, from its input source (the lidar, or
a CNN in the loop: the rules then learn to act on what the CNN reports), and the teacher's command
from the true pose; a state the teacher calls doomed (every arc collides) carries no label and is
dropped. A world where the teacher's own drive loses a start (a pocket it cannot turn in:
``docs/experiments.md``, "The map-aware teacher") keeps only the episodes the teacher followed through
and is left out of the later rounds: the teacher cannot teach there. After each round the rules are
fitted again on every state gathered so far:

- **antecedents** from k-means on (S1..S4, label) (clustering in input-output space, Setnes 2000, so
  that situations the teacher answers differently fall to different rules): each rule's centres are
  its cluster's mean inputs, its widths ``width_factor`` x the cluster's spread, within ``widths``;
- **consequents** by ridge least squares, eq. 3 being linear in them given the normalised firing
  strengths: on ``[w_i]`` for the paper's constant consequents (``order`` 0), on ``[w_i, w_i S_1, ...,
  w_i S_n]`` for first-order ones (``order`` 1; Jang's ANFIS, Yen et al. 1998 on local fits).

Deterministic: the same worlds, starts, source and config give the same rule base.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np
from scipy.cluster.vq import kmeans2

from sim2d import BatchSim, SimConfig, World
from sim2d.starts import wall_poses
from xfuzzy.control.rollout import InputSource, LidarInput, as_worlds
from xfuzzy.control.teacher import Teacher, TeacherConfig
from xfuzzy.fuzzy.tsk import TSK

#: The first seed of a distillation's start poses (far from the evaluation's held-out seeds).
START_SEED = 7_000_000
#: What the commands of a taught rule base are clipped to (rad/s): the teacher's arcs span -2.0 to 1.4.
STEER_LIMIT = 2.5


@dataclass(frozen=True)
class DistillConfig:
    """How a rule base is taught (module doc)."""

    rules: int = 20  # R (10, the paper's, takes fewer generated worlds' corners: docs/method.md)
    order: int = 1  # 0: constant consequents (the paper's); 1: first order
    iterations: int = 4  # DAgger rounds after the teacher's own drive
    starts: int = 8  # random start poses per world and round, beside the walls
    steps: int = 800  # control steps of each drive
    width_factor: float = 2.0  # a rule's width: this x its cluster's spread of each input
    widths: tuple[float, float] = (0.15, 1.5)  # m, the widths' bounds
    ridge: float = 1e-3  # the least squares' ridge
    label_weight: float = 1.0  # the label's weight beside the inputs (m per rad/s) in the clustering
    input_range: tuple[float, float] = (0.0, 3.0)  # the rules' input universe (the lidar's range)
    seed: int = 0  # start poses and the clustering
    teacher: TeacherConfig = field(default_factory=TeacherConfig)

    def __post_init__(self) -> None:
        checks = {
            "rules": self.rules >= 1,
            "order": self.order in (0, 1),
            "iterations": self.iterations >= 0,
            "starts": self.starts >= 1,
            "steps": self.steps >= 1,
            "width_factor": math.isfinite(self.width_factor) and self.width_factor > 0,
            "widths": 0 < self.widths[0] <= self.widths[1],
            "ridge": math.isfinite(self.ridge) and self.ridge >= 0,
            "label_weight": math.isfinite(self.label_weight) and self.label_weight >= 0,
            "input_range": self.input_range[0] < self.input_range[1],
        }
        for name, ok in checks.items():
            if not ok:
                raise ValueError(f"DistillConfig.{name}: {getattr(self, name)!r} is out of range")


@dataclass
class Distillation:
    """A taught rule base and how it was taught.

    Attributes:
        tsk: the rule base.
        inputs: (M, n) every labelled state, as the student read it (clamped).
        labels: (M,) the teacher's command at each.
        rounds: per round (0: the teacher drove): states labelled, doomed ones dropped, and the
            student's fit on all states so far (rms error, and on the hard turns, |label| > 0.5 rad/s).
    """

    tsk: TSK
    inputs: np.ndarray
    labels: np.ndarray
    rounds: list[dict[str, float | str]]


def fit_rules(x: np.ndarray, y: np.ndarray, config: DistillConfig) -> TSK:
    """The rule base fitted on states ``x`` (M, n) and labels ``y`` (M,) (module doc)."""
    if len(x) < config.rules:
        raise ValueError(f"distillation: {len(x)} labelled states cannot place {config.rules} rules")
    data = np.c_[x, config.label_weight * y]
    _, cluster = kmeans2(data, config.rules, minit="++", seed=np.random.default_rng(config.seed), iter=30)
    n = x.shape[1]
    centres = np.empty((config.rules, n))
    spread = np.empty((config.rules, n))
    for i in range(config.rules):
        mine = x[cluster == i]
        if len(mine) == 0:  # an empty cluster: a wide rule on a random state (it will own nothing)
            mine = x[[int(np.random.default_rng([config.seed, i]).integers(len(x)))]]
        centres[i] = mine.mean(axis=0)
        spread[i] = mine.std(axis=0) if len(mine) > 1 else config.widths[1]
    widths = np.clip(config.width_factor * spread, *config.widths)
    zero = np.zeros(config.rules) if config.order == 0 else np.zeros((config.rules, n + 1))
    tsk = TSK(centres, widths, zero, input_range=config.input_range)
    w = np.asarray(tsk.normalised_firing_strengths(x))  # (M, R)
    if config.order == 1:
        w = (w[:, :, None] * np.c_[np.ones(len(x)), x][:, None, :]).reshape(len(x), -1)  # [w_i, w_i S_j]
    theta = np.linalg.solve(w.T @ w + config.ridge * np.eye(w.shape[1]), w.T @ y)
    return TSK(centres, widths, theta.reshape(zero.shape), input_range=config.input_range)


def _drive(
    world: World,
    starts: np.ndarray,
    teacher: Teacher,
    student: TSK | None,
    source: InputSource,
    steps: int,
    sim_config: SimConfig,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, int, np.ndarray]:
    """One drive from ``starts``: the student steers (the teacher where ``student`` is None), the teacher
    labels each running robot's state; returns the states, their labels, the robot of each, the doomed
    ones dropped and (N,) which robots failed."""
    sim = BatchSim(world, starts, sim_config)
    obs = sim.last
    xs, ys, who, dropped = [], [], [], 0
    lo, hi = student.input_range if student is not None and student.input_range else (-np.inf, np.inf)
    for _ in range(steps):
        run = np.flatnonzero(obs.alive)
        if not len(run):
            break
        x = np.asarray(source(sim, obs, obs.alive), dtype=np.float64)[run]
        label, doomed = teacher.label(obs.poses[run])
        keep = ~doomed
        xs.append(x[keep])
        ys.append(label[keep])
        who.append(run[keep])
        dropped += int(doomed.sum())
        steer = np.zeros(len(obs.alive))
        if student is None:
            steer[run] = label
        else:
            steer[run] = np.clip(np.asarray(student.output(np.clip(x, lo, hi))), -STEER_LIMIT, STEER_LIMIT)
        obs = sim.step(steer)
    x_all = np.concatenate(xs) if xs else np.zeros((0, 4))
    robot = np.concatenate(who) if who else np.zeros(0, dtype=np.int64)
    return x_all, np.concatenate(ys) if ys else np.zeros(0), robot, dropped, ~obs.alive


def distill(
    worlds: World | Sequence[World],
    source: InputSource | None = None,
    config: DistillConfig | None = None,
    sim: SimConfig | None = None,
) -> Distillation:
    """Teach a rule base in ``worlds`` by DAgger (module doc).

    Args:
        worlds: the training worlds (the teacher reads their walls).
        source: where the student's inputs come from (default the lidar's S1..S4).
        config: the rules and the rounds (default :class:`DistillConfig`).
        sim: the simulator's settings (a hybrid's camera), default :class:`sim2d.SimConfig`.
    """
    cfg = config or DistillConfig()
    source = source or LidarInput()
    sim_config = sim or SimConfig()
    train = as_worlds(worlds)
    teachers = [Teacher(w, cfg.teacher, sim_config) for w in train]
    xs: list[np.ndarray] = []
    ys: list[np.ndarray] = []
    rounds: list[dict[str, float | str]] = []
    student: TSK | None = None
    untaught: list[str] = []  # worlds where the teacher itself lost a start: it cannot teach there
    for r in range(cfg.iterations + 1):
        labelled = dropped = 0
        for k, (world, teacher) in enumerate(zip(train, teachers, strict=True)):
            if world.name in untaught:
                continue
            starts = wall_poses(world, cfg.starts, seed=START_SEED + 10_000 * cfg.seed + 100 * r + k, config=sim_config)
            x, y, robot, d, failed = _drive(world, starts, teacher, student, source, cfg.steps, sim_config)
            if student is None and failed.any():
                untaught.append(world.name)
                keep = ~failed[robot]  # its episodes that the teacher did follow through
                x, y = x[keep], y[keep]
            xs.append(np.clip(x, *cfg.input_range))
            ys.append(y)
            labelled, dropped = labelled + len(y), dropped + d
        x_all, y_all = np.concatenate(xs), np.concatenate(ys)
        student = fit_rules(x_all, y_all, cfg)
        err = np.asarray(student.output(x_all)) - y_all
        hard = np.abs(y_all) > 0.5
        rounds.append(
            {
                "round": r,
                "driver": "teacher" if r == 0 else "student",
                "labelled": labelled,
                "doomed_dropped": dropped,
                "rms": float(np.sqrt(np.mean(err**2))),
                "rms_hard_turns": float(np.sqrt(np.mean(err[hard] ** 2))) if hard.any() else float("nan"),
                "hard_turn_share": float(hard.mean()),
                "worlds_left_out": ", ".join(untaught),
            }
        )
    assert student is not None
    return Distillation(student, np.concatenate(xs), np.concatenate(ys), rounds)
