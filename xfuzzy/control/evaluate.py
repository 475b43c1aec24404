"""Evaluating a trained controller in a world: survival, f1..f3, wall distance, progress along the wall."""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any, NotRequired, TypedDict

import numpy as np

from sim2d import World
from sim2d.config import EPISODE_STEPS, LidarConfig
from sim2d.sensors import read_lidar
from xfuzzy.bundle import write_json_atomic
from xfuzzy.control.following import FOLLOWING_TARGET, contour_coverage, following_share
from xfuzzy.control.on_policy import edge_calls, edge_sides, on_policy_accuracy
from xfuzzy.control.rollout import InputSource, RolloutConfig, RolloutResult, rollout, start_set
from xfuzzy.fuzzy.interpretability import COVERAGE_LEVELS, coverage, measure
from xfuzzy.fuzzy.tsk import TSK

#: A robot within this distance (m) of a wall counts as following it.
FOLLOWING_DISTANCE = 1.5


#: Offset of the held-out start seed from the run's seed: training draws its random starts from the
#: seed itself, evaluation from seed + HELD_OUT_SEED_OFFSET, so the two sets are independent draws.
HELD_OUT_SEED_OFFSET = 104_729

#: The rollout settings an evaluation replaces with its own, at their defaults.
_ROLLOUT_STARTS = {
    name: getattr(RolloutConfig(), name) for name in ("max_steps", "n_starts", "random_starts", "start_seed")
}


@dataclass(frozen=True)
class EvalConfig:
    """How a controller is evaluated.

    The world file's start poses come first, then ``held_out`` random poses beside the walls drawn
    from ``held_out_seed`` (:func:`sim2d.starts.wall_poses`), which neither training nor the selection
    of the controller used when that seed differs from the training seed (``HELD_OUT_SEED_OFFSET``).

    ``max_steps`` is the episode length and ``n_starts``, ``held_out``, ``held_out_seed`` the start
    poses; ``rollout`` gives the rest (simulation, objectives, interpretability pressure). A
    ``rollout`` that sets its own length or starts is refused: the evaluation would not use them.
    """

    max_steps: int = EPISODE_STEPS
    n_starts: int = 0  # 0: every start pose of the world
    held_out: int = 0  # random start poses beside the walls, after the file's
    held_out_seed: int = HELD_OUT_SEED_OFFSET
    rollout: RolloutConfig = field(default_factory=RolloutConfig)

    def __post_init__(self) -> None:
        if self.max_steps < 1:
            raise ValueError(f"max_steps: expected a positive number of steps, got {self.max_steps}")
        set_here = {name: getattr(self.rollout, name) for name in _ROLLOUT_STARTS}
        unused = {
            name: value
            for name, value in set_here.items()
            if value != _ROLLOUT_STARTS[name] and not (name == "max_steps" and value == self.max_steps)
        }
        if unused:
            raise ValueError(
                f"EvalConfig.rollout: {unused} would be ignored; an evaluation takes its episode length from "
                "EvalConfig.max_steps and its starts from n_starts, held_out and held_out_seed"
            )


def trajectory_metrics(world: World, poses: np.ndarray, steps: int) -> dict[str, float]:
    """Wall distance and progress of one trajectory (T + 1, 3), cut at the steps it survived."""
    xy = np.asarray(poses)[: steps + 1, :2]
    wall = world.clearance(xy)
    seg = np.linalg.norm(np.diff(xy, axis=0), axis=1)
    near = (wall[1:] <= FOLLOWING_DISTANCE) & (wall[:-1] <= FOLLOWING_DISTANCE)
    c = world.obstacle_centroid
    ang = np.unwrap(np.arctan2(xy[:, 1] - c[1], xy[:, 0] - c[0]))
    return {
        "wall_distance_mean": float(wall.mean()),
        "wall_distance_std": float(wall.std()),
        "distance_travelled": float(seg.sum()),
        "distance_along_wall": float(seg[near].sum()),
        "laps": float((ang[-1] - ang[0]) / (2 * np.pi)) if len(ang) > 1 else 0.0,
    }


