"""Evaluating a trained controller in a world: survival, f1..f3, wall distance, progress along the wall."""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any, NotRequired, TypedDict

import numpy as np

from sim2d import World
from sim2d.config import EPISODE_STEPS, LidarConfig
from sim2d.sensors import read_lidar
from xfuzzy.bundle import write_json_atomic
from xfuzzy.control.following import FOLLOWING_TARGET, contour_coverage, following_share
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
    interpretability: dict[str, Any]
    input_mae_vs_lidar: NotRequired[list[float] | None]
    on_policy: NotRequired[dict[str, Any]]
    label: NotRequired[str]
    trained_in: NotRequired[list[str]]
    initialised_from: NotRequired[str | None]
    identical_rules_to: NotRequired[list[str]]
    offline: NotRequired[dict[str, list[float | None]]]
    offline_before_aggregation: NotRequired[dict[str, list[float | None]]]
    on_policy_replay: NotRequired[dict[str, Any]]


def _runs(
    controller: TSK, world: World, starts: np.ndarray, n_file: int, cfg: EvalConfig, res: RolloutResult
) -> list[dict[str, Any]]:
    """One record per start pose: where and how it ended, f1..f3, wall distance and progress, following
    (``control/following``), chattering."""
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
                **{f"coverage_{eps:g}": coverage(controller, res.inputs[:steps, k], eps) for eps in COVERAGE_LEVELS},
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
    runs = _runs(controller, world, starts, n_file, cfg, res)
    assert res.inputs is not None and res.steer is not None
    lengths = [int(res.steps[0, k]) for k in range(n)]
    interpretability = measure(
        controller,
        [res.inputs[: lengths[k], k] for k in range(n)],
        [res.steer[: lengths[k], k] for k in range(n)],
    ).to_dict()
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
        "inputs": source.name,
        "input_range": None if controller.input_range is None else list(controller.input_range),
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
    if res.sensor is not None and res.truth is not None and source.name != "lidar":
        mask = np.arange(len(res.sensor))[:, None] < res.steps[0][None, :]
        err = np.abs(res.sensor - res.truth)[mask]
        summary["input_mae_vs_lidar"] = err.mean(axis=0).tolist() if len(err) else None
        lidar_cfg = cfg.rollout.sim.lidar
        assert res.poses is not None
        ranges = read_lidar(res.poses[:-1][mask], world.segments, lidar_cfg).ranges
        summary["on_policy"] = on_policy_accuracy(
            res.sensor[mask], res.truth[mask], lidar_cfg.max_range, edge_calls(ranges, lidar_cfg),
            sides=edge_sides(ranges, lidar_cfg),
        )  # fmt: skip
    return summary, res


#: A far wall: the lidar reads it in range, but within this many metres of its range.
FAR_WALL_BAND: float = 1.0

#: The sector-edge band, degrees: about one camera pixel at S3's outer edge (the default camera's 64
#: columns over 90 degrees are 1.4 degrees wide on average and 1.8 at the image centre, 5 degrees from
#: that edge). A step is "at a sector edge" when the lidar's own in/out call of the sector changes as
#: its edges move this far in or out: a wall edge that close to the sector's edge is a question of
#: one pixel in the image.
EDGE_BAND_DEG: float = 2.0


def edge_calls(
    ranges: np.ndarray,
    lidar: LidarConfig,
    sectors: int = 4,
    band_deg: float = EDGE_BAND_DEG,
    side: str = "both",
) -> np.ndarray:
    """Beam ranges (N, n_beams) -> (N, sectors) bool: the first ``sectors`` sectors' in/out call differs
    between the sector widened by ``band_deg`` on each side and the sector narrowed by as much
    (:data:`EDGE_BAND_DEG`); an edge at the end of the lidar's field of view does not move.

    ``side`` moves only one edge of each sector: ``"left"``, the edge at its lower beam index (the
    larger bearing: S4's at 20 degrees), or ``"right"`` (S4's straight ahead, where the default
    camera's frame ends); ``"both"`` (default) moves both.
    """
    if side not in ("both", "left", "right"):
        raise ValueError(f"side: expected 'both', 'left' or 'right', got {side!r}")
    r = np.asarray(ranges, dtype=float)
    k = round(band_deg / math.degrees(lidar.fov / lidar.n_beams))
    edges = lidar.sector_edges
    out = np.zeros((len(r), sectors), dtype=bool)
    seen = r <= lidar.max_range
    n = lidar.n_beams
    for j in range(sectors):
        a, b = edges[j], edges[j + 1]
        ka = k if side in ("both", "left") and a > 0 else 0  # the ends of the lidar's view stay where they are
        kb = k if side in ("both", "right") and b < n else 0
        wide = seen[:, a - ka : b + kb].any(axis=1)
        narrow = seen[:, a + ka : b - kb].any(axis=1) if b - kb > a + ka else np.zeros(len(r), dtype=bool)
        out[:, j] = wide != narrow
    return out


