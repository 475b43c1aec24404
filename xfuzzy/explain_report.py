"""``xfuzzy explain``: explain saved models (a controller bundle or a whole run folder) as an HTML report.

From a run folder (``xfuzzy demo``, its names in :class:`xfuzzy.runlayout.RunLayout`) the report covers
the hybrid multi-task controller, both CNNs, the lidar baseline's and the hybrid's training histories
and every evaluation; from a single bundle it covers that controller. Either way the images explained
are camera frames along the controller's own evaluation run in the chosen world.

Three steps: :func:`load_target` turns the folder into models and run data (a thin loader), the
``*_data`` functions compute explanation data (saliency maps, their faithfulness, the chain's maps),
and :mod:`reports` presents them (:func:`xfuzzy.report.build_report` gathers the page).
"""

from __future__ import annotations

import json
import tempfile
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import torch

from reports.vision import chain_figures, cnn_section, saliency_sections, truth_section
from sim2d import Camera, SimConfig, World, load_world
from xfuzzy.bundle import load_bundle, read_model_json
from xfuzzy.control.evaluate import EvalConfig, evaluate
from xfuzzy.control.rollout import RolloutConfig
from xfuzzy.explain.attribution import (
    DEFAULT_METHODS,
    METHODS,
    CNNAttribution,
    channels_last_copy,
    model_heads,
    parse_methods,
)
from xfuzzy.explain.chain import ChainGradient, ChainOcclusion
from xfuzzy.explain.faithfulness import evaluate_faithfulness
from xfuzzy.explain.load import LoadedController, controller_tsk, load_controller
from xfuzzy.explain.saliency import CNNOcclusion, CNNSmoothGrad, sky_rows_from_camera
from xfuzzy.explain.timeline import chain_saliency
from xfuzzy.explain.trust import TRUTH_FRAMES, truth_data
from xfuzzy.fuzzy.tsk import LEFT_SECTORS, TSK
from xfuzzy.report import ReportInputs, build_report, rules_data
from xfuzzy.runlayout import CONTROLLER_STAGES, RunLayout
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
    simplified: dict[str, Any] | None = None  # the other rule base of a simplified pair (report.simplified_block)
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
    """Load the controller of a bundle (or of a run folder, with the run's own data)."""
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


def cnn_metrics(cnn_folders: dict[str, Path]) -> dict[str, tuple[dict[str, Any], Path | None]]:
    """The test metrics (metrics.json) and learning curve of each CNN bundle that has them."""
    out = {}
    for name, folder in cnn_folders.items():
        if (folder / "metrics.json").exists():
            curve = folder / "learning_curve.png"
            out[name] = (json.loads((folder / "metrics.json").read_text()), curve if curve.exists() else None)
    return out


def _explained_maps(
    name: str,
    net: DistanceCNN,
    images: np.ndarray,
    sky: np.ndarray,
    stride: int,
    seed: int,
    methods: Sequence[str] = DEFAULT_METHODS,
) -> list:
    """(method, head, maps, explainer) of every map the report shows for one CNN, in the order of ``methods``.

    The paper's two keep the paper's figures: occlusion of every head (Figs. 7-8) and SmoothGrad of the
    classification head (Fig. 9; the regression head for a regression-only network). Every other method
    explains every head the network has. Every explainer (and the faithfulness checks after it) runs on
    a channels-last copy of the network: the same maps to float rounding, faster convolutions on a CPU.
    """
    net = channels_last_copy(net)
    out: list = []
    for method in methods:
        if method == "occlusion":  # every head from one pass over the patches (the incremental engine)
            occ = CNNOcclusion(net, sky_rows=sky)
            heads = occ.attribute_all(images, stride=stride)
            out += [("occlusion", h, heads[h], occ) for h in model_heads(net)]
        elif method == "smoothgrad":
            sg = CNNSmoothGrad(net, sky_rows=sky)
            head = "classification" if net.cfg.multitask else "regression"
            out.append(("smoothgrad", head, sg.attribute(images, head=head, seed=seed), sg))
        else:
            attr = CNNAttribution(net, sky_rows=sky)
            out += [(method, h, attr.attribute(images, method, head=h, seed=seed), attr) for h in model_heads(net)]
    return out


