"""``xfuzzy demo``: the whole method from nothing, on one machine, into one run folder.

world file -> collect a data set -> train the CNN (multi-task and regression) -> train the lidar FNN
baseline -> train the hybrid FNN from scratch with each CNN in the loop (``hybrid_from_baseline``
seeds its swarm with the baseline instead, and the bundle, the table and the report say so) ->
evaluate all three controllers in the training world and the two unseen worlds -> s-metric of
baseline vs hybrid trained on in an unseen world (the paper's Fig. 5) -> explain ->
``RUN/report/index.html``.

The presets (their sizes) are in :mod:`xfuzzy.pipeline.presets`, the run folder's names in
:mod:`xfuzzy.pipeline.layout`.
"""

from __future__ import annotations

import json
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

from reports.tables import evaluation_markdown, generalisation_markdown, on_policy_markdown
from reports.training import training_figures
from sim2d import SimConfig, World, load_world
from sim2d.plots import trajectory_figure
from xfuzzy.bundle import load_bundle, read_model_json, write_json_atomic
from xfuzzy.control.evaluate import (
    HELD_OUT_SEED_OFFSET,
    EvalConfig,
    EvaluationSummary,
    evaluate,
    replay_on_policy,
    write_evaluation,
)
from xfuzzy.control.hybrid import HybridController
from xfuzzy.control.rollout import LidarInput, RolloutConfig
from xfuzzy.control.selection import SELECTION_RULE, unverified_warning
from xfuzzy.control.train import OBJECTIVE_NAMES, train_fnn
from xfuzzy.pipeline.layout import RunLayout
from xfuzzy.pipeline.presets import TRAIN_WORLDS, UNSEEN, Preset
from xfuzzy.progress import Progress

#: Seed offset of the aggregated data set's collection (other episodes than the scripted set's).
AGGREGATE_SEED_OFFSET = 7919


def _stage(log: Callable[[str], None], timings: dict[str, float], name: str) -> Callable[[], None]:
    t0 = time.perf_counter()
    log(f"[{name}] ...")

    def done() -> None:
        timings[name] = round(time.perf_counter() - t0, 1)
        log(f"[{name}] done in {timings[name]:.1f} s")

    return done


@dataclass
class _Run:
    """What the stages of one demo share."""

    out: Path
    preset: Preset
    seed: int
    worlds: tuple[World, ...]
    progress: Progress[Any]
    log: Callable[[str], None]
    timings: dict[str, float] = field(default_factory=dict)

    @property
    def layout(self) -> RunLayout:
        return RunLayout(self.out)

    def stage(self, name: str) -> Callable[[], None]:
        return _stage(self.log, self.timings, name)


def run_demo(
    out: str | Path,
    preset: Preset,
    *,
    seed: int = 0,
    world: str | None = None,
    progress: Progress[Any] = False,
    log: Callable[[str], None] = print,
) -> dict[str, Any]:
    """Run every stage into ``out``; return the summary (also written to ``out/summary.json``).

    ``world``: train in this world alone instead of the preset's ``train_worlds``.
    """
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    names = (world,) if world else preset.training_worlds(seed)
    run = _Run(out, preset, seed, tuple(load_world(w) for w in names), progress, log)
    write_json_atomic(run.layout.config, {"preset": asdict(preset), "seed": seed, "worlds": list(names)})
    cnns0 = _collect_and_train_cnns(run)
    done = run.stage("train-fnn lidar")
    trained = train_fnn(run.worlds, run.layout.baseline.folder, config=preset.baseline.config(seed), seed=seed)
    warn_unverified(trained, "lidar FNN", log)
    training_figures(run.layout.baseline.folder, OBJECTIVE_NAMES)
    baseline = load_bundle(run.layout.baseline.bundle, kind="tsk")
    done()
    cnns = _aggregate(run, baseline, cnns0)
    controllers = _train_hybrids(run, baseline, cnns)
    evaluations, figures, rolls = _evaluate_all(run, controllers, cnns, cnns0)
    evaluations += _simplify_all(run, controllers, rolls)
    generated = _evaluate_generated(run, controllers)
    curves, budgets = _generalisation(run, controllers)
    report = _explain(run, _report_world(names), curves, budgets, figures)
    from xfuzzy.modelcard import write_run_cards

    cards = write_run_cards(out, report=report)
    summary = {
        "preset": preset.name,
        "seed": seed,
        "train_worlds": list(names),
        "model_cards": [str(c) for c in cards],
        "timings_s": run.timings,
        "total_s": round(sum(run.timings.values()), 1),
        "report": str(report),
        "evaluation": evaluations,
        "generated": generated,
    }
    write_json_atomic(run.layout.summary, summary)
    return summary