def on_policy_accuracy(
    estimate: np.ndarray,
    lidar: np.ndarray,
    max_range: float,
    edge: np.ndarray | None = None,
    *,
    sides: Mapping[str, np.ndarray] | None = None,
) -> dict[str, Any]:
    """The CNN measured on the frames the controller itself produced, per sector (S1..S4).

    ``estimate`` and ``lidar`` are (T, 4) at the same steps and poses (the CNN's eq. 9 output and the
    lidar). The lidar has a sector in range when it reads below ``max_range`` (the sentinel
    otherwise); the CNN calls it in range when eq. 9 did not give the sentinel, i.e. when its output
    is at most ``max_range`` (eq. 9 clips an in-range value to ``[0, max_range]``, so a multi-task
    classifier's "in range" with a regression of 3.4 m reads 3.0 m and is an in-range call). That is
    the call the offline test split scores (:func:`xfuzzy.vision.scores.evaluate`).

    - ``agreement``: share of steps on which the CNN's in/out-of-range call equals the lidar's;
    - ``in_range_mae``: mean |CNN - lidar| (m) over the steps where both say in range;
    - ``in_range_share``: share of steps on which the lidar has the sector in range;
    - ``far_disagreements``: share of the disagreements on which the lidar reads the wall in range
      but within :data:`FAR_WALL_BAND` (1 m) of ``max_range`` (a far wall; None where there is no disagreement);
    - ``at_range_end``: share of steps on which the CNN called the sector in range at exactly
      ``max_range`` (eq. 9's clip: the classifier said in range, the regression said ``max_range`` or more);
    - ``saturated_mae``: mean |min(CNN, max_range) - min(lidar, max_range)| (m) over every step: the
      error of what the rules read in the default input mode (``saturate``), where an out-of-range
      call on a wall at 2.6 m costs 0.4 m, not the sentinel's 7.4;
    - with ``edge`` ((T, 4) bool, :func:`edge_calls` at the same steps): ``edge_share``, the share of
      steps at a sector edge, ``edge_disagreements``, the share of the disagreements that lie there,
      and ``agreement_off_edge``, the agreement over the other steps (None where there are none);
    - with ``sides`` (name -> (T, 4) bool, e.g. :func:`edge_sides`): ``side_disagreements``, per name
      the share of each sector's disagreements on the steps that mask marks (None where there is no
      disagreement), and ``disagreements``, their count per sector.

    >>> est = np.array([[0.8, 10.0], [1.0, 2.0]]); lid = np.array([[0.9, 10.0], [1.0, 10.0]])
    >>> acc = on_policy_accuracy(est, lid, 3.0)
    >>> acc["agreement"], acc["far_disagreements"], [round(v, 3) for v in acc["saturated_mae"]]
    ([1.0, 0.5], [None, 0.0], [0.05, 0.5])
    """
    e, t = np.asarray(estimate, dtype=float), np.asarray(lidar, dtype=float)
    e_in, t_in = e <= max_range, t < max_range  # eq. 9's call (not the sentinel); the lidar's reading
    both = e_in & t_in
    n = max(len(e), 1)
    mae = [
        float(np.abs(e[both[:, j], j] - t[both[:, j], j]).mean()) if both[:, j].any() else None
        for j in range(e.shape[1])
    ]
    differ = e_in != t_in
    far = t_in & (t >= max_range - FAR_WALL_BAND)
    far_share = _disagreement_share(differ, far)
    saturated = np.abs(np.minimum(e, max_range) - np.minimum(t, max_range))
    out: dict[str, Any] = {
        "steps": len(e),
        "agreement": [float(v) for v in (e_in == t_in).sum(axis=0) / n],
        "in_range_mae": mae,
        "in_range_share": [float(v) for v in t_in.sum(axis=0) / n],
        "far_disagreements": far_share,
        "at_range_end": [float(v) for v in (e == max_range).sum(axis=0) / n],
        "saturated_mae": [float(v) for v in saturated.sum(axis=0) / n],
    }
    if edge is not None:
        at = _step_mask(edge, e.shape, "edge")
        off = ~at
        out["edge_share"] = [float(v) for v in at.sum(axis=0) / n]
        out["edge_disagreements"] = _disagreement_share(differ, at)
        out["agreement_off_edge"] = [
            float((e_in[off[:, j], j] == t_in[off[:, j], j]).mean()) if off[:, j].any() else None
            for j in range(e.shape[1])
        ]
    if sides is not None:
        out["disagreements"] = [int(v) for v in differ.sum(axis=0)]
        out["side_disagreements"] = {
            name: _disagreement_share(differ, _step_mask(m, e.shape, f"sides[{name!r}]")) for name, m in sides.items()
        }
    return out


