"""``xfuzzy explain``: explain saved models (a controller bundle or a whole run folder) as an HTML report.

From a run folder (``xfuzzy demo``) the report covers the hybrid multi-task controller, both CNNs,
the lidar baseline's and the hybrid's training histories and every evaluation; from a single
bundle it covers that controller. Either way the images explained are camera frames along the
controller's own evaluation run in the chosen world.
"""

from __future__ import annotations

import json
import tempfile
from pathlib import Path
from typing import Any

import numpy as np
import torch

from reports.figures import curves_figure, saliency_grid
from sim2d import Camera, CameraConfig, World, load_world
from xfuzzy.bundle import load_bundle, read_model_json
from xfuzzy.control.evaluate import EvalConfig, evaluate
from xfuzzy.control.hybrid import HybridController
from xfuzzy.control.rollout import LidarInput
from xfuzzy.explain.chain import ChainGradient, ChainOcclusion
from xfuzzy.explain.faithfulness import evaluate_faithfulness
from xfuzzy.explain.saliency import CNNOcclusion, CNNSmoothGrad, sky_rows_from_camera
from xfuzzy.report import ReportInputs, build_report
from xfuzzy.vision.inference import DistanceEstimator
from xfuzzy.vision.models import DistanceCNN

SECTORS = ("S1", "S2", "S3", "S4")


def _metrics_rows(metrics: dict[str, Any]) -> list[dict[str, Any]]:
    t = metrics["test"]

    def row(name: str, key: str, fmt: str, mean_key: str | None = None) -> dict[str, Any] | None:
        values = t.get(key)
        if not values:
            return None
        cells = [("-" if values.get(s) is None else format(values[s], fmt)) for s in SECTORS]
        mean = t.get(mean_key) if mean_key else None
        cells.append("-" if mean is None else format(mean, fmt))
        return {"name": name, "values": cells}

    rows = [
        row("in-range label accuracy", "label_accuracy", ".4f", "label_accuracy_mean"),
        row("in-range MAE, regression head (m)", "mae_in_range", ".3f", "mae_in_range_mean"),
        row("eq. 9 MAE where both in range (m)", "eq9_mae_both_in_range", ".3f"),
    ]
    return [r for r in rows if r is not None]


def cnn_section(cnn_folders: dict[str, Path], assets: dict[str, Any]) -> dict[str, Any] | None:
    """Test-split metrics and learning curves of the CNN bundles that have a metrics.json."""
    models = []
    for name, folder in cnn_folders.items():
        mfile = folder / "metrics.json"
        if not mfile.exists():
            continue
        metrics = json.loads(mfile.read_text())
        figures = []
        if (folder / "learning_curve.png").exists():
            assets[f"curve_{name}.png"] = folder / "learning_curve.png"
            figures.append({"file": f"curve_{name}.png", "caption": f"learning curve of the {name} CNN"})
        t = metrics.get("test", {})
        models.append(
            {
                "name": f"{name} CNN ({metrics.get('settings', {}).get('target', '')} target, "
                f"{metrics.get('epochs_run', '?')} epochs, test loss {t.get('loss', float('nan')):.4f})",
                "sectors": list(SECTORS),
                "rows": _metrics_rows(metrics),
                "figures": figures,
            }
        )
    if not models:
        return None
    return {
        "note": "Measured on the held-out test split of the data set (split by episode). The paper reports "
        "regression loss 0.2482, multi-task loss 0.3017 and multi-task label accuracy 0.9899.",
        "models": models,
    }


