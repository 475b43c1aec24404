"""``xfuzzy explain``: a saved controller bundle or a whole run folder explained, as data and as a report.

From a run folder (``xfuzzy demo``, its names in :class:`xfuzzy.pipeline.RunLayout`) the explanation
covers the hybrid multi-task controller, both CNNs, the lidar baseline's and the hybrid's training
histories and every evaluation; from a single bundle it covers that controller. Either way the images
explained are camera frames along the controller's own evaluation run in the chosen world.

Three steps: :func:`load_target` turns the folder into models and run data (the controller through
:func:`xfuzzy.explain.load.load_controller`, as every command loads it), :func:`explanation` computes
the explanation data (:mod:`xfuzzy.explain.report_data`: plain dicts and arrays), and :func:`explain`
has :mod:`reports` present them (:func:`reports.page.write_page`), written atomically.
"""

from __future__ import annotations

import json
from collections.abc import Iterable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import torch

from reports.page import write_page
from sim2d import Camera, SimConfig, World, load_world
from xfuzzy.bundle import load_bundle, read_model_json
from xfuzzy.control.evaluate import EvalConfig, evaluate
from xfuzzy.control.rollout import RolloutConfig
from xfuzzy.explain.attribution import DEFAULT_METHODS, parse_methods
from xfuzzy.explain.load import LoadedController, controller_tsk, load_controller
from xfuzzy.explain.report_data import ReportInputs, cnn_data, controller_data
from xfuzzy.explain.saliency import sky_rows_from_camera
from xfuzzy.explain.timeline import chain_saliency
from xfuzzy.explain.trust import TRUTH_FRAMES
from xfuzzy.fsio import atomic_folder
from xfuzzy.fuzzy.tsk import TSK
from xfuzzy.pipeline.layout import CONTROLLER_STAGES, RunLayout
from xfuzzy.vision.models import DistanceCNN


@dataclass
class ExplainTarget:
    """What a bundle or a run folder holds for the report: the controller and the run's own data."""

    loaded: LoadedController  # the controller, as every command loads it
    nets: dict[str, DistanceCNN] = field(default_factory=dict)  # CNNs to explain, by kind
    cnn_folders: dict[str, Path] = field(default_factory=dict)  # their bundles (with metrics.json)
    history: dict[str, list[float]] = field(default_factory=dict)
    budgets: dict[str, str] = field(default_factory=dict)
    evaluations: list[dict[str, Any]] = field(default_factory=list)
    comparison_figures: list[tuple[str, str]] = field(default_factory=list)
    generated: dict[str, Any] = field(default_factory=dict)  # label -> its row in the generated worlds
    simplified: dict[str, Any] | None = None  # the other rule base of a simplified pair (tsk, record, names)
    eval_label: str | None = None  # the controller's label in the run's evaluation table


def _simplification(fnn_folder: Path) -> dict[str, Any] | None:
    """The simplification record in a (simplified) controller's model.json, if any."""
    meta = read_model_json(fnn_folder).get("metadata")
    record = meta.get("simplification") if isinstance(meta, dict) else None
    return record if isinstance(record, dict) else None


def _explained_of_pair(full: Path) -> tuple[Path, dict[str, Any] | None]:
    """The bundle to explain of a stage's full bundle and its ``simplified/`` sibling (if the demo wrote
    one): the simplified one where it drives as well, else the full one; and the other's data."""
    simplified = full.parent / "simplified"
    if not (simplified / "model.json").exists():
        return full, None
    fnn = simplified / "fnn" if (simplified / "fnn" / "model.json").exists() else simplified
    record = _simplification(fnn)
    if record is None:
        return full, None
    explained, other = (simplified, full) if record.get("drives_as_well") else (full, simplified)
    other_tsk = controller_tsk(other, read_model_json(other)["kind"])
    names = ("simplified", "full") if explained == simplified else ("full", "simplified")
    return explained, {"tsk": other_tsk, "record": record, "explained": names[0], "other": names[1]}


def _read_run(run: RunLayout, target: ExplainTarget) -> None:
    """Add a run folder's CNNs, training histories, evaluation table and comparison figures."""
    target.cnn_folders.update(run.cnn_bundles())
    for stage, label in CONTROLLER_STAGES:
        h = run.stage(stage).history
        if h.exists():
            data = json.loads(h.read_text())
            target.history[f"{label} (training world)"] = data["s_metric"]
            target.budgets[f"{label} (training world)"] = str(data.get("budget", "budget not recorded"))
    if run.eval_table.exists():
        target.evaluations = json.loads(run.eval_table.read_text())
    if run.eval_generated.exists():
        target.generated = json.loads(run.eval_generated.read_text())
    target.comparison_figures = [
        (str(p), f"controllers compared in '{p.stem.removeprefix('compare_')}'") for p in run.comparison_figures()
    ]


