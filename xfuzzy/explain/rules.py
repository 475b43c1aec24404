"""Fuzzy explanations: firing-strength traces along a trajectory, rule usage, the eq. 3 check, and
membership-function curves with their linguistic labels (Table II).

All results are plain data (dataclasses of numpy arrays with ``to_dict``); plotting is the report's.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from xfuzzy.explain.jsonable import jsonable
from xfuzzy.fuzzy.labels import LABEL_NAMES, LabelScale, centre_labels, rule_table
from xfuzzy.fuzzy.tsk import TSK

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]


def _single(tsk: TSK) -> None:
    if tsk.is_swarm:
        raise ValueError("tsk: expected one controller, not a swarm; use tsk.controller(p)")


@dataclass(frozen=True, eq=False)
class FiringTrace:
    """Everything the TSK computed at each step of a trajectory.

    Attributes:
        inputs: (T, n) the distances read, m.
        membership_degrees: (T, R, n) mu_ij (eq. 2).
        firing_strengths: (T, R) Phi_i (eq. 4; may underflow to 0).
        log_firing_strengths: (T, R) log Phi_i (never -inf).
        normalised_firing_strengths: (T, R) Phi_i / sum_k Phi_k (sums to 1 at every step).
        outputs: (T,) the steering command (eq. 3), rad/s.
        dominant_rule: (T,) index of the rule with the largest normalised strength.
        consequents: (R,) each rule's command (first order: at its own centres, ``TSK.centre_commands``).
        input_names: n input names.
        rule_names: R rule names (``R1``...).
        rule_commands: (T, R) each rule's command at each step (the consequents, or for first-order rules
            ``a_i0 + sum_j a_ij S_j``): eq. 3 weighs these.
    """

    inputs: FloatArray
    membership_degrees: FloatArray
    firing_strengths: FloatArray
    log_firing_strengths: FloatArray
    normalised_firing_strengths: FloatArray
    outputs: FloatArray
    dominant_rule: IntArray
    consequents: FloatArray
    input_names: tuple[str, ...]
    rule_names: tuple[str, ...]
    rule_commands: FloatArray

    def to_dict(self) -> dict[str, Any]:
        """Return JSON-ready data."""
        return jsonable(self)


def firing_trace(tsk: TSK, inputs: ArrayLike) -> FiringTrace:
    """Evaluate one controller at every step of a trajectory.

    Args:
        tsk: one controller.
        inputs: (T, n) distances, m (the lidar's or the CNN's eq. 9 output).

    >>> tsk = TSK(centres=[[0.0], [2.0]], widths=[[1.0], [1.0]], consequents=[1.0, -1.0])
    >>> tr = firing_trace(tsk, [[0.0], [1.0], [2.0]])
    >>> tr.dominant_rule.tolist(), tr.normalised_firing_strengths[1].tolist()
    ([0, 0, 1], [0.5, 0.5])
    """
    _single(tsk)
    x = np.atleast_2d(np.asarray(inputs, dtype=np.float64))
    inf = tsk.infer(x)
    w = np.asarray(inf.normalised_firing_strengths)  # (T, R)
    return FiringTrace(
        inputs=x,
        membership_degrees=np.asarray(inf.membership_degrees),
        firing_strengths=np.asarray(inf.firing_strengths),
        log_firing_strengths=np.asarray(inf.log_firing_strengths),
        normalised_firing_strengths=w,
        outputs=np.asarray(inf.output),
        dominant_rule=np.argmax(w, axis=1).astype(np.int64),
        consequents=np.asarray(tsk.centre_commands(), dtype=np.float64).copy(),
        input_names=tsk.input_names,
        rule_names=tuple(f"R{i + 1}" for i in range(tsk.n_rules)),
        rule_commands=np.asarray(tsk.rule_outputs(x), dtype=np.float64),
    )


@dataclass(frozen=True, eq=False)
class RuleUsage:
    """Which rules carry the decisions along a trajectory.

    Attributes:
        dominant_share: (R,) share of steps at which each rule has the largest normalised strength.
        mean_normalised_strength: (R,) mean normalised firing strength (sums to 1).
        mean_contribution: (R,) mean of ``w_i * a_i``: the part of the average command due to rule i.
        rule_names: R names.
        steps: T.
    """

    dominant_share: FloatArray
    mean_normalised_strength: FloatArray
    mean_contribution: FloatArray
    rule_names: tuple[str, ...]
    steps: int

    def to_dict(self) -> dict[str, Any]:
        """Return JSON-ready data."""
        return jsonable(self)


def rule_usage(trace: FiringTrace) -> RuleUsage:
    """Summarise a firing trace per rule.

    >>> tsk = TSK(centres=[[0.0], [2.0]], widths=[[1.0], [1.0]], consequents=[1.0, -1.0])
    >>> rule_usage(firing_trace(tsk, [[0.0], [0.2], [2.0]])).dominant_share.round(3).tolist()
    [0.667, 0.333]
    """
    w = trace.normalised_firing_strengths  # (T, R)
    t, r = w.shape
    counts = np.bincount(trace.dominant_rule, minlength=r)
    return RuleUsage(
        dominant_share=counts / max(t, 1),
        mean_normalised_strength=w.mean(axis=0),
        mean_contribution=(w * trace.rule_commands).mean(axis=0),
        rule_names=trace.rule_names,
        steps=t,
    )


@dataclass(frozen=True)
class WeightedSumCheck:
    """The eq. 3 check along a trajectory: output = sum_i w_i a_i at every step, and the trace's consistency.

    Attributes:
        max_abs_error: max over steps of |output - sum_i w_i a_i| (normalised strengths w).
        max_abs_error_raw: max of |output - sum_i Phi_i a_i / sum_i Phi_i| from the raw strengths,
            over the steps where sum Phi_i does not underflow (NaN if it underflows everywhere).
        max_weight_sum_error: max over steps of |sum_i w_i - 1|.
        max_product_error: max of |Phi_i - prod_j mu_ij| (eq. 4 from the recorded memberships).
        underflow_steps: steps where every Phi_i underflowed to 0 (eq. 3 then comes from the logs).
        ok: every error is at most ``tol``.
        tol: the tolerance used.
    """

    max_abs_error: float
    max_abs_error_raw: float
    max_weight_sum_error: float
    max_product_error: float
    underflow_steps: int
    ok: bool
    tol: float


def check_weighted_sum(tsk: TSK, trace: FiringTrace, tol: float = 1e-9) -> WeightedSumCheck:
    """Check that a trace's outputs equal the normalised-strength-weighted sum of ``tsk``'s consequents.

    Args:
        tsk: the controller whose consequents a_i are used.
        trace: a :class:`FiringTrace` (of ``tsk``, or one to be checked against it).
        tol: largest error that passes.

    >>> tsk = TSK(centres=[[0.0], [2.0]], widths=[[1.0], [1.0]], consequents=[1.0, -1.0])
    >>> check_weighted_sum(tsk, firing_trace(tsk, [[0.3], [1.7]])).ok
    True
    """
    _single(tsk)
    a = np.asarray(tsk.rule_outputs(trace.inputs), dtype=np.float64)  # (T, R): a_i, or first order a_i0 + a_i . S
    y = trace.outputs  # (T,)
    w = trace.normalised_firing_strengths  # (T, R)
    phi = trace.firing_strengths  # (T, R)
    err = float(np.max(np.abs(y - (w * a).sum(axis=1)), initial=0.0))
    total = phi.sum(axis=1)
    fine = total > np.finfo(np.float64).tiny
    raw = (phi[fine] * a[fine]).sum(axis=1) / total[fine]
    err_raw = float(np.max(np.abs(y[fine] - raw), initial=0.0)) if fine.any() else float("nan")
    weight_err = float(np.max(np.abs(w.sum(axis=1) - 1.0), initial=0.0))
    product_err = float(np.max(np.abs(phi - trace.membership_degrees.prod(axis=2)), initial=0.0))
    worst = max(err, weight_err, product_err, 0.0 if np.isnan(err_raw) else err_raw)
    return WeightedSumCheck(
        max_abs_error=err,
        max_abs_error_raw=err_raw,
        max_weight_sum_error=weight_err,
        max_product_error=product_err,
        underflow_steps=int((~fine).sum()),
        ok=bool(worst <= tol),
        tol=tol,
    )


@dataclass(frozen=True, eq=False)
class MembershipCurves:
    """Membership-function curves per input, ready to plot with their linguistic labels.

    Attributes:
        x: (G,) distances, m.
        mu: (n, R, G) membership degree of rule i's antecedent on input j at each x.
        centres: (R, n) the Gaussian centres, m.
        widths: (R, n) the Gaussian widths, m.
        labels: (R, n) short labels (VS, S, M, H) of the centres.
        label_names: short label -> full name.
        text: (R, n) ``LABEL(centre, width)`` as in Table II.
        input_names: n input names.
        rule_names: R rule names (``R1``...).
        shoulders: whether the controller's per-rule lab-style shoulders are used.
    """

    x: FloatArray
    mu: FloatArray
    centres: FloatArray
    widths: FloatArray
    labels: tuple[tuple[str, ...], ...]
    label_names: dict[str, str]
    text: tuple[tuple[str, ...], ...]
    input_names: tuple[str, ...]
    rule_names: tuple[str, ...]
    shoulders: bool

    def to_dict(self) -> dict[str, Any]:
        """Return JSON-ready data."""
        return jsonable(self)


def membership_curves(
    tsk: TSK, x: ArrayLike | None = None, scale: LabelScale | None = None, decimals: int = 2
) -> MembershipCurves:
    """Return the membership curves of every rule on every input, with the Table II labels.

    Args:
        tsk: one controller.
        x: (G,) distances to evaluate, m (default 201 points over [0, 10]).
        scale: where the labels change (default :class:`LabelScale`).
        decimals: decimals of the ``LABEL(centre, width)`` text.

    >>> tsk = TSK(centres=[[0.5, 3.0]], widths=[[1.0, 0.5]], consequents=[0.2])
    >>> c = membership_curves(tsk, x=[0.5, 3.0])
    >>> c.mu[:, 0].round(4).tolist()  # (inputs, grid) for rule 1
    [[1.0, 0.0019], [0.0, 1.0]]
    >>> c.labels, c.text
    ((('S', 'M'),), (('S(0.50, 1.00)', 'M(3.00, 0.50)'),))
    """
    _single(tsk)
    grid = np.linspace(0.0, 10.0, 201) if x is None else np.asarray(x, dtype=np.float64).reshape(-1)
    # mu_ij depends only on d_j, so one evaluation with every input at x gives every curve
    probe = np.repeat(grid[:, None], tsk.n_inputs, axis=1)  # (G, n)
    mu = np.asarray(tsk.membership_degrees(probe)).transpose(2, 1, 0)  # (G, R, n) -> (n, R, G)
    table = rule_table(tsk, scale)
    text = tuple(tuple(a.text(decimals) for a in row.antecedents) for row in table.rows)
    labels = centre_labels(tsk.centres, scale)
    return MembershipCurves(
        x=grid,
        mu=mu,
        centres=np.asarray(tsk.centres, dtype=np.float64).copy(),
        widths=np.asarray(tsk.widths, dtype=np.float64).copy(),
        labels=tuple(tuple(str(v) for v in row) for row in labels),
        label_names=dict(LABEL_NAMES),
        text=text,
        input_names=tsk.input_names,
        rule_names=tuple(f"R{i + 1}" for i in range(tsk.n_rules)),
        shoulders=tsk.shoulders,
    )
