"""Interpretability measures of a TSK rule base over the inputs it actually visits.

After the complexity vs semantic taxonomy of rule-base interpretability (Gacto, Alcala and Herrera,
2011), four measures an explanation of this controller depends on:

- **coverage(eps)**: the fraction of visited inputs where the strongest rule's *raw* firing strength
  ``max_i Phi_i = max_i prod_j mu_ij`` is at least ``eps`` (0.1 and 0.5 are reported). Below it, no
  rule describes the input: the normalised strengths still sum to 1, so the controller then acts as
  a nearest-prototype switch and a rule's label ("S2 is Medium") says little about what decided.
- **rules used**: how many rules are the strongest one on at least 1% of the decisions (a semantic
  measure of how much of the rule base the behaviour needs).
- **distinguishability**: per input, the largest Jaccard similarity ``sum min(mu_a, mu_b) / sum
  max(mu_a, mu_b)`` between two of its membership functions over the input universe (1: two
  identical terms that no label can tell apart).
- **chattering**: the share of steps on which the steering swings across the band ``[-0.1, 0.1]``
  rad/s (a swing counts when the command leaves the band on the side opposite to where it last left
  it, so a slow sweep from -0.5 to +0.5 over several steps is one swing, and values inside the band
  count for nothing), and the mean ``|u_t - u_{t-1}|`` per step (rad/s).

:class:`EpisodeMeasures` accumulates the per-robot counts step by step (the rollouts use it for the
training pressure, ``control/objectives``); the functions below run the same accumulator over a
recorded sequence, so one definition serves both.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from xfuzzy.fuzzy.tsk import TSK

#: The coverage levels every report gives.
COVERAGE_LEVELS = (0.1, 0.5)
#: The band the steering must cross to count as a swing (rad/s).
SWING_BAND = 0.1
#: A rule is "used" when it is the strongest on at least this share of the decisions.
USED_SHARE = 0.01
#: A rule "owns a situation" when it is the strongest on at least this share of the decisions.
OWNING_SHARE = 0.05


class EpisodeMeasures:
    """Per-robot counts of covered steps, swings and command changes, added step by step.

    Args:
        n: number of robots.
        eps: the coverage level (raw firing strength of the strongest rule).
        band: the swing band half-width (rad/s).

    >>> acc = EpisodeMeasures(1)
    >>> for u, strongest in [(-1.0, 0.5), (1.0, 0.5), (0.05, 0.01), (1.0, 0.2)]:
    ...     acc.add(np.array([u]), np.log([strongest]), np.array([True]))
    >>> acc.coverage().tolist(), acc.swing_rate().tolist(), acc.mean_abs_change().round(3).tolist()
    ([0.75], [0.3333333333333333], [1.3])
    """

    def __init__(self, n: int, eps: float = COVERAGE_LEVELS[0], band: float = SWING_BAND, n_rules: int = 0) -> None:
        if not (0.0 < eps <= 1.0):
            raise ValueError(f"eps: expected a firing strength in (0, 1], got {eps}")
        self.log_eps = math.log(eps)
        self.rule_counts = np.zeros((n, n_rules), dtype=np.int64)  # (N, R) decisions each rule was strongest on
        self.in_band = np.zeros(n, dtype=np.int64)  # decisions taken with the side wall in the following band
        self.band = float(band)
        self.steps = np.zeros(n, dtype=np.int64)
        self.covered = np.zeros(n, dtype=np.int64)
        self.swings = np.zeros(n, dtype=np.int64)
        self.abs_change = np.zeros(n)
        self._side = np.zeros(n, dtype=np.int8)  # -1 / +1: where the command last left the band; 0: not yet
        self._last = np.zeros(n)

    def add(
        self,
        steer: np.ndarray,
        log_strongest: np.ndarray,
        running: np.ndarray,
        rule: np.ndarray | None = None,
        in_band: np.ndarray | None = None,
    ) -> None:
        """Count one decision of the robots ``running`` (N,): their command, ``max_i log Phi_i``,
        where the accumulator counts rules (``n_rules``) the index of the strongest rule (N,), and
        whether the side wall lay in the following band (N,) bool (``control/following``)."""
        u = np.asarray(steer, dtype=np.float64)
        run = np.asarray(running, dtype=bool)
        if in_band is not None:
            self.in_band += run & np.asarray(in_band, dtype=bool)
        if rule is not None and self.rule_counts.shape[1]:
            idx = np.flatnonzero(run)
            np.add.at(self.rule_counts, (idx, np.asarray(rule)[idx]), 1)
        self.covered += run & (np.asarray(log_strongest) >= self.log_eps)
        side = np.where(u > self.band, 1, np.where(u < -self.band, -1, 0)).astype(np.int8)
        self.swings += run & (side != 0) & (self._side != 0) & (side != self._side)
        self._side = np.where(run & (side != 0), side, self._side)
        self.abs_change += np.where(run & (self.steps > 0), np.abs(u - self._last), 0.0)
        self._last = np.where(run, u, self._last)
        self.steps += run

    def coverage(self) -> np.ndarray:
        """(N,) the share of each robot's decisions with a rule firing at least ``eps`` (1 before any)."""
        return np.where(self.steps > 0, self.covered / np.maximum(self.steps, 1), 1.0)

    def swing_rate(self) -> np.ndarray:
        """(N,) swings per step change (``steps - 1``); 0 for fewer than two steps."""
        return self.swings / np.maximum(self.steps - 1, 1)

    def mean_abs_change(self) -> np.ndarray:
        """(N,) mean |u_t - u_{t-1}| per step change (rad/s)."""
        return self.abs_change / np.maximum(self.steps - 1, 1)

    def following_share(self) -> np.ndarray:
        """(N,) the share of each robot's decisions taken with the side wall in the following band
        (1 before any)."""
        return np.where(self.steps > 0, self.in_band / np.maximum(self.steps, 1), 1.0)

    def owning_rules(self, share: float = OWNING_SHARE) -> np.ndarray:
        """(N,) how many rules were the strongest on at least ``share`` of each robot's decisions
        (the rule count given at construction; 0 where no rule was counted)."""
        shares = self.rule_counts / np.maximum(self.steps, 1)[:, None]
        return np.sum(shares >= share, axis=1)


