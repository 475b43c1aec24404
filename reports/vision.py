"""The CNN's sections of the report: test metrics, saliency grids (the paper's Figs. 7-9), their
measured faithfulness and the steering attributed to the pixels, from explanation data.

As in :mod:`reports.sections`, every function takes plain data, draws into ``tmp``, registers the
files in ``assets`` and returns what the template reads; nothing here computes an explanation.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from reports.figures import curves_figure, saliency_grid

CNN_NOTE = (
    "Measured on the held-out test split of the data set (split by episode). The paper reports "
    "regression loss 0.2482, multi-task loss 0.3017 and multi-task label accuracy 0.9899."
)
FAITHFULNESS_NOTE = (
    "Deletion: pixels are set to black in order of saliency (most salient first) or in random order, "
    "and the change of the explained output is integrated over the fraction deleted (AUC; larger = the map "
    "finds the pixels that matter). 'faster' is the share of images where the saliency order beats random. "
    "Infidelity (captum.metrics) relative to a uniform map: below 1 means the map explains better than "
    "spreading importance evenly (16 black-square perturbations per image). sensitivity_max (captum.metrics, 3 "
    "samples, radius 0.02): how much the map changes under tiny input noise (smaller = more stable); computed "
    "for SmoothGrad only (for occlusion it would re-run the whole sweep per sample)."
)
FAITHFULNESS_HEADER = [
    "CNN",
    "method",
    "head",
    "deletion AUC (salient first)",
    "deletion AUC (random)",
    "faster",
    "infidelity vs uniform",
]
CHAIN_CAPTION = (
    "the steering command through CNN, eq. 9 and the rules: occlusion (steer(original) - steer(patched), rad/s) "
    "and the signed gradient of steer. The gradient flows only through the sectors eq. 9 kept in range "
    "(named per row); a sector read as out of range (the sentinel 10) passes none."
)


def _metrics_rows(metrics: Mapping[str, Any], sectors: Sequence[str]) -> list[dict[str, Any]]:
    t = metrics["test"]

    def row(name: str, key: str, fmt: str, mean_key: str | None = None) -> dict[str, Any] | None:
        values = t.get(key)
        if not values:
            return None
        cells = [("-" if values.get(s) is None else format(values[s], fmt)) for s in sectors]
        mean = t.get(mean_key) if mean_key else None
        cells.append("-" if mean is None else format(mean, fmt))
        return {"name": name, "values": cells}

    rows = [
        row("in-range label accuracy", "label_accuracy", ".4f", "label_accuracy_mean"),
        row("in-range MAE, regression head (m)", "mae_in_range", ".3f", "mae_in_range_mean"),
        row("eq. 9 MAE where both in range (m)", "eq9_mae_both_in_range", ".3f"),
    ]
    return [r for r in rows if r is not None]


def cnn_section(
    models: Mapping[str, tuple[Mapping[str, Any], Path | None]], sectors: Sequence[str], assets: dict[str, Any]
) -> dict[str, Any] | None:
    """Test-split metrics and learning curves: ``models`` maps a CNN's name to (its metrics.json, the
    learning-curve PNG or None)."""
    out = []
    for name, (metrics, curve) in models.items():
        figures = []
        if curve is not None:
            assets[f"curve_{name}.png"] = curve
            figures.append({"file": f"curve_{name}.png", "caption": f"learning curve of the {name} CNN"})
        t = metrics.get("test", {})
        out.append(
            {
                "name": f"{name} CNN ({metrics.get('settings', {}).get('target', '')} target, "
                f"{metrics.get('epochs_run', '?')} epochs, test loss {t.get('loss', float('nan')):.4f})",
                "sectors": list(sectors),
                "rows": _metrics_rows(metrics, sectors),
                "figures": figures,
            }
        )
    return {"note": CNN_NOTE, "models": out} if out else None


#: (method, head) -> file prefix, colour map, title and caption of its grid ({name}, {stride} filled in).
_GRIDS: Mapping[tuple[str, str], tuple[str, str, str, str]] = {
    ("occlusion", "regression"): (
        "occ_reg",
        "inferno",
        "{name} CNN, occlusion (4x4 black patch, stride {stride}): squared change of each regression output "
        "(and their mean)",
        "{name}: regression occlusion (Fig. 7)",
    ),
    ("occlusion", "classification"): (
        "occ_cls",
        "viridis",
        "{name} CNN, occlusion: in-range probability with the patch at each place",
        "{name}: classification occlusion (Fig. 8)",
    ),
    ("smoothgrad", "classification"): (
        "sg",
        "inferno",
        "{name} CNN, SmoothGrad (10 samples, noise variance 0.125): gradient of the out-of-range probability",
        "{name}: SmoothGrad of the classification head (Fig. 9)",
    ),
}


def saliency_sections(
    explained: Sequence[Mapping[str, Any]],
    images: np.ndarray,
    n_sky: int,
    stride: int,
    assets: dict[str, Any],
    tmp: Path,
) -> tuple[dict[str, Any], dict[str, Any]]:
    """The saliency grids of every explained map and the faithfulness table and deletion curves.

    ``explained``: in order, one dict per map: cnn (name), method, head, maps (K, O, H, W), outputs (O
    names), summary (the faithfulness report's means: deletion_auc_saliency, deletion_auc_random,
    deletion_faster_share, infidelity_vs_uniform) and deletion (output, fractions, saliency, random: the
    mean curves of the first output).
    """
    figures, rows, curves = [], [], {}
    for e in explained:
        name, method, head = e["cnn"], e["method"], e["head"]
        prefix, cmap, title, caption = _GRIDS[(method, head)]
        grid = tmp / f"{prefix}_{name}.png"
        title = title.format(name=name, stride=stride)
        saliency_grid(images, e["maps"], list(e["outputs"]), grid, n_sky, cmap=cmap, title=title)
        assets[grid.name] = grid
        figures.append({"file": grid.name, "caption": caption.format(name=name)})
    for e in explained:
        summ, d = e["summary"], e["deletion"]
        rows.append(
            [
                e["cnn"],
                e["method"],
                e["head"],
                f"{summ['deletion_auc_saliency']:.4f}",
                f"{summ['deletion_auc_random']:.4f}",
                f"{summ['deletion_faster_share']:.0%}",
                f"{summ['infidelity_vs_uniform']:.3f}",
            ]
        )
        key = f"{e['cnn']} {e['method']} {e['head']} ({d['output']})"
        curves[f"{key}, salient first"] = (list(d["fractions"]), list(d["saliency"]))
        curves[f"{key}, random order"] = (list(d["fractions"]), list(d["random"]))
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
        "note": FAITHFULNESS_NOTE,
        "header": FAITHFULNESS_HEADER,
        "rows": rows,
        "figures": [{"file": "deletion.png", "caption": "deletion curves of the first output of each map"}],
    }
    return saliency, faith


def chain_figures(
    images: np.ndarray,
    occlusion: np.ndarray,
    gradient: np.ndarray,
    flows: np.ndarray,
    sectors: Sequence[str],
    n_sky: int,
    assets: dict[str, Any],
    tmp: Path,
) -> list[dict[str, str]]:
    """The steering command attributed to the pixels: occlusion and gradient maps (N, 1, H, W) side by side,
    each row named by the sectors (``flows`` (N, 4)) the gradient passed through."""
    rows = []
    for i in range(len(images)):
        kept = ",".join(s for s, flowed in zip(sectors, flows[i], strict=True) if flowed)
        rows.append(f"grad via {kept}" if kept else "no gradient (all out)")
    path = tmp / "chain.png"
    saliency_grid(
        images,
        np.concatenate([occlusion, gradient], axis=1),
        ["occlusion of steer", "d steer / d pixel"],
        path,
        n_sky,
        title="why it turned (red: pushes left)",
        row_titles=rows,
        cmap="coolwarm",
        symmetric=True,
    )
    assets[path.name] = path
    return [{"file": path.name, "caption": CHAIN_CAPTION}]
