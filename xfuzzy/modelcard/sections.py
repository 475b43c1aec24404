"""The sections of a model card (Mitchell et al. 2019), each a list of Markdown lines from plain data."""

from __future__ import annotations

import os
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any, Final

import xfuzzy
from xfuzzy.modelcard.controller import inference_lines
from xfuzzy.modelcard.sources import EVALUATIONS
from xfuzzy.modelcard.text import SECTORS, _href, _meta, _num, _table, md

#: Report figures shown in the card when the report has them (file name in assets/, caption).
REPORT_FIGURES: Final = (
    ("world.png", "the evaluation run in its world"),
    ("membership.png", "membership functions of the rules"),
    ("firing.png", "rule firing along the run"),
    ("occ_reg_multitask.png", "occlusion saliency of the regression head"),
    ("occ_reg_regression.png", "occlusion saliency of the regression CNN"),
    ("sg_multitask.png", "SmoothGrad of the out-of-range probability"),
    ("chain.png", "pixels to steering (chain saliency)"),
)


PAPER: Final = (
    "Explainable Hybrid CNN and FNN Approach Applied on Robotic Wall-Following Behaviour Learning (conference paper)"
)


def _rule_table(model: Mapping[str, Any]) -> list[str]:
    labels = model.get("labels") or {}
    rows = labels.get("rows") or []
    if not rows:
        return []
    names = [a.get("input", "") for a in rows[0].get("antecedents", [])]
    body = []
    for r in rows:
        cells = [str(r.get("rule", ""))]
        for a in r.get("antecedents", []):
            cells.append(f"{md(a.get('label', ''))} ({_num(a.get('centre'), '.2f')}, {_num(a.get('width'), '.2f')})")
        cells.append(_num(r.get("consequent"), "+.3f"))
        body.append(cells)
    return _table(["rule", *[md(n) for n in names], "steer (rad/s)"], body)


def _details(folder: Path, model: Mapping[str, Any], fnn: Mapping[str, Any] | None) -> list[str]:
    kind = model.get("kind")
    meta = _meta(model)
    lines = ["## Model details", ""]
    lines.append(f"- **Kind**: `{md(kind)}` bundle, schema version {md(model.get('schema_version'))}, ")
    lines[-1] += f"written by {md(model.get('created_by', 'xfuzzy'))}."
    if kind == "hybrid":
        lines.append(f"- **Pipeline**: {md(model.get('pipeline', ''))}.")
    if kind == "cnn":
        cfg = model.get("config", {})
        lines.append(f"- **Architecture**: {md(model.get('architecture', ''))}.")
        lines.append(
            f"- **Input**: {md(cfg.get('image_size'))} x {md(cfg.get('image_size'))} RGB camera frames; "
            f"**output**: S1..S4 distances (m) by eq. 9, sentinel {md(cfg.get('sentinel'))} out of range "
            f"(max range {md(cfg.get('max_range'))} m)."
        )
    lines += inference_lines(folder, model)
    if fnn is not None:
        cfg = fnn.get("config", {})
        rng = cfg.get("input_range")
        lines.append(
            f"- **Fuzzy controller**: a {'first' if cfg.get('order', 0) == 1 else 'zero'}-order TSK of "
            f"{md(cfg.get('n_rules'))} rules over "
            f"{md(', '.join(cfg.get('input_names', [])))} (m) to {md(cfg.get('output_name', 'steer'))} (rad/s, "
            f"positive turns left); membership {md(cfg.get('membership_formula', cfg.get('membership', '')))}; "
            + (f"inputs clamped to [{_num(rng[0], 'g')}, {_num(rng[1], 'g')}] m." if rng else "inputs unclamped.")
        )
    if meta.get("inputs") is not None:
        lines.append(
            f"- **Inputs**: {md(meta.get('inputs'))}; trained in world {md(meta.get('trained_in', '-'))}, "
            f"seed {md(meta.get('seed', '-'))}."
        )
    if meta.get("initialised_from"):
        lines.append(f"- **Initialised from**: {md(meta['initialised_from'])} (not trained from scratch).")
    if fnn is not None and _rule_table(fnn):
        lines += ["", "Rule table (the paper's Table II: label (centre, width) in m per input):", ""]
        lines += _rule_table(fnn)
    return [*lines, ""]


