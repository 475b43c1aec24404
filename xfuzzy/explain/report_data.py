"""The report's explanation data: a controller along its evaluation run, and its CNNs, as plain data.

Everything here works from models and their runs (:mod:`xfuzzy.explain.run` loads them from saved
folders): the controller (a lidar TSK or the FNN of a hybrid), its input source, the world. The data
are dicts of numbers, strings, lists and numpy arrays, from this package's functions: the rule table
and membership curves (:func:`rules_data`), the firing trace and its checks (:func:`firing_data`), the
decision timeline (:func:`xfuzzy.explain.timeline.rule_timeline`, the one the tests check), who decides
(:func:`xfuzzy.explain.ownership.rule_ownership`), the saliency maps of every chosen method with their
faithfulness (:func:`saliency_data`, through the one registry of :mod:`xfuzzy.explain.attribution`), and
the pixels-to-steering chain (:func:`chain_data`). :func:`reports.page.write_page` turns them into the page.
"""

from __future__ import annotations

import json
import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from sim2d import Camera, SimConfig, World
from xfuzzy.control.evaluate import EvalConfig, EvaluationSummary, evaluate
from xfuzzy.control.rollout import InputSource, RolloutConfig
from xfuzzy.explain.attribution import (
    DEFAULT_METHODS,
    METHODS,
    channels_last_copy,
    explainer_for,
    method_maps,
    model_heads,
)
from xfuzzy.explain.chain import ChainGradient, ChainOcclusion
from xfuzzy.explain.counterfactual import Decider
from xfuzzy.explain.decision_data import counterfactuals_data, sanity_data, surfaces_data, uncertainty_data
from xfuzzy.explain.faithfulness import evaluate_faithfulness
from xfuzzy.explain.ownership import rule_ownership
from xfuzzy.explain.rules import check_weighted_sum, firing_trace, membership_curves, rule_usage
from xfuzzy.explain.saliency import sky_rows_from_camera
from xfuzzy.explain.timeline import rule_timeline
from xfuzzy.explain.trust import TRUTH_FRAMES, truth_data
from xfuzzy.explain.why import decision
from xfuzzy.fuzzy.interpretability import COVERAGE_LEVELS, measure
from xfuzzy.fuzzy.labels import LABEL_NAMES, default_scale, rule_table
from xfuzzy.fuzzy.names import LEFT_SECTORS
from xfuzzy.fuzzy.tsk import TSK, input_universe
from xfuzzy.vision.models import DistanceCNN

#: Grid step of the timeline's flip search, m.
TIMELINE_FLIP_RESOLUTION = 0.02


@dataclass
class ReportInputs:
    """What the controller's part of a report is computed from (``run`` None: evaluated here)."""

    title: str
    controller: TSK
    source: InputSource
    world: World
    label: str
    history: dict[str, list[float]] = field(default_factory=dict)  # s-metric curves by name
    history_budgets: dict[str, str] = field(default_factory=dict)  # curve name -> what it was measured on
    evaluations: list[dict[str, Any]] = field(default_factory=list)  # metrics.json dicts
    evaluation_figures: list[tuple[str, str]] = field(default_factory=list)  # (png path, caption)
    generated: dict[str, Any] = field(default_factory=dict)  # label -> its row of eval/generated.json
    cnn: dict[str, Any] | None = None  # the CNNs' part (:func:`cnn_data`), None without a CNN
    chain: Callable[[np.ndarray], np.ndarray] | None = None  # frames (N,H,W,3) uint8 -> steering maps (N,H,W)
    timeline_steps: int = 60
    timeline_every: int = 4
    summary_lines: list[str] = field(default_factory=list)
    sim: SimConfig = field(default_factory=SimConfig)
    run: tuple[EvaluationSummary, Any] | None = None  # (metrics, RolloutResult) of the controller, if already run
    decisions: np.ndarray | None = None  # (B, n) inputs of the decisions whose owners the report names (None: run's)
    decisions_where: str = ""  # what those decisions were
    simplified: dict[str, Any] | None = None  # the other rule base of a pair: tsk, record, which one is explained
    eval_label: str | None = None  # the explained controller's label in ``evaluations`` (a run's table)
    generations: dict[str, Any] | None = None  # its training.json "generations" record
    net: DistanceCNN | None = None  # a hybrid's CNN (the controller's sanity check randomises it)


