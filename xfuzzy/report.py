"""The controller's explanation data along its evaluation run, handed to ``reports`` (``xfuzzy explain``).

Everything here works from saved models and run files alone (see :mod:`xfuzzy.explain_report`, which
loads them): the controller (a lidar TSK or the FNN of a hybrid), its input source, the world. The
explanations are data (:mod:`xfuzzy.explain`): the rule table and membership curves, the firing trace
and its checks, the decision timeline (:func:`xfuzzy.explain.timeline.rule_timeline`, the one the
tests check); :mod:`reports` turns them into the page, its prose and its figures.
"""

from __future__ import annotations

import math
import tempfile
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from reports import evaluation as eval_section
from reports import sections
from reports.render import write_report
from sim2d import Camera, SimConfig, World
from xfuzzy.control.evaluate import EvalConfig, EvaluationSummary, evaluate
from xfuzzy.control.rollout import InputSource, RolloutConfig
from xfuzzy.explain.ownership import rule_ownership
from xfuzzy.explain.rules import check_weighted_sum, firing_trace, membership_curves, rule_usage
from xfuzzy.explain.timeline import rule_timeline
from xfuzzy.fsio import atomic_folder
from xfuzzy.fuzzy.interpretability import COVERAGE_LEVELS, measure
from xfuzzy.fuzzy.labels import LABEL_NAMES, default_scale, rule_table
from xfuzzy.fuzzy.tsk import TSK, input_universe

#: Grid step of the timeline's flip search, m.
TIMELINE_FLIP_RESOLUTION = 0.02


@dataclass
class ReportInputs:
    """What a report is built from (paths may be None when a stage was not run)."""

    title: str
    controller: TSK
    source: InputSource
    world: World
    label: str
    history: dict[str, list[float]] = field(default_factory=dict)  # s-metric curves by name
    history_budgets: dict[str, str] = field(default_factory=dict)  # curve name -> what it was measured on
    evaluations: list[dict[str, Any]] = field(default_factory=list)  # metrics.json dicts
    evaluation_figures: list[tuple[str, str]] = field(default_factory=list)  # (png path, caption)
    cnn_section: dict[str, Any] | None = None
    cnn_assets: dict[str, Any] = field(default_factory=dict)
    saliency_section: dict[str, Any] | None = None
    faithfulness_section: dict[str, Any] | None = None
    chain: Callable[[np.ndarray], np.ndarray] | None = None  # frames (N,H,W,3) uint8 -> steering maps (N,H,W)
    timeline_steps: int = 60
    timeline_every: int = 4
    summary_lines: list[str] = field(default_factory=list)
    sim: SimConfig = field(default_factory=SimConfig)
    run: tuple[EvaluationSummary, Any] | None = None  # (metrics, RolloutResult) of the controller, if already run
    decisions: np.ndarray | None = None  # (B, n) inputs of the decisions whose owners the report names (None: run's)
    decisions_where: str = ""  # what those decisions were
    simplified: dict[str, Any] | None = None  # the simplified rule base: rules_data, record, which one is explained
    eval_label: str | None = None  # the explained controller's label in ``evaluations`` (a run's table)
    generations: dict[str, Any] | None = None  # its training.json "generations" record