def saliency_data(
    nets: dict[str, DistanceCNN],
    images: np.ndarray,
    sky: np.ndarray,
    stride: int,
    seed: int,
    methods: Sequence[str] = DEFAULT_METHODS,
) -> list[dict[str, Any]]:
    """Saliency maps (the paper's Figs. 7-9, and those of the other chosen methods) of every CNN and
    their measured faithfulness, as data."""
    explained = []
    for name, net in nets.items():
        for method, head, maps, explainer in _explained_maps(name, net, images, sky, stride, seed, methods):
            outputs = [o for o in maps.outputs if o != "mean"]
            # sensitivity_max re-runs the explanation per noisy sample: cheap for SmoothGrad, a whole
            # occlusion sweep per sample otherwise (left out there to keep explain under a minute)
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
            explained.append(
                {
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
            )
    return explained


def chain_data(net: DistanceCNN, tsk: TSK, images: np.ndarray, sky: np.ndarray, stride: int) -> dict[str, Any]:
    """The steering command attributed to the pixels through CNN -> eq. 9 -> TSK: occlusion and gradient."""
    occ = ChainOcclusion(net, tsk, sky_rows=sky).attribute(images, stride=stride)
    grad = ChainGradient(net, tsk, sky_rows=sky).attribute(images)
    return {
        "occlusion": occ.saliency.maps,  # (N, 1, H, W)
        "gradient": grad.saliency.maps,  # (N, 1, H, W)
        "flows": grad.trace.gradient_flows,  # (N, 4) which sectors eq. 9 left in range
    }


def _cnn_sections(
    loaded: ExplainTarget,
    res: Any,
    camera: Camera,
    n_images: int,
    stride: int,
    seed: int,
    tmp: Path,
    methods: Sequence[str] = DEFAULT_METHODS,
    truth_frames: int = TRUTH_FRAMES,
) -> tuple[dict[str, Any] | None, dict[str, Any] | None, dict[str, Any]]:
    """The saliency and faithfulness sections (None without a CNN) and their assets.

    With ``truth_frames`` > 0 the saliency section carries the ground-truth check of the chosen methods
    (:func:`xfuzzy.explain.trust.truth_data`) on that many frames spread along the same run.
    """
    assets: dict[str, Any] = {}
    if not loaded.nets:
        return None, None, assets
    steps = int(res.steps[0, 0])
    picks = np.linspace(0, max(steps - 1, 0), n_images).astype(int)
    images = camera.render(res.poses[picks, 0])
    sky = sky_rows_from_camera(camera)
    explained = saliency_data(loaded.nets, images, sky, stride, seed, methods)
    saliency, faith = saliency_sections(explained, images, int(sky.sum()), stride, assets, tmp)
    if truth_frames > 0:
        at = np.unique(np.linspace(0, max(steps - 1, 0), truth_frames).astype(int))
        poses = res.poses[at, 0]
        truth = truth_data(loaded.nets, camera.render(poses), poses, camera.world, camera.cfg, sky, methods, seed=seed)
        saliency["truth"] = truth_section(truth, int(sky.sum()), assets, tmp)
    if loaded.loaded.hybrid is not None:
        chain = chain_data(loaded.loaded.hybrid.cnn, loaded.loaded.controller, images, sky, stride)
        saliency["figures"] += chain_figures(
            images, chain["occlusion"], chain["gradient"], chain["flows"], LEFT_SECTORS, int(sky.sum()), assets, tmp
        )
    return saliency, faith, assets


def _chain_overlays(net: DistanceCNN, tsk: TSK, camera: Camera, stride: int) -> Any:
    sky = sky_rows_from_camera(camera)

    def overlays(frames: np.ndarray) -> np.ndarray:
        return np.abs(chain_saliency(net, tsk, frames, method="occlusion", stride=stride, sky_rows=sky)[0])

    return overlays


def explain(
    target: str | Path,
    out: str | Path,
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
) -> Path:
    """Build the report for a controller bundle or a run folder; return the path of index.html.

    ``methods``: the saliency methods (names of :data:`xfuzzy.explain.attribution.METHODS`, default the
    paper's occlusion and SmoothGrad); ``truth_frames``: frames of the ground-truth check of those
    methods (0 leaves it out).

    Torch's global generator is seeded with ``seed`` inside :func:`torch.random.fork_rng` (for captum's
    internal draws, if any; SmoothGrad forks its own), so the caller's random state is left as it was.
    """
    chosen = parse_methods(methods)
    if truth_frames < 0:
        raise ValueError(f"truth_frames: expected 0 or more frames, got {truth_frames}")
    with torch.random.fork_rng(devices=[]), tempfile.TemporaryDirectory() as tmpdir:
        torch.manual_seed(seed)
        explained = load_target(target)
        explained.history.update(extra_history or {})
        explained.budgets.update(extra_budgets or {})
        loaded = explained.loaded
        w: World = load_world(world or loaded.trained_world)
        sim = loaded.sim  # a hybrid renders its own camera's frames
        camera = Camera(w, sim.camera)
        run_metrics, res = evaluate(loaded.controller, w, loaded.source, EvalConfig(rollout=RolloutConfig(sim=sim)))
        assert res.poses is not None
        decisions, where = _decisions(loaded, w, res, list(loaded.trained_worlds), sim)
        saliency, faith, assets = _cnn_sections(
            explained, res, camera, n_images, stride, seed, Path(tmpdir), chosen, truth_frames
        )
        cnn = cnn_section(cnn_metrics(explained.cnn_folders), LEFT_SECTORS, assets)
        hybrid = loaded.hybrid
        inp = ReportInputs(
            title="xfuzzy explanation report",
            controller=loaded.controller,
            source=loaded.source,
            world=w,
            sim=sim,
            label=loaded.label,
            history=explained.history,
            history_budgets=explained.budgets,
            evaluations=explained.evaluations,
            evaluation_figures=list(comparison_figures or []) or explained.comparison_figures,
            cnn_section=cnn,
            saliency_section=saliency,
            faithfulness_section=faith,
            chain=None if hybrid is None else _chain_overlays(hybrid.cnn, loaded.controller, camera, stride),
            timeline_steps=timeline_steps,
            cnn_assets=assets,
            run=(run_metrics, res),
            decisions=decisions,
            decisions_where=where,
            eval_label=explained.eval_label,
            generations=_generations(loaded.folder),
            simplified=None
            if explained.simplified is None
            else {**explained.simplified, "rules": rules_data(explained.simplified["tsk"])},
        )
        return build_report(inp, out)


def _generations(bundle: Path) -> dict[str, Any] | None:
    """The "generations" record of the training.json beside a controller bundle, if there is one."""
    path = bundle.parent / "training.json"
    if not path.is_file():
        return None
    record = json.loads(path.read_text()).get("generations")
    return record if isinstance(record, dict) else None


def _decisions(loaded: LoadedController, world: World, res: Any, trained: list[str], sim: SimConfig) -> tuple[Any, str]:
    """The decisions whose owners the report names: every step from the world file's starts in each
    training world (the explained world's run reused), else in the explained world alone."""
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