def rules_data(tsk: TSK) -> dict[str, Any]:
    """The rule table (Table II form), the membership curves over the universe and the label scale.

    Args:
        tsk: the rule base.

    Returns:
        Plain data: table header and cells, rules as text, curves (x, mu), label bands and the universe.
    """
    scale = default_scale(tsk)
    table = rule_table(tsk, scale)
    lo, hi = input_universe(tsk)
    curves = membership_curves(tsk, x=np.linspace(lo, hi, 401))
    return {
        "header": list(table.columns),
        "rows": table.cells(),
        "text": table.rules_text(),
        "x": curves.x,
        "mu": curves.mu,
        "input_names": list(curves.input_names),
        "rule_names": list(curves.rule_names),
        "terms": curves.text,
        "bands": list(scale.intervals()),
        "short_name": LABEL_NAMES["VS"],
        "short_from": scale.short_from,
        "medium_from": scale.medium_from,
        "high_from": scale.high_from,
        "universe": (lo, hi),
        "clamped": tsk.input_range is not None,
        "shoulders": tsk.shoulders,
    }


def firing_data(
    tsk: TSK, inputs: np.ndarray, steer: np.ndarray, interpretability: dict[str, Any] | None = None
) -> dict[str, Any]:
    """The firing trace along one run, its eq. 3 check, rule usage and this run's interpretability.

    Args:
        tsk: the rule base.
        inputs: (T, n) as the rules read them.
        steer: (T,) the commands recorded.
        interpretability: the evaluation's measures over every start, if known (passed through).

    Returns:
        Plain data of the trace (per step and per rule) and its checks.
    """
    trace = firing_trace(tsk, inputs)
    check = check_weighted_sum(tsk, trace)
    usage = rule_usage(trace)
    run = measure(tsk, [inputs], [steer])
    log10_raw = trace.log_firing_strengths / math.log(10.0)  # (T, R)
    some = len(log10_raw) > 0
    return {
        "steps": usage.steps,
        "rule_names": list(trace.rule_names),
        "normalised": trace.normalised_firing_strengths,
        "outputs": trace.outputs,
        "log10_raw": log10_raw,
        "levels": COVERAGE_LEVELS,
        "dominant_share": usage.dominant_share,
        "mean_normalised": usage.mean_normalised_strength,
        "raw_median": 10 ** np.median(log10_raw, axis=0) if some else None,  # (R,)
        "raw_max": 10 ** np.max(log10_raw, axis=0) if some else None,  # (R,)
        "strongest_median": float(10 ** np.median(log10_raw.max(axis=1))) if some else float("nan"),
        "check": {"max_abs_error": check.max_abs_error, "ok": check.ok, "tol": check.tol},
        "replay": float(np.max(np.abs(trace.outputs - steer))) if len(steer) else 0.0,
        "run": {
            "coverage": run.coverage,
            "rules_used": run.rules_used,
            "swing_rate_mean": run.swing_rate_mean,
            "mean_abs_change_mean": run.mean_abs_change_mean,
            "distinguishability_max": run.distinguishability["max"],
        },
        "interpretability": interpretability,
    }


