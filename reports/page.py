"""The explanation report's page: one explanation's plain data in, ``index.html`` and its assets out.

:func:`write_page` is the one renderer of ``xfuzzy explain`` (and of the demo's report). It takes the
data ``xfuzzy.explain.run.explanation`` returns and computes nothing: it has each section of
:mod:`reports.sections`, :mod:`reports.vision` and :mod:`reports.evaluation` format its part, draws
the figures and writes the page (:func:`reports.render.write_report`). The keys of the data:

- ``title``, ``label`` (the controller's), ``world`` and ``sim`` (``sim2d.World``, ``sim2d.SimConfig``);
- ``summary`` (the explained run's evaluation summary), ``summary_lines`` (more opening lines),
  ``eval_label`` (the controller's label in ``evaluations``), ``generations`` (its training length);
- ``evaluations``, ``evaluation_figures`` ((png, caption)), ``history`` and ``history_budgets``;
- ``trajectories`` (start name -> poses), ``longest`` (the run the traces follow), ``frames`` and
  ``frame_steps`` (its camera frames and their steps);
- ``rules`` (the rule table and curves), ``ownership`` (``data``: who decides, ``where``: over which
  decisions), ``simplified`` (the other rule base of a pair, or None), ``surfaces`` (``where``: the visited
  states' runs, ``surfaces``: ``xfuzzy.explain.surface.Surface.to_dict()`` each);
- ``firing`` and ``timeline`` (``data``, ``overlays``, ``source``, ``clamped``, ``why``: per step the
  sentence and each rule's contribution; ``counterfactuals``: per chosen decision ``step``, ``pose``,
  ``found``, ``lines`` and ``panels``; ``uncertainty``: a hybrid's steering band per step and the flag's
  measured quality, or None), None when no decision
  was recorded;
- ``sanity``: the sanity check of the whole controller (``xfuzzy.explain.controller_sanity``), or None;
- ``cnn``: None without a CNN, else ``metrics``, ``sectors`` and ``saliency`` (``explained``, ``images``,
  ``sky``, ``stride``, ``truth``, ``chain``; None without a network to explain).
"""

from __future__ import annotations

import tempfile
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

from reports import decisions, sections
from reports.evaluation import evaluation_section, generated_lines
from reports.render import write_report
from reports.vision import chain_figures, cnn_section, saliency_sections, truth_section


def write_page(data: Mapping[str, Any], folder: str | Path) -> Path:
    """Write the report of one explanation into ``folder`` (an existing, empty folder); return index.html.

    Args:
        data: the explanation (the module docstring lists its keys).
        folder: where ``index.html`` and ``assets/`` go (the caller swaps it into place).

    Returns:
        ``folder/index.html``.
    """
    assets: dict[str, Any] = {}
    with tempfile.TemporaryDirectory() as tmp:
        page = page_data(data, assets, Path(tmp))
        return write_report(page, assets, folder)


def page_data(data: Mapping[str, Any], assets: dict[str, Any], tmp: Path) -> dict[str, Any]:
    """The template's data of one explanation; figures go to ``tmp`` and are registered in ``assets``."""
    cnn, saliency, faithfulness = _cnn_sections(data.get("cnn"), assets, tmp)
    parts = _controller_sections(data, assets, tmp)
    summary = data["summary"]
    lines = summary_lines(data["label"], data["world"].name, summary, data.get("summary_lines", []))
    lines += verdict_lines(data["eval_label"], data["evaluations"]) if data.get("eval_label") else []
    lines += generated_lines(data.get("eval_label"), data.get("generated") or {})
    gen_lines, gen_warnings = generations_line(data.get("generations"))
    lines += gen_lines
    if data.get("simplified"):
        lines.append(f"The page explains the {data['simplified']['explained']} rule base (Fuzzy rules).")
    warnings = [w for w in [parts["firing"].get("warning"), *(parts["evaluation"] or {}).get("warnings", [])] if w]
    warnings += gen_warnings
    return {
        "title": data["title"],
        "summary": {
            "subtitle": f"controller: {data['label']}; world: {data['world'].name}",
            "lines": lines,
            "table": None,
            "warnings": warnings,
        },
        "cnn": cnn,
        "saliency": saliency,
        "faithfulness": faithfulness,
        **parts,
    }


