"""Gathering explanation data from saved models into the HTML report (``xfuzzy explain``).

Everything here works from saved bundles and run files alone: the controller bundle (a lidar TSK or
a hybrid CNN + TSK), the CNN bundles and their metrics, the evaluation files. Explanations are data
(``xfuzzy.explain``); this module turns them into the plain dict and figures ``reports`` renders.
"""

from __future__ import annotations

import math
import tempfile
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from reports.figures import firing_figure, frame_png, membership_figure, s_metric_figure
from reports.render import render_report
from sim2d import SimConfig, World
from sim2d.plots import trajectory_figure
from xfuzzy.control.evaluate import EvalConfig, evaluate
from xfuzzy.control.rollout import InputSource
from xfuzzy.explain.chain import decision_sensitivity
from xfuzzy.explain.rules import check_weighted_sum, firing_trace, membership_curves, rule_usage
from xfuzzy.fuzzy.interpretability import COVERAGE_LEVELS, measure
from xfuzzy.fuzzy.labels import LABEL_NAMES, default_scale, rule_table
from xfuzzy.fuzzy.tsk import TSK

#: Below this coverage (eps 0.1) the report warns that the controller is extrapolating.
COVERAGE_WARNING = 0.9


def sig(x: float, digits: int = 3) -> str:
    """A number with ``digits`` significant digits: small memberships and firings stay visible.

    >>> sig(0.66), sig(3.2e-7), sig(0.0), sig(1e-300)
    ('0.660', '3.20e-07', '0', '1.00e-300')
    """
    if x == 0:
        return "0"
    if abs(x) >= 0.01:
        return f"{x:.{digits}f}"
    return f"{x:.{digits - 1}e}"


def extrapolation_warning(coverage_01: float, where: str) -> str | None:
    """The report's warning when no rule fires above 0.1 on too many steps (None when coverage is fine)."""
    if coverage_01 >= COVERAGE_WARNING:
        return None
    return (
        f"The controller is extrapolating: no rule fires above 0.1 on {1 - coverage_01:.0%} of steps ({where}). "
        "There the normalised strengths still sum to 1, so the nearest rule decides although its labels do not "
        "describe the input."
    )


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
    chain: Any = None  # callable(images (N,H,W,3) uint8) -> saliency maps (N,H,W) of the steering
    timeline_steps: int = 60
    timeline_every: int = 4
    summary_lines: list[str] = field(default_factory=list)
    sim: SimConfig = field(default_factory=SimConfig)
    run: tuple[dict[str, Any], Any] | None = None  # (metrics, RolloutResult) of the controller, if already run


def _fmt(x: float, d: int = 2) -> str:
    return "-" if x is None or (isinstance(x, float) and math.isnan(x)) else f"{x:.{d}f}"


def rules_section(tsk: TSK, assets: dict[str, Any], tmp: Path) -> dict[str, Any]:
    """Rule table (Table II form), rules as text, membership plots."""
    scale = default_scale(tsk)
    table = rule_table(tsk, scale)
    lo, hi = tsk.input_range if tsk.input_range is not None else (0.0, 10.0)
    curves = membership_curves(tsk, x=np.linspace(lo, hi, 401))
    labels = [[f"{curves.rule_names[i]} {curves.text[i][j]}" for i in range(tsk.n_rules)] for j in range(tsk.n_inputs)]
    bands = [(name, max(a, lo - 1.0), min(b, hi)) for name, a, b in scale.intervals() if min(b, hi) > max(a, lo)]
    membership_figure(curves.x, curves.mu, list(curves.input_names), labels, tmp / "membership.png", bands)
    assets["membership.png"] = tmp / "membership.png"
    cuts = " <= ".join(
        [
            f"{LABEL_NAMES['VS']} < {scale.short_from:g}",
            "S < " + f"{scale.medium_from:g}",
            "M < " + f"{scale.high_from:g}",
        ]
    )
    universe = (
        f"Every input is clamped to its universe [{lo:g}, {hi:g}] m before the rules read it (an out-of-range "
        f"sector reads {hi:g} m); the labels cut that universe in thirds. "
        if tsk.input_range is not None
        else "Inputs are not clamped (out of range reads the sentinel); the labels are the paper's (Table II). "
    )
    return {
        "note": universe + f"Each antecedent is LABEL(centre, width) with {cuts} <= H (metres), named by the "
        "interval that holds most of its membership function's mass; the consequent is the steering command "
        "(rad/s, positive turns left). Membership mu = exp(-((d - m) / s)^2)"
        + (", with the lab's shoulders." if tsk.shoulders else " (no shoulders)."),
        "header": list(table.columns),
        "rows": table.cells(),
        "text": table.rules_text(),
        "figures": [{"file": "membership.png", "caption": "membership functions of every rule, per input"}],
    }