def saliency_and_faithfulness(
    nets: dict[str, DistanceCNN],
    images: np.ndarray,
    camera: Camera,
    stride: int,
    seed: int,
    assets: dict[str, Any],
    tmp: Path,
) -> tuple[dict[str, Any], dict[str, Any]]:
    """Saliency grids (the paper's Figs. 7-9) for every CNN, and their measured faithfulness."""
    sky = sky_rows_from_camera(camera)
    n_sky = int(sky.sum())
    figures, rows, curves = [], [], {}
    for name, net in nets.items():
        occ = CNNOcclusion(net, sky_rows=sky)
        heads = (
            occ.attribute_all(images, stride=stride)
            if net.cfg.multitask
            else {"regression": occ.attribute(images, head="regression", stride=stride, perturbations_per_eval=64)}
        )
        explained: list[tuple[str, str, Any, Any]] = [("occlusion", "regression", heads["regression"], occ)]
        grid = tmp / f"occ_reg_{name}.png"
        saliency_grid(
            images,
            heads["regression"].maps,
            list(heads["regression"].outputs),
            grid,
            n_sky,
            title=f"{name} CNN, occlusion (4x4 black patch, stride {stride}): squared change of each "
            "regression output (and their mean)",
        )
        assets[grid.name] = grid
        figures.append({"file": grid.name, "caption": f"{name}: regression occlusion (Fig. 7)"})
        if net.cfg.multitask:
            cls = heads["classification"]
            grid = tmp / f"occ_cls_{name}.png"
            saliency_grid(
                images,
                cls.maps,
                list(cls.outputs),
                grid,
                n_sky,
                cmap="viridis",
                title=f"{name} CNN, occlusion: in-range probability with the patch at each place",
            )
            assets[grid.name] = grid
            figures.append({"file": grid.name, "caption": f"{name}: classification occlusion (Fig. 8)"})
            sg = CNNSmoothGrad(net, sky_rows=sky)
            smooth = sg.attribute(images, head="classification", seed=seed)
            grid = tmp / f"sg_{name}.png"
            saliency_grid(
                images,
                smooth.maps,
                list(smooth.outputs),
                grid,
                n_sky,
                title=f"{name} CNN, SmoothGrad (10 samples, noise variance 0.125): gradient of the "
                "out-of-range probability",
            )
            assets[grid.name] = grid
            figures.append({"file": grid.name, "caption": f"{name}: SmoothGrad of the classification head (Fig. 9)"})
            explained += [("occlusion", "classification", cls, occ), ("smoothgrad", "classification", smooth, sg)]
        for method, head, maps, explainer in explained:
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
            summ = rep.summary()["mean"]
            rows.append(
                [
                    name,
                    method,
                    head,
                    f"{summ['deletion_auc_saliency']:.4f}",
                    f"{summ['deletion_auc_random']:.4f}",
                    f"{summ['deletion_faster_share']:.0%}",
                    f"{summ['infidelity_vs_uniform']:.3f}",
                ]
            )
            first = rep.deletion[outputs[0]]
            curves[f"{name} {method} {head} ({outputs[0]}), salient first"] = (
                first.fractions.tolist(),
                first.saliency.mean(axis=0).tolist(),
            )
            curves[f"{name} {method} {head} ({outputs[0]}), random order"] = (
                first.fractions.tolist(),
                first.random.mean(axis=0).tolist(),
            )
    curves_figure(
        curves,
        tmp / "deletion.png",
        "fraction of pixels deleted",
        "|output change|",
        "deletion curves (mean over the explained images)",
    )
    assets["deletion.png"] = tmp / "deletion.png"
    saliency = {
        "note": f"{len(images)} camera frames along the evaluation run. The top {n_sky} rows only ever show sky "
        "(camera geometry: no wall can reach them while the robot runs) and are excluded from every map "
        "(hatched), as in the paper.",
        "figures": figures,
    }
    faith = {
        "note": "Deletion: pixels are set to black in order of saliency (most salient first) or in random order, "
        "and the change of the explained output is integrated over the fraction deleted (AUC; larger = the map "
        "finds the pixels that matter). 'faster' is the share of images where the saliency order beats random. "
        "Infidelity (captum.metrics) relative to a uniform map: below 1 means the map explains better than "
        "spreading importance evenly (16 black-square perturbations per image). sensitivity_max (captum.metrics, 3 "
        "samples, radius 0.02): how much the map changes under tiny input noise (smaller = more stable); computed "
        "for SmoothGrad only (for occlusion it would re-run the whole sweep per sample).",
        "header": [
            "CNN",
            "method",
            "head",
            "deletion AUC (salient first)",
            "deletion AUC (random)",
            "faster",
            "infidelity vs uniform",
        ],
        "rows": rows,
        "figures": [{"file": "deletion.png", "caption": "deletion curves of the first output of each map"}],
    }
    return saliency, faith