def _controller_sections(data: Mapping[str, Any], assets: dict[str, Any], tmp: Path) -> dict[str, Any]:
    """The controller's sections: world, rules, firing, evaluation, timeline."""
    world, label, frames = data["world"], data["label"], data["frames"]
    figs = sections.world_figures(
        world, label, data["trajectories"], frames, data["frame_steps"], data["longest"], assets, tmp
    )
    figs += sections.history_figures(data["history"], data["history_budgets"], assets, tmp)
    firing, timeline = sections.NO_DECISION, None
    if data["firing"] is not None:
        firing = sections.firing_section(data["firing"], assets, tmp)
    if data["timeline"] is not None:
        tl = data["timeline"]
        timeline = sections.timeline_section(
            tl["data"],
            frames,
            tl["overlays"],
            tl["source"],
            tl["clamped"],
            assets,
            tl.get("why"),
            tl.get("uncertainty"),
        )
        timeline["counterfactuals"] = decisions.counterfactual_block(tl.get("counterfactuals"), world, assets, tmp)
    ownership = sections.ownership_block(data["ownership"]["data"], data["ownership"]["where"])
    simplified = sections.simplified_block(data["simplified"]) if data.get("simplified") else None
    return {
        "world": sections.world_section(world, data["sim"], figs, int(data["summary"]["max_steps"])),
        "rules": sections.rules_section(data["rules"], assets, tmp, ownership, simplified),
        "surfaces": decisions.surfaces_block(data.get("surfaces"), label, assets, tmp),
        "firing": firing,
        "evaluation": evaluation_section(
            data["evaluations"], data["evaluation_figures"], assets, data.get("generated") or {}
        ),
        "timeline": timeline,
        "sanity": decisions.sanity_block(data.get("sanity"), assets, tmp),
    }


def _cnn_sections(
    cnn: Mapping[str, Any] | None, assets: dict[str, Any], tmp: Path
) -> tuple[dict[str, Any] | None, dict[str, Any] | None, dict[str, Any] | None]:
    """The CNN's metrics, saliency and faithfulness sections (each None where there is nothing to show)."""
    if cnn is None:
        return None, None, None
    metrics = cnn_section(cnn["metrics"], cnn["sectors"], assets)
    s = cnn.get("saliency")
    if s is None:
        return metrics, None, None
    saliency, faith = saliency_sections(s["explained"], s["images"], s["sky"], s["stride"], assets, tmp)
    if s.get("truth") is not None:
        saliency["truth"] = truth_section(s["truth"], s["sky"], assets, tmp)
    if s.get("chain") is not None:
        c = s["chain"]
        saliency["figures"] += chain_figures(
            s["images"], c["occlusion"], c["gradient"], c["flows"], cnn["sectors"], s["sky"], assets, tmp
        )
    return metrics, saliency, faith


def verdict_lines(label: str, evaluations: Sequence[Mapping[str, Any]]) -> list[str]:
    """Per world, whether the controller evaluated as ``label`` survived and followed the wall, or failed:
    failing worlds first, then those it survived without following, then those it followed in."""
    rows = [e for e in evaluations if e.get("label") == label]
    verdicts = []
    for e in rows:
        starts, survived, followed = int(e["starts"]), int(e["survived"]), int(e.get("followed", 0))
        if survived < starts:
            rank, text = 0, f"failed {starts - survived} of {starts} starts"
        elif followed < starts:
            rank, text = 1, f"survived all {starts} starts, followed the wall on {followed}"
        else:
            rank, text = 2, f"survived and followed the wall from all {starts} starts"
        verdicts.append((rank, f"'{e['world']}': {text}"))
    if not verdicts:
        return []
    verdicts.sort(key=lambda v: v[0])
    return [f"{label}, world by world (failing worlds first): " + "; ".join(t for _, t in verdicts) + "."]


def generations_line(generations: Mapping[str, Any] | None) -> tuple[list[str], list[str]]:
    """(summary lines, warnings) of the explained controller's training length and verification."""
    if not generations:
        return [], []
    line = (
        f"Its rules trained for {generations['used']} generations ({generations['planned']} planned, cap "
        f"{generations['cap']}); the chosen candidate: {generations['status']}."
    )
    warn = (
        [f"Training reached its cap of {generations['cap']} generations without a verified candidate: the "
         "controller explained did not pass every check of the verification."]
        if generations.get("cap_hit_unverified")
        else []
    )  # fmt: skip
    return [line], warn


def summary_lines(label: str, world_name: str, summary: Mapping[str, Any], extra: Sequence[str]) -> list[str]:
    """The report's opening lines: how the explained controller did in the explained world."""
    mean = summary["mean"]
    return [
        f"{label} in '{world_name}': survived {summary['survived']} of {summary['starts']} starts, "
        f"{mean['distance_along_wall']:.1f} m along the wall on average, wall distance "
        f"{mean['wall_distance_mean']:.2f} m.",
        *extra,
    ]