def firing_section(
    tsk: TSK,
    inputs: np.ndarray,
    steer: np.ndarray,
    assets: dict[str, Any],
    tmp: Path,
    interpretability: dict[str, Any] | None = None,
) -> dict:
    """Firing-strength traces (raw and normalised), rule usage, coverage and the eq. 3 check along one run.

    ``inputs`` are as the rules read them; ``interpretability`` (the evaluation's measures over every
    start, if known) adds the whole evaluation's coverage beside this run's.
    """
    trace = firing_trace(tsk, inputs)
    check = check_weighted_sum(tsk, trace)
    usage = rule_usage(trace)
    run = measure(tsk, [inputs], [steer])
    log10_raw = trace.log_firing_strengths / math.log(10.0)  # (T, R)
    firing_figure(
        trace.normalised_firing_strengths,
        trace.outputs,
        tmp / "firing.png",
        list(trace.rule_names),
        log10_strongest=log10_raw.max(axis=1),
        levels=COVERAGE_LEVELS,
    )
    assets["firing.png"] = tmp / "firing.png"
    rows = [
        {
            "rule": trace.rule_names[i],
            "dominant": f"{usage.dominant_share[i]:.1%}",
            "mean": f"{usage.mean_normalised_strength[i]:.3f}",
            "raw_median": sig(float(10 ** np.median(log10_raw[:, i]))) if len(log10_raw) else "-",
            "raw_max": sig(float(10 ** np.max(log10_raw[:, i]))) if len(log10_raw) else "-",
        }
        for i in np.argsort(-usage.mean_normalised_strength)
    ]
    replay = float(np.max(np.abs(trace.outputs - steer))) if len(steer) else 0.0
    cov = run.coverage
    strongest = 10 ** np.median(log10_raw.max(axis=1)) if len(log10_raw) else float("nan")
    measures = [
        ("coverage (strongest raw firing >= 0.1 / >= 0.5), this run", f"{cov['0.1']:.1%} / {cov['0.5']:.1%}"),
        ("median raw firing of the strongest rule, this run", sig(float(strongest))),
        ("rules used (strongest on >= 1% of decisions), this run", str(run.rules_used)),
        ("steering swings across +-0.1 rad/s, this run", f"{run.swing_rate_mean:.1%} of steps"),
        ("mean |change| of the steering, this run", f"{run.mean_abs_change_mean:.3f} rad/s per step"),
        (
            "distinguishability (largest Jaccard similarity of two terms of one input)",
            f"{run.distinguishability['max']:.2f}",
        ),
    ]
    if interpretability is not None:
        c = interpretability["coverage"]
        measures.insert(
            1,
            (
                f"coverage over every start of the evaluation ({interpretability['steps']} steps)",
                f"{c['0.1']:.1%} / {c['0.5']:.1%}",
            ),
        )
    worst = min(cov["0.1"], interpretability["coverage"]["0.1"] if interpretability else 1.0)
    return {
        "note": f"{usage.steps} control steps of the longest evaluation run. Raw firing strength Phi_i = prod_j mu_ij "
        "(eq. 4) says how well rule i describes the input; the normalised one Phi_i / sum_k Phi_k how much it "
        "weighs in the command (it sums to 1 even when no rule fits). The output equals the sum of normalised "
        f"firing strength x consequent at every step: largest difference {check.max_abs_error:.2e} "
        f"({'passes' if check.ok else 'FAILS'} at {check.tol:g}); the steering recorded in the run differs from "
        f"the recomputed one by at most {replay:.2e}.",
        "warning": extrapolation_warning(worst, "this run" if worst == cov["0.1"] else "the evaluation"),
        "measures": measures,
        "usage": rows,
        "figures": [
            {
                "file": "firing.png",
                "caption": "normalised firing strength of each rule over time, the strongest rule's raw firing "
                "(log scale, with the 0.1 and 0.5 coverage levels), and the steering it produced",
            }
        ],
        "check_max_error": check.max_abs_error,
        "coverage": cov,
    }