def _controller(bundle: Path) -> ExplainTarget:
    """The controller of a bundle (:func:`xfuzzy.explain.load.load_controller`) and a hybrid's CNN."""
    loaded = load_controller(bundle)
    target = ExplainTarget(loaded)
    if loaded.hybrid is not None:
        name = "multitask" if loaded.hybrid.cnn.cfg.multitask else "regression"
        target.nets[name] = loaded.hybrid.cnn
        target.cnn_folders[name] = loaded.folder / "cnn"
    return target


def load_target(target: str | Path) -> ExplainTarget:
    """Load the controller of a bundle (or of a run folder, with the run's own data).

    Args:
        target: a run folder (``xfuzzy demo``), a controller bundle, or a training folder holding ``bundle/``.

    Returns:
        The controller, the CNNs to explain and what the run folder adds.
    """
    target = Path(target)
    run = RunLayout(target)
    simplified: dict[str, Any] | None = None
    if run.is_run():
        full = run.controller_bundle()
        if full is None:
            raise ValueError(f"{target}: no controller bundle in hybrid_multitask/, hybrid_regression/ or baseline/")
        bundle, simplified = _explained_of_pair(full)
    else:
        bundle = target if (target / "model.json").exists() else target / "bundle"
        if not (bundle / "model.json").exists():
            raise ValueError(f"{target}: neither a run folder (config.json) nor a bundle (model.json)")
    explained = _controller(bundle)
    if run.is_run():
        explained.simplified = simplified
        stage = bundle.parent.name
        base = "lidar FNN" if stage == "baseline" else f"hybrid FNN ({stage.removeprefix('hybrid_')})"
        explained.eval_label = base + (", simplified" if bundle.name == "simplified" else "")
        own, explained.cnn_folders = explained.cnn_folders, {}
        _read_run(run, explained)
        for name, folder in own.items():  # the run's CNN bundle (with its metrics) wins over the hybrid's copy
            explained.cnn_folders.setdefault(name, folder)
    for name, folder in explained.cnn_folders.items():
        if name not in explained.nets:
            explained.nets[name] = load_bundle(folder, kind="cnn")
    return explained


def _chain_overlays(net: DistanceCNN, tsk: TSK, camera: Camera, stride: int) -> Any:
    sky = sky_rows_from_camera(camera)

    def overlays(frames: np.ndarray) -> np.ndarray:
        return np.abs(chain_saliency(net, tsk, frames, method="occlusion", stride=stride, sky_rows=sky)[0])

    return overlays


def explanation(
    target: str | Path,
    *,
    world: str | None = None,
    n_images: int = 5,
    stride: int = 4,
    timeline_steps: int = 50,
    seed: int = 0,
    extra_history: dict[str, list[float]] | None = None,
    extra_budgets: dict[str, str] | None = None,
    comparison_figures: list[tuple[str, str]] | None = None,
    methods: str | Iterable[str] = DEFAULT_METHODS,
    truth_frames: int = TRUTH_FRAMES,
) -> dict[str, Any]:
    """Explain a controller bundle or a run folder; return the explanation as plain data.

    Torch's global generator is seeded with ``seed`` inside :func:`torch.random.fork_rng` (for captum's
    internal draws, if any; SmoothGrad forks its own), so the caller's random state is left as it was.

    Args:
        target: a run folder, a controller bundle, or a training folder holding ``bundle/``.
        world: the world explained (default: the first one the controller was trained in).
        n_images: camera frames whose saliency maps are shown.
        stride: occlusion stride.
        timeline_steps: steps of the decision timeline.
        seed: seed of every random draw.
        extra_history: more s-metric curves to show, name -> values per generation.
        extra_budgets: what each of those curves was measured on, name -> text.
        comparison_figures: (png path, caption) of the evaluation (default: the run folder's own).
        methods: the saliency methods (names of :data:`xfuzzy.explain.attribution.METHODS`, default the
            paper's occlusion and SmoothGrad).
        truth_frames: frames of the ground-truth check of those methods (0 leaves it out).

    Returns:
        :func:`xfuzzy.explain.report_data.controller_data`'s dict, its ``cnn`` part from
        :func:`xfuzzy.explain.report_data.cnn_data`.
    """
    chosen = parse_methods(methods)
    if truth_frames < 0:
        raise ValueError(f"truth_frames: expected 0 or more frames, got {truth_frames}")
    with torch.random.fork_rng(devices=[]):
        torch.manual_seed(seed)
        explained = load_target(target)
        explained.history.update(extra_history or {})
        explained.budgets.update(extra_budgets or {})
        if comparison_figures:
            explained.comparison_figures = list(comparison_figures)
        w: World = load_world(world or explained.loaded.trained_world)
        cnn = {"n_images": n_images, "stride": stride, "seed": seed, "methods": chosen, "truth_frames": truth_frames}
        return controller_data(_report_inputs(explained, w, timeline_steps, cnn))