class EvaluationSummary(TypedDict):
    """What :func:`evaluate` returns and an evaluation's ``metrics.json`` holds: one controller in one world.

    ``mean`` averages ``runs`` (one record per start pose) over steps, wall distance (mean, std), distance
    along the wall and laps. A CNN-fed controller adds ``input_mae_vs_lidar`` and ``on_policy``; the demo
    adds how the controller was made (``label`` .. ``on_policy_replay``).
    """

    world: str
    inputs: str
    input_range: list[float] | None
    max_steps: int
    starts: int
    file_starts: int
    held_out_starts: int
    held_out_seed: int | None
    survived_held_out: int
    survived: int
    followed: int
    collisions: int
    lost_wall: int
    mean: dict[str, float]
    f_normalised_mean: list[float]
    runs: list[dict[str, Any]]
    interpretability: dict[str, Any] | None  # None for a driver without rules (the teacher)
    input_mae_vs_lidar: NotRequired[list[float] | None]
    on_policy: NotRequired[dict[str, Any]]
    label: NotRequired[str]
    trained_in: NotRequired[list[str]]
    initialised_from: NotRequired[str | None]
    identical_rules_to: NotRequired[list[str]]
    offline: NotRequired[dict[str, list[float | None]]]
    offline_before_aggregation: NotRequired[dict[str, list[float | None]]]
    on_policy_replay: NotRequired[dict[str, Any]]
    teacher: NotRequired[dict[str, Any]]


def _runs(
    controller: TSK | None, world: World, starts: np.ndarray, n_file: int, cfg: EvalConfig, res: RolloutResult
) -> list[dict[str, Any]]:
    """One record per start pose: where and how it ended, f1..f3, wall distance and progress, following
    (``control/following``), chattering; the rules' coverage where there are rules (else None)."""
    assert res.poses is not None and res.truth is not None and res.inputs is not None
    runs = []
    for k in range(len(starts)):
        steps = int(res.steps[0, k])
        runs.append(
            {
                "start": starts[k].tolist(),
                "start_kind": "world file" if k < n_file else f"held out (seed {cfg.held_out_seed})",
                "steps": steps,
                "survived": steps >= cfg.max_steps,
                "collision": bool(res.collision[0, k]),
                "lost_wall": bool(res.lost_wall[0, k]),
                "f": res.raw[0, k].tolist(),
                "f_normalised": res.normalised[0, k].tolist(),
                **trajectory_metrics(world, res.poses[:, k], steps),
                "following_share": following_share(res.truth[:steps, k, 0]),
                "contour_coverage": contour_coverage(world, res.poses[: steps + 1, k, :2]),
                **{
                    f"coverage_{eps:g}": (
                        None if controller is None else coverage(controller, res.inputs[:steps, k], eps)
                    )
                    for eps in COVERAGE_LEVELS
                },
                "swing_rate": float(res.swing_rate[0, k]),
                "mean_abs_change": float(res.mean_abs_change[0, k]),
            }
        )
    return runs


def evaluate(
    controller: TSK,
    world: World,
    source: InputSource,
    config: EvalConfig | None = None,
) -> tuple[EvaluationSummary, RolloutResult]:
    """Drive one controller from the world's start poses; return metrics and the recorded rollout."""
    cfg = config or EvalConfig()
    n_file = cfg.n_starts or len(world.start_poses)
    starts = start_set(world, n_file, cfg.held_out, cfg.held_out_seed, cfg.rollout.sim)
    n = len(starts)
    rc = replace(cfg.rollout, max_steps=cfg.max_steps, n_starts=n, random_starts=0)
    res = rollout(controller, world, source, rc, starts=starts, record=True)
    summary = summarise(world, source.name, controller, starts, n_file, cfg, res)
    if res.sensor is not None and res.truth is not None and source.name != "lidar":
        summary["input_mae_vs_lidar"], summary["on_policy"] = _camera_input_scores(res, world, cfg.rollout.sim.lidar)
    return summary, res


