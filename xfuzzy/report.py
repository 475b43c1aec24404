"""Gathering explanation data from saved models into the HTML report (``xfuzzy explain``).

Everything here works from saved bundles and run files alone: the controller bundle (a lidar TSK or
a hybrid CNN + TSK), the CNN bundles and their metrics, the evaluation files. Explanations are data
(``xfuzzy.explain``); this module turns them into the plain dict and figures ``reports`` renders.
"""

from __future__ import annotations

import json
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
from xfuzzy.fuzzy.labels import LabelScale, rule_table
from xfuzzy.fuzzy.tsk import TSK


@dataclass
class ReportInputs:
    """What a report is built from (paths may be None when a stage was not run)."""

    title: str
    controller: TSK
    source: InputSource
    world: World
    label: str
    history: dict[str, list[float]] = field(default_factory=dict)  # s-metric curves by name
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
    table = rule_table(tsk)
    curves = membership_curves(tsk, x=np.linspace(0.0, 10.0, 401))
    labels = [[f"{curves.rule_names[i]} {curves.text[i][j]}" for i in range(tsk.n_rules)] for j in range(tsk.n_inputs)]
    scale = LabelScale()
    bands = [
        ("VS", -1.0, scale.short_from),
        ("S", scale.short_from, scale.medium_from),
        ("M", scale.medium_from, scale.high_from),
        ("H", scale.high_from, 10.0),
    ]
    membership_figure(curves.x, curves.mu, list(curves.input_names), labels, tmp / "membership.png", bands)
    assets["membership.png"] = tmp / "membership.png"
    return {
        "note": "Each antecedent is LABEL(centre, width) with VS < 0 <= S < 2 <= M < 4 <= H (metres); the "
        "consequent is the steering command (rad/s, positive turns left). Membership mu = exp(-((d - m) / s)^2)"
        + (", with the lab's shoulders." if tsk.shoulders else " (no shoulders)."),
        "header": list(table.columns),
        "rows": table.cells(),
        "text": table.rules_text(),
        "figures": [{"file": "membership.png", "caption": "membership functions of every rule, per input"}],
    }


def firing_section(tsk: TSK, inputs: np.ndarray, steer: np.ndarray, assets: dict[str, Any], tmp: Path) -> dict:
    """Firing-strength traces, rule usage and the weighted-average check along one trajectory."""
    trace = firing_trace(tsk, inputs)
    check = check_weighted_sum(tsk, trace)
    usage = rule_usage(trace)
    firing_figure(trace.normalised_firing_strengths, trace.outputs, tmp / "firing.png", list(trace.rule_names))
    assets["firing.png"] = tmp / "firing.png"
    rows = [
        {
            "rule": trace.rule_names[i],
            "dominant": f"{usage.dominant_share[i]:.1%}",
            "mean": f"{usage.mean_normalised_strength[i]:.3f}",
        }
        for i in np.argsort(-usage.mean_normalised_strength)
    ]
    replay = float(np.max(np.abs(trace.outputs - steer))) if len(steer) else 0.0
    return {
        "note": f"{usage.steps} control steps of the first evaluation run. The output equals the sum of normalised "
        f"firing strength x consequent at every step: largest difference {check.max_abs_error:.2e} "
        f"({'passes' if check.ok else 'FAILS'} at {check.tol:g}); the steering recorded in the run differs from "
        f"the recomputed one by at most {replay:.2e}.",
        "usage": rows,
        "figures": [
            {
                "file": "firing.png",
                "caption": "normalised firing strength of each rule over time, and the steering it produced",
            }
        ],
        "check_max_error": check.max_abs_error,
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
    sens = decision_sensitivity(tsk, inputs, resolution=0.02)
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
            "membership": np.round(mu[k], 4).tolist(),
            "firing": np.round(w[k], 5).tolist(),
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
        "note": "Scrub through the first evaluation run. For each step: what the camera saw"
        + (
            ", the pixels that changed the steering most when occluded (through CNN, eq. 9 and the rules)"
            if overlays is not None
            else ""
        )
        + f", the distances the controller read ({inp.source.name}) beside the lidar's, how much the steering "
        "changes per metre of each input (d steer / d S), the smallest change of one input that would flip the "
        "turn (none: no such change within 0..10 m), every rule's memberships and normalised firing strength, "
        "and the steering.",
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
    ]
    rows = []
    for m in inp.evaluations:
        mean = m["mean"]
        rows.append(
            [
                m.get("label", m["inputs"]),
                m["world"],
                f"{m['survived']}/{m['starts']}",
                str(m["collisions"]),
                str(m["lost_wall"]),
                f"{mean['steps']:.0f}",
                f"{mean['wall_distance_mean']:.2f} +- {mean['wall_distance_std']:.2f}",
                f"{mean['distance_along_wall']:.1f}",
                f"{mean['laps']:+.2f}",
                " / ".join(f"{v:.3f}" for v in m["f_normalised_mean"]),
            ]
        )
    figures = []
    for k, (png, caption) in enumerate(inp.evaluation_figures):
        assets[f"eval{k}.png"] = png
        figures.append({"file": f"eval{k}.png", "caption": caption})
    return {
        "note": "Each controller is driven from every start pose of each world for up to "
        f"{inp.evaluations[0]['max_steps']} steps. Wall distance: clearance of the robot centre to the nearest wall.",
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
        n = int(res.steps[0, 0])
        inputs, lidar, steer = res.inputs[:n, 0], res.truth[:n, 0], res.steer[:n, 0]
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
        frames = cam.render(res.poses[picks, 0])
        strip = tmp / "frames.png"
        from sim2d.plots import frame_grid

        frame_grid(frames[:16], strip, [f"t={t}" for t in picks[:16]], title="camera frames of the first run")
        assets["frames.png"] = strip
        figs: list[dict[str, str]] = [
            {"file": "world.png", "caption": f"{inp.label} from every start pose"},
            {"file": "frames.png", "caption": "what the camera saw along the first run"},
        ]
        if inp.history:
            s_metric_figure(inp.history, tmp / "s_metric.png", "s-metric of the training archive per generation")
            assets["s_metric.png"] = tmp / "s_metric.png"
            figs.append({"file": "s_metric.png", "caption": "hypervolume of the normalised objectives per generation"})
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
        data = {
            "title": inp.title,
            "summary": {"subtitle": f"controller: {inp.label}; world: {inp.world.name}", "lines": lines, "table": None},
            "world": world,
            "cnn": inp.cnn_section,
            "saliency": inp.saliency_section,
            "faithfulness": inp.faithfulness_section,
            "rules": rules_section(inp.controller, assets, tmp),
            "firing": firing_section(inp.controller, inputs, steer, assets, tmp),
            "evaluation": evaluation_section(inp, assets),
            "timeline": timeline_section(inp, frames, inputs[picks], lidar[picks], steer[picks], assets),
        }
        return render_report(data, assets, out)


def load_json(path: Path) -> Any:
    return json.loads(Path(path).read_text())
