"""Which rule decides which situation: each rule's share of the decisions, where it decides, in words.

A TSK's output is a weighted mean of every rule's consequent, so "the rule that decided" is the
strongest one (the largest firing strength). Over the decisions a controller took, each rule
**owns** the share of them on which it was the strongest; a rule that is the strongest on at least
:data:`~xfuzzy.fuzzy.interpretability.OWNING_SHARE` of them owns a situation, one that never is
decides nothing (``xfuzzy simplify`` removes it). Where a rule decides is read off the inputs of
the decisions it owns: their median per input, with the label of the rule table's scale, and one
plain-language name of the situation (:func:`situation`) from the left sectors' geometry.

Everything here is data; ``reports`` writes the sentences' table.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from xfuzzy.fuzzy.interpretability import OWNING_SHARE
from xfuzzy.fuzzy.labels import LABEL_NAMES, LabelScale, default_scale
from xfuzzy.fuzzy.tsk import TSK

#: S1 (the side-most sector) closer than this (m): too close to the wall.
TOO_CLOSE = 0.6
#: S1 farther than this (m) with nothing ahead: the wall falls away (a convex corner, or too far out).
TOO_FAR = 1.3
#: S4 (straight ahead-left) or S3 closer than these (m): a wall ahead (a concave corner).
WALL_AHEAD_S4, WALL_AHEAD_S3 = 1.5, 1.0


def situation(medians: ArrayLike) -> str:
    """The situation the left sectors' readings (S1..S4, m) describe, in words.

    >>> situation([0.8, 1.0, 1.6, 3.0]), situation([0.8, 0.9, 0.9, 1.0]), situation([2.2, 3.0, 3.0, 3.0])
    ('along the wall', 'a wall ahead (concave corner)', 'the wall falls away (convex corner, or too far out)')
    """
    s = np.asarray(medians, dtype=np.float64)
    s1, s3, s4 = s[0], s[2] if len(s) > 2 else np.inf, s[3] if len(s) > 3 else np.inf
    if s4 < WALL_AHEAD_S4 or s3 < WALL_AHEAD_S3:
        return "a wall ahead (concave corner)"
    if s1 < TOO_CLOSE:
        return "too close to the wall"
    if s1 > TOO_FAR:
        return "the wall falls away (convex corner, or too far out)"
    return "along the wall"


def _words(names: list[str], medians: np.ndarray, scale: LabelScale, top: float | None) -> str:
    parts = []
    for name, m in zip(names, medians, strict=True):
        if top is not None and m >= top - 1e-9:
            parts.append(f"{name} out of range")
        else:
            parts.append(f"{name} {LABEL_NAMES[scale.label(float(m))].lower()} ({m:.2f} m)")
    return ", ".join(parts)


def rule_ownership(tsk: TSK, inputs: ArrayLike, share: float = OWNING_SHARE) -> dict[str, Any]:
    """Each rule's share of the decisions on ``inputs`` (B, n, as the rules read them) and where it decides.

    Returns ``{"steps", "owning_share", "rules_owning", "strongest_fires_0.5", "rules": [...]}`` with
    the rules ordered by their share (largest first); each rule: ``rule`` (numbered from 1),
    ``share``, ``owns`` (share >= ``share``), ``decides`` (share > 0), ``medians`` (per input, m, or
    None), ``where`` (the medians in words), ``situation``, ``firing_median`` (the median raw firing
    strength on the decisions it owns: how strongly it fires where it decides) and ``consequent``.
    """
    x = np.atleast_2d(np.asarray(inputs, dtype=np.float64))
    scale = default_scale(tsk)
    top = tsk.input_range[1] if tsk.input_range is not None else None
    log_phi = np.asarray(tsk.log_firing_strengths(x)) if len(x) else np.zeros((0, tsk.n_rules))
    strongest = np.argmax(log_phi, axis=1) if len(x) else np.zeros(0, dtype=int)
    clamped = np.asarray(tsk.clamp_inputs(x)) if len(x) else x
    rules: list[dict[str, Any]] = []
    for i in range(tsk.n_rules):
        mine = strongest == i
        n_mine = int(mine.sum())
        med = np.median(clamped[mine], axis=0) if n_mine else None
        rules.append(
            {
                "rule": i + 1,
                "share": n_mine / len(x) if len(x) else 0.0,
                "owns": bool(len(x) and n_mine / len(x) >= share),
                "decides": n_mine > 0,
                "medians": None if med is None else med.tolist(),
                "where": None if med is None else _words(list(tsk.input_names), med, scale, top),
                "situation": None if med is None else situation(med),
                "firing_median": float(np.exp(np.median(log_phi[mine, i]))) if n_mine else None,
                "consequent": float(tsk.centre_commands()[i]),  # first order: the command at its centres
            }
        )
    rules.sort(key=lambda r: (-float(r["share"]), int(r["rule"])))
    fires = float(np.mean(log_phi.max(axis=1) >= np.log(0.5))) if len(x) else 0.0
    return {
        "steps": len(x),
        "owning_share": share,
        "rules_owning": sum(r["owns"] for r in rules),
        "strongest_fires_0.5": fires,
        "rules": rules,
    }