def _report_inputs(explained: ExplainTarget, w: World, timeline_steps: int, cnn: dict[str, Any]) -> ReportInputs:
    """Evaluate the controller in ``w`` and gather what its report shows (``cnn``: :func:`cnn_data`'s options)."""
    loaded = explained.loaded
    sim = loaded.sim  # a hybrid renders its own camera's frames
    camera = Camera(w, sim.camera)
    run_metrics, res = evaluate(loaded.controller, w, loaded.source, EvalConfig(rollout=RolloutConfig(sim=sim)))
    assert res.poses is not None
    decisions, where = _decisions(loaded, w, res, sim)
    hybrid = loaded.hybrid
    chain = None if hybrid is None else (hybrid.cnn, loaded.controller)
    return ReportInputs(
        title="xfuzzy explanation report",
        controller=loaded.controller,
        source=loaded.source,
        world=w,
        sim=sim,
        label=loaded.label,
        history=explained.history,
        history_budgets=explained.budgets,
        evaluations=explained.evaluations,
        evaluation_figures=explained.comparison_figures,
        generated=explained.generated,
        cnn=cnn_data(explained.nets, explained.cnn_folders, res, camera, hybrid=chain, **cnn),
        chain=None if chain is None else _chain_overlays(*chain, camera, cnn["stride"]),
        timeline_steps=timeline_steps,
        run=(run_metrics, res),
        decisions=decisions,
        decisions_where=where,
        eval_label=explained.eval_label,
        generations=_generations(loaded.folder),
        simplified=explained.simplified,
        net=None if hybrid is None else hybrid.cnn,
    )


def explain(target: str | Path, out: str | Path, **options: Any) -> Path:
    """Explain a controller bundle or a run folder as an HTML report; return the path of index.html.

    Args:
        target: as :func:`explanation` takes it.
        out: the report folder (replaced as a whole, atomically).
        **options: :func:`explanation`'s keyword arguments.

    Returns:
        ``out/index.html``.
    """
    return write_explanation(explanation(target, **options), out)


def build_report(inp: ReportInputs, out: str | Path) -> Path:
    """The report of one controller given as models (not saved folders); return the path of index.html.

    Args:
        inp: the controller, its world and source, and what else the page shows.
        out: the report folder (replaced as a whole, atomically).

    Returns:
        ``out/index.html``.
    """
    return write_explanation(controller_data(inp), out)


def write_explanation(data: dict[str, Any], out: str | Path) -> Path:
    """Have :mod:`reports` render explanation data into ``out`` (a temporary sibling swapped into place)."""
    with atomic_folder(out) as folder:
        write_page(data, folder)
    return Path(out) / "index.html"


def _generations(bundle: Path) -> dict[str, Any] | None:
    """The "generations" record of the training.json beside a controller bundle, if there is one."""
    path = bundle.parent / "training.json"
    if not path.is_file():
        return None
    record = json.loads(path.read_text()).get("generations")
    return record if isinstance(record, dict) else None


def _decisions(loaded: LoadedController, world: World, res: Any, sim: SimConfig) -> tuple[Any, str]:
    """The decisions whose owners the report names: every step from the world file's starts in each
    training world (the explained world's run reused), else in the explained world alone."""
    trained = list(loaded.trained_worlds)
    names = trained if world.name in trained else [world.name]
    parts = []
    for name in names:
        roll = (
            res
            if name == world.name
            else evaluate(
                loaded.controller, load_world(name), loaded.source, EvalConfig(rollout=RolloutConfig(sim=sim))
            )[1]
        )
        assert roll.inputs is not None
        parts += [roll.inputs[: int(roll.steps[0, k]), k] for k in range(roll.steps.shape[1])]
    where = "every step from the world file's starts in " + " and ".join(f"'{n}'" for n in names)
    return np.concatenate(parts) if parts else None, where
