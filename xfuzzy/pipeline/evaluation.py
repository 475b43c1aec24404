"""The demo's evaluation stages: every controller in every training and shipped unseen world
(:func:`evaluate_all`), in the generated evaluation worlds (:func:`evaluate_generated`), and simplified
(:func:`simplify_all`); the run's tables under ``eval/``."""

from __future__ import annotations

import json
from typing import Any

from reports.tables import evaluation_markdown, on_policy_markdown
from sim2d import SimConfig, World, load_world
from sim2d.plots import trajectory_figure
from xfuzzy.bundle import load_bundle, read_model_json, write_json_atomic
from xfuzzy.control.evaluate import (
    HELD_OUT_SEED_OFFSET,
    EvalConfig,
    EvaluationSummary,
    evaluate,
    write_evaluation,
)
from xfuzzy.control.on_policy import replay_on_policy
from xfuzzy.control.rollout import RolloutConfig
from xfuzzy.fuzzy.names import LEFT_SECTORS
from xfuzzy.pipeline.context import DemoRun
from xfuzzy.pipeline.presets import TRAIN_WORLDS, UNSEEN


def stage_of(label: str) -> str:
    """The training folder (``baseline``, ``hybrid_<kind>``) of a controller the demo trains, by its label."""
    return "baseline" if label == "lidar FNN" else "hybrid_" + label.removeprefix("hybrid FNN (").rstrip(")")


def eval_config(run: DemoRun, camera: Any) -> EvalConfig:
    """The evaluation settings of a run: its preset's steps and held-out starts, rendered with ``camera``."""
    p = run.preset
    return EvalConfig(
        max_steps=p.eval_steps,
        held_out=p.held_out_starts,
        held_out_seed=run.seed + HELD_OUT_SEED_OFFSET,
        rollout=RolloutConfig(sim=SimConfig(camera=camera)),
    )


Rolls = dict[str, dict[str, tuple[World, EvaluationSummary, Any]]]


def evaluate_all(
    run: DemoRun, controllers: dict[str, tuple[Any, Any]], cnns: dict[str, Any], cnns0: dict[str, Any]
) -> tuple[list[EvaluationSummary], list[tuple[str, str]], Rolls]:
    """Every controller in every training and unseen world, from the file's and held-out starts; the
    hybrids' CNNs also measured on their own frames, beside the CNN before data aggregation."""
    from xfuzzy.vision.inference import estimator_for

    p = run.preset
    done = run.stage("evaluate")
    offline = {f"hybrid FNN ({k})": offline_accuracy(t.metrics) for k, t in cnns.items()}
    aggregated = cnns is not cnns0  # _aggregate returns the first CNNs themselves when it does nothing
    offline_before = {f"hybrid FNN ({k})": offline_accuracy(t.metrics) for k, t in cnns0.items() if aggregated}
    before = {f"hybrid FNN ({k})": estimator_for(t.model) for k, t in cnns0.items() if aggregated}
    cameras = {f"hybrid FNN ({k})": t.model.camera for k, t in cnns.items()}
    seeded = "the lidar FNN" if p.hybrid_from_baseline else None
    evaluations: list[EvaluationSummary] = []
    figures: list[tuple[str, str]] = []
    rolls: Rolls = {label: {} for label in controllers}
    trained_in = [w.name for w in run.worlds]
    for wname in (*trained_in, *(u for u in (*TRAIN_WORLDS, *UNSEEN) if u not in trained_in)):
        w = load_world(wname)
        first_runs = {}
        for label, (tsk, source) in controllers.items():
            summary, roll = evaluate(tsk, w, source, eval_config(run, cameras.get(label, p.camera)))
            rolls[label][wname] = (w, summary, roll)
            summary["label"] = label
            summary["trained_in"] = trained_in
            summary["initialised_from"] = seeded if label != "lidar FNN" else None
            summary["identical_rules_to"] = [o for o, (t, _) in controllers.items() if o != label and t == tsk]
            if label in offline:
                summary["offline"] = offline[label]
            if label in before:
                summary["offline_before_aggregation"] = offline_before[label]
                replay = replay_on_policy({"before_aggregation": before[label]}, w, cameras[label], roll)
                summary["on_policy_replay"] = replay
            write_evaluation(summary, roll, w, run.layout.eval_run(label, wname), label)
            evaluations.append(summary)
            assert roll.poses is not None
            first_runs[label] = roll.poses[: int(roll.steps[0, 0]) + 1, 0]
        png = run.layout.comparison_figure(wname)
        trajectory_figure(w, first_runs, png, title=f"three controllers in '{wname}' (first start pose)")
        figures.append((str(png), f"lidar baseline vs hybrid controllers in '{wname}' (the paper's Figs. 4 and 6)"))
    write_json_atomic(run.layout.eval_table, evaluations)
    run.layout.eval_markdown.write_text(evaluation_markdown(evaluations) + "\n" + on_policy_markdown(evaluations))
    done()
    return evaluations, figures, rolls


