"""``xfuzzy demo``: the whole method from nothing, on one machine, into one run folder.

world file -> collect a data set -> train the CNN (multi-task and regression) -> train the lidar FNN
baseline -> train the hybrid FNN from scratch with each CNN in the loop (``hybrid_from_baseline``
seeds its swarm with the baseline instead, and the bundle, the table and the report say so) ->
evaluate all three controllers in the
training world and the two unseen worlds -> s-metric of baseline vs hybrid trained on in an unseen
world (the paper's Fig. 5) -> explain -> ``RUN/report/index.html``.

Presets (measured on a 2-core machine; see the README):

- ``quick``: tiny everything, about 2 minutes (the tests use it);
- ``default``: small defaults, about 10 minutes on an AVX-512 CPU, 15 on an AVX2 one;
- ``full``: the default with the hybrid's FNN budget equal to the baseline's (24 x 24 x 1000 steps)
  and 12 + 4 CNN epochs instead of 8 + 3, about 25 minutes on an AVX2 CPU;
- ``paper``: the authors' lab scale (20k images, 50 particles x 200 generations x 2000 steps).
"""

from __future__ import annotations

import json
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path
from typing import Any

from reports.tables import evaluation_markdown, generalisation_markdown, on_policy_markdown
from reports.training import training_figures
from sim2d import CameraConfig, World, load_world
from sim2d.plots import trajectory_figure
from xfuzzy.bundle import load_bundle, write_json_atomic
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
from xfuzzy.control.train import OBJECTIVE_NAMES, FNNTrainConfig, train_fnn
from xfuzzy.optim.movbpso import PSOConfig
from xfuzzy.progress import Progress
from xfuzzy.runlayout import RunLayout

UNSEEN = ("unseen_l", "unseen_hex", "unseen_hex_green")
#: The default training worlds: the paper's (convex corners only) and one with concave corners.
TRAIN_WORLDS = ("train", "train_cross")
#: The CNN kinds the demo trains, each giving one hybrid controller.
KINDS = ("multitask", "regression")


@dataclass(frozen=True)
class FNNStage:
    """The budget of one MO-VBPSO training run."""

    particles: int
    generations: int
    steps: int  # episode length during training
    starts: int  # the world file's start poses per particle
    verify_steps: int  # episode length of the verification of candidates
    random_starts: int = 0  # more start poses beside the walls per particle (seeded, sim2d.starts)

    def config(self, seed: int = 0) -> FNNTrainConfig:
        return FNNTrainConfig(
            pso=PSOConfig(n_particles=self.particles, n_generations=self.generations),
            rollout=RolloutConfig(
                max_steps=self.steps, n_starts=self.starts, random_starts=self.random_starts, start_seed=seed
            ),
            verify_steps=self.verify_steps,
        )


@dataclass(frozen=True)
class Preset:
    """Sizes of every stage of the demo."""

    name: str
    images: int  # data set frames (scripted policies, in every training world)
    cnn_epochs: int
    cnn_lr: float  # Adam learning rate of the CNNs (the paper's 1e-4 needs many more epochs than a demo has)
    baseline: FNNStage  # starts per training world
    hybrid: FNNStage  # from scratch with the CNN in the loop (the paper's method); starts per training world
    unseen: FNNStage  # the Fig. 5 experiment: train on in an unseen world from the pretrained controllers
    eval_steps: int
    explain_images: int
    occlusion_stride: int
    timeline_steps: int
    held_out_starts: int = 4  # random start poses per world in the evaluation, drawn from another seed
    hybrid_from_baseline: bool = False  # seed the hybrid swarm with the baseline (not the paper's method)
    train_worlds: tuple[str, ...] = TRAIN_WORLDS  # the CNN's data and both FNNs' training
    appearance: float = 0.5  # share of data set episodes in a random look (sim2d.appearance)
    aggregate_images: int = 0  # frames collected along the baseline's trajectories (0: no aggregation)
    aggregate_share: float = 0.6  # share of those episodes the baseline drives (the rest scripted)
    aggregate_epochs: int = 3  # fine-tuning epochs of each CNN on the scripted + aggregated data
    fig5_seeds: int = 3  # optimiser seeds of the Fig. 5 runs (same starts and budget: comparable curves)
    color_augment: bool = True  # photometric colour augmentation of the CNNs' batches (xfuzzy.vision.augment)
    camera_size: int = 64  # side of the square camera frame, pixels (a multiple of 16: the CNN's input)

    @property
    def camera(self) -> CameraConfig:
        """The camera of every data set, and so of the CNNs and hybrids (the default aim and field of view)."""
        return CameraConfig(width=self.camera_size, height=self.camera_size)

    def __post_init__(self) -> None:
        if isinstance(self.camera_size, bool) or not isinstance(self.camera_size, int) or self.camera_size < 16:
            raise ValueError(f"camera_size: expected a multiple of 16 pixels, at least 16, got {self.camera_size!r}")
        if self.camera_size % 16:
            raise ValueError(
                f"camera_size: expected a multiple of 16 pixels (the CNN halves the frame four times), "
                f"got {self.camera_size}"
            )


