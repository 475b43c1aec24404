"""``xfuzzy demo``: the whole method from nothing, on one machine, into one run folder.

world file -> collect a data set -> train the CNN (multi-task and regression) -> train the lidar FNN
baseline -> train the hybrid FNN from scratch with each CNN in the loop (``hybrid_from_baseline``
seeds its swarm with the baseline instead, and the bundle, the table and the report say so) ->
evaluate all three controllers in the
training world and the two unseen worlds -> s-metric of baseline vs hybrid trained on in an unseen
world (the paper's Fig. 5) -> explain -> ``RUN/report/index.html``.

Presets (measured on a 2-core machine; see the README):

- ``quick``: tiny everything, about 2 minutes (the tests use it);
- ``default``: small defaults, about 10 minutes;
- ``paper``: the authors' lab scale (20k images, 50 particles x 200 generations x 2000 steps).
"""

from __future__ import annotations

import json
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass, replace
from pathlib import Path
from typing import Any

from sim2d import load_world
from sim2d.plots import trajectory_figure
from xfuzzy.bundle import load_bundle, write_json_atomic
from xfuzzy.control.evaluate import HELD_OUT_SEED_OFFSET, EvalConfig, evaluate, write_evaluation
from xfuzzy.control.hybrid import HybridController
from xfuzzy.control.rollout import LidarInput, RolloutConfig
from xfuzzy.control.train import FNNTrainConfig, train_fnn
from xfuzzy.optim.movbpso import PSOConfig

UNSEEN = ("unseen_l", "unseen_hex")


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
    images: int  # data set frames
    cnn_epochs: int
    cnn_lr: float  # Adam learning rate of the CNNs (the paper's 1e-4 needs many more epochs than a demo has)
    baseline: FNNStage
    hybrid: FNNStage  # from scratch with the CNN in the loop (the paper's method)
    unseen: FNNStage  # the Fig. 5 experiment: train on in an unseen world from the pretrained controllers
    eval_steps: int
    explain_images: int
    occlusion_stride: int
    timeline_steps: int
    held_out_starts: int = 4  # random start poses per world in the evaluation, drawn from another seed
    hybrid_from_baseline: bool = False  # seed the hybrid swarm with the baseline (not the paper's method)


PRESETS = {
    "quick": Preset(
        "quick",
        images=1200,
        cnn_epochs=2,
        cnn_lr=1e-3,
        baseline=FNNStage(16, 10, 300, 2, 400, random_starts=2),
        hybrid=FNNStage(8, 3, 200, 1, 200, random_starts=1),
        unseen=FNNStage(6, 2, 150, 1, 150),
        eval_steps=400,
        explain_images=3,
        occlusion_stride=4,
        timeline_steps=12,
    ),
    "default": Preset(
        "default",
        images=12000,
        cnn_epochs=10,
        cnn_lr=1e-3,
        baseline=FNNStage(24, 24, 1000, 2, 2000, random_starts=4),
        hybrid=FNNStage(24, 16, 600, 2, 2000, random_starts=2),
        unseen=FNNStage(10, 4, 400, 1, 400),
        eval_steps=2000,
        explain_images=5,
        occlusion_stride=4,
        timeline_steps=50,
    ),
    "paper": Preset(
        "paper",
        images=20000,
        cnn_epochs=40,
        cnn_lr=1e-4,
        baseline=FNNStage(50, 200, 2000, 1, 2000, random_starts=3),
        hybrid=FNNStage(50, 200, 2000, 1, 2000, random_starts=3),
        unseen=FNNStage(50, 50, 2000, 1, 2000),
        eval_steps=2000,
        explain_images=5,
        occlusion_stride=1,
        timeline_steps=100,
    ),
}


def _stage(log: Callable[[str], None], timings: dict[str, float], name: str) -> Callable[[], None]:
    t0 = time.perf_counter()
    log(f"[{name}] ...")

    def done() -> None:
        timings[name] = round(time.perf_counter() - t0, 1)
        log(f"[{name}] done in {timings[name]:.1f} s")

    return done