def _report_world(trained: tuple[str, ...]) -> str:
    """The world the report explains in: the first training world, unless it is a generated one (a run
    trained on generated worlds is explained in the shipped 'train', which it did not see)."""
    from sim2d.world import GENERATED_NAME

    return next((w for w in trained if not GENERATED_NAME.fullmatch(w)), TRAIN_WORLDS[0])


def _explain(
    run: _Run, world: str, curves: dict[str, list[float]], budgets: dict[str, str], figures: list[tuple[str, str]]
) -> Path:
    """The run's report (``RUN/report/index.html``) in ``world``, with the Fig. 5 curves and the comparison figures."""
    from xfuzzy.explain.run import explain as explain_run

    done = run.stage("explain")
    p = run.preset
    report = explain_run(
        run.out,
        run.layout.report,
        world=world,
        n_images=p.explain_images,
        stride=p.occlusion_stride,
        timeline_steps=p.timeline_steps,
        seed=run.seed,
        extra_history=curves,
        extra_budgets=budgets,
        comparison_figures=figures,
    )
    done()
    return report


def _collect_and_train_cnns(run: _Run) -> dict[str, Any]:
    """The scripted data set (in every training world, a share in random looks) and a CNN of each kind."""
    from xfuzzy.vision.dataset import collect_dataset
    from xfuzzy.vision.driving import CollectSettings
    from xfuzzy.vision.train import train_cnn

    p = run.preset
    done = run.stage("collect")
    settings = CollectSettings(appearance=p.appearance)
    collect_dataset(
        run.worlds, p.images, run.layout.dataset, seed=run.seed, settings=settings, camera=p.camera, overwrite=True
    )
    done()
    cnns: dict[str, Any] = {}
    for kind in p.kinds:
        done = run.stage(f"train-cnn {kind}")
        folder = run.layout.cnn_before_aggregation(kind) if p.aggregate_images else run.layout.cnn(kind)
        cnns[kind] = train_cnn(
            run.layout.dataset,
            kind,
            folder,
            seed=run.seed,
            epochs=p.cnn_epochs,
            lr=p.cnn_lr,
            color_augment=p.color_augment,
            precision=p.cnn_precision,
            progress=run.progress,
        )
        done()
    return cnns


def _aggregate(run: _Run, baseline: Any, cnns0: dict[str, Any]) -> dict[str, Any]:
    """Data aggregation: frames along the baseline's own trajectories (DAgger's first round with the
    expert-like lidar controller driving), then each CNN fine-tuned on the scripted + aggregated data."""
    if not run.preset.aggregate_images:
        return cnns0
    import tempfile

    from xfuzzy.vision.aggregate import merge_datasets
    from xfuzzy.vision.dataset import collect_dataset
    from xfuzzy.vision.driving import CollectSettings, ControllerDriver
    from xfuzzy.vision.train import train_cnn

    p = run.preset
    done = run.stage("collect along the baseline")
    settings = CollectSettings(appearance=p.appearance).with_controller_share(p.aggregate_share)
    driver = ControllerDriver(baseline, LidarInput(), "lidar FNN (baseline/bundle)")
    collect_dataset(
        run.worlds,
        p.aggregate_images,
        run.layout.dataset_aggregated,
        seed=run.seed + AGGREGATE_SEED_OFFSET,
        settings=settings,
        camera=p.camera,
        drivers=[driver],
        overwrite=True,
    )
    done()
    cnns: dict[str, Any] = {}
    with tempfile.TemporaryDirectory(prefix="xfuzzy-aggregated-") as tmp:
        merged = Path(tmp) / "dataset_all"
        merge_datasets([run.layout.dataset, run.layout.dataset_aggregated], merged)
        for kind, before in cnns0.items():
            done = run.stage(f"fine-tune cnn {kind}")
            cnns[kind] = train_cnn(
                merged,
                kind,
                run.layout.cnn(kind),
                seed=run.seed,
                epochs=p.aggregate_epochs,
                lr=p.cnn_lr,
                color_augment=p.color_augment,
                precision=p.cnn_precision,
                progress=run.progress,
                init=before.model,
            )
            done()
    return cnns


