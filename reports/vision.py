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

from reports.figures import curves_figure, evidence_figure, randomisation_figure, saliency_grid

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
    ("smoothgrad", "regression"): (
        "sg_reg",
        "inferno",
        "{name} CNN, SmoothGrad (10 samples, noise variance 0.125): gradient of each distance",
        "{name}: SmoothGrad of the regression head",
    ),
}


def _grid_style(e: Mapping[str, Any]) -> tuple[str, str, str, str, bool]:
    """File prefix, colour map, title, caption and whether the scale is symmetric, of one explained map."""
    method, head = e["method"], e["head"]
    if (method, head) in _GRIDS:
        return (*_GRIDS[(method, head)], False)
    title = e.get("title", method)
    signed = bool(e.get("signed", False))
    return (
        f"{method}_{head[:3]}",
        "coolwarm" if signed else "inferno",
        "{name} CNN, " + f"{title}: {e.get('quantity', '')}" + (" (red +, blue -)" if signed else ""),
        "{name}: " + f"{title}, {head} head",
        signed,
    )


def _faithfulness_rows(explained: Sequence[Mapping[str, Any]], png: Path) -> list[list[str]]:
    """One faithfulness table row per explained map; the mean deletion curves (salient first and in random
    order) of each map's first output drawn at ``png``."""
    rows: list[list[str]] = []
    curves: dict[str, tuple[list[float], list[float]]] = {}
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
    title = "deletion curves (mean over the explained images)"
    curves_figure(curves, png, "fraction of pixels deleted", "|output change|", title)
    return rows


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
    names), optionally title, quantity and signed (the method's name, what a value measures, whether
    the map has both signs: a symmetric colour scale), summary (the faithfulness report's means:
    deletion_auc_saliency, deletion_auc_random, deletion_faster_share, infidelity_vs_uniform) and
    deletion (output, fractions, saliency, random: the mean curves of the first output). The saliency
    section holds one entry per method (``methods``: name, title, figures), in the order first seen,
    and ``figures`` for the caller to extend.
    """
    methods: dict[str, dict[str, Any]] = {}
    for e in explained:
        name, method = e["cnn"], e["method"]
        prefix, cmap, title, caption, symmetric = _grid_style(e)
        grid = tmp / f"{prefix}_{name}.png"
        title = title.format(name=name, stride=stride)
        saliency_grid(images, e["maps"], list(e["outputs"]), grid, n_sky, cmap=cmap, title=title, symmetric=symmetric)
        assets[grid.name] = grid
        section = methods.setdefault(method, {"name": method, "title": e.get("title", method), "figures": []})
        section["figures"].append({"file": grid.name, "caption": caption.format(name=name)})
    rows = _faithfulness_rows(explained, tmp / "deletion.png")
    assets["deletion.png"] = tmp / "deletion.png"
    saliency = {
        "note": f"{len(images)} camera frames along the evaluation run. The top {n_sky} rows only ever show sky "
        "(camera geometry: no wall can reach them while the robot runs) and are excluded from every map "
        "(hatched), as in the paper.",
        "methods": list(methods.values()),
        "figures": [],
        "truth": None,  # the ground-truth check (truth_section), when the caller has one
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


TRUTH_HEADER = [
    "CNN",
    "method",
    "head",
    "mass (face)",
    "rank (face)",
    "pointing (face)",
    "mass (foot band)",
    "mass / random",
    "rho, random net",
    "pairs",
]
TRUTH_NOTE = (
    "{frames} frames along the same run in '{world}'; the renderer's ground truth (computed from each frame's "
    "pose, sim2d.evidence) marks the pixels that show the wall points each in-range sector's beams hit: the wall "
    "face and the foot band where it meets the floor. {masked} of the {in_view} in-range sectors in view have "
    "a mask (a sector out of range or out of view has none). Relevance = |attribution|, sky rows left out. "
    "Mass: share of the relevance inside the mask; rank: share of the |mask| most relevant pixels inside it; "
    "pointing: whether the most relevant pixel is inside (ties counted in expectation, so the uniform map "
    "scores the mask's share of the pixels on all three). Mean ± standard deviation over the (frame, masked "
    "sector) pairs ('pairs': how many; a map with no relevance at all on a frame is left out there). rho: "
    "Spearman rank correlation of the maps with those of the same network with every layer re-initialised "
    "({rand_frames} frames; flagged above {threshold}). A few frames only: the table on "
    "200 + 200 frames is experiments/saliency_groundtruth.py's."
)


def _cell(summary: Mapping[str, Any], pct: bool = False) -> str:
    if not summary.get("n"):
        return "n/a"
    if pct:
        return f"{summary['mean']:.0%} ± {summary['std']:.0%}"
    return f"{summary['mean']:.3f} ± {summary['std']:.3f}"


def _rho(row: Mapping[str, Any], threshold: float) -> str:
    r = row.get("randomisation")
    if not r or r.get("final") is None or not np.isfinite(r["final"]):
        return "-"
    return f"{r['final']:.2f}" + (f" (> {threshold}: flagged)" if r["flagged"] else "")


def trust_sentence(rows: Sequence[Mapping[str, Any]], random_mass: float, chance: float, threshold: float) -> str:
    """One sentence on what the numbers of one method (its rows: one per head, same CNN) mean for trusting it.

    A head *finds the evidence* when its relevance mass is at least 3 times the random map's and its maps
    do not survive the randomisation of the network (rank correlation at most ``threshold``).
    """
    first = rows[0]
    parts, found, partly, copies = [], [], [], []
    for r in rows:
        face = r["scores"]["face"]
        if not face["mass"]["n"]:
            parts.append(f"on the {r['head']} head no frame had a masked sector")
            continue
        ratio = r["mass_ratio"]
        parts.append(
            f"on the {r['head']} head {face['mass']['mean']:.0%} of its relevance lies on the measured wall "
            f"({ratio:.1f}x a random map's {random_mass:.0%}) and its top pixel hits it in "
            f"{face['pointing']['mean']:.0%} of the sectors (chance {chance:.0%})"
        )
        rand = r.get("randomisation") or {}
        if rand.get("flagged"):
            copies.append(f"{r['head']} maps keep rho = {rand['final']:.2f} with a fully randomised network")
        elif ratio >= 3:
            found.append(r["head"])
        elif ratio >= 1.5:
            partly.append(r["head"])
    text = f"{first['title']}, {first['cnn']} CNN: " + "; ".join(parts)
    if copies:
        text += "; but its " + " and ".join(copies) + " (they show the image more than the network)"
    if found:
        verdict = f"trust it here to point at the evidence the {' and '.join(found)} head uses"
    elif partly:
        verdict = f"trust it with care: its {' and '.join(partly)} maps lean towards the wall but spread well beyond it"
    elif copies:
        verdict = "do not trust it here as an explanation of this network"
    else:
        verdict = "it does not find the measured wall here (the network may read other cues, such as the top edge)"
    return f"{text}: {verdict}."


def _truth_rows(data: Mapping[str, Any]) -> list[list[str]]:
    """The table's rows: one per CNN, method and head, then the random and the uniform map."""
    threshold, base = data["flag_threshold"], data["baselines"]
    rows: list[list[str]] = []
    for r in data["rows"]:
        sc = r["scores"]
        ratio = "n/a" if not np.isfinite(r["mass_ratio"]) else f"{r['mass_ratio']:.1f}x"
        metrics = [_cell(sc["face"][m]) for m in ("mass", "rank", "pointing")] + [_cell(sc["foot"]["mass"])]
        rows.append(
            [r["cnn"], r["method"], r["head"], *metrics, ratio, _rho(r, threshold), str(sc["face"]["mass"]["n"])]
        )
    for b in ("random", "uniform"):
        sc = base[b]
        metrics = [_cell(sc["face"][m]) for m in ("mass", "rank", "pointing")] + [_cell(sc["foot"]["mass"])]
        ratio = "1.0x" if b == "random" else ""
        rows.append(["-", f"{b} map", "-", *metrics, ratio, "", str(sc["face"]["mass"]["n"])])
    return rows


