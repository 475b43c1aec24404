"""Model-card sections of a controller's own choices: how many generations its training took, whether
a verified candidate was found, what a simplification removed and how it drove before and after, and
the arithmetic its CNN runs in."""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path
from typing import Any

from xfuzzy.modelcard.text import _num, _read_json, md


def generations_lines(generations: Mapping[str, Any] | None) -> list[str]:
    """The training's generations: planned, used, cap, the verification's verdict (a warning where the
    cap was reached without a verified candidate)."""
    if not generations:
        return []
    line = (
        f"- **Generations**: {_num(generations.get('used'), 'd')} used of {_num(generations.get('planned'), 'd')} "
        f"planned (cap {_num(generations.get('cap'), 'd')}, {_num(generations.get('extend_by'), 'd')} more at a "
        f"time while no candidate passes the verification); chosen candidate: {md(generations.get('status'))}."
    )
    lines = [line]
    if generations.get("cap_hit_unverified"):
        lines.append(
            "- **Warning**: the cap was reached without a verified candidate: the controller kept did not pass "
            "every check of the verification (it may lose starts that training and validation had)."
        )
    return lines


def _ladder_lines(tried: Any) -> list[str]:
    """One line on the simplifications tried before the kept one (``check_simplified``'s ladder)."""
    if not isinstance(tried, list) or len(tried) < 2:
        return []
    steps = "; ".join(
        f"{md(t.get('step'))}: {'kept survival' if t.get('keeps_survival_in_training_worlds') else 'lost starts'}"
        for t in tried
        if isinstance(t, Mapping)
    )
    return [f"- **Tried in turn** (boldest first, on the training worlds' starts): {steps}."]


def simplification_section(metadata: Mapping[str, Any] | None) -> list[str]:
    """``## Simplified`` for a bundle written by ``xfuzzy simplify`` (or the demo), else nothing."""
    s = (metadata or {}).get("simplification")
    if not isinstance(s, Mapping):
        return []
    merged = s.get("merged_terms") or {}
    lines = [
        "## Simplified",
        "",
        f"Simplified from `{md((metadata or {}).get('simplified_from'))}` on its own evaluation steps in its training "
        "worlds (`xfuzzy simplify`, `xfuzzy.fuzzy.simplify`).",
        "",
        f"- **Rules**: {_num(s.get('rules_after'), 'd')} of {_num(s.get('rules_before'), 'd')} kept; removed "
        f"(never the strongest rule): {md(', '.join(map(str, s.get('removed_rules') or [])) or 'none')}.",
        "- **Merged terms** (Jaccard similarity at least the threshold): "
        + (
            md("; ".join(f"{k}: rules {' / '.join('+'.join(map(str, g)) for g in v)}" for k, v in merged.items()))
            or "none"
        )
        + ".",
        f"- **Consequents**: {'refitted by bounded least squares' if s.get('refitted') else 'kept'}; RMS "
        f"{_num(s.get('rms_after'), '.3f')} rad/s against the full controller's commands on its visited inputs.",
        *_ladder_lines(s.get("tried")),
        "",
        "| world | survived, full | survived, simplified | followed, full | followed, simplified |",
        "| --- | --- | --- | --- | --- |",
    ]
    for world, row in (s.get("closed_loop") or {}).items():
        b, a = row.get("before", {}), row.get("after", {})
        lines.append(
            f"| {md(world)} | {_num(b.get('survived'), 'd')}/{_num(b.get('starts'), 'd')} | "
            f"{_num(a.get('survived'), 'd')}/{_num(a.get('starts'), 'd')} | {_num(b.get('followed'), 'd')} | "
            f"{_num(a.get('followed'), 'd')} |"
        )
    verdict = (
        "drives as well as the full one (as many starts survived in every world)"
        if s.get("drives_as_well")
        else "does **not** drive as well as the full one: it loses starts the full one survives"
    )
    return [*lines, "", f"The simplified controller {verdict}.", ""]


def inference_lines(folder: Path, model: Mapping[str, Any]) -> list[str]:
    """The arithmetic a CNN-bearing bundle's CNN runs in, as its model.json records it (what every command runs).

    Args:
        folder: the bundle folder.
        model: its model.json.

    Returns:
        One Markdown line for a cnn or hybrid bundle; none for a tsk bundle.
    """
    where = {"cnn": "model.json", "hybrid": "cnn/model.json"}.get(str(model.get("kind")))
    if where is None:
        return []
    cnn = model if where == "model.json" else _read_json(folder / where)
    inference = cnn.get("inference") if isinstance(cnn, Mapping) else None
    # a CNN saved before the arithmetic was recorded runs in fp32
    precision = inference.get("precision", "fp32") if isinstance(inference, Mapping) else "fp32"
    return [
        f"- **Inference arithmetic**: {md(precision)} (`inference.precision` in {where}): every command runs the "
        "CNN in it; `xfuzzy evaluate --precision` overrides it and says so."
    ]
