"""Simplifying a rule base on the inputs it actually visits: drop the rules that decide nothing, merge
near-identical terms, refit the consequents.

What Xfuzzy 3's xfsp and pyFUME's GRABS do to a rule base, in three steps, each recorded:

1. **Dead rules.** A rule that is the strongest on fewer than ``min_share`` of the visited inputs
   (by default: on none) owns no decision; it is removed. Its firing still entered every weighted
   mean, so the output moves: step 3 and the closed-loop check (``xfuzzy simplify``) say by how much.
2. **Merged terms.** Per input, two membership functions whose Jaccard similarity over the input's
   universe (:func:`~xfuzzy.fuzzy.interpretability.distinguishability`'s measure) is at least
   ``jaccard`` are one term that no label can tell apart: the most similar pair is replaced by one
   Gaussian (mean centre, mean width of every member) until no pair reaches the threshold. Rules then
   share the term (the same centre and width).
3. **Refitted consequents.** The consequents that reproduce the original controller's commands on
   the visited inputs best, by bounded least squares on the simplified rules' normalised firing
   strengths (eq. 3 is linear in them), kept only where that fits better than the old consequents.

This module works on a rule base and inputs; it never drives a robot. Whether the simplified
controller still drives as well is a closed-loop question: :mod:`xfuzzy.control.simplify` (``xfuzzy
simplify``) evaluates both in every world with the same starts.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from xfuzzy.fuzzy.interpretability import strongest_rule_shares, universe_of
from xfuzzy.fuzzy.tsk import TSK

#: Two terms of one input at least this similar (Jaccard) are merged.
MERGE_JACCARD = 0.8
#: The consequents' bounds (the particle layout's, ``xfuzzy.fuzzy.particles.ParticleBounds``).
CONSEQUENT_BOUNDS = (-3.0, 3.0)


@dataclass(frozen=True)
class Simplification:
    """What :func:`simplify` did: the new rule base and the record of each step."""

    tsk: TSK
    removed_rules: list[int]  # numbered from 1, in the original rule base
    kept_rules: list[int]  # the original numbers of the new rules, in order
    merged_terms: dict[str, list[list[int]]]  # input -> groups of (new) rule numbers now sharing a term
    refitted: bool
    rms_before_refit: float  # rad/s, against the original's commands on the visited inputs
    rms_after: float

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready record (without the rule base)."""
        return {
            "removed_rules": self.removed_rules,
            "kept_rules": self.kept_rules,
            "merged_terms": self.merged_terms,
            "refitted": self.refitted,
            "rms_before_refit": self.rms_before_refit,
            "rms_after": self.rms_after,
            "rules_before": len(self.removed_rules) + len(self.kept_rules),
            "rules_after": len(self.kept_rules),
        }


def _jaccard(mu_a: np.ndarray, mu_b: np.ndarray) -> float:
    union = float(np.maximum(mu_a, mu_b).sum())
    return float(np.minimum(mu_a, mu_b).sum()) / union if union > 0 else 0.0


def _gauss(grid: np.ndarray, centre: float, width: float) -> np.ndarray:
    return np.asarray(np.exp(-(((grid - centre) / width) ** 2)))


def merge_terms(tsk: TSK, jaccard: float = MERGE_JACCARD, points: int = 1201) -> tuple[TSK, dict[str, list[list[int]]]]:
    """Merge the terms of each input whose Jaccard similarity is at least ``jaccard`` (module doc).

    Returns the new rule base and, per input, the groups of rules (numbered from 1) that share a
    merged term. Shoulders are not taken into account (a shouldered rule base is returned unchanged).

    >>> tsk = TSK(centres=[[0.5], [0.52], [2.5]], widths=[[0.4], [0.4], [0.4]], consequents=[1.0, 0.0, -1.0])
    >>> new, groups = merge_terms(tsk)
    >>> new.centres[:, 0].round(2).tolist(), groups
    ([0.51, 0.51, 2.5], {'S1': [[1, 2]]})
    """
    if tsk.shoulders or tsk.n_rules < 2:
        return tsk, {}
    lo, hi = universe_of(tsk)
    grid = np.linspace(lo, hi, points)
    centres, widths = tsk.centres.copy(), tsk.widths.copy()
    merged: dict[str, list[list[int]]] = {}
    for j, name in enumerate(tsk.input_names):
        groups: list[list[int]] = []  # rules sharing one term: the identical ones to start with
        for i in range(tsk.n_rules):
            same = next(
                (g for g in groups if centres[g[0], j] == centres[i, j] and widths[g[0], j] == widths[i, j]), None
            )
            if same is None:
                groups.append([i])
            else:
                same.append(i)
        while len(groups) > 1:
            terms = [(float(np.mean(centres[g, j])), float(np.mean(widths[g, j]))) for g in groups]
            mus = [_gauss(grid, m, s) for m, s in terms]
            best, pair = -1.0, (0, 0)
            for a in range(len(groups)):
                for b in range(a + 1, len(groups)):
                    sim = _jaccard(mus[a], mus[b])
                    if sim > best:
                        best, pair = sim, (a, b)
            if best < jaccard:
                break
            a, b = pair
            groups[a] = sorted(groups[a] + groups[b])
            del groups[b]
            g = groups[a]
            centres[g, j], widths[g, j] = np.mean(centres[g, j]), np.mean(widths[g, j])
        shared = [[i + 1 for i in g] for g in groups if len(g) > 1]
        if shared:
            merged[name] = shared
    return _with(tsk, centres, widths, tsk.consequents), merged