def _truth_figures(data: Mapping[str, Any], n_sky: int, assets: dict[str, Any], tmp: Path) -> list[dict[str, str]]:
    """The maps under the masks' outlines (one figure per CNN) and the randomisation curves."""
    threshold = data["flag_threshold"]
    figures = []
    for fig in data["figures"]:
        path = tmp / f"truth_{fig['cnn']}.png"
        columns = [(f"{m} ({h[:3]}.)", v) for m, h, v in fig["columns"]]
        evidence_figure(
            fig["images"],
            fig["face"],
            fig["foot"],
            columns,
            path,
            n_sky,
            row_titles=[f"frame {i}, {k}" for i, k in fig["picks"]],
            title=f"{fig['cnn']} CNN: |attribution| of the named sector; wall face solid, foot band dashed",
        )
        assets[path.name] = path
        caption = (
            f"{fig['cnn']} CNN: each method's map of one in-range sector per frame, under the outlines of that "
            "sector's ground-truth evidence (wall face solid, foot band dashed)"
        )
        figures.append({"file": path.name, "caption": caption})
    panels: dict[str, dict[str, tuple[list[float], list[float]]]] = {}
    for r in data["rows"]:
        if r.get("randomisation"):
            rand = r["randomisation"]
            panels.setdefault(f"{r['cnn']} CNN, {r['head']} head", {})[r["method"]] = (rand["mean"], rand["std"])
    if panels:
        path = tmp / "randomisation.png"
        randomisation_figure(data["steps"], panels, threshold, path)
        assets[path.name] = path
        caption = (
            "model-parameter randomisation test (Adebayo et al. 2018): rank correlation of each method's maps "
            "with the trained network's as the layers are re-initialised from the top; a method whose maps stay "
            f"above {threshold} (dashed) with every layer random shows the image, not the network"
        )
        figures.append({"file": path.name, "caption": caption})
    return figures