def chain_figures(
    net: DistanceCNN, tsk: Any, images: np.ndarray, camera: Camera, stride: int, assets: dict[str, Any], tmp: Path
) -> list[dict[str, str]]:
    """The steering command attributed to the pixels through CNN -> eq. 9 -> TSK: occlusion and gradient."""
    sky = sky_rows_from_camera(camera)
    occ = ChainOcclusion(net, tsk, sky_rows=sky).attribute(images, stride=stride)
    grad = ChainGradient(net, tsk, sky_rows=sky).attribute(images)
    flows = grad.trace.gradient_flows  # (N, 4) which sectors eq. 9 left in range
    maps = np.concatenate([occ.saliency.maps, grad.saliency.maps], axis=1)
    rows = []
    for i in range(len(images)):
        kept = ",".join(f"S{k + 1}" for k in range(4) if flows[i, k])
        rows.append(f"grad via {kept}" if kept else "no gradient (all out)")
    path = tmp / "chain.png"
    saliency_grid(
        images,
        maps,
        ["occlusion of steer", "d steer / d pixel"],
        path,
        int(sky.sum()),
        title="why it turned (red: pushes left)",
        row_titles=rows,
        cmap="coolwarm",
        symmetric=True,
    )
    assets[path.name] = path
    return [
        {
            "file": path.name,
            "caption": "the steering command through CNN, eq. 9 and the rules: occlusion (steer(original) - "
            "steer(patched), rad/s) "
            "and the signed gradient of steer. The gradient flows only through the sectors eq. 9 kept in range "
            "(named per row); a sector read as out of range (the sentinel 10) passes none.",
        }
    ]


