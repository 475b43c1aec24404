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
from collections.abc import Callable
from dataclasses import asdict
from pathlib import Path
from typing import Any

from reports.tables import generalisation_markdown
from reports.training import training_figures
from sim2d import load_world
from xfuzzy.bundle import load_bundle, write_json_atomic
from xfuzzy.control.hybrid import HybridController
from xfuzzy.control.rollout import LidarInput
from xfuzzy.control.selection import SELECTION_RULE, unverified_warning
from xfuzzy.control.train import OBJECTIVE_NAMES, train_fnn
from xfuzzy.pipeline.context import DemoRun
from xfuzzy.pipeline.evaluation import evaluate_all, evaluate_generated, simplify_all
from xfuzzy.pipeline.presets import TRAIN_WORLDS, UNSEEN, Preset
from xfuzzy.progress import Progress

#: Seed offset of the aggregated data set's collection (other episodes than the scripted set's).
AGGREGATE_SEED_OFFSET = 7919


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
    run = DemoRun(out, preset, seed, tuple(load_world(w) for w in names), progress, log)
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
    evaluations, figures, rolls = evaluate_all(run, controllers, cnns, cnns0)
    evaluations += simplify_all(run, controllers, rolls)
    generated = evaluate_generated(run, controllers)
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
    run: DemoRun, world: str, curves: dict[str, list[float]], budgets: dict[str, str], figures: list[tuple[str, str]]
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


def _collect_and_train_cnns(run: DemoRun) -> dict[str, Any]:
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


def _aggregate(run: DemoRun, baseline: Any, cnns0: dict[str, Any]) -> dict[str, Any]:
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


def _train_hybrids(run: DemoRun, baseline: Any, cnns: dict[str, Any]) -> dict[str, tuple[Any, Any]]:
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


def _generalisation(
    run: DemoRun, controllers: dict[str, tuple[Any, Any]]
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


__all__ = ["AGGREGATE_SEED_OFFSET", "run_demo", "warn_unverified"]