def truth_section(data: Mapping[str, Any], n_sky: int, assets: dict[str, Any], tmp: Path) -> dict[str, Any]:
    """The ground-truth check of the saliency methods: table (method x metric beside the random and
    uniform maps), one sentence per method, the figure of maps under mask outlines and the
    randomisation curves, from :func:`xfuzzy.explain.trust.truth_data`'s dict."""
    threshold = data["flag_threshold"]
    random_mass = data["baselines"]["random"]["face"]["mass"]["mean"]
    groups: dict[tuple[str, str], list[Mapping[str, Any]]] = {}
    for r in data["rows"]:
        groups.setdefault((r["cnn"], r["method"]), []).append(r)
    sentences = [
        {"method": m, "cnn": c, "text": trust_sentence(g, random_mass, data["mask_share"], threshold)}
        for (c, m), g in groups.items()
    ]
    warnings = [
        f"{r['title']} ({r['cnn']} CNN, {r['head']} head): its maps keep a rank correlation of "
        f"{r['randomisation']['final']:.2f} (above {threshold}) with a fully randomised network: they do not "
        "depend on what the network learnt."
        for r in data["rows"]
        if r.get("randomisation") and r["randomisation"]["flagged"]
    ]
    note = TRUTH_NOTE.format(
        frames=data["frames"],
        world=data["world"],
        masked=data["sectors_with_mask"],
        in_view=data["in_view"],
        rand_frames=data["randomisation_frames"],
        threshold=threshold,
    )
    return {
        "note": note,
        "header": TRUTH_HEADER,
        "rows": _truth_rows(data),
        "sentences": sentences,
        "warnings": warnings,
        "figures": _truth_figures(data, n_sky, assets, tmp),
    }