PRESETS = {
    "quick": Preset(
        "quick",
        images=1200,
        cnn_epochs=2,
        cnn_lr=1e-3,
        baseline=FNNStage(16, 16, 300, 1, 400, random_starts=1),
        hybrid=FNNStage(8, 3, 200, 1, 200),
        unseen=FNNStage(6, 2, 150, 1, 150),
        eval_steps=400,
        explain_images=3,
        occlusion_stride=4,
        timeline_steps=12,
        aggregate_images=400,
        aggregate_epochs=1,
        fig5_seeds=2,
    ),
    "default": Preset(
        "default",
        images=12000,
        cnn_epochs=8,
        cnn_lr=1e-3,
        baseline=FNNStage(24, 24, 1000, 1, 2000, random_starts=2),
        hybrid=FNNStage(24, 16, 600, 1, 2000, random_starts=1),
        unseen=FNNStage(10, 4, 400, 1, 400),
        eval_steps=2000,
        explain_images=5,
        occlusion_stride=4,
        timeline_steps=50,
        aggregate_images=4000,
        aggregate_epochs=3,
    ),
    "paper": Preset(
        "paper",
        images=20000,
        cnn_epochs=40,
        cnn_lr=1e-4,
        baseline=FNNStage(50, 200, 2000, 1, 2000, random_starts=1),
        hybrid=FNNStage(50, 200, 2000, 1, 2000, random_starts=1),
        unseen=FNNStage(50, 50, 2000, 1, 2000),
        eval_steps=2000,
        explain_images=5,
        occlusion_stride=1,
        timeline_steps=100,
        aggregate_images=6000,
        aggregate_epochs=10,
    ),
}

# The default with the hybrid's FNN budget equal to the baseline's and 50% more CNN epochs: on the
# default's 16 x 600-step budget, one seed of three trained a hybrid that lost 6 of 10 unseen_l starts,
# and the same CNN with this budget kept all 10 (README, "`xfuzzy demo --full`").
PRESETS["full"] = replace(
    PRESETS["default"],
    name="full",
    cnn_epochs=12,
    hybrid=PRESETS["default"].baseline,
    aggregate_epochs=4,
)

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
    names = (world,) if world else preset.train_worlds
    run = _Run(out, preset, seed, tuple(load_world(w) for w in names), progress, log)
    write_json_atomic(run.layout.config, {"preset": asdict(preset), "seed": seed, "worlds": list(names)})
    cnns0 = _collect_and_train_cnns(run)
    done = run.stage("train-fnn lidar")
    train_fnn(run.worlds, run.layout.baseline.folder, config=preset.baseline.config(seed), seed=seed)
    training_figures(run.layout.baseline.folder, OBJECTIVE_NAMES)
    baseline = load_bundle(run.layout.baseline.bundle, kind="tsk")
    done()
    cnns = _aggregate(run, baseline, cnns0)
    controllers = _train_hybrids(run, baseline, cnns)
    evaluations, figures = _evaluate_all(run, controllers, cnns, cnns0)
    curves, budgets = _generalisation(run, controllers)

    done = run.stage("explain")
    from xfuzzy.explain_report import explain as explain_run

    report = explain_run(
        out,
        run.layout.report,
        world=names[0],
        n_images=preset.explain_images,
        stride=preset.occlusion_stride,
        timeline_steps=preset.timeline_steps,
        seed=seed,
        extra_history=curves,
        extra_budgets=budgets,
        comparison_figures=figures,
    )
    done()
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
    }
    write_json_atomic(run.layout.summary, summary)
    return summary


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
    for kind in KINDS:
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
                progress=run.progress,
                init=before.model,
            )
            done()
    return cnns