def timeline_section(
    inp: ReportInputs,
    frames: np.ndarray,
    inputs: np.ndarray,
    lidar: np.ndarray,
    steer: np.ndarray,
    assets: dict[str, Any],
) -> dict[str, Any]:
    """The decision timeline: per step frame, saliency of the steering, distances, memberships, firing."""
    tsk = inp.controller
    trace = firing_trace(tsk, inputs)
    mu, w = trace.membership_degrees, trace.normalised_firing_strengths
    universe = tsk.input_range if tsk.input_range is not None else (0.0, 10.0)
    sens = decision_sensitivity(tsk, inputs, resolution=0.02, search_range=universe)
    raw = trace.firing_strengths
    overlays = inp.chain(frames) if inp.chain is not None else None
    steps = []
    for k in range(len(frames)):
        name = f"timeline/frame{k:04d}.png"
        assets[name] = frame_png(frames[k])
        entry: dict[str, Any] = {
            "t": k * inp.timeline_every,
            "frame": name,
            "overlay": None,
            "inputs": np.round(inputs[k], 4).tolist(),
            "lidar": np.round(lidar[k], 4).tolist(),
            "membership": [[float(f"{v:.3g}") for v in row] for row in mu[k]],
            "firing": np.round(w[k], 5).tolist(),
            "raw": [float(f"{v:.3g}") for v in raw[k]],
            "steer": round(float(steer[k]), 5),
            "gradient": np.round(sens.gradient[k], 4).tolist(),
            "flip": [None if not np.isfinite(v) else round(float(v), 3) for v in sens.flip_delta[k]],
        }
        if overlays is not None:
            oname = f"timeline/overlay{k:04d}.png"
            assets[oname] = frame_png(frames[k], overlays[k])
            entry["overlay"] = oname
        steps.append(entry)
    return {
        "note": "Scrub through the longest evaluation run. For each step: what the camera saw"
        + (
            ", the pixels that changed the steering most when occluded (through CNN, eq. 9 and the rules)"
            if overlays is not None
            else ""
        )
        + f", the distances as the rules read them ({inp.source.name}"
        + (f", clamped to [{universe[0]:g}, {universe[1]:g}] m" if tsk.input_range is not None else "")
        + ") beside the lidar's, how much the steering changes per metre of each input (d steer / d S), the "
        f"smallest change of one input that would flip the turn (none: no such change within "
        f"{universe[0]:g}..{universe[1]:g} m), every rule's memberships, raw firing strength (prod of the "
        "memberships, eq. 4) and normalised firing strength, and the steering.",
        "source": inp.source.name,
        "inputs": list(tsk.input_names),
        "rules": [{"name": f"R{i + 1}", "consequent": f"{tsk.consequents[i]:+.2f}"} for i in range(tsk.n_rules)],
        "steps": steps,
    }