def _intended_use(kind: Any) -> list[str]:
    what = {
        "tsk": "steer a differential-drive robot along the wall on its left from four lidar sector distances",
        "hybrid": "steer a differential-drive robot along the wall on its left from a camera image alone",
        "cnn": "estimate the four left lidar sector distances S1..S4 from one camera frame",
    }.get(str(kind), "control or perception in the sim2d worlds")
    return [
        "## Intended use",
        "",
        f"- **Primary use**: {what}, in the `sim2d` simulated worlds, for research and teaching on explainable "
        "hybrid CNN + fuzzy control (the rules can be read, exported to FuzzyLite/MATLAB, and explained).",
        "- **Users**: researchers, teachers and students reproducing or extending the paper.",
        "- **Out of scope**: real robots and people's safety (never validated outside the simulator); worlds, "
        "cameras, lighting or robots unlike the training ones (see the measured limitations below).",
        "",
    ]


def _cnn_test(cnn: Mapping[str, Any] | None, test_only: Mapping[str, Any] | None) -> list[str]:
    t = (cnn or {}).get("test") or test_only
    if not t:
        return []
    rows = []
    for s in SECTORS:
        rows.append(
            [
                s,
                _num(t.get("label_accuracy", {}).get(s), ".4f"),
                _num(t.get("mae_in_range", {}).get(s), ".4f"),
                _num(t.get("eq9_mae_both_in_range", {}).get(s), ".4f"),
                _num(t.get("false_in_range", {}).get(s), "d"),
                _num(t.get("false_out_of_range", {}).get(s), "d"),
            ]
        )
    frames = t.get("frames")
    head = f"CNN on its test split ({_num(frames, 'd')} frames):" if frames else "CNN on its test split:"
    return [
        head,
        "",
        *_table(
            ["sector", "in/out accuracy", "MAE in range (m)", "eq. 9 MAE (m)", "false in range", "false out"], rows
        ),
        "",
    ]


SURVIVAL_COLUMNS: Final = (
    "controller",
    "world",
    "survived",
    "held out survived",
    "collisions",
    "lost wall",
    "episode steps",
    "mean steps",
    "along wall (m)",
    "wall distance (m)",
    "laps",
)
INTERPRETABILITY_COLUMNS: Final = (
    "controller",
    "world",
    "coverage 0.1",
    "coverage 0.5",
    "rules used",
    "swings (mean)",
    "swings (worst run)",
    "mean abs change (rad/s)",
    "distinguishability",
)


def _who(e: Mapping[str, Any]) -> list[str]:
    return [md(e.get("label", e.get("inputs", ""))), md(e.get("world", ""))]


def _survival_row(e: Mapping[str, Any]) -> list[str]:
    m = e.get("mean", {})
    return [
        *_who(e),
        f"{_num(e.get('survived'), 'd')}/{_num(e.get('starts'), 'd')}",
        f"{_num(e.get('survived_held_out'), 'd')}/{_num(e.get('held_out_starts'), 'd')}",
        _num(e.get("collisions"), "d"),
        _num(e.get("lost_wall"), "d"),
        _num(e.get("max_steps"), "d"),
        _num(m.get("steps"), ".1f"),
        _num(m.get("distance_along_wall"), ".2f"),
        f"{_num(m.get('wall_distance_mean'), '.3f')} +- {_num(m.get('wall_distance_std'), '.3f')}",
        _num(m.get("laps"), "+.2f"),
    ]


def _interpretability_row(e: Mapping[str, Any]) -> list[str]:
    i = e.get("interpretability") or {}
    cov = i.get("coverage", {})
    return [
        *_who(e),
        _num(cov.get("0.1"), ".3f"),
        _num(cov.get("0.5"), ".3f"),
        _num(i.get("rules_used"), "d"),
        _num(i.get("swing_rate_mean"), ".4f"),
        _num(i.get("swing_rate_max"), ".4f"),
        _num(i.get("mean_abs_change_mean"), ".4f"),
        _num((i.get("distinguishability") or {}).get("max"), ".3f"),
    ]


