"""The Takagi-Sugeno (TSK) fuzzy controller of the paper (eqs. 1-4, corrected), zero or first order.

Rule i reads: IF d_1 is mu_i1 AND ... AND d_n is mu_in THEN u = a_i (a constant consequent: zero
order, the paper's); first order (consequents (R, n + 1)): THEN u_i = a_i0 + sum_j a_ij d_j, eq. 3 over the u_i.

- Membership (eq. 2, with the square the paper's print drops): ``mu_ij(d) = exp(-((d - m_ij) / s_ij)^2)``.
- Firing strength (eq. 4): ``Phi_i = prod_j mu_ij(d_j)``.
- Output (eq. 3): ``y = sum_i Phi_i a_i / sum_i Phi_i``.

Optional *shoulders* (the authors' lab controller, off by default): within each rule, the input
whose centre is the largest (the last one on ties) has ``mu = 1`` for ``d`` above its centre and
the input whose centre is the smallest (the first one on ties) has ``mu = 1`` for ``d`` below its
centre. They are worked out per rule: nothing carries over from one rule to the next.

Numerics (the underflow rule). Everything is computed in log space: ``log Phi_i = -sum_j z_ij^2``
with ``z_ij = (d_j - m_ij) / s_ij``. The normalised firing strengths ``w_i = Phi_i / sum_k Phi_k``
are a softmax of the log-firing strengths (each is first divided by the largest one), so eq. 3 is
evaluated exactly even where every ``Phi_i`` underflows to 0 in float64 (for example all four
sectors at the sentinel 10 with narrow rules): the output is then still the exact value of eq. 3,
which for inputs far from every rule tends to the consequent of the rule with the largest
log-firing strength. The firing strengths themselves (``exp(log Phi)``) may underflow to 0; use the
log or the normalised ones where that matters. To keep ``sum_j z_ij^2`` finite, ``|z|`` is capped at
``sqrt(max_float / (2 n))`` (about 4.7e153 in float64 for n = 4), which changes nothing short of
absurd inputs (distances beyond about 1e153 m); rules that the capped (or float-rounded) log-firing
strengths cannot tell apart share the weight equally. The output is never NaN for finite inputs
(it is always a convex combination of the rules' commands), and neither is ``input_gradient``; NaN or
infinite inputs raise ``ValueError``.

Input universe (``input_range``, optional). A controller may carry the closed interval its inputs
live in, ``(lo, hi)``; every input is then clamped into it before eq. 2, exactly as FuzzyLite's
``lock-range: true`` does. With the lidar's 3 m range as ``hi``, an out-of-range sector (which reads
the sentinel 10) and a sector that reads just under 3 m both reach the rules as about 3 m: the
input is continuous in the distance and lies where the membership functions can cover it
(``docs/method.md``, "Input universe"). ``None`` (the paper's form) passes inputs through unchanged.

One implementation serves one controller and a swarm of P controllers, in numpy (float64) and in
torch (any floating dtype, differentiable with autograd):

==========================  =================  ===================  ==============
parameters                  inputs             outputs              normalised w
==========================  =================  ===================  ==============
centres (R, n)              (n,)               ()                   (R,)
centres (R, n)              (B, n)             (B,)                 (B, R)
centres (P, R, n) (swarm)   (P, n)             (P,)                 (P, R)
centres (P, R, n) (swarm)   (P, B, n)          (P, B)               (P, B, R)
==========================  =================  ===================  ==============

Particle layout (MO-VBPSO): a controller is a vector of length ``R * (2n + 1)`` (90 for R = 10,
n = 4); for each rule in turn: its n centres, then its n widths, then its consequent.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from xfuzzy.fuzzy.kernels import (
    _gradient,
    _log_firing,
    _normalised,
    _standardised_distances,
    _z_cap,
    broadcast_inputs,
    check_input_range,
    check_names,
    check_shapes,
    rule_outputs,
    shoulder_masks,
)
from xfuzzy.fuzzy.names import DEFAULT_OUTPUT_NAME, SENTINEL_UNIVERSE, default_input_names
from xfuzzy.fuzzy.particles import ParticleBounds, parameters_to_particles, particles_to_parameters

FloatArray = NDArray[np.float64]
BoolArray = NDArray[np.bool_]


def input_universe(tsk: TSK) -> tuple[float, float]:
    """The interval a controller's inputs live in: its ``input_range``, else :data:`SENTINEL_UNIVERSE`.

    >>> input_universe(TSK([[1.0]], [[1.0]], [0.0])), input_universe(TSK([[1.0]], [[1.0]], [0.0], input_range=(0, 3)))
    ((0.0, 10.0), (0.0, 3.0))
    """
    return SENTINEL_UNIVERSE if tsk.input_range is None else tsk.input_range


# ----------------------------------------------------------------------------------------------
# The controller
# ----------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class Inference:
    """Everything an explanation of one evaluation needs (numpy arrays or torch tensors).

    ``lead + batch`` is the input's shape without its last axis (see the module's shape table).
    """

    membership_degrees: Any  # lead + batch + (R, n), eq. 2
    log_firing_strengths: Any  # lead + batch + (R,), log of eq. 4 (never -inf for finite inputs)
    firing_strengths: Any  # lead + batch + (R,), eq. 4 (may underflow to 0)
    normalised_firing_strengths: Any  # lead + batch + (R,), Phi_i / sum_k Phi_k, sums to 1
    output: Any  # lead + batch, eq. 3


@dataclass(frozen=True, eq=False)
class TSK:
    """A TSK rule base with Gaussian memberships (zero order, the paper's, or first order), or a swarm of P.

    Args:
        centres: m, (R, n) for one controller or (P, R, n) for a swarm; metres.
        widths: s, same shape, strictly positive; metres.
        consequents: a, (R,) or (P, R); the steering command of each rule (rad/s, positive = left).
            First-order rules (R, n + 1) or (P, R, n + 1): each rule's command is
            ``a_i0 + sum_j a_ij d_j`` on the inputs as the rules read them (clamped to
            ``input_range``), column 0 the constant (rad/s), column j the slope on input j (rad/s per m).
        input_names: one name per input (identifiers); default S1..Sn.
        output_name: the output's name (an identifier); default "steer".
        shoulders: whether the per-rule lab-style shoulders are used (module doc); default False.
        input_range: ``(lo, hi)``, the input universe every input is clamped into before eq. 2
            (FuzzyLite's ``lock-range``; module doc); default None (no clamping, the paper's form).

    The arrays are copied to read-only float64. Evaluation methods accept numpy array-likes (float64
    results) or torch tensors (results in the tensor's dtype and device, differentiable).

    A 2-rule, 1-input example: at d = 1 both rules fire exp(-1), so the output is the mean of the
    consequents.

    >>> tsk = TSK(centres=[[0.0], [2.0]], widths=[[1.0], [1.0]], consequents=[1.0, -1.0], input_names=("d",))
    >>> float(tsk.output([1.0]))
    0.0
    >>> tsk.firing_strengths([1.0]).round(4)
    array([0.3679, 0.3679])
    >>> tsk.output([[0.0], [2.0]]).round(4)
    array([ 0.964, -0.964])
    """

    centres: FloatArray
    widths: FloatArray
    consequents: FloatArray
    input_names: tuple[str, ...] = ()
    output_name: str = DEFAULT_OUTPUT_NAME
    shoulders: bool = False
    input_range: tuple[float, float] | None = None
    _above: BoolArray = field(init=False, repr=False)
    _below: BoolArray = field(init=False, repr=False)

    def __post_init__(self) -> None:
        m = _readonly(self.centres, "centres")
        s = _readonly(self.widths, "widths")
        a = _readonly(self.consequents, "consequents")
        check_shapes(m, s, a)
        if not isinstance(self.shoulders, bool):
            raise ValueError(f"shoulders must be a bool; got {self.shoulders!r}")
        names = check_names(tuple(self.input_names) or default_input_names(m.shape[-1]), self.output_name, m.shape[-1])
        universe = check_input_range(self.input_range)
        above, below = shoulder_masks(m)
        for attr, value in (
            ("input_range", universe),
            ("centres", m),
            ("widths", s),
            ("consequents", a),
            ("input_names", names),
            ("_above", above),
            ("_below", below),
        ):
            object.__setattr__(self, attr, value)

    # -- shape and identity -------------------------------------------------------------------

    @property
    def n_rules(self) -> int:
        """R, the number of rules."""
        return int(self.centres.shape[-2])

    @property
    def n_inputs(self) -> int:
        """n, the number of inputs."""
        return int(self.centres.shape[-1])

    @property
    def order(self) -> int:
        """0: each rule's command is a constant (the paper's); 1: ``a_i0 + sum_j a_ij d_j`` (first order)."""
        return int(self.consequents.ndim == self.centres.ndim)

    @property
    def first_order(self) -> bool:
        """Whether the rules' commands are linear in the inputs (:attr:`order` 1)."""
        return self.order == 1

    def rule_outputs(self, inputs: Any) -> Any:
        """Each rule's command u_i at ``inputs`` (clamped), lead + batch + (R,): a_i, or ``a_i0 + sum_j a_ij d_j``."""
        xp, x, _, _, a, _, _ = self._prepare(inputs)
        u = rule_outputs(x, a, self.first_order)
        return u if self.first_order else xp.broadcast_to(u, (*x.shape[:-1], self.n_rules))

    def centre_commands(self) -> FloatArray:
        """Each rule's command at its own centres, (R,) or (P, R): the consequent a_i (zero order), or
        ``a_i0 + sum_j a_ij m_ij`` (first order: what the rule says where it fires fully)."""
        if not self.first_order:
            return self.consequents
        a = self.consequents
        return np.asarray(a[..., 0] + (a[..., 1:] * self.centres).sum(-1))

    @property
    def swarm_size(self) -> int | None:
        """P for a swarm, None for one controller."""
        return int(self.centres.shape[0]) if self.centres.ndim == 3 else None

    @property
    def is_swarm(self) -> bool:
        """Whether this holds P controllers."""
        return self.centres.ndim == 3

    def __repr__(self) -> str:
        return (
            f"TSK(n_rules={self.n_rules}, n_inputs={self.n_inputs}, swarm_size={self.swarm_size}, "
            f"input_names={self.input_names}, output_name={self.output_name!r}, shoulders={self.shoulders}, "
            f"input_range={self.input_range})"
        )

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, TSK):
            return NotImplemented
        return (
            self.input_names == other.input_names
            and self.output_name == other.output_name
            and self.shoulders == other.shoulders
            and self.input_range == other.input_range
            and all(np.array_equal(getattr(self, k), getattr(other, k)) for k in ("centres", "widths", "consequents"))
        )

    __hash__ = None  # type: ignore[assignment]

    # -- construction -------------------------------------------------------------------------

    @classmethod
    def from_particles(
        cls,
        particles: ArrayLike,
        n_inputs: int = 4,
        *,
        input_names: Sequence[str] = (),
        output_name: str = DEFAULT_OUTPUT_NAME,
        shoulders: bool = False,
        input_range: tuple[float, float] | None = None,
        order: int = 0,
    ) -> TSK:
        """Build one controller from a particle (D,) or a swarm from a particle matrix (P, D)
        (``order=1``: first-order rules, the layout of :mod:`xfuzzy.fuzzy.particles`).

        >>> swarm = TSK.from_particles(np.random.default_rng(0).uniform(0.3, 1.0, (50, 90)))
        >>> swarm.swarm_size, swarm.n_rules, swarm.n_inputs
        (50, 10, 4)
        """
        x = np.asarray(particles, dtype=np.float64)
        if x.ndim not in (1, 2):
            raise ValueError(f"particles must be (D,) or (P, D); got shape {x.shape}")
        m, s, a = particles_to_parameters(x, n_inputs, order)
        return cls(m, s, a, tuple(input_names), output_name, shoulders, input_range)

    def to_particles(self) -> FloatArray:
        """Return the particle (D,) of one controller or the particle matrix (P, D) of a swarm."""
        return parameters_to_particles(self.centres, self.widths, self.consequents)

    @classmethod
    def uniform(
        cls,
        rng: np.random.Generator,
        n_rules: int = 10,
        n_inputs: int = 4,
        *,
        swarm_size: int | None = None,
        bounds: ParticleBounds | None = None,
        shoulders: bool = False,
        input_range: tuple[float, float] | None = None,
    ) -> TSK:
        """Draw a controller (or a swarm of ``swarm_size``) uniformly inside ``bounds``."""
        b = bounds if bounds is not None else ParticleBounds()
        x = b.sample(rng, 1 if swarm_size is None else swarm_size, n_rules, n_inputs)
        return cls.from_particles(
            x[0] if swarm_size is None else x, n_inputs, shoulders=shoulders, input_range=input_range
        )

    def controller(self, p: int) -> TSK:
        """Return controller p of a swarm as a TSK of its own."""
        if not self.is_swarm:
            raise ValueError("controller(p) needs a swarm; this TSK holds one controller")
        return TSK(
            self.centres[p],
            self.widths[p],
            self.consequents[p],
            self.input_names,
            self.output_name,
            self.shoulders,
            self.input_range,
        )

    def with_input_range(self, input_range: tuple[float, float] | None) -> TSK:
        """Return the same rule base reading its inputs clamped to ``input_range`` (None: unclamped)."""
        return TSK(
            self.centres,
            self.widths,
            self.consequents,
            self.input_names,
            self.output_name,
            self.shoulders,
            input_range,
        )

    @classmethod
    def stack(cls, controllers: Sequence[TSK]) -> TSK:
        """Stack single controllers with the same names, shoulders and input range into a swarm."""
        if not controllers or any(c.is_swarm for c in controllers):
            raise ValueError("stack needs a non-empty sequence of single controllers")
        first = controllers[0]
        for c in controllers:
            if (c.input_names, c.output_name, c.shoulders, c.input_range) != (
                first.input_names,
                first.output_name,
                first.shoulders,
                first.input_range,
            ):
                raise ValueError("stacked controllers must share input/output names, shoulders and input range")
        return cls(
            np.stack([c.centres for c in controllers]),
            np.stack([c.widths for c in controllers]),
            np.stack([c.consequents for c in controllers]),
            first.input_names,
            first.output_name,
            first.shoulders,
            first.input_range,
        )

    # -- evaluation ---------------------------------------------------------------------------

    def membership_degrees(self, inputs: Any) -> Any:
        """Return mu_ij(d_j) (eq. 2) with shape lead + batch + (R, n)."""
        xp, x, m, s, _, above, below = self._prepare(inputs)
        z = _standardised_distances(xp, x, m, s, above, below)
        return xp.exp(-(z * z))

    def log_firing_strengths(self, inputs: Any) -> Any:
        """Return log Phi_i = -sum_j z_ij^2 (log of eq. 4), lead + batch + (R,); never -inf."""
        xp, x, m, s, _, above, below = self._prepare(inputs)
        return _log_firing(_standardised_distances(xp, x, m, s, above, below))

    def firing_strengths(self, inputs: Any) -> Any:
        """Return Phi_i = prod_j mu_ij (eq. 4), lead + batch + (R,); may underflow to 0."""
        xp, x, m, s, _, above, below = self._prepare(inputs)
        return xp.exp(_log_firing(_standardised_distances(xp, x, m, s, above, below)))

    def normalised_firing_strengths(self, inputs: Any) -> Any:
        """Return w_i = Phi_i / sum_k Phi_k, lead + batch + (R,), exact under underflow (module doc)."""
        xp, x, m, s, _, above, below = self._prepare(inputs)
        return _normalised(xp, _log_firing(_standardised_distances(xp, x, m, s, above, below)))

    def output(self, inputs: Any) -> Any:
        """Return the steering command y = sum_i Phi_i a_i / sum_i Phi_i (eq. 3), shape lead + batch."""
        xp, x, m, s, a, above, below = self._prepare(inputs)
        w = _normalised(xp, _log_firing(_standardised_distances(xp, x, m, s, above, below)))
        return (w * rule_outputs(x, a, self.first_order)).sum(-1)

    __call__ = output

    def output_and_strongest(self, inputs: Any) -> tuple[Any, Any]:
        """Return (output, log of the strongest rule's raw firing ``max_i log Phi_i``), shapes lead + batch.

        One evaluation serves the command and the coverage of the visited input (``interpretability``).
        """
        xp, x, m, s, a, above, below = self._prepare(inputs)
        log_phi = _log_firing(_standardised_distances(xp, x, m, s, above, below))
        w = _normalised(xp, log_phi)
        return (w * rule_outputs(x, a, self.first_order)).sum(-1), xp.amax(log_phi, -1)

    def decide(self, inputs: Any) -> tuple[Any, Any, Any]:
        """Return (output, ``max_i log Phi_i``, the index of the strongest rule), shapes lead + batch.

        The rollouts' one evaluation per step: the command, the coverage of the visited input and
        which rule decided it (``interpretability.EpisodeMeasures`` counts each rule's share).
        """
        xp, x, m, s, a, above, below = self._prepare(inputs)
        log_phi = _log_firing(_standardised_distances(xp, x, m, s, above, below))
        w = _normalised(xp, log_phi)
        u = rule_outputs(x, a, self.first_order)
        return (w * u).sum(-1), xp.amax(log_phi, -1), xp.argmax(log_phi, -1)

    def infer(self, inputs: Any) -> Inference:
        """Evaluate once and return memberships, firing strengths (raw and normalised) and output."""
        xp, x, m, s, a, above, below = self._prepare(inputs)
        z = _standardised_distances(xp, x, m, s, above, below)
        log_phi = _log_firing(z)
        w = _normalised(xp, log_phi)
        return Inference(
            membership_degrees=xp.exp(-(z * z)),
            log_firing_strengths=log_phi,
            firing_strengths=xp.exp(log_phi),
            normalised_firing_strengths=w,
            output=(w * rule_outputs(x, a, self.first_order)).sum(-1),
        )

    def input_gradient(self, inputs: Any) -> Any:
        """Return d steer / d S_j analytically, shape lead + batch + (n,) (the inputs' shape).

        ``d y / d d_j = sum_i w_i (a_i - y) (-2 z_ij / s_ij)``; 0 where a shoulder holds mu at 1
        and where ``d_j`` lies outside ``input_range`` (the clamp is flat there).

        >>> tsk = TSK(centres=[[0.0], [2.0]], widths=[[1.0], [1.0]], consequents=[1.0, -1.0])
        >>> float(tsk.input_gradient([1.0])[0])  # w = 1/2 each: -(2 * 1 + 2 * 1) / 2
        -2.0
        """
        xp, x, m, s, a, above, below = self._prepare(inputs)
        z = _standardised_distances(xp, x, m, s, above, below)
        w = _normalised(xp, _log_firing(z))
        u = rule_outputs(x, a, self.first_order)
        y = (w * u).sum(-1)
        grad = _gradient(z, s, w, u, y, _z_cap(xp, x, self.n_inputs), a[..., 1:] if self.first_order else None)
        if self.input_range is not None:
            raw = inputs if xp is not np else np.asarray(inputs, dtype=np.float64)
            lo, hi = self.input_range
            grad = grad * ((raw >= lo) & (raw <= hi))
        return grad

    def clamp_inputs(self, inputs: ArrayLike) -> FloatArray:
        """Return the inputs as the rules read them: clamped to ``input_range`` (unchanged if None).

        >>> TSK([[1.0]], [[1.0]], [0.0], input_range=(0.0, 3.0)).clamp_inputs([[10.0], [2.5], [-1.0]]).ravel()
        array([3. , 2.5, 0. ])
        """
        x = np.asarray(inputs, dtype=np.float64)
        return x if self.input_range is None else np.clip(x, *self.input_range)

    # -- plumbing -----------------------------------------------------------------------------

    def _prepare(self, inputs: Any) -> tuple[Any, Any, Any, Any, Any, Any, Any]:
        """Check the inputs; return (xp, x, m, s, a, above, below) broadcast to lead + batch."""
        above, below = (self._above, self._below) if self.shoulders else (None, None)
        return broadcast_inputs(inputs, self.centres, self.widths, self.consequents, above, below, self.input_range)


def _readonly(values: ArrayLike, name: str) -> FloatArray:
    """Copy to a read-only float64 array; reject NaN and inf."""
    x = np.array(values, dtype=np.float64)
    if not np.isfinite(x).all():
        raise ValueError(f"{name} must be finite; got NaN or inf")
    x.setflags(write=False)
    return x