def summarise(
    world: World,
    inputs: str,
    controller: TSK | None,
    starts: np.ndarray,
    n_file: int,
    cfg: EvalConfig,
    res: RolloutResult,
) -> EvaluationSummary:
    """The :class:`EvaluationSummary` of a recorded rollout from ``starts`` (the first ``n_file`` the
    world file's); ``controller`` None for a driver without rules (the teacher: no coverage, no
    interpretability)."""
    runs = _runs(controller, world, starts, n_file, cfg, res)
    assert res.inputs is not None and res.steer is not None
    n = len(starts)
    lengths = [int(res.steps[0, k]) for k in range(n)]
    interpretability = (
        None
        if controller is None
        else measure(
            controller,
            [res.inputs[: lengths[k], k] for k in range(n)],
            [res.steer[: lengths[k], k] for k in range(n)],
        ).to_dict()
    )
    keys = [
        "steps",
        "wall_distance_mean",
        "wall_distance_std",
        "distance_along_wall",
        "laps",
        "following_share",
        "contour_coverage",
    ]
    summary: EvaluationSummary = {
        "world": world.name,
        "inputs": inputs,
        "input_range": None if controller is None or controller.input_range is None else list(controller.input_range),
        "max_steps": cfg.max_steps,
        "starts": n,
        "file_starts": n_file,
        "held_out_starts": n - n_file,
        "held_out_seed": cfg.held_out_seed if n > n_file else None,
        "survived_held_out": sum(r["survived"] for r in runs[n_file:]),
        "survived": sum(r["survived"] for r in runs),
        "followed": sum(bool(r["survived"] and r["following_share"] >= FOLLOWING_TARGET) for r in runs),
        "collisions": sum(r["collision"] for r in runs),
        "lost_wall": sum(r["lost_wall"] for r in runs),
        "mean": {k: float(np.mean([r[k] for r in runs])) for k in keys},
        "f_normalised_mean": np.mean([r["f_normalised"] for r in runs], axis=0).tolist(),
        "runs": runs,
        "interpretability": interpretability,
    }
    return summary


def _camera_input_scores(
    res: RolloutResult, world: World, lidar_cfg: LidarConfig
) -> tuple[list[float] | None, dict[str, Any]]:
    """A CNN-driven run's inputs against the lidar on its own steps: the mean absolute error per sector
    (``input_mae_vs_lidar``) and the in-range calls' agreement (``on_policy``, :func:`on_policy_accuracy`)."""
    assert res.sensor is not None and res.truth is not None and res.poses is not None
    mask = np.arange(len(res.sensor))[:, None] < res.steps[0][None, :]
    err = np.abs(res.sensor - res.truth)[mask]
    ranges = read_lidar(res.poses[:-1][mask], world.segments, lidar_cfg).ranges
    on_policy = on_policy_accuracy(
        res.sensor[mask], res.truth[mask], lidar_cfg.max_range, edge_calls(ranges, lidar_cfg),
        sides=edge_sides(ranges, lidar_cfg),
    )  # fmt: skip
    return (err.mean(axis=0).tolist() if len(err) else None), on_policy


def write_evaluation(summary: EvaluationSummary, res: RolloutResult, world: World, out: str | Path, label: str) -> Path:
    """Write metrics.json, trajectory.json and a top-view PNG for one controller in one world."""
    from sim2d.plots import trajectory_figure  # matplotlib: only when a figure is drawn

    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    assert res.poses is not None and res.inputs is not None and res.steer is not None and res.truth is not None
    write_json_atomic(out / "metrics.json", summary)
    traj = {
        "world": world.name,
        "label": label,
        "input_range": summary.get("input_range"),
        "runs": [
            {
                "steps": int(res.steps[0, k]),
                "poses": np.round(res.poses[: int(res.steps[0, k]) + 1, k], 5).tolist(),
                # exactly as the rule base reads them (clamped to its input universe), then the raw readings
                "inputs": res.inputs[: int(res.steps[0, k]), k].tolist(),
                "sensor": np.round(res.sensor[: int(res.steps[0, k]), k], 5).tolist()
                if res.sensor is not None
                else None,
                "lidar": np.round(res.truth[: int(res.steps[0, k]), k], 5).tolist(),
                "steer": np.round(res.steer[: int(res.steps[0, k]), k], 5).tolist(),
            }
            for k in range(res.steps.shape[1])
        ],
    }
    write_json_atomic(out / "trajectory.json", traj)
    trajectory_figure(
        world,
        {f"start {k}": res.poses[: int(res.steps[0, k]) + 1, k] for k in range(res.steps.shape[1])},
        out / "trajectory.png",
        title=f"{label} in '{world.name}'",
    )
    return out
