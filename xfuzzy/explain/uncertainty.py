"""How sure the CNN is, carried through the rules: a band of the steering and a flag per decision.

A hybrid's CNN gives one reading per sector; how much that reading would move under changes of the
frame the robot cannot tell apart from noise says how far to trust it. Here the spread comes from
test-time perturbations of each frame (:data:`PERTURBATIONS`: brightness +-15%, a shift of one
pixel left, right or down, i.e. a slightly other exposure or a camera nudged by a pixel), each read
by the same CNN, so an "ensemble" costs :data:`MEMBERS` passes of one network and no training.
Every member's eq. 9 reading goes through the rules: the **band** of the steering is the least and
the largest command over the members, and a decision is **unsure** when the members disagree on the
turn's side or on the deciding rule.

:func:`flag_quality` measures whether the flag means something: on the hybrid's own trajectory, how
often the CNN and the lidar disagree (a sector called in range by one and out by the other, or the
rules' readings more than :data:`DISAGREE_M` apart) on unsure steps against the others (precision,
recall), and the AUC of the band's width as a score of disagreement (0.5: no better than chance).
Beside it, for a multi-task CNN, the in-range classifier's own doubt (:func:`classifier_doubt`: a
sector's probability near 0.5) is scored the same way: a second, free measure of how sure the CNN is.

What it can show: whether the steps where the CNN's reading is fragile are the steps where it is
wrong. What it cannot: a trained ensemble or another perturbation family could rank steps otherwise;
the figures hold for this CNN on this run.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np

from xfuzzy.fuzzy.tsk import TSK

#: The perturbations: (brightness factor, columns shifted right, rows shifted down); the first is the frame.
PERTURBATIONS: tuple[tuple[float, int, int], ...] = (
    (1.0, 0, 0),
    (0.85, 0, 0),
    (1.15, 0, 0),
    (1.0, -1, 0),
    (1.0, 1, 0),
    (1.0, 0, 1),
)
#: Members of the perturbation ensemble (CNN passes per decision).
MEMBERS = len(PERTURBATIONS)
#: The rules' readings of the CNN and the lidar further apart than this (m, in any sector): they disagree.
DISAGREE_M = 0.25


def perturbed(frames: np.ndarray) -> np.ndarray:
    """(MEMBERS, N, H, W, 3) uint8: each frame under every perturbation (edges repeated where shifted)."""
    f = np.asarray(frames)
    if f.dtype != np.uint8 or f.ndim != 4:
        raise ValueError(f"frames: expected uint8 (N, H, W, 3), got {f.dtype} {f.shape}")
    out = np.empty((MEMBERS, *f.shape), dtype=np.uint8)
    for k, (gain, dx, dy) in enumerate(PERTURBATIONS):
        g = np.clip(f.astype(np.float32) * gain, 0, 255).astype(np.uint8) if gain != 1.0 else f
        if dx:
            g = (
                np.concatenate([g[:, :, :1].repeat(dx, 2), g[:, :, :-dx]], axis=2)
                if dx > 0
                else np.concatenate([g[:, :, -dx:], g[:, :, -1:].repeat(-dx, 2)], axis=2)
            )
        if dy:
            g = np.concatenate([g[:, :1].repeat(dy, 1), g[:, :-dy]], axis=1)
        out[k] = g
    return out


def members_readings(estimator: Callable[[np.ndarray], Any], frames: np.ndarray) -> np.ndarray:
    """(MEMBERS, N, 4) eq. 9 readings of every perturbed frame by ``estimator`` (one batch)."""
    stack = perturbed(frames)
    k, n = stack.shape[:2]
    return np.asarray(estimator(stack.reshape(k * n, *stack.shape[2:])), dtype=np.float64).reshape(k, n, -1)


def steering_band(tsk: TSK, readings: np.ndarray) -> dict[str, np.ndarray]:
    """The rules on every member's reading: ``steer`` (N,) of the frame itself, ``low``/``high`` (N,) the
    band, ``unsure`` (N,) the members disagree on the side or the deciding rule, ``spread`` (N, n) the
    range of the rules' readings per sector (m, clamped as the rules read them).

    Args:
        tsk: the rule base.
        readings: (MEMBERS, N, n) from :func:`members_readings` (member 0: the frame itself).

    Returns:
        The arrays above.
    """
    steer, _, rule = tsk.decide(readings)  # (K, N)
    steer, rule = np.asarray(steer), np.asarray(rule)
    clamped = tsk.clamp_inputs(readings)
    sides = np.sign(steer)
    unsure = (sides != sides[:1]).any(axis=0) | (rule != rule[:1]).any(axis=0)
    return {
        "steer": steer[0],
        "low": steer.min(axis=0),
        "high": steer.max(axis=0),
        "unsure": unsure,
        "spread": clamped.max(axis=0) - clamped.min(axis=0),
    }


def disagreement(tsk: TSK, cnn: np.ndarray, lidar: np.ndarray, max_range: float) -> np.ndarray:
    """(N,) the CNN and the lidar disagree: a sector in range for one and out for the other, or the rules'
    readings of the two more than :data:`DISAGREE_M` apart in some sector."""
    c, lid = np.asarray(cnn, dtype=np.float64), np.asarray(lidar, dtype=np.float64)
    call = (c < max_range) != (lid < max_range)
    apart = np.abs(tsk.clamp_inputs(c) - tsk.clamp_inputs(lid)) > DISAGREE_M
    return np.asarray((call | apart).any(axis=1))


def _auc(score: np.ndarray, positive: np.ndarray) -> float | None:
    """The probability that a random positive scores above a random negative (ties count half)."""
    pos, neg = score[positive], score[~positive]
    if not len(pos) or not len(neg):
        return None
    order = np.argsort(np.concatenate([pos, neg]), kind="stable")
    ranks = np.empty(len(order))
    values = np.concatenate([pos, neg])[order]
    i = 0
    while i < len(values):  # average ranks of ties
        j = i
        while j + 1 < len(values) and values[j + 1] == values[i]:
            j += 1
        ranks[order[i : j + 1]] = (i + j) / 2 + 1
        i = j + 1
    return float((ranks[: len(pos)].sum() - len(pos) * (len(pos) + 1) / 2) / (len(pos) * len(neg)))


def flag_quality(unsure: np.ndarray, width: np.ndarray, disagree: np.ndarray) -> dict[str, Any]:
    """How well the flag and the band's width pick out the steps where the CNN and the lidar disagree.

    Args:
        unsure: (N,) the flag.
        width: (N,) the band's width, rad/s (the score).
        disagree: (N,) the truth: the CNN and the lidar disagree.

    Returns:
        ``steps``, ``unsure_share``, ``disagree_share``, ``precision`` (disagreeing among unsure steps),
        ``disagree_when_sure``, ``recall`` (unsure among disagreeing steps) and ``auc`` (None where a
        share is empty).
    """
    u, d = np.asarray(unsure, dtype=bool), np.asarray(disagree, dtype=bool)
    return {
        "steps": len(u),
        "unsure_share": float(u.mean()) if len(u) else 0.0,
        "disagree_share": float(d.mean()) if len(d) else 0.0,
        "precision": float(d[u].mean()) if u.any() else None,
        "disagree_when_sure": float(d[~u].mean()) if (~u).any() else None,
        "recall": float(u[d].mean()) if d.any() else None,
        "auc": _auc(np.asarray(width, dtype=np.float64), d),
    }


#: The in-range classifier's probability within this of 0.5 in some sector: its call is unsure.
MARGIN = 0.2


def classifier_doubt(probability: np.ndarray) -> np.ndarray:
    """(N,) how unsure a multi-task CNN's in-range classifier is: 0.5 minus the smallest distance of a
    sector's probability from 0.5 (0: every call certain, 0.5: a call at even odds). NaN (a regression-only
    CNN) gives NaN.

    >>> classifier_doubt(np.array([[0.99, 0.02, 0.6, 0.9]])).round(2).tolist()
    [0.4]
    """
    p = np.asarray(probability, dtype=np.float64)
    return 0.5 - np.abs(p - 0.5).min(axis=1)


def uncertainty_sentence(q: dict[str, Any]) -> str:
    """:func:`flag_quality`'s figures in one sentence."""
    if q["precision"] is None or q["recall"] is None:
        return (
            f"The perturbation ensemble flagged {q['unsure_share']:.0%} of {q['steps']} steps as unsure; the CNN "
            f"and the lidar disagreed on {q['disagree_share']:.0%}: too few of one kind to measure the flag."
        )
    sure = q["disagree_when_sure"]
    others = "no step was sure" if sure is None else f"against {sure:.0%} on the others"
    auc = (
        ""
        if q["auc"] is None
        else f"; the band's width ranks disagreeing steps above the others with AUC {q['auc']:.2f}"
    )
    doubt = q.get("classifier")
    tail = (
        ""
        if not doubt or doubt.get("auc") is None
        else f" The in-range classifier's own doubt (a sector's probability within {MARGIN:g} of 0.5 on "
        f"{doubt['unsure_share']:.0%} of the steps) ranks them with AUC {doubt['auc']:.2f}, and "
        f"{0.0 if doubt['precision'] is None else doubt['precision']:.0%} of its doubtful steps disagree."
    )
    return _main_sentence(q, others, auc) + tail


def _main_sentence(q: dict[str, Any], others: str, auc: str) -> str:
    """The ensemble's part of :func:`uncertainty_sentence`."""
    return (
        f"The perturbation ensemble ({MEMBERS} readings of each frame) flagged {q['unsure_share']:.0%} of "
        f"{q['steps']} steps as unsure (the turn's side or the deciding rule could change). On them the CNN and "
        f"the lidar disagreed {q['precision']:.0%} of the time ({others}); the flag caught {q['recall']:.0%} of "
        f"the disagreeing steps{auc}."
    )