def coverage(tsk: TSK, inputs: ArrayLike, eps: float = COVERAGE_LEVELS[0]) -> float:
    """The share of ``inputs`` (B, n) where the strongest rule's raw firing strength is at least ``eps``.

    >>> tsk = TSK(centres=[[0.0], [2.0]], widths=[[1.0], [1.0]], consequents=[1.0, -1.0])
    >>> coverage(tsk, [[0.0], [1.0], [5.0], [9.0]], eps=0.3)  # exp(-1) = 0.37 at 1.0; exp(-9) at 5.0
    0.5
    """
    x = np.atleast_2d(np.asarray(inputs, dtype=np.float64))
    if len(x) == 0:
        return 1.0
    _, strongest = tsk.output_and_strongest(x)
    return float(np.mean(strongest >= math.log(eps)))


def strongest_rule_shares(tsk: TSK, inputs: ArrayLike) -> np.ndarray:
    """(R,) the share of ``inputs`` (B, n) on which each rule has the largest firing strength."""
    x = np.atleast_2d(np.asarray(inputs, dtype=np.float64))
    if len(x) == 0:
        return np.zeros(tsk.n_rules)
    top = np.argmax(tsk.log_firing_strengths(x), axis=-1)
    return np.bincount(top, minlength=tsk.n_rules) / len(x)


def rules_used(tsk: TSK, inputs: ArrayLike, share: float = USED_SHARE) -> int:
    """How many rules are the strongest on at least ``share`` of the decisions.

    >>> tsk = TSK(centres=[[0.0], [2.0], [9.0]], widths=[[1.0], [1.0], [1.0]], consequents=[1.0, -1.0, 0.0])
    >>> rules_used(tsk, [[0.1], [0.2], [1.9]])
    2
    """
    return int(np.sum(strongest_rule_shares(tsk, inputs) >= share))


def universe_of(tsk: TSK) -> tuple[float, float]:
    """The input universe: the controller's ``input_range``, else the rules' span m +- 3 s."""
    if tsk.input_range is not None:
        return tsk.input_range
    return float(np.min(tsk.centres - 3 * tsk.widths)), float(np.max(tsk.centres + 3 * tsk.widths))


