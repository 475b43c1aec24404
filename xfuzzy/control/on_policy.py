"""A CNN-driven controller's inputs measured against the lidar on the steps it drove (on-policy): the
in/out-of-range calls' agreement per sector, overall, at sector edges and near far walls
(:func:`on_policy_accuracy`), and other CNNs replayed on the same poses (:func:`replay_on_policy`, the
data-aggregation comparison of the demo's evaluation table)."""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import replace
from typing import Any

import numpy as np

from sim2d import World
from sim2d.config import LidarConfig
from sim2d.sensors import read_lidar
from xfuzzy.control.rollout import RolloutResult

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


# long: the docstring (31 lines) defines each figure the function returns; the body is 36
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