def evaluate_generated(run: DemoRun, controllers: dict[str, tuple[Any, Any]]) -> dict[str, Any]:
    """Each trained controller in the generated evaluation worlds (``xfuzzy.control.generated``), one
    row per controller, written to ``eval/generated.json``."""
    from xfuzzy.control.generated import evaluate_generated, evaluation_worlds

    if not run.preset.generated_worlds:
        return {}
    done = run.stage("evaluate generated worlds")
    worlds = evaluation_worlds(run.preset.generated_worlds)
    rows = {}
    for label, (tsk, source) in controllers.items():
        camera = getattr(load_bundle(run.layout.stage(stage_of(label)).bundle), "camera", run.preset.camera)
        rows[label] = evaluate_generated(tsk, source, eval_config(run, camera), worlds)
        r = rows[label]
        run.log(
            f"  {label}: survived {r['survived']}/{r['starts']} starts in {r['worlds']} generated worlds, "
            f"followed {r['followed']}, block coverage {r['block_coverage']:.2f}"
        )
    write_json_atomic(run.layout.eval_generated, rows)
    done()
    return rows


def simplify_all(run: DemoRun, controllers: dict[str, tuple[Any, Any]], rolls: Rolls) -> list[EvaluationSummary]:
    """Each controller simplified on its evaluation steps in the training worlds (``xfuzzy simplify``),
    written to its stage's ``simplified/`` and evaluated in every world from the same starts (rows
    labelled "<label>, simplified" in the evaluation table)."""
    from xfuzzy.control.simplify import check_simplified, save_simplified

    done = run.stage("simplify")
    trained_in = [w.name for w in run.worlds]
    rows: list[EvaluationSummary] = []
    for label, (tsk, source) in controllers.items():
        stage = run.layout.stage(stage_of(label))
        camera = getattr(load_bundle(stage.bundle), "camera", run.preset.camera)
        check = check_simplified(tsk, source, rolls[label], trained_in, eval_config(run, camera))
        original = load_bundle(stage.bundle)
        metadata = (read_model_json(stage.bundle / "fnn" if label != "lidar FNN" else stage.bundle)).get("metadata", {})
        save_simplified(check, original, stage.simplified, metadata, str(stage.bundle.relative_to(run.out)))
        for wname, (summary, roll) in check.evaluations.items():
            summary["label"] = f"{label}, simplified"
            summary["trained_in"] = trained_in
            w = rolls[label][wname][0]
            write_evaluation(summary, roll, w, run.layout.eval_run(summary["label"], wname), summary["label"])
            rows.append(summary)
        s = check.simplification
        run.log(
            f"  {label}: {len(s.kept_rules)} of {tsk.n_rules} rules kept; "
            + (
                "drives as well in every world"
                if check.drives_as_well
                else "loses starts: the report explains the full one"
            )
        )
    table = json.loads(run.layout.eval_table.read_text())
    write_json_atomic(run.layout.eval_table, table + rows)
    done()
    return rows


def offline_accuracy(metrics: dict[str, Any]) -> dict[str, list[float | None]]:
    """A CNN's test-split figures in the shape of the on-policy ones (label accuracy, eq. 9 in-range MAE)."""
    test = metrics["test"]
    names = LEFT_SECTORS

    def num(v: Any) -> float | None:
        return None if v is None else float(v)

    return {
        "agreement": [num(test["label_accuracy"][k]) for k in names],
        "in_range_mae": [num(test["eq9_mae_both_in_range"][k]) for k in names],
    }