def _with(tsk: TSK, centres: np.ndarray, widths: np.ndarray, consequents: np.ndarray) -> TSK:
    return TSK(centres, widths, consequents, tsk.input_names, tsk.output_name, tsk.shoulders, tsk.input_range)


def refit_consequents(
    tsk: TSK, inputs: ArrayLike, targets: ArrayLike, bounds: tuple[float, float] = CONSEQUENT_BOUNDS
) -> TSK:
    """The consequents (within ``bounds``) that best reproduce ``targets`` (B,) on ``inputs`` (B, n),
    by bounded least squares: eq. 3 is linear in them given the normalised firing strengths."""
    from scipy.optimize import lsq_linear

    x = np.asarray(inputs, dtype=np.float64)
    w = np.asarray(tsk.normalised_firing_strengths(x))  # (B, R)
    if tsk.first_order:  # eq. 3 is linear in every coefficient: columns [w_i, w_i S_1, ..., w_i S_n] per rule
        basis = np.c_[np.ones(len(x)), tsk.clamp_inputs(x)]  # (B, n + 1)
        w = (w[:, :, None] * basis[:, None, :]).reshape(len(x), -1)  # (B, R (n + 1))
    fit = lsq_linear(w, np.asarray(targets, dtype=np.float64), bounds=bounds, method="bvls")
    return _with(tsk, tsk.centres, tsk.widths, np.asarray(fit.x).reshape(tsk.consequents.shape))


def _rms(tsk: TSK, inputs: np.ndarray, targets: np.ndarray) -> float:
    return float(np.sqrt(np.mean((np.asarray(tsk.output(inputs)) - targets) ** 2)))


def simplify(
    tsk: TSK,
    inputs: ArrayLike,
    *,
    min_share: float = 0.0,
    jaccard: float = MERGE_JACCARD,
    refit: bool = True,
    remove: bool = True,
) -> Simplification:
    """Simplify a single rule base on the inputs it visited (B, n), as the rules read them (module doc).

    Args:
        tsk: one controller (not a swarm).
        inputs: visited inputs (B, n); the controller's own ``input_range`` clamps them as it drives.
        min_share: rules that are the strongest on at most this share of ``inputs`` are removed
            (0: only those that never are). At least one rule is always kept.
        jaccard: terms of one input at least this similar are merged (above 1: none are).
        refit: refit the consequents (kept only where they fit the original commands better).
        remove: remove the dead rules (False: keep every rule, merge terms only).
    """
    if tsk.is_swarm:
        raise ValueError("simplify: expected one controller, got a swarm")
    x = np.atleast_2d(np.asarray(inputs, dtype=np.float64))
    if len(x) == 0:
        raise ValueError("simplify: expected visited inputs, got none")
    target = np.asarray(tsk.output(x))
    shares = strongest_rule_shares(tsk, x)
    if not 0.0 <= min_share < 1.0:
        raise ValueError(f"min_share: expected a share in [0, 1), got {min_share}")
    keep = [i for i in range(tsk.n_rules) if shares[i] > min_share or not remove]
    if not keep:
        keep = [int(np.argmax(shares))]
    kept = _with(tsk, tsk.centres[keep], tsk.widths[keep], tsk.consequents[keep])
    merged_tsk, merged = merge_terms(kept, jaccard)
    rms_plain = _rms(merged_tsk, x, target)
    result, refitted, rms = merged_tsk, False, rms_plain
    if refit:
        candidate = refit_consequents(merged_tsk, x, target)
        rms_fit = _rms(candidate, x, target)
        if rms_fit < rms_plain:
            result, refitted, rms = candidate, True, rms_fit
    return Simplification(
        tsk=result,
        removed_rules=[i + 1 for i in range(tsk.n_rules) if i not in keep],
        kept_rules=[i + 1 for i in keep],
        merged_terms=merged,
        refitted=refitted,
        rms_before_refit=rms_plain,
        rms_after=rms,
    )