def run_demo(
    out: str | Path,
    preset: Preset,
    *,
    seed: int = 0,
    world: str = "train",
    progress: bool = False,
    log: Callable[[str], None] = print,
) -> dict[str, Any]:
    """Run every stage into ``out``; return the summary (also written to ``out/summary.json``)."""
    from xfuzzy.vision.dataset import collect_dataset
    from xfuzzy.vision.inference import DistanceEstimator, configure_allocator
    from xfuzzy.vision.train import train_cnn

    configure_allocator()
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    write_json_atomic(out / "config.json", {"preset": asdict(preset), "seed": seed, "world": world})
    timings: dict[str, float] = {}
    train_world = load_world(world)

    done = _stage(log, timings, "collect")
    collect_dataset(train_world, preset.images, out / "dataset", seed=seed, overwrite=True, progress=progress)
    done()
    cnns: dict[str, Any] = {}
    for kind in ("multitask", "regression"):
        done = _stage(log, timings, f"train-cnn {kind}")
        res = train_cnn(
            out / "dataset",
            kind,
            out / f"cnn_{kind}",
            seed=seed,
            epochs=preset.cnn_epochs,
            lr=preset.cnn_lr,
            progress=progress,
        )
        cnns[kind] = res
        done()

    done = _stage(log, timings, "train-fnn lidar")
    train_fnn(train_world, out / "baseline", config=preset.baseline.config(seed), seed=seed)
    baseline = load_bundle(out / "baseline" / "bundle", kind="tsk")
    done()

    controllers: dict[str, tuple[Any, Any]] = {"lidar FNN": (baseline, LidarInput())}
    hybrids: dict[str, HybridController] = {}
    for kind, trained in cnns.items():
        done = _stage(log, timings, f"train-fnn cnn-{kind}")
        net = trained.model
        est = DistanceEstimator(net)
        camera = net.camera
        probe = HybridController(cnn=net, fnn=baseline, camera=camera)

        def package(tsk: Any, net: Any = net, camera: Any = camera) -> HybridController:
            return HybridController(cnn=net, fnn=tsk, camera=camera, selection="see training.json")

        train_fnn(
            train_world,
            out / f"hybrid_{kind}",
            config=preset.hybrid.config(seed),
            source=probe.source(est),
            seed=seed,
            initial=baseline if preset.hybrid_from_baseline else None,
            metadata={"initialised_from": "baseline/bundle (the lidar FNN)"} if preset.hybrid_from_baseline else None,
            package=package,
        )
        hybrid = load_bundle(out / f"hybrid_{kind}" / "bundle", kind="hybrid")
        hybrids[kind] = hybrid
        controllers[f"hybrid FNN ({kind})"] = (hybrid.fnn, hybrid.source(DistanceEstimator(hybrid.cnn)))
        done()

    offline = {f"hybrid FNN ({kind})": offline_accuracy(trained.metrics) for kind, trained in cnns.items()}
    initialised = {
        label: ("the lidar FNN" if preset.hybrid_from_baseline and label != "lidar FNN" else None)
        for label in controllers
    }
    done = _stage(log, timings, "evaluate")
    evaluations = []
    figures: list[tuple[str, str]] = []
    for wname in (world, *UNSEEN):
        w = load_world(wname)
        first_runs = {}
        for label, (tsk, source) in controllers.items():
            cfg = EvalConfig(
                max_steps=preset.eval_steps, held_out=preset.held_out_starts, held_out_seed=seed + HELD_OUT_SEED_OFFSET
            )
            summary, roll = evaluate(tsk, w, source, cfg)
            summary["label"] = label
            summary["initialised_from"] = initialised.get(label)
            summary["identical_rules_to"] = [o for o, (t, _) in controllers.items() if o != label and t == tsk]
            if label in offline:
                summary["offline"] = offline[label]
            slug = label.replace(" ", "_").replace("(", "").replace(")", "")
            write_evaluation(summary, roll, w, out / "eval" / slug / wname, label)
            evaluations.append(summary)
            assert roll.poses is not None
            first_runs[label] = roll.poses[: int(roll.steps[0, 0]) + 1, 0]
        png = out / "eval" / f"compare_{wname}.png"
        trajectory_figure(w, first_runs, png, title=f"three controllers in '{wname}' (first start pose)")
        figures.append((str(png), f"lidar baseline vs hybrid controllers in '{wname}' (the paper's Figs. 4 and 6)"))
    write_json_atomic(out / "eval" / "table.json", evaluations)
    (out / "eval" / "table.md").write_text(evaluation_markdown(evaluations) + "\n" + on_policy_markdown(evaluations))
    done()

    done = _stage(log, timings, "generalisation (Fig. 5)")
    unseen_world = load_world(UNSEEN[1])
    curves: dict[str, list[float]] = {}
    budgets: dict[str, str] = {}
    for label, (tsk, source) in [
        ("lidar FNN", controllers["lidar FNN"]),
        ("hybrid FNN (multitask)", controllers["hybrid FNN (multitask)"]),
    ]:
        folder = out / "generalisation" / label.replace(" ", "_").replace("(", "").replace(")", "")
        train_fnn(
            unseen_world,
            folder,
            config=preset.unseen.config(seed),
            source=source,
            seed=seed,
            initial=tsk,
            metadata={"initialised_from": f"{label} trained in '{world}'"},
        )
        history = json.loads((folder / "history.json").read_text())
        curves[f"{label} in '{unseen_world.name}'"] = history["s_metric"]
        budgets[f"{label} in '{unseen_world.name}'"] = history["budget"]
    write_json_atomic(out / "generalisation" / "s_metric.json", curves)
    done()

    done = _stage(log, timings, "explain")
    from xfuzzy.explain_report import explain as explain_run

    report = explain_run(
        out,
        out / "report",
        world=world,
        n_images=preset.explain_images,
        stride=preset.occlusion_stride,
        timeline_steps=preset.timeline_steps,
        seed=seed,
        extra_history=curves,
        extra_budgets=budgets,
        comparison_figures=figures,
    )
    done()
    summary = {
        "preset": preset.name,
        "seed": seed,
        "timings_s": timings,
        "total_s": round(sum(timings.values()), 1),
        "report": str(report),
        "evaluation": evaluations,
    }
    write_json_atomic(out / "summary.json", summary)
    return summary