@dataclass(frozen=True)
class LongestRun:
    """The evaluation run the traces follow (the longest; the first on ties), cut to its recorded steps."""

    index: int
    inputs: np.ndarray  # (n, 4) as the rules read them
    lidar: np.ndarray  # (n, 4) the lidar's S1..S4
    steer: np.ndarray  # (n,)
    poses: np.ndarray  # (n + 1, 3)

    @classmethod
    def of(cls, res: Any) -> LongestRun:
        """The longest run of a recorded rollout (``RolloutResult`` of one controller)."""
        assert res.poses is not None and res.inputs is not None and res.steer is not None and res.truth is not None
        k0 = int(np.argmax(res.steps[0]))
        n = int(res.steps[0, k0])
        return cls(k0, res.inputs[:n, k0], res.truth[:n, k0], res.steer[:n, k0], res.poses[: n + 1, k0])


def _timeline(inp: ReportInputs, longest: LongestRun, picks: np.ndarray, frames: np.ndarray) -> dict[str, Any]:
    """The decision timeline at the steps ``picks`` of the longest run, and the steering maps of its frames."""
    tsk = inp.controller
    tl = rule_timeline(
        tsk,
        longest.inputs[picks],
        lidar=longest.lidar[picks],
        steps=picks,
        flip_resolution=TIMELINE_FLIP_RESOLUTION,
    )
    overlays = inp.chain(frames) if inp.chain is not None else None
    decided = [decision(tsk, x) for x in longest.inputs[picks]]
    driven = Decider(tsk, inp.sim, getattr(inp.source, "estimator", None))
    return {
        "data": tl.__dict__,
        "why": [{"sentence": d.sentence(), "contributions": d.contributions} for d in decided],
        "counterfactuals": counterfactuals_data(driven, inp.world, longest.poses, picks),
        "uncertainty": uncertainty_data(driven, inp.world, longest.poses, longest.lidar, frames, inp.net),
        "overlays": overlays,
        "source": inp.source.name,
        "clamped": tsk.input_range is not None,
    }


def controller_data(inp: ReportInputs) -> dict[str, Any]:
    """The controller's explanation data along its evaluation run (evaluated here unless ``inp.run`` has it).

    Args:
        inp: the controller, its world and source, and what the run folder adds.

    Returns:
        The plain data :func:`reports.page.write_page` renders (its docstring lists the keys).
    """
    summary, res = inp.run or evaluate(
        inp.controller, inp.world, inp.source, EvalConfig(rollout=RolloutConfig(sim=inp.sim))
    )
    assert res.inputs is not None and res.poses is not None
    longest = LongestRun.of(res)
    n = len(longest.steer)
    picks = np.arange(0, max(n, 1), inp.timeline_every)[: inp.timeline_steps]
    frames = Camera(inp.world, inp.sim.camera).render(longest.poses[picks])
    decisions, where = inp.decisions, inp.decisions_where
    if decisions is None:
        decisions = np.concatenate([res.inputs[: int(res.steps[0, k]), k] for k in range(res.steps.shape[1])])
        where = f"every evaluation start in '{inp.world.name}'"
    simplified = inp.simplified
    if simplified is not None:
        simplified = {k: v for k, v in simplified.items() if k != "tsk"} | {"rules": rules_data(simplified["tsk"])}
    return {
        "title": inp.title,
        "label": inp.label,
        "world": inp.world,
        "sim": inp.sim,
        "summary": summary,
        "summary_lines": list(inp.summary_lines),
        "eval_label": inp.eval_label,
        "generations": inp.generations,
        "evaluations": inp.evaluations,
        "evaluation_figures": inp.evaluation_figures,
        "generated": inp.generated,
        "history": inp.history,
        "history_budgets": inp.history_budgets,
        "trajectories": {f"start {k}": res.poses[: int(res.steps[0, k]) + 1, k] for k in range(res.steps.shape[1])},
        "longest": longest.index,
        "frames": frames,
        "frame_steps": picks.tolist(),
        "rules": rules_data(inp.controller),
        "ownership": {"data": rule_ownership(inp.controller, decisions), "where": where},
        "surfaces": surfaces_data(inp.controller, decisions, where),
        "simplified": simplified,
        # every run failed on its first step: there is no recorded decision to trace
        "firing": None
        if n == 0
        else firing_data(inp.controller, longest.inputs, longest.steer, summary.get("interpretability")),
        "timeline": None if n == 0 else _timeline(inp, longest, picks, frames),
        "sanity": None
        if n == 0
        else sanity_data(inp.controller, longest.inputs[picks], inp.net, frames, inp.world, inp.sim),
        "cnn": inp.cnn,
    }