def rules_data(tsk: TSK) -> dict[str, Any]:
    """The rule table (Table II form), the membership curves over the universe and the label scale."""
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

    ``inputs`` (T, n) are as the rules read them, ``steer`` (T,) the commands recorded; ``interpretability``
    (the evaluation's measures over every start, if known) is passed through.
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
        assert res.poses is not None and res.inputs is not None and res.steer is not None and res.truth is not None
        k0 = int(np.argmax(res.steps[0]))
        n = int(res.steps[0, k0])
        return cls(k0, res.inputs[:n, k0], res.truth[:n, k0], res.steer[:n, k0], res.poses[: n + 1, k0])


def _timeline(
    inp: ReportInputs, longest: LongestRun, picks: np.ndarray, frames: np.ndarray, assets: dict[str, Any]
) -> dict[str, Any]:
    """The decision timeline at the steps ``picks`` of the longest run (the rules' part is explanation data)."""
    tsk = inp.controller
    tl = rule_timeline(
        tsk,
        longest.inputs[picks],
        lidar=longest.lidar[picks],
        steps=picks,
        flip_resolution=TIMELINE_FLIP_RESOLUTION,
    )
    overlays = inp.chain(frames) if inp.chain is not None else None
    clamped = tsk.input_range is not None
    return sections.timeline_section(tl.__dict__, frames, overlays, inp.source.name, clamped, assets)


def _sections(inp: ReportInputs, res: Any, summary: EvaluationSummary, assets: dict[str, Any], tmp: Path) -> dict:
    """Every section of the controller's part of the page (the CNN's come ready in ``inp``)."""
    longest = LongestRun.of(res)
    n = len(longest.steer)
    picks = np.arange(0, max(n, 1), inp.timeline_every)[: inp.timeline_steps]
    frames = Camera(inp.world, inp.sim.camera).render(longest.poses[picks])
    starts = {f"start {k}": res.poses[: int(res.steps[0, k]) + 1, k] for k in range(res.steps.shape[1])}
    figs = sections.world_figures(inp.world, inp.label, starts, frames, picks.tolist(), longest.index, assets, tmp)
    figs += sections.history_figures(inp.history, inp.history_budgets, assets, tmp)
    if n == 0:  # every run failed on its first step: there is no recorded decision to trace
        firing, timeline = sections.NO_DECISION, None
    else:
        data = firing_data(inp.controller, longest.inputs, longest.steer, summary.get("interpretability"))
        firing = sections.firing_section(data, assets, tmp)
        timeline = _timeline(inp, longest, picks, frames, assets)
    decisions, where = inp.decisions, inp.decisions_where
    if decisions is None:
        decisions = np.concatenate([res.inputs[: int(res.steps[0, k]), k] for k in range(res.steps.shape[1])])
        where = f"every evaluation start in '{inp.world.name}'"
    ownership = sections.ownership_block(rule_ownership(inp.controller, decisions), where)
    simplified = sections.simplified_block(inp.simplified) if inp.simplified else None
    return {
        "world": sections.world_section(inp.world, inp.sim, figs, int(summary["max_steps"])),
        "rules": sections.rules_section(rules_data(inp.controller), assets, tmp, ownership, simplified),
        "firing": firing,
        "evaluation": eval_section.evaluation_section(inp.evaluations, inp.evaluation_figures, assets),
        "timeline": timeline,
    }


def build_report(inp: ReportInputs, out: str | Path) -> Path:
    """Evaluate the controller once for the traces (unless ``inp.run`` has it), gather every section and
    write ``out/index.html`` atomically (the folder is replaced as a whole)."""
    assets: dict[str, Any] = dict(inp.cnn_assets)
    summary, res = inp.run or evaluate(
        inp.controller, inp.world, inp.source, EvalConfig(rollout=RolloutConfig(sim=inp.sim))
    )
    with tempfile.TemporaryDirectory() as tmpdir:
        parts = _sections(inp, res, summary, assets, Path(tmpdir))
        lines = sections.summary_lines(inp.label, inp.world.name, summary, inp.summary_lines)
        lines += sections.verdict_lines(inp.eval_label, inp.evaluations) if inp.eval_label else []
        gen_lines, gen_warnings = sections.generations_line(inp.generations)
        lines += gen_lines
        if inp.simplified:
            lines.append(f"The page explains the {inp.simplified['explained']} rule base (Fuzzy rules).")
        warnings = [w for w in [parts["firing"].get("warning"), *(parts["evaluation"] or {}).get("warnings", [])] if w]
        warnings += gen_warnings
        data = {
            "title": inp.title,
            "summary": {
                "subtitle": f"controller: {inp.label}; world: {inp.world.name}",
                "lines": lines,
                "table": None,
                "warnings": warnings,
            },
            "cnn": inp.cnn_section,
            "saliency": inp.saliency_section,
            "faithfulness": inp.faithfulness_section,
            **parts,
        }
        with atomic_folder(out) as folder:
            write_report(data, assets, folder)
    return Path(out) / "index.html"
