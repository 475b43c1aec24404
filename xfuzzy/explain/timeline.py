"""The decision timeline: for each step of a trajectory, everything needed to see why the robot turned.

Per step t: the camera frame, the CNN's eq. 9 distances next to the lidar's truth, the membership
degrees, firing strengths (raw and normalised), the steering command, its sensitivity to each distance
(d steer / d S_k) and the smallest one-input change that would flip the turn; every ``every``-th step
also the chain's saliency map (:mod:`xfuzzy.explain.chain`, occlusion or gradient) with the sky rows
excluded. :meth:`DecisionTimeline.to_dict` gives JSON-ready data for the report's slider; the frames
(the bulk) stay out of it unless asked for, since the report stores them as images.

The rules' part is :func:`rule_timeline` (a :class:`RuleTimeline`): it serves any input source (the
lidar or the CNN) and is what the HTML report shows; :func:`decision_timeline` adds the CNN's part
for a hybrid controller. :func:`chain_saliency` is the saliency of the steering for a batch of frames.

The trajectory itself (frames, lidar, poses) comes from an evaluation rollout; this module only
explains it.
"""

from __future__ import annotations

from dataclasses import dataclass, fields
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from xfuzzy.explain.chain import FLIP_RANGE, ChainGradient, ChainOcclusion, chain_trace, decision_sensitivity
from xfuzzy.explain.jsonable import jsonable
from xfuzzy.explain.rules import firing_trace
from xfuzzy.explain.saliency import OCCLUSION_WINDOW, resolve_excluded_rows
from xfuzzy.fuzzy.labels import rules_text
from xfuzzy.fuzzy.tsk import TSK, input_universe
from xfuzzy.vision.models import DistanceCNN

FloatArray = NDArray[np.float64]

#: Chain saliency methods a timeline can show.
TIMELINE_METHODS: tuple[str, ...] = ("occlusion", "gradient")


@dataclass(frozen=True, eq=False, kw_only=True)
class RuleDecisions:
    """What the rules did at each of T steps, the part both timelines share (arrays indexed by step).

    Attributes:
        membership_degrees: (T, R, n) membership degree of rule i's antecedent on input j (eq. 2).
        firing_strengths: (T, R) each rule's firing strength Phi_i (eq. 4; may underflow to 0).
        normalised_firing_strengths: (T, R) Phi_i / sum_k Phi_k (sums to 1 at every step).
        dominant_rule: (T,) rule with the largest normalised strength.
        steer: (T,) the command, rad/s, positive turns left.
        sensitivity: (T, n) d steer / d S_k, rad/s per m.
        flip_delta: (T, n) smallest change of S_k that flips the turn, m (NaN: none in the search range).
    """

    membership_degrees: FloatArray
    firing_strengths: FloatArray
    normalised_firing_strengths: FloatArray
    dominant_rule: NDArray[np.int64]
    steer: FloatArray
    sensitivity: FloatArray
    flip_delta: FloatArray


#: The fields a :class:`DecisionTimeline` takes from the :class:`RuleTimeline` of its CNN distances (its
#: command comes from the chain itself).
_FROM_RULES = tuple(f.name for f in fields(RuleDecisions) if f.name != "steer")


@dataclass(frozen=True, eq=False, kw_only=True)
class RuleTimeline(RuleDecisions):
    """What the rules did at each of T steps of a trajectory, whatever produced their inputs.

    Attributes:
        steps: (T,) step numbers.
        inputs: (T, n) the distances as the rules read them (clamped into the universe), m.
        lidar: (T, n) lidar truth S1..S4, m, or None.
        membership_degrees: (T, R, n) membership degree of rule i's antecedent on input j (eq. 2).
        firing_strengths: (T, R) each rule's firing strength Phi_i (eq. 4; may underflow to 0).
        normalised_firing_strengths: (T, R) Phi_i / sum_k Phi_k (sums to 1 at every step).
        dominant_rule: (T,) rule with the largest normalised strength.
        steer: (T,) the command TSK(inputs) (eq. 3), rad/s, positive turns left.
        sensitivity: (T, n) d steer / d S_k, rad/s per m.
        flip_delta: (T, n) smallest change of S_k that flips the turn, m (NaN: none in ``search_range``).
        search_range: the interval the flip search stayed in, m.
        input_names: the TSK's input names.
        rules: each rule as text (Table II form).
        consequents: (R,) each rule's command, rad/s.
    """

    steps: NDArray[np.int64]
    inputs: FloatArray
    lidar: FloatArray | None
    search_range: tuple[float, float]
    input_names: tuple[str, ...]
    rules: tuple[str, ...]
    consequents: FloatArray

    def __len__(self) -> int:
        return len(self.steps)

    def to_dict(self) -> dict[str, Any]:
        """Return JSON-ready data (NaN -> None)."""
        return jsonable(self.__dict__)