def _step_mask(mask: np.ndarray, shape: tuple[int, ...], name: str) -> np.ndarray:
    at = np.asarray(mask, dtype=bool)
    if at.shape != shape:
        raise ValueError(f"{name}: expected the estimate's shape {shape}, got {at.shape}")
    return at


def _disagreement_share(differ: np.ndarray, at: np.ndarray) -> list[float | None]:
    """Per sector, the share of the disagreements (``differ``) on the steps ``at`` marks."""
    return [
        float((differ[:, j] & at[:, j]).sum() / differ[:, j].sum()) if differ[:, j].any() else None
        for j in range(differ.shape[1])
    ]


def edge_sides(ranges: np.ndarray, lidar: LidarConfig) -> dict[str, np.ndarray]:
    """:func:`edge_calls` with one edge moved at a time: ``{"left": ..., "right": ...}``, the
    ``sides`` argument of :func:`on_policy_accuracy`."""
    return {side: edge_calls(ranges, lidar, side=side) for side in ("left", "right")}


def replay_on_policy(
    estimators: Mapping[str, Any],
    world: World,
    camera: Any,
    res: RolloutResult,
    *,
    every: int = 4,
    max_range: float = 3.0,
    batch: int = 256,
    cameras: Mapping[str, Any] | None = None,
) -> dict[str, Any]:
    """Other CNNs measured on the frames one controller produced: every ``every``-th step of each
    recorded run is rendered again at its pose and given to each estimator (images (N, H, W, 3) uint8
    -> eq. 9 distances (N, 4)); each is compared with the lidar at the same pose
    (:func:`on_policy_accuracy`, with the sector-edge masks and their one-sided split
    :func:`edge_sides`). ``"recorded"`` is the controller's own CNN output on the same steps, so the
    figures compare like with like (e.g. the CNN before and after data aggregation).

    ``camera`` renders the frames; ``cameras`` (estimator name -> camera) gives an estimator frames of
    its own camera at the same poses instead (a CNN trained with another field of view or aim). Each
    distinct camera renders the steps once."""
    from sim2d.camera import Camera

    assert res.poses is not None and res.truth is not None and res.sensor is not None
    picks = [(t, k) for k in range(res.steps.shape[1]) for t in range(0, int(res.steps[0, k]), every)]
    if not picks:
        return {"every": every, "steps": 0}
    own = dict(cameras or {})
    unknown = sorted(set(own) - set(estimators))
    if unknown:
        raise ValueError(f"cameras: no estimator named {', '.join(map(repr, unknown))}")
    t_idx, k_idx = (np.array(v) for v in zip(*picks, strict=True))
    poses, truth = res.poses[t_idx, k_idx], res.truth[t_idx, k_idx]
    lidar = replace(LidarConfig(), max_range=max_range)
    ranges = read_lidar(poses, world.segments, lidar).ranges
    at_edge, sides = edge_calls(ranges, lidar), edge_sides(ranges, lidar)
    out: dict[str, Any] = {
        "every": every,
        "recorded": on_policy_accuracy(res.sensor[t_idx, k_idx], truth, max_range, at_edge, sides=sides),
    }
    frames: dict[Any, Any] = {}  # camera -> a render function over the picked poses
    for name, estimate in estimators.items():
        cam = own.get(name, camera)
        if cam not in frames:
            view = Camera(world, cam)
            frames[cam] = [view.render(poses[i : i + batch]) for i in range(0, len(poses), batch)]
        est = np.concatenate([np.asarray(estimate(f), float) for f in frames[cam]])
        out[name] = on_policy_accuracy(est, truth, max_range, at_edge, sides=sides)
        if name in own:
            out[name]["camera"] = {"fov_deg": cam.fov_deg, "yaw_deg": cam.yaw_deg}
    return out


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