def evaluation_section(inp: ReportInputs, assets: dict[str, Any]) -> dict[str, Any] | None:
    if not inp.evaluations:
        return None
    header = [
        "controller",
        "world",
        "survived",
        "collisions",
        "lost wall",
        "mean steps",
        "wall dist. (m)",
        "along wall (m)",
        "laps",
        "f1n / f2n / f3n",
        "coverage 0.1 / 0.5",
        "rules used",
        "swings (worst run)",
        "mean abs change (worst, rad/s)",
        "notes",
    ]
    rows = []
    warnings = []
    for m in inp.evaluations:
        mean = m["mean"]
        i = m.get("interpretability") or {}
        cov = i.get("coverage", {})
        notes = []
        if m.get("initialised_from"):
            notes.append(f"trained from the rules of {m['initialised_from']}, not from scratch")
        if m.get("identical_rules_to"):
            notes.append("identical rule base to " + ", ".join(m["identical_rules_to"]))
        held = m.get("held_out_starts", 0)
        warn = extrapolation_warning(cov["0.1"], f"{m.get('label', m['inputs'])} in {m['world']}") if cov else None
        if warn:
            warnings.append(warn)
        rows.append(
            [
                m.get("label", m["inputs"]),
                m["world"],
                f"{m['survived']}/{m['starts']}"
                + (f" ({m.get('survived_held_out', 0)}/{held} held out)" if held else ""),
                str(m["collisions"]),
                str(m["lost_wall"]),
                f"{mean['steps']:.0f}",
                f"{mean['wall_distance_mean']:.2f} +- {mean['wall_distance_std']:.2f}",
                f"{mean['distance_along_wall']:.1f}",
                f"{mean['laps']:+.2f}",
                " / ".join(f"{v:.3f}" for v in m["f_normalised_mean"]),
                f"{cov['0.1']:.2f} / {cov['0.5']:.2f}" if cov else "-",
                str(i.get("rules_used", "-")),
                f"{i['swing_rate_max']:.1%}" if i else "-",
                f"{i['mean_abs_change_max']:.3f}" if i else "-",
                "; ".join(notes) or "-",
            ]
        )
    cnn_rows = []
    for m in inp.evaluations:
        p = m.get("on_policy")
        if not p:
            continue
        off = m.get("offline") or {}

        def nums(values: list[Any], d: int = 3) -> str:
            return " / ".join("-" if v is None else f"{v:.{d}f}" for v in values)

        cnn_rows.append(
            [
                m.get("label", m["inputs"]),
                m["world"],
                str(p["steps"]),
                nums(p["agreement"]),
                nums(p["in_range_mae"]),
                (nums(off["agreement"]) + "; " + nums(off["in_range_mae"])) if off else "-",
            ]
        )
    figures = []
    for k, (png, caption) in enumerate(inp.evaluation_figures):
        assets[f"eval{k}.png"] = png
        figures.append({"file": f"eval{k}.png", "caption": caption})
    return {
        "note": "Each controller is driven from every start pose of each world for up to "
        f"{inp.evaluations[0]['max_steps']} steps; the held-out starts are random poses beside the walls drawn from "
        "a seed that neither training nor the selection of the controller used. Wall distance: clearance of the "
        "robot centre to the nearest wall. Coverage: share of visited inputs where the strongest rule's raw firing "
        "reaches 0.1 / 0.5.",
        "warnings": warnings,
        "cnn_note": "The CNN measured on the frames its own controller produced (the distribution that decides), "
        "beside its offline test split: in/out-of-range agreement with the lidar and in-range MAE per sector.",
        "cnn_header": [
            "controller",
            "world",
            "steps",
            "agreement S1..S4",
            "in-range MAE S1..S4 (m)",
            "test split: agreement; MAE",
        ],
        "cnn_rows": cnn_rows,
        "header": header,
        "rows": rows,
        "figures": figures,
    }