def cnn_metrics(cnn_folders: Mapping[str, Path]) -> dict[str, tuple[dict[str, Any], Path | None]]:
    """The test metrics (metrics.json) and learning curve of each CNN bundle that has them.

    Args:
        cnn_folders: CNN name -> its bundle folder.

    Returns:
        CNN name -> (metrics, the learning-curve PNG or None), for the bundles with a metrics.json.
    """
    out = {}
    for name, folder in cnn_folders.items():
        if (folder / "metrics.json").exists():
            curve = folder / "learning_curve.png"
            out[name] = (json.loads((folder / "metrics.json").read_text()), curve if curve.exists() else None)
    return out


def cnn_data(
    nets: Mapping[str, DistanceCNN],
    cnn_folders: Mapping[str, Path],
    res: Any,
    camera: Camera,
    *,
    hybrid: tuple[DistanceCNN, TSK] | None = None,
    n_images: int = 5,
    stride: int = 4,
    seed: int = 0,
    methods: Sequence[str] = DEFAULT_METHODS,
    truth_frames: int = TRUTH_FRAMES,
) -> dict[str, Any] | None:
    """The CNNs' explanation data: test metrics, and saliency on frames along the controller's first run.

    Args:
        nets: the CNNs to explain, by name.
        cnn_folders: their bundles (the metrics.json and learning curve of those that have them).
        res: the controller's recorded evaluation (``RolloutResult``); the frames follow its first start.
        camera: the camera the frames are rendered with.
        hybrid: (CNN, rule base) of a hybrid, for the pixels-to-steering chain (None: no chain).
        n_images: frames explained.
        stride: occlusion stride.
        seed: seed of the noise of SmoothGrad, GradientShap and the checks.
        methods: the saliency methods.
        truth_frames: frames of the ground-truth check of the methods (0: none).

    Returns:
        None without a CNN; else ``metrics`` (:func:`cnn_metrics`), ``sectors``, and ``saliency``
        (None without a network to explain): ``explained`` (:func:`saliency_data`), ``images``, ``sky``
        (rows left out), ``stride``, ``truth`` (:func:`xfuzzy.explain.trust.truth_data` or None) and
        ``chain`` (:func:`chain_data` or None).
    """
    if not nets and not cnn_folders:
        return None
    out: dict[str, Any] = {"metrics": cnn_metrics(cnn_folders), "sectors": list(LEFT_SECTORS), "saliency": None}
    if not nets:
        return out
    steps = int(res.steps[0, 0])
    images = camera.render(res.poses[np.linspace(0, max(steps - 1, 0), n_images).astype(int), 0])
    sky = sky_rows_from_camera(camera)
    saliency: dict[str, Any] = {"images": images, "sky": int(sky.sum()), "stride": stride, "truth": None}
    saliency["explained"] = saliency_data(nets, images, sky, stride, seed, methods)
    if truth_frames > 0:
        poses = res.poses[np.unique(np.linspace(0, max(steps - 1, 0), truth_frames).astype(int)), 0]
        saliency["truth"] = truth_data(
            nets, camera.render(poses), poses, camera.world, camera.cfg, sky, methods, seed=seed
        )
    saliency["chain"] = None if hybrid is None else chain_data(*hybrid, images, sky, stride)
    out["saliency"] = saliency
    return out


def report_heads(net: DistanceCNN, method: str) -> tuple[str, ...]:
    """The heads the report explains with ``method``: the paper's figures for SmoothGrad (Fig. 9: the
    classification head; the regression head of a regression-only network), every head otherwise."""
    if method == "smoothgrad":
        return ("classification",) if net.cfg.multitask else ("regression",)
    return model_heads(net)