def distinguishability(tsk: TSK, points: int = 1201) -> dict[str, Any]:
    """The largest Jaccard similarity between two membership functions of each input, over its universe.

    Returns ``{"max": float, "per_input": {name: float}, "pairs": {name: [rule_a, rule_b]}}`` (rules
    numbered from 1). Shoulders are taken into account. Computed on ``points`` evenly spaced points.
    Rules that share a term (the same membership function, as ``xfuzzy simplify`` leaves merged terms)
    use one term of the input: it is compared with the others once, not with itself.

    >>> tsk = TSK(centres=[[0.5], [0.52], [2.5]], widths=[[0.4], [0.4], [0.4]], consequents=[1.0, 0.0, -1.0])
    >>> d = distinguishability(tsk)
    >>> round(d["max"], 2), d["pairs"]["S1"]
    (0.95, [1, 2])
    >>> shared = TSK(centres=[[0.5], [0.5], [2.5]], widths=[[0.4], [0.4], [0.4]], consequents=[1.0, 0.0, -1.0])
    >>> round(distinguishability(shared)["max"], 6)  # rules 1 and 2 share one term
    0.0
    """
    if tsk.n_rules < 2:
        return {"max": 0.0, "per_input": dict.fromkeys(tsk.input_names, 0.0), "pairs": {}}
    lo, hi = universe_of(tsk)
    grid = np.linspace(lo, hi, points)
    mu = tsk.with_input_range(None).membership_degrees(np.repeat(grid[:, None], tsk.n_inputs, axis=1))  # (G, R, n)
    per_input: dict[str, float] = {}
    pairs: dict[str, list[int]] = {}
    for j, name in enumerate(tsk.input_names):
        _, first = np.unique(np.round(mu[:, :, j].T, 12), axis=0, return_index=True)
        terms = np.sort(first)  # one rule per distinct term of this input
        if len(terms) < 2:
            per_input[name] = 0.0
            continue
        m = mu[:, terms, j]  # (G, distinct terms)
        ia, ib = np.triu_indices(len(terms), k=1)
        a, b = terms[ia], terms[ib]
        m = mu[:, :, j]  # (G, R)
        inter = np.minimum(m[:, a], m[:, b]).sum(0)
        union = np.maximum(m[:, a], m[:, b]).sum(0)
        jac = np.where(union > 0, inter / np.where(union > 0, union, 1.0), 0.0)
        k = int(np.argmax(jac))
        per_input[name] = float(jac[k])
        pairs[name] = [int(a[k]) + 1, int(b[k]) + 1]
    return {"max": max(per_input.values()), "per_input": per_input, "pairs": pairs}


def chattering(steer: ArrayLike, band: float = SWING_BAND) -> tuple[float, float]:
    """(swing rate, mean |change| per step) of one command sequence (T,) (module doc).

    >>> chattering([-1.0, 1.0, -1.0, 1.0])
    (1.0, 2.0)
    >>> chattering([-0.5, 0.0, 0.05, 0.5, 0.5])  # one slow sweep across the band
    (0.25, 0.25)
    """
    u = np.asarray(steer, dtype=np.float64).reshape(-1)
    acc = EpisodeMeasures(1, band=band)
    for value in u:
        acc.add(np.array([value]), np.zeros(1), np.array([True]))
    return float(acc.swing_rate()[0]), float(acc.mean_abs_change()[0])


@dataclass(frozen=True)
class InterpretabilityReport:
    """The measures of one controller over the episodes of an evaluation."""

    coverage: dict[str, float]  # "0.1", "0.5" -> share of visited inputs
    rules_used: int
    rules_owning: int  # rules that are the strongest on at least OWNING_SHARE of the decisions
    strongest_rule_shares: list[float]  # (R,)
    distinguishability: dict[str, Any]
    swing_rate_mean: float
    swing_rate_max: float
    mean_abs_change_mean: float  # rad/s per step, averaged over the episodes
    mean_abs_change_max: float
    steps: int

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready plain data."""
        return {
            "coverage": dict(self.coverage),
            "rules_used": self.rules_used,
            "rules_owning": self.rules_owning,
            "owning_share": OWNING_SHARE,
            "strongest_rule_shares": list(self.strongest_rule_shares),
            "distinguishability": self.distinguishability,
            "swing_rate_mean": self.swing_rate_mean,
            "swing_rate_max": self.swing_rate_max,
            "mean_abs_change_mean": self.mean_abs_change_mean,
            "mean_abs_change_max": self.mean_abs_change_max,
            "steps": self.steps,
            "swing_band": SWING_BAND,
            "used_share": USED_SHARE,
        }


def measure(tsk: TSK, inputs: Sequence[ArrayLike], steers: Sequence[ArrayLike]) -> InterpretabilityReport:
    """The measures over episodes: ``inputs[k]`` (T_k, n) as the sensors gave them, ``steers[k]`` (T_k,).

    Coverage and rule use pool every visited input; chattering is per episode (mean and worst).
    """
    pooled = [np.asarray(x, dtype=np.float64).reshape(-1, tsk.n_inputs) for x in inputs]
    x = np.concatenate(pooled) if pooled else np.zeros((0, tsk.n_inputs))
    chat = [chattering(u) for u in steers if len(np.asarray(u)) > 0] or [(0.0, 0.0)]
    swings, changes = zip(*chat, strict=True)
    return InterpretabilityReport(
        coverage={str(eps): coverage(tsk, x, eps) for eps in COVERAGE_LEVELS},
        rules_used=rules_used(tsk, x),
        rules_owning=rules_used(tsk, x, OWNING_SHARE),
        strongest_rule_shares=strongest_rule_shares(tsk, x).tolist(),
        distinguishability=distinguishability(tsk),
        swing_rate_mean=float(np.mean(swings)),
        swing_rate_max=float(np.max(swings)),
        mean_abs_change_mean=float(np.mean(changes)),
        mean_abs_change_max=float(np.max(changes)),
        steps=len(x),
    )