def build_report(inp: ReportInputs, out: str | Path) -> Path:
    """Evaluate the controller once for the traces, gather every section and render ``out/index.html``."""
    assets: dict[str, Any] = dict(inp.cnn_assets)
    with tempfile.TemporaryDirectory() as tmpdir:
        tmp = Path(tmpdir)
        summary, res = inp.run or evaluate(
            inp.controller, inp.world, inp.source, EvalConfig(max_steps=inp.sim.failure.max_steps)
        )
        assert res.poses is not None and res.inputs is not None and res.steer is not None and res.truth is not None
        k0 = int(np.argmax(res.steps[0]))  # the traces follow the longest run (the first on ties)
        n = int(res.steps[0, k0])
        inputs, lidar, steer = res.inputs[:n, k0], res.truth[:n, k0], res.steer[:n, k0]
        world_fig = tmp / "trajectory.png"
        trajectory_figure(
            inp.world,
            {f"start {k}": res.poses[: int(res.steps[0, k]) + 1, k] for k in range(res.steps.shape[1])},
            world_fig,
            title=f"{inp.label} in '{inp.world.name}'",
        )
        assets["world.png"] = world_fig
        picks = np.arange(0, max(n, 1), inp.timeline_every)[: inp.timeline_steps]
        from sim2d import Camera

        cam = Camera(inp.world, inp.sim.camera)
        frames = cam.render(res.poses[picks, k0])
        strip = tmp / "frames.png"
        from sim2d.plots import frame_grid

        frame_grid(frames[:16], strip, [f"t={t}" for t in picks[:16]], title=f"camera frames of run {k0}")
        assets["frames.png"] = strip
        figs: list[dict[str, str]] = [
            {"file": "world.png", "caption": f"{inp.label} from every start pose"},
            {"file": "frames.png", "caption": f"what the camera saw along run {k0} (the longest)"},
        ]
        # curves share a figure only when they share episode length, starts, normalisation and pressure
        groups: dict[str, dict[str, list[float]]] = {}
        for name, curve in inp.history.items():
            groups.setdefault(inp.history_budgets.get(name, "budget not recorded"), {})[name] = curve
        for g, (budget, curves) in enumerate(groups.items()):
            fname = f"s_metric_{g}.png"
            s_metric_figure(curves, tmp / fname, "s-metric of the training archive per generation")
            assets[fname] = tmp / fname
            figs.append(
                {
                    "file": fname,
                    "caption": f"hypervolume of the normalised objectives per generation; {budget}"
                    + (" (one budget: comparable)" if len(curves) > 1 else ""),
                }
            )
        c = inp.sim.camera
        world = {
            "name": inp.world.name,
            "description": f"{len(inp.world.obstacles)} obstacle(s), {len(inp.world.start_poses)} start poses.",
            "settings": [
                (
                    "camera",
                    f"{c.width}x{c.height}, FOV {c.fov_deg:g} deg, aimed {c.yaw_deg:g} deg left, "
                    f"{c.mount_height:g} m up",
                ),
                (
                    "lidar",
                    f"{inp.sim.lidar.n_beams} beams, sectors {inp.sim.lidar.sector_edges}, range "
                    f"{inp.sim.lidar.max_range:g} m, out of range reads {inp.sim.lidar.sentinel:g}",
                ),
                (
                    "failure",
                    f"collision < {inp.sim.failure.collision_distance:g} m, lost wall: S1 > "
                    f"{inp.sim.failure.lost_distance:g} m, episode {inp.sim.failure.max_steps} steps",
                ),
            ],
            "figures": figs,
        }
        lines = [
            f"{inp.label} in '{inp.world.name}': survived {summary['survived']} of {summary['starts']} starts, "
            f"{summary['mean']['distance_along_wall']:.1f} m along the wall on average, wall distance "
            f"{summary['mean']['wall_distance_mean']:.2f} m.",
            *inp.summary_lines,
        ]
        firing: dict[str, Any]
        if n == 0:  # every run failed on its first step: there is no recorded decision to trace
            firing = {
                "note": "Every run failed on its first step: no decision was recorded.",
                "warning": None,
                "measures": [],
                "usage": [],
                "figures": [],
            }
        else:
            firing = firing_section(
                inp.controller, inputs, steer, assets, tmp, summary.get("interpretability") if summary else None
            )
        evaluation = evaluation_section(inp, assets)
        summary_warnings = [w for w in [firing.get("warning"), *(evaluation or {}).get("warnings", [])] if w]
        data = {
            "title": inp.title,
            "summary": {
                "subtitle": f"controller: {inp.label}; world: {inp.world.name}",
                "lines": lines,
                "table": None,
                "warnings": summary_warnings,
            },
            "world": world,
            "cnn": inp.cnn_section,
            "saliency": inp.saliency_section,
            "faithfulness": inp.faithfulness_section,
            "rules": rules_section(inp.controller, assets, tmp),
            "firing": firing,
            "evaluation": evaluation,
            "timeline": timeline_section(inp, frames, inputs[picks], lidar[picks], steer[picks], assets) if n else None,
        }
        return render_report(data, assets, out)