def rule_timeline(
    tsk: TSK,
    inputs: ArrayLike,
    *,
    lidar: ArrayLike | None = None,
    steps: ArrayLike | None = None,
    flip_resolution: float = 0.01,
    search_range: tuple[float, float] | None = None,
) -> RuleTimeline:
    """Explain the rules' part of every decision of a trajectory.

    Args:
        tsk: one controller.
        inputs: (T, n) distances the rules read, m (the lidar's or the CNN's eq. 9 output).
        lidar: (T, n) or (T, 8) lidar sectors (truth; the first n are kept), or None.
        steps: (T,) step numbers (default 0..T-1).
        flip_resolution: grid step of the flip search, m.
        search_range: where the flip search may move an input (default the controller's universe,
            :func:`xfuzzy.fuzzy.tsk.input_universe`).

    >>> tsk = TSK(centres=[[0.0], [2.0]], widths=[[1.0], [1.0]], consequents=[1.0, -1.0])
    >>> tl = rule_timeline(tsk, [[0.5], [1.5]])
    >>> tl.dominant_rule.tolist(), [round(float(d), 3) for d in tl.flip_delta[:, 0]]
    ([0, 1], [0.5, -0.5])
    """
    x = np.atleast_2d(np.asarray(inputs, dtype=np.float64))
    t = len(x)
    truth = None
    if lidar is not None:
        truth = np.asarray(lidar, dtype=np.float64)
        if truth.ndim != 2 or len(truth) != t or truth.shape[1] < tsk.n_inputs:
            raise ValueError(f"lidar: expected ({t}, 4) or ({t}, 8) sectors, got {truth.shape}")
        truth = truth[:, : tsk.n_inputs].copy()
    step_arr = np.arange(t, dtype=np.int64) if steps is None else np.asarray(steps, dtype=np.int64)
    if step_arr.shape != (t,):
        raise ValueError(f"steps: expected ({t},), got {step_arr.shape}")
    universe = input_universe(tsk) if search_range is None else search_range
    fuzzy = firing_trace(tsk, x)
    sens = decision_sensitivity(tsk, x, resolution=flip_resolution, search_range=universe)
    return RuleTimeline(
        steps=step_arr,
        inputs=x,
        lidar=truth,
        membership_degrees=fuzzy.membership_degrees,
        firing_strengths=fuzzy.firing_strengths,
        normalised_firing_strengths=fuzzy.normalised_firing_strengths,
        dominant_rule=fuzzy.dominant_rule,
        steer=fuzzy.outputs,
        sensitivity=sens.gradient,
        flip_delta=sens.flip_delta,
        search_range=(float(universe[0]), float(universe[1])),
        input_names=tsk.input_names,
        rules=tuple(rules_text(tsk)),
        consequents=fuzzy.consequents,
    )


def chain_saliency(
    model: DistanceCNN,
    tsk: TSK,
    frames: ArrayLike,
    *,
    method: str = "occlusion",
    stride: int = OCCLUSION_WINDOW,
    window: int = OCCLUSION_WINDOW,
    sky_rows: ArrayLike | int | None = None,
) -> tuple[FloatArray, str]:
    """The saliency of the steering command for frames (K, H, W, 3) through CNN, eq. 9 and the rules.

    Returns the maps (K, H, W) (NaN on the excluded rows) and what they are, in words.
    """
    if method not in TIMELINE_METHODS:
        raise ValueError(f"method: expected one of {TIMELINE_METHODS}, got {method!r}")
    if method == "occlusion":
        explained = ChainOcclusion(model, tsk, sky_rows).attribute(frames, stride=stride, window=window)
    else:
        explained = ChainGradient(model, tsk, sky_rows).attribute(frames)
    return np.asarray(explained.saliency.maps[:, 0], dtype=np.float64), explained.note


@dataclass(frozen=True, eq=False, kw_only=True)
class DecisionTimeline(RuleDecisions):
    """The decision timeline of one trajectory of T steps (arrays indexed by step).

    Attributes:
        steps: (T,) step numbers.
        frames: (T, H, W, 3) uint8 camera frames.
        cnn_distances: (T, 4) eq. 9 output, m.
        cnn_regression: (T, 4) the regression head's output, m.
        in_range_probability: (T, 4) classifier's in-range probability (NaN for a regression-only net).
        in_range: (T, 4) eq. 9 judged the sector in range.
        lidar: (T, 4) lidar truth S1..S4, m, or None.
        poses: (T, 3) x, y (m), heading (rad), or None.
        membership_degrees: (T, R, n) membership degree of rule i's antecedent on input j (eq. 2).
        firing_strengths: (T, R) each rule's firing strength Phi_i (eq. 4; may underflow to 0).
        normalised_firing_strengths: (T, R) Phi_i / sum_k Phi_k (sums to 1 at every step).
        dominant_rule: (T,) rule with the largest normalised strength.
        steer: (T,) the command TSK(eq9(CNN(frame))), rad/s, positive turns left.
        sensitivity: (T, 4) d steer / d S_k, rad/s per m.
        flip_delta: (T, 4) smallest change of S_k that flips the turn, m (NaN: none in [0, 10]).
        saliency_steps: (K,) indices into the T steps that have a saliency map.
        saliency: (K, H, W) chain saliency of the command, NaN on the excluded rows.
        saliency_method: ``"occlusion"`` or ``"gradient"``.
        saliency_note: what the map is, in words.
        excluded_rows: (H,) rows excluded from the maps (the sky).
        input_names: the TSK's input names.
        rules: each rule as text (Table II form).
    """

    steps: NDArray[np.int64]
    frames: NDArray[np.uint8]
    cnn_distances: FloatArray
    cnn_regression: FloatArray
    in_range_probability: FloatArray
    in_range: NDArray[np.bool_]
    lidar: FloatArray | None
    poses: FloatArray | None
    saliency_steps: NDArray[np.int64]
    saliency: FloatArray
    saliency_method: str
    saliency_note: str
    excluded_rows: NDArray[np.bool_]
    input_names: tuple[str, ...]
    rules: tuple[str, ...]

    def __len__(self) -> int:
        return len(self.steps)

    def to_dict(self, include_frames: bool = False) -> dict[str, Any]:
        """Return JSON-ready data (NaN -> None); the frames only if ``include_frames``."""
        data = jsonable({k: v for k, v in self.__dict__.items() if k != "frames"})
        if include_frames:
            data["frames"] = self.frames.tolist()
        return data