def _train_hybrids(run: _Run, baseline: Any, cnns: dict[str, Any]) -> dict[str, tuple[Any, Any]]:
    """The hybrid FNNs, from scratch with each CNN in the loop (or seeded with the baseline)."""
    p = run.preset
    controllers: dict[str, tuple[Any, Any]] = {"lidar FNN": (baseline, LidarInput())}
    for kind, trained in cnns.items():
        done = run.stage(f"train-fnn cnn-{kind}")
        net = trained.model
        probe = HybridController(cnn=net, fnn=baseline, camera=net.camera)

        def package(tsk: Any, net: Any = net) -> HybridController:
            return HybridController(cnn=net, fnn=tsk, camera=net.camera, selection=SELECTION_RULE)

        trained_fnn = train_fnn(
            run.worlds,
            run.layout.hybrid(kind).folder,
            config=p.hybrid.config(run.seed, net.camera),
            source=probe.source(),
            seed=run.seed,
            initial=baseline if p.hybrid_from_baseline else None,
            metadata={"initialised_from": "baseline/bundle (the lidar FNN)"} if p.hybrid_from_baseline else None,
            package=package,
        )
        warn_unverified(trained_fnn, f"hybrid FNN ({kind})", run.log)
        training_figures(run.layout.hybrid(kind).folder, OBJECTIVE_NAMES)
        hybrid = load_bundle(run.layout.hybrid(kind).bundle, kind="hybrid")
        controllers[f"hybrid FNN ({kind})"] = (hybrid.fnn, hybrid.source())
        done()
    return controllers


#: Which training folder holds each controller the demo trains, by its label.
def _stage_of(label: str) -> str:
    return "baseline" if label == "lidar FNN" else "hybrid_" + label.removeprefix("hybrid FNN (").rstrip(")")


def _eval_config(run: _Run, camera: Any) -> EvalConfig:
    p = run.preset
    return EvalConfig(
        max_steps=p.eval_steps,
        held_out=p.held_out_starts,
        held_out_seed=run.seed + HELD_OUT_SEED_OFFSET,
        rollout=RolloutConfig(sim=SimConfig(camera=camera)),
    )


Rolls = dict[str, dict[str, tuple[World, EvaluationSummary, Any]]]