def _on_policy_row(e: Mapping[str, Any]) -> list[str]:
    p = e["on_policy"]
    return [
        *_who(e),
        _num(p.get("steps"), "d"),
        " / ".join(_num(v, ".4f") for v in p.get("agreement", [])),
        " / ".join(_num(v, ".2f") for v in p.get("edge_share", [])) or "-",
        " / ".join(_num(v, ".4f") for v in p.get("agreement_off_edge", [])) or "-",
        " / ".join(_num(v, ".4f") for v in p.get("in_range_mae", [])),
    ]


def _evaluation(evals: list[dict[str, Any]], cnn: Any, test_only: Any) -> list[str]:
    lines = ["## Evaluation", ""]
    if not evals:
        lines += ["Not evaluated yet: `xfuzzy evaluate BUNDLE --world WORLD --out FOLDER` adds a row here.", ""]
        return lines + _cnn_test(cnn, test_only)
    lines += [
        "Each row is one `metrics.json` (listed under Sources): every start pose of the world file, then random "
        "held-out starts drawn from a seed training did not use.",
        "",
        *_table(SURVIVAL_COLUMNS, [_survival_row(e) for e in evals]),
        "",
        "Interpretability measures on the visited inputs (`xfuzzy.fuzzy.interpretability`): coverage = share of "
        "inputs on which the strongest rule fires at least 0.1 / 0.5; swings = share of steps whose command "
        "crosses +-0.1 rad/s; distinguishability = largest Jaccard overlap of two memberships of one input.",
        "",
        *_table(INTERPRETABILITY_COLUMNS, [_interpretability_row(e) for e in evals]),
        "",
    ]
    on_policy = [_on_policy_row(e) for e in evals if e.get("on_policy")]
    if on_policy:
        lines += [
            "On-policy CNN accuracy: the CNN on the frames its own controller produced, against the lidar "
            "at the same poses (S1 / S2 / S3 / S4). A step is at a sector edge when the lidar's own call changes "
            "as the sector's edges move 2 degrees (about one camera pixel) in or out.",
            "",
            *_table(
                [
                    "controller",
                    "world",
                    "steps",
                    "in/out agreement",
                    "steps at a sector edge",
                    "agreement off the edges",
                    "in-range MAE (m)",
                ],
                on_policy,
            ),
            "",
        ]
    return lines + _cnn_test(cnn, test_only)


def _cite() -> list[str]:
    return [
        "## How to cite",
        "",
        f"- The method: *{PAPER}*; cite the authors' paper for the method.",
        f"- This implementation: xfuzzy {xfuzzy.__version__}, an independent implementation and extension (not the "
        "authors' code), with this bundle's `model.json` for the exact configuration.",
        "",
        "```bibtex",
        "@software{xfuzzy,",
        "  title   = {xfuzzy: explainable hybrid CNN + fuzzy (TSK) wall following},",
        f"  version = {{{xfuzzy.__version__}}},",
        "  note    = {independent implementation of the paper cited above}",
        "}",
        "```",
        "",
    ]


def _report_section(folder: Path, report: Path | None) -> list[str]:
    if report is None or not report.is_file():
        return []
    rel = Path(os.path.relpath(report, folder)).as_posix()
    lines = ["## Explanation report", "", f"Open [the report]({_href(rel)}) (`xfuzzy explain`) in a browser.", ""]
    assets = report.parent / "assets"
    for name, caption in REPORT_FIGURES:
        if (assets / name).is_file():
            src = Path(os.path.relpath(assets / name, folder)).as_posix()
            lines += [f"![{caption}]({_href(src)})", ""]
    return lines


def _sources(folder: Path, used: Sequence[Path], evals: list[dict[str, Any]]) -> list[str]:
    lines = ["## Sources of this card", ""]
    for p in used:
        lines.append(f"- {md(Path(os.path.relpath(p, folder)).as_posix())}")
    for e in evals:
        if e.get("source"):
            lines.append(f"- {md(Path(os.path.relpath(e['source'], folder)).as_posix())} (evaluation)")
    lines += [
        "",
        f"Regenerated by `xfuzzy.modelcard.write_model_card`; the evaluations are kept in `{EVALUATIONS}`.",
        "",
    ]
    return lines