def saliency_data(
    nets: Mapping[str, DistanceCNN],
    images: np.ndarray,
    sky: np.ndarray,
    stride: int,
    seed: int,
    methods: Sequence[str] = DEFAULT_METHODS,
) -> list[dict[str, Any]]:
    """Saliency maps of every CNN by every chosen method (the paper's Figs. 7-9 and the others) and their
    measured faithfulness, as data.

    Every explainer (and the faithfulness checks after it) runs on a channels-last copy of the network:
    the same maps to float rounding, faster convolutions on a CPU.

    Args:
        nets: CNN name -> network.
        images: (N, H, W, 3) uint8 frames.
        sky: (H,) rows left out of every map.
        stride: occlusion stride.
        seed: seed of SmoothGrad's, GradientShap's and the checks' noise.
        methods: names of :data:`xfuzzy.explain.attribution.METHODS`, in the order of the page.

    Returns:
        One dict per map (the keys :func:`reports.vision.saliency_sections` reads).
    """
    explained = []
    for name, original in nets.items():
        net = channels_last_copy(original)
        maps = []
        for method in methods:
            explainer = explainer_for(net, method, sky_rows=sky)
            heads = method_maps(explainer, method, images, report_heads(net, method), stride=stride, seed=seed)
            maps += [(method, head, m, explainer) for head, m in heads.items()]
        explained += [_faithful(name, method, head, m, explainer, images, seed) for method, head, m, explainer in maps]
    return explained


def _faithful(name: str, method: str, head: str, maps: Any, explainer: Any, images: np.ndarray, seed: int) -> dict:
    """One map of one CNN with its faithfulness checks, as data."""
    outputs = [o for o in maps.outputs if o != "mean"]
    # sensitivity_max re-runs the explanation per noisy sample: cheap for SmoothGrad, a whole occlusion
    # sweep per sample otherwise (left out there to keep explain under a minute)
    rep = evaluate_faithfulness(
        explainer,
        images,
        maps,
        outputs=outputs,
        seed=seed,
        n_perturb_samples=16,
        sensitivity=method == "smoothgrad",
        sensitivity_samples=3,
    )
    first = rep.deletion[outputs[0]]
    return {
        "cnn": name,
        "method": method,
        "title": METHODS[method].title,
        "signed": METHODS[method].signed,
        "quantity": maps.quantity,
        "head": head,
        "maps": maps.maps,
        "outputs": list(maps.outputs),
        "summary": rep.summary()["mean"],
        "deletion": {
            "output": outputs[0],
            "fractions": first.fractions.tolist(),
            "saliency": first.saliency.mean(axis=0).tolist(),
            "random": first.random.mean(axis=0).tolist(),
        },
    }


def chain_data(net: DistanceCNN, tsk: TSK, images: np.ndarray, sky: np.ndarray, stride: int) -> dict[str, Any]:
    """The steering command attributed to the pixels through CNN -> eq. 9 -> TSK: occlusion and gradient.

    Args:
        net: the hybrid's CNN.
        tsk: its rule base.
        images: (N, H, W, 3) uint8 frames.
        sky: (H,) rows left out.
        stride: occlusion stride.

    Returns:
        ``occlusion`` and ``gradient`` maps (N, 1, H, W), and ``flows`` (N, 4): the sectors eq. 9 left in range.
    """
    occ = ChainOcclusion(net, tsk, sky_rows=sky).attribute(images, stride=stride)
    grad = ChainGradient(net, tsk, sky_rows=sky).attribute(images)
    return {
        "occlusion": occ.saliency.maps,  # (N, 1, H, W)
        "gradient": grad.saliency.maps,  # (N, 1, H, W)
        "flows": grad.trace.gradient_flows,  # (N, 4) which sectors eq. 9 left in range
    }