def evaluation_markdown(evaluations: list[dict[str, Any]]) -> str:
    """The evaluation table as Markdown (survival of the held-out starts in brackets; notes say which
    controllers were seeded from another one and which share identical rule bases)."""
    lines = [
        "| controller | world | survived (held out) | collisions | lost wall | mean steps | wall distance (m) "
        "| along wall (m) | laps | coverage 0.1 / 0.5 | rules used | swings (max) | mean abs change (max, rad/s) "
        "| notes |",
        "| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |",
    ]
    for m in evaluations:
        mean = m["mean"]
        i = m.get("interpretability") or {}
        cov = i.get("coverage", {})
        held = m.get("held_out_starts", 0)
        held_text = f" ({m.get('survived_held_out', 0)}/{held})" if held else ""
        notes = []
        if m.get("initialised_from"):
            notes.append(f"seeded from {m['initialised_from']}")
        if m.get("identical_rules_to"):
            notes.append("identical rule base to " + ", ".join(m["identical_rules_to"]))
        lines.append(
            f"| {m.get('label', m['inputs'])} | {m['world']} | {m['survived']}/{m['starts']}{held_text} | "
            f"{m['collisions']} | {m['lost_wall']} | {mean['steps']:.0f} | {mean['wall_distance_mean']:.2f} +- "
            f"{mean['wall_distance_std']:.2f} | {mean['distance_along_wall']:.1f} | {mean['laps']:+.2f} | "
            f"{cov.get('0.1', float('nan')):.2f} / {cov.get('0.5', float('nan')):.2f} | {i.get('rules_used', '-')} | "
            f"{i.get('swing_rate_max', float('nan')):.1%} | {i.get('mean_abs_change_max', float('nan')):.3f} | "
            f"{'; '.join(notes) or '-'} |"
        )
    return "\n".join(lines) + "\n"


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


def on_policy_markdown(evaluations: list[dict[str, Any]]) -> str:
    """The CNN on the frames its own controller produced, per world and sector, beside its test split."""
    lines = [
        "| controller | world | steps | in/out agreement S1..S4 | in-range MAE S1..S4 (m) | "
        "test split: agreement / MAE (m) |",
        "| --- | --- | --- | --- | --- | --- |",
    ]
    for m in evaluations:
        p = m.get("on_policy")
        if not p:
            continue
        off = m.get("offline") or {}

        def nums(values: list[float | None], fmt: str) -> str:
            return " / ".join("-" if v is None else format(v, fmt) for v in values)

        ref = f"{nums(off['agreement'], '.3f')}; {nums(off['in_range_mae'], '.3f')}" if off else "-"
        lines.append(
            f"| {m.get('label', m['inputs'])} | {m['world']} | {p['steps']} | {nums(p['agreement'], '.3f')} | "
            f"{nums(p['in_range_mae'], '.3f')} | {ref} |"
        )
    return "\n".join(lines) + "\n"


def preset_by_name(name: str, **overrides: Any) -> Preset:
    """A preset by name, with some fields replaced."""
    if name not in PRESETS:
        raise ValueError(f"--preset: expected one of {sorted(PRESETS)}, got {name!r}")
    return replace(PRESETS[name], **overrides) if overrides else PRESETS[name]