# long: the signature and the docstring give each of its 12 parameters a line (38 lines); the body is 35
def decision_timeline(
    model: DistanceCNN,
    tsk: TSK,
    frames: ArrayLike,
    *,
    lidar: ArrayLike | None = None,
    poses: ArrayLike | None = None,
    steps: ArrayLike | None = None,
    every: int = 10,
    method: str = "occlusion",
    stride: int = OCCLUSION_WINDOW,
    window: int = OCCLUSION_WINDOW,
    sky_rows: ArrayLike | int | None = None,
    flip_resolution: float = 0.01,
) -> DecisionTimeline:
    """Explain every decision of a trajectory.

    Args:
        model: the distance network of the hybrid controller.
        tsk: its fuzzy controller (one).
        frames: (T, H, W, 3) uint8 camera frames, one per control step.
        lidar: (T, 4) or (T, 8) lidar sectors (truth; the first four, S1..S4, are kept), or None.
        poses: (T, 3) robot poses, or None.
        steps: (T,) step numbers (default 0..T-1).
        every: a saliency map at every ``every``-th step (0, every, 2 every, ...); bounds the cost.
        method: chain saliency ``"occlusion"`` (default) or ``"gradient"``.
        stride: occlusion patch step, pixels (default 4).
        window: occlusion patch side, pixels (default 4).
        sky_rows: rows excluded from the maps: a (H,) mask, a number of top rows, or None.
        flip_resolution: grid step of the flip search, m.

    >>> from xfuzzy.vision.models import CNNConfig
    >>> net = DistanceCNN(CNNConfig(image_size=32, filters=8, hidden=16))
    >>> frames = np.zeros((3, 32, 32, 3), np.uint8)
    >>> tl = decision_timeline(net, TSK.uniform(np.random.default_rng(0)), frames, every=2, sky_rows=8)
    >>> len(tl), tl.saliency_steps.tolist(), tl.saliency.shape, bool(np.isnan(tl.saliency[:, :8]).all())
    (3, [0, 2], (2, 32, 32), True)
    """
    if method not in TIMELINE_METHODS:
        raise ValueError(f"method: expected one of {TIMELINE_METHODS}, got {method!r}")
    if every < 1:
        raise ValueError(f"every: expected a positive number of steps, got {every}")
    f = np.asarray(frames)
    if f.dtype != np.uint8 or f.ndim != 4 or f.shape[-1] != 3 or len(f) == 0:
        raise ValueError(f"frames: expected uint8 (T, H, W, 3) with T >= 1, got {f.dtype} {f.shape}")
    pose_arr = None if poses is None else np.asarray(poses, dtype=np.float64)
    if pose_arr is not None and pose_arr.shape != (len(f), 3):
        raise ValueError(f"poses: expected ({len(f)}, 3), got {pose_arr.shape}")
    trace = chain_trace(model, tsk, f)
    rules = rule_timeline(
        tsk, trace.distances, lidar=lidar, steps=steps, flip_resolution=flip_resolution, search_range=FLIP_RANGE
    )
    chosen = np.arange(0, len(f), every, dtype=np.int64)
    maps, note = chain_saliency(model, tsk, f[chosen], method=method, stride=stride, window=window, sky_rows=sky_rows)
    return DecisionTimeline(
        steps=rules.steps,
        frames=f,
        cnn_distances=trace.distances,
        cnn_regression=trace.regression,
        in_range_probability=trace.in_range_probability,
        in_range=trace.in_range,
        lidar=rules.lidar,
        poses=pose_arr,
        steer=trace.steer,
        **{name: getattr(rules, name) for name in _FROM_RULES},
        saliency_steps=chosen,
        saliency=maps,
        saliency_method=method,
        saliency_note=note,
        excluded_rows=resolve_excluded_rows(sky_rows, f.shape[1]),
        input_names=tsk.input_names,
        rules=rules.rules,
    )