def _evaluate_all(
    run: _Run, controllers: dict[str, tuple[Any, Any]], cnns: dict[str, Any], cnns0: dict[str, Any]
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
            summary, roll = evaluate(tsk, w, source, _eval_config(run, cameras.get(label, p.camera)))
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


def _evaluate_generated(run: _Run, controllers: dict[str, tuple[Any, Any]]) -> dict[str, Any]:
    """Each trained controller in the generated evaluation worlds (``xfuzzy.control.generated``), one
    row per controller, written to ``eval/generated.json``."""
    from xfuzzy.control.generated import evaluate_generated, evaluation_worlds

    if not run.preset.generated_worlds:
        return {}
    done = run.stage("evaluate generated worlds")
    worlds = evaluation_worlds(run.preset.generated_worlds)
    rows = {}
    for label, (tsk, source) in controllers.items():
        camera = getattr(load_bundle(run.layout.stage(_stage_of(label)).bundle), "camera", run.preset.camera)
        rows[label] = evaluate_generated(tsk, source, _eval_config(run, camera), worlds)
        r = rows[label]
        run.log(
            f"  {label}: survived {r['survived']}/{r['starts']} starts in {r['worlds']} generated worlds, "
            f"followed {r['followed']}, block coverage {r['block_coverage']:.2f}"
        )
    write_json_atomic(run.layout.eval_generated, rows)
    done()
    return rows


def _simplify_all(run: _Run, controllers: dict[str, tuple[Any, Any]], rolls: Rolls) -> list[EvaluationSummary]:
    """Each controller simplified on its evaluation steps in the training worlds (``xfuzzy simplify``),
    written to its stage's ``simplified/`` and evaluated in every world from the same starts (rows
    labelled "<label>, simplified" in the evaluation table)."""
    from xfuzzy.control.simplify import check_simplified, save_simplified

    done = run.stage("simplify")
    trained_in = [w.name for w in run.worlds]
    rows: list[EvaluationSummary] = []
    for label, (tsk, source) in controllers.items():
        stage = run.layout.stage(_stage_of(label))
        camera = getattr(load_bundle(stage.bundle), "camera", run.preset.camera)
        check = check_simplified(tsk, source, rolls[label], trained_in, _eval_config(run, camera))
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


def _generalisation(
    run: _Run, controllers: dict[str, tuple[Any, Any]]
) -> tuple[dict[str, list[float]], dict[str, str]]:
    """The paper's Fig. 5: baseline and multi-task hybrid each trained on in an unseen world from its
    own pretrained rules, over several optimiser seeds with the same starts and budget."""
    done = run.stage("generalisation (Fig. 5)")
    unseen_world = load_world(UNSEEN[1])
    curves: dict[str, list[float]] = {}
    budgets: dict[str, str] = {}
    finals: dict[str, list[float]] = {}
    hybrid = "multitask" if "multitask" in run.preset.kinds else run.preset.kinds[0]
    for label in ("lidar FNN", f"hybrid FNN ({hybrid})"):
        tsk, source = controllers[label]
        for i in range(run.preset.fig5_seeds):
            trained = run.layout.generalisation_run(label, run.seed + i)
            folder = trained.folder
            train_fnn(
                unseen_world,
                folder,
                config=run.preset.unseen.config(run.seed, run.preset.camera),  # the same starts for every seed
                source=source,
                seed=run.seed + i,
                initial=tsk,
                metadata={"initialised_from": f"{label} trained in {'+'.join(w.name for w in run.worlds)}"},
            )
            training_figures(folder, OBJECTIVE_NAMES)
            history = json.loads(trained.history.read_text())
            key = f"{label} in '{unseen_world.name}' (optimiser seed {run.seed + i})"
            curves[key] = history["s_metric"]
            budgets[key] = history["budget"]
            finals.setdefault(label, []).append(float(history["s_metric"][-1]))
    write_json_atomic(run.layout.generalisation_curves, curves)
    write_json_atomic(run.layout.generalisation_finals, finals)
    run.layout.generalisation_markdown.write_text(generalisation_markdown(finals, unseen_world.name))
    done()
    return curves, budgets


def warn_unverified(training: dict[str, Any], label: str, log: Callable[[str], None]) -> None:
    """Log :func:`unverified_warning` where there is one."""
    text = unverified_warning(training, label)
    if text:
        log(text)


def offline_accuracy(metrics: dict[str, Any]) -> dict[str, list[float | None]]:
    """A CNN's test-split figures in the shape of the on-policy ones (label accuracy, eq. 9 in-range MAE)."""
    test = metrics["test"]
    names = ("S1", "S2", "S3", "S4")

    def num(v: Any) -> float | None:
        return None if v is None else float(v)

    return {
        "agreement": [num(test["label_accuracy"][k]) for k in names],
        "in_range_mae": [num(test["eq9_mae_both_in_range"][k]) for k in names],
    }


__all__ = ["AGGREGATE_SEED_OFFSET", "offline_accuracy", "run_demo", "warn_unverified"]