def _train_hybrids(run: _Run, baseline: Any, cnns: dict[str, Any]) -> dict[str, tuple[Any, Any]]:
    """The hybrid FNNs, from scratch with each CNN in the loop (or seeded with the baseline)."""
    from xfuzzy.vision.inference import DistanceEstimator

    p = run.preset
    controllers: dict[str, tuple[Any, Any]] = {"lidar FNN": (baseline, LidarInput())}
    for kind, trained in cnns.items():
        done = run.stage(f"train-fnn cnn-{kind}")
        net = trained.model
        probe = HybridController(cnn=net, fnn=baseline, camera=net.camera)

        def package(tsk: Any, net: Any = net) -> HybridController:
            return HybridController(cnn=net, fnn=tsk, camera=net.camera, selection="see training.json")

        train_fnn(
            run.worlds,
            run.layout.hybrid(kind).folder,
            config=p.hybrid.config(run.seed),
            source=probe.source(DistanceEstimator(net)),
            seed=run.seed,
            initial=baseline if p.hybrid_from_baseline else None,
            metadata={"initialised_from": "baseline/bundle (the lidar FNN)"} if p.hybrid_from_baseline else None,
            package=package,
        )
        training_figures(run.layout.hybrid(kind).folder, OBJECTIVE_NAMES)
        hybrid = load_bundle(run.layout.hybrid(kind).bundle, kind="hybrid")
        controllers[f"hybrid FNN ({kind})"] = (hybrid.fnn, hybrid.source(DistanceEstimator(hybrid.cnn)))
        done()
    return controllers


def _evaluate_all(
    run: _Run, controllers: dict[str, tuple[Any, Any]], cnns: dict[str, Any], cnns0: dict[str, Any]
) -> tuple[list[EvaluationSummary], list[tuple[str, str]]]:
    """Every controller in every training and unseen world, from the file's and held-out starts; the
    hybrids' CNNs also measured on their own frames, beside the CNN before data aggregation."""
    from xfuzzy.vision.inference import DistanceEstimator

    p = run.preset
    done = run.stage("evaluate")
    offline = {f"hybrid FNN ({k})": offline_accuracy(t.metrics) for k, t in cnns.items()}
    aggregated = cnns is not cnns0  # _aggregate returns the first CNNs themselves when it does nothing
    offline_before = {f"hybrid FNN ({k})": offline_accuracy(t.metrics) for k, t in cnns0.items() if aggregated}
    before = {f"hybrid FNN ({k})": DistanceEstimator(t.model) for k, t in cnns0.items() if aggregated}
    cameras = {f"hybrid FNN ({k})": t.model.camera for k, t in cnns.items()}
    seeded = "the lidar FNN" if p.hybrid_from_baseline else None
    evaluations: list[EvaluationSummary] = []
    figures: list[tuple[str, str]] = []
    trained_in = [w.name for w in run.worlds]
    for wname in (*trained_in, *(u for u in UNSEEN if u not in trained_in)):
        w = load_world(wname)
        first_runs = {}
        for label, (tsk, source) in controllers.items():
            cfg = EvalConfig(
                max_steps=p.eval_steps, held_out=p.held_out_starts, held_out_seed=run.seed + HELD_OUT_SEED_OFFSET
            )
            summary, roll = evaluate(tsk, w, source, cfg)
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
    return evaluations, figures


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
    for label in ("lidar FNN", "hybrid FNN (multitask)"):
        tsk, source = controllers[label]
        for i in range(run.preset.fig5_seeds):
            trained = run.layout.generalisation_run(label, run.seed + i)
            folder = trained.folder
            train_fnn(
                unseen_world,
                folder,
                config=run.preset.unseen.config(run.seed),  # the same starts for every optimiser seed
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


def preset_by_name(name: str, **overrides: Any) -> Preset:
    """A preset by name, with some fields replaced."""
    if name not in PRESETS:
        raise ValueError(f"--preset: expected one of {sorted(PRESETS)}, got {name!r}")
    return replace(PRESETS[name], **overrides) if overrides else PRESETS[name]


__all__ = [
    "PRESETS",
    "TRAIN_WORLDS",
    "UNSEEN",
    "FNNStage",
    "Preset",
    "evaluation_markdown",
    "generalisation_markdown",
    "offline_accuracy",
    "on_policy_markdown",
    "preset_by_name",
    "run_demo",
]