def _chain_overlays(net: DistanceCNN, tsk: Any, camera: Camera, stride: int) -> Any:
    occ = ChainOcclusion(net, tsk, sky_rows=sky_rows_from_camera(camera))

    def overlays(frames: np.ndarray) -> np.ndarray:
        maps = occ.attribute(frames, stride=stride).saliency.maps[:, 0]
        return np.abs(maps)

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
) -> Path:
    """Build the report for a controller bundle or a run folder; return the path of index.html."""
    torch.manual_seed(seed)  # captum's internal draws, if any, start from the seed (SmoothGrad forks its own)
    target = Path(target)
    run = target if (target / "config.json").exists() and not (target / "model.json").exists() else None
    cnn_folders: dict[str, Path] = {}
    history: dict[str, list[float]] = {}
    budgets: dict[str, str] = {}
    evaluations: list[dict[str, Any]] = []
    if run is not None:
        bundle = next(
            (
                run / d / "bundle"
                for d in ("hybrid_multitask", "hybrid_regression", "baseline")
                if (run / d / "bundle" / "model.json").exists()
            ),
            None,
        )
        if bundle is None:
            raise ValueError(f"{run}: no controller bundle in hybrid_multitask/, hybrid_regression/ or baseline/")
        for kind in ("multitask", "regression"):
            if (run / f"cnn_{kind}" / "model.json").exists():
                cnn_folders[kind] = run / f"cnn_{kind}"
        for stage, label in (
            ("baseline", "lidar FNN"),
            ("hybrid_multitask", "hybrid multitask"),
            ("hybrid_regression", "hybrid regression"),
        ):
            h = run / stage / "history.json"
            if h.exists():
                data = json.loads(h.read_text())
                history[f"{label} (training world)"] = data["s_metric"]
                budgets[f"{label} (training world)"] = str(data.get("budget", "budget not recorded"))
        table = run / "eval" / "table.json"
        if table.exists():
            evaluations = json.loads(table.read_text())
    else:
        bundle = target if (target / "model.json").exists() else target / "bundle"
        if not (bundle / "model.json").exists():
            raise ValueError(f"{target}: neither a run folder (config.json) nor a bundle (model.json)")
    history.update(extra_history or {})
    budgets.update(extra_budgets or {})
    kind = read_model_json(bundle)["kind"]
    if kind == "hybrid":
        hybrid: HybridController = load_bundle(bundle, kind="hybrid")
        controller, camera_cfg = hybrid.fnn, hybrid.camera
        source: Any = hybrid.source(DistanceEstimator(hybrid.cnn))
        nets = {"multitask" if hybrid.cnn.cfg.multitask else "regression": hybrid.cnn}
        cnn_folders.setdefault(next(iter(nets)), bundle / "cnn")
        label = f"hybrid FNN ({source.name})"
    elif kind == "tsk":
        controller, camera_cfg, source, nets, label = (
            load_bundle(bundle, kind="tsk"),
            CameraConfig(),
            LidarInput(),
            {},
            "lidar FNN",
        )
    else:
        raise ValueError(f"{bundle}: a '{kind}' bundle is not a controller")
    for name, folder in cnn_folders.items():
        if name not in nets:
            nets[name] = load_bundle(folder, kind="cnn")
    w: World = (
        load_world(world)
        if world
        else load_world(_trained_in(json.loads((bundle / "model.json").read_text()).get("metadata", {})))
    )
    camera = Camera(w, camera_cfg)
    assets: dict[str, Any] = {}
    with tempfile.TemporaryDirectory() as tmpdir:
        tmp = Path(tmpdir)
        saliency = faith = None
        run_metrics, res = evaluate(controller, w, source, EvalConfig())
        assert res.poses is not None
        if nets:
            steps = int(res.steps[0, 0])
            picks = np.linspace(0, max(steps - 1, 0), n_images).astype(int)
            images = camera.render(res.poses[picks, 0])
            saliency, faith = saliency_and_faithfulness(nets, images, camera, stride, seed, assets, tmp)
        chain = None
        if kind == "hybrid":
            chain = _chain_overlays(hybrid.cnn, controller, camera, stride)
            if saliency is not None:
                saliency["figures"] += chain_figures(hybrid.cnn, controller, images, camera, stride, assets, tmp)
        figures = list(comparison_figures or [])
        if run is not None and not figures:
            figures = [
                (str(p), f"controllers compared in '{p.stem.removeprefix('compare_')}'")
                for p in sorted((run / "eval").glob("compare_*.png"))
            ]
        inp = ReportInputs(
            title="xfuzzy explanation report",
            controller=controller,
            source=source,
            world=w,
            label=label,
            history=history,
            history_budgets=budgets,
            evaluations=evaluations,
            evaluation_figures=figures,
            cnn_section=cnn_section(cnn_folders, assets),
            saliency_section=saliency,
            faithfulness_section=faith,
            chain=chain,
            timeline_steps=timeline_steps,
            cnn_assets=assets,
            run=(run_metrics, res),
        )
        return build_report(inp, out)


def explain_run(run: str | Path, out: str | Path, **kwargs: Any) -> Path:
    """The report of a whole run folder (see :func:`explain`)."""
    return explain(run, out, **kwargs)


def _trained_in(metadata: dict[str, Any]) -> str:
    """The (first) world a bundle was trained in, by its metadata."""
    worlds = metadata.get("trained_in_worlds")
    if isinstance(worlds, list) and worlds and isinstance(worlds[0], str):
        return worlds[0]
    return str(metadata.get("trained_in", "train"))
