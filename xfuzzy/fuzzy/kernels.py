"""The TSK's maths (eqs. 2-4 and the input gradient), written once for numpy and torch.

``xp`` is the numpy or the torch module; the log-space evaluation and the cap on ``|z|`` are
explained in :mod:`xfuzzy.fuzzy.tsk` ("Numerics"). :class:`xfuzzy.fuzzy.tsk.TSK` is the public face.
"""

from __future__ import annotations

import math
import sys
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

BoolArray = NDArray[np.bool_]


def _z_cap(xp: Any, x: Any, n_inputs: int) -> float:
    """Largest |z| whose square summed over the inputs (times 2) stays finite in x's dtype."""
    info = np.finfo(np.float64) if xp is np else xp.finfo(x.dtype)
    return math.sqrt(float(info.max) / (2 * n_inputs))


def _standardised_distances(xp: Any, x: Any, m: Any, s: Any, above: Any, below: Any) -> Any:
    """Return z = (d - m) / s (..., R, n), 0 where a shoulder holds mu at 1, capped (see module doc)."""
    d = x[..., None, :]  # lead + batch + (1, n)
    if xp is np:
        with np.errstate(over="ignore"):  # an overflow to inf is capped below
            z = (d - m) / s  # lead + batch + (R, n)
    else:
        z = (d - m) / s
    if above is not None:
        flat = (above & (d > m)) | (below & (d < m))
        z = xp.where(flat, 0.0, z)
    cap = _z_cap(xp, x, m.shape[-1])
    return xp.clip(z, -cap, cap)


def _log_firing(z: Any) -> Any:
    """log Phi_i = sum_j log mu_ij = -sum_j z_ij^2 (eqs. 2 and 4): (..., R)."""
    return -(z * z).sum(-1)


def _normalised(xp: Any, log_phi: Any) -> Any:
    """w_i = Phi_i / sum_k Phi_k as a softmax of log Phi (exact under underflow): (..., R)."""
    e = xp.exp(log_phi - xp.amax(log_phi, -1)[..., None])  # the largest term is exp(0) = 1
    return e / e.sum(-1)[..., None]


def rule_outputs(x: Any, a: Any, first_order: bool) -> Any:
    """Each rule's command u_i: the constant a_i (zero order: ``a`` lead + (1,)*k + (R,)), or
    ``a_i0 + sum_j a_ij d_j`` (first order: ``a`` lead + (1,)*k + (R, n + 1)) on the inputs ``x``
    lead + batch + (n,) as the rules read them: lead + batch + (R,)."""
    if not first_order:
        return a
    return a[..., 0] + (a[..., 1:] * x[..., None, :]).sum(-1)


def _gradient(z: Any, s: Any, w: Any, u: Any, y: Any, cap: float, slopes: Any = None) -> Any:
    """d y / d d_j = sum_i w_i (u_i - y) d log Phi_i / d d_j (+ sum_i w_i a_ij for first-order rules,
    ``slopes`` the a_ij, lead + (1,)*k + (R, n)), with d log Phi_i / d d_j = -2 z_ij / s_ij."""
    dlog = -2.0 * z / s  # lead + batch + (R, n); 0 where a shoulder holds mu at 1 (z is 0 there)
    dlog = dlog * ((z < cap) & (z > -cap))  # the cap is flat: no slope beyond it
    coeff = w * (u - y[..., None])  # lead + batch + (R,)
    grad = (coeff[..., None] * dlog).sum(-2)  # lead + batch + (n,)
    if slopes is not None:
        grad = grad + (w[..., None] * slopes).sum(-2)
    return grad


def check_shapes(m: NDArray[np.float64], s: NDArray[np.float64], a: NDArray[np.float64]) -> None:
    """Centres (R, n) or (P, R, n), widths of their shape and strictly positive, consequents (R,) or
    (P, R) (zero order) or with n + 1 coefficients a rule (first order); a ``ValueError`` otherwise."""
    if m.ndim not in (2, 3) or m.shape[-1] == 0 or m.shape[-2] == 0:
        raise ValueError(f"centres must be (R, n) or (P, R, n) with R, n >= 1; got shape {m.shape}")
    if s.shape != m.shape:
        raise ValueError(f"widths must have the shape of centres {m.shape}; got {s.shape}")
    if a.shape not in (m.shape[:-1], (*m.shape[:-1], m.shape[-1] + 1)):
        raise ValueError(
            f"consequents must have shape {m.shape[:-1]} (zero order) or {(*m.shape[:-1], m.shape[-1] + 1)} "
            f"(first order: a constant and one slope per input); got {a.shape}"
        )
    if not np.all(s > 0):
        raise ValueError(f"widths must be strictly positive; smallest is {s.min()!r}")


def check_names(names: tuple[str, ...], output_name: str, n_inputs: int) -> tuple[str, ...]:
    """The input names checked against the output's: ``n_inputs`` distinct ASCII identifiers."""
    if len(names) != n_inputs:
        raise ValueError(f"expected {n_inputs} input names; got {len(names)}: {names}")
    for name in (*names, output_name):
        if not (isinstance(name, str) and name.isascii() and name.isidentifier()):
            raise ValueError(f"names must be ASCII identifiers (letters, digits, _); got {name!r}")
    if len(set(names)) != len(names) or output_name in names:
        raise ValueError(f"input and output names must be distinct; got {names} and {output_name!r}")
    return names


def check_input_range(input_range: Any) -> tuple[float, float] | None:
    """An input universe ``(lo, hi)`` as floats, finite with lo < hi (``None`` passes)."""
    if input_range is None:
        return None
    try:
        lo, hi = (float(v) for v in input_range)
    except (TypeError, ValueError):
        raise ValueError(f"input_range must be (lo, hi) numbers; got {input_range!r}") from None
    if not (math.isfinite(lo) and math.isfinite(hi) and lo < hi):
        raise ValueError(f"input_range must be finite with lo < hi; got {input_range!r}")
    return lo, hi


def shoulder_masks(centres: ArrayLike) -> tuple[BoolArray, BoolArray]:
    """Return (above, below) masks (..., R, n): which input of each rule gets each shoulder.

    ``above`` marks, per rule, the input with the largest centre (the last one on ties): its
    membership is 1 for d above the centre. ``below`` marks the input with the smallest centre (the
    first one on ties): its membership is 1 for d below the centre. Each rule is looked at on its
    own. With one input, that input gets both (its membership is then 1 everywhere).

    >>> above, below = shoulder_masks([[1.0, 3.0, 2.0], [4.0, 0.0, 4.0]])
    >>> above.astype(int), below.astype(int)
    (array([[0, 1, 0], [0, 0, 1]]), array([[1, 0, 0], [0, 1, 0]]))
    """
    m = np.asarray(centres, dtype=np.float64)
    n = m.shape[-1]
    last_max = n - 1 - np.argmax(m[..., ::-1], axis=-1)  # (..., R)
    first_min = np.argmin(m, axis=-1)  # (..., R)
    j = np.arange(n)
    return j == last_max[..., None], j == first_min[..., None]


def broadcast_inputs(
    inputs: Any,
    centres: NDArray[np.float64],
    widths: NDArray[np.float64],
    consequents: NDArray[np.float64],
    above: BoolArray | None,
    below: BoolArray | None,
    input_range: tuple[float, float] | None,
) -> tuple[Any, Any, Any, Any, Any, Any, Any]:
    """Check a controller's inputs and broadcast its parameters against them (numpy or torch).

    Args:
        inputs: (n,) or (B, n) for one controller, (P, n) or (P, B, n) for a swarm; a torch tensor
            keeps torch (and autograd), anything else is read as float64 numpy.
        centres: (R, n) or (P, R, n).
        widths: the same shape as ``centres``.
        consequents: (R,) or (P, R); first-order rules (R, n + 1) or (P, R, n + 1).
        above: the upper shoulder masks, the centres' shape (``None``: no shoulders).
        below: the lower shoulder masks.
        input_range: the clamp of FuzzyLite's lock-range (``None``: none).

    Returns:
        (xp, x, m, s, a, above, below): the array module, the (clamped) inputs and the parameters
        reshaped to lead + (1,) * batch axes + their own axes.

    Raises:
        ValueError: inputs of the wrong shape, or NaN or inf in them (the index named).
    """
    torch = sys.modules.get("torch")
    if torch is not None and isinstance(inputs, torch.Tensor):
        xp: Any = torch
        x = inputs if inputs.is_floating_point() else inputs.to(torch.float64)
        finite = bool(torch.isfinite(x.detach()).all())
    else:
        xp = np
        x = np.asarray(inputs, dtype=np.float64)
        finite = bool(np.isfinite(x).all())
    lead, n_inputs = centres.shape[:-2], centres.shape[-1]  # lead: () or (P,)
    if x.ndim < 1 + len(lead) or x.shape[-1] != n_inputs or tuple(x.shape[: len(lead)]) != lead:
        expected = "(P, n) or (P, B, n)" if lead else "(n,) or (B, n)"
        swarm = lead[0] if lead else None
        raise ValueError(f"inputs must be {expected} with P={swarm}, n={n_inputs}; got shape {tuple(x.shape)}")
    if not finite:
        bad = np.argwhere(~np.isfinite(x.detach().cpu().numpy() if xp is not np else x))
        raise ValueError(
            f"inputs must be finite: NaN or inf at index {tuple(int(i) for i in bad[0])} ({len(bad)} value(s) in all)"
        )
    if input_range is not None:  # FuzzyLite's lock-range: the rules read the clamped value
        x = xp.clip(x, *input_range)
    shape = lead + (1,) * (x.ndim - 1 - len(lead))  # lead + one 1 per batch axis
    m = centres.reshape(shape + centres.shape[-2:])  # lead + (1,)*k + (R, n)
    s = widths.reshape(shape + widths.shape[-2:])
    a = consequents.reshape(shape + consequents.shape[len(lead) :])  # lead + (1,)*k + (R,) or (R, n + 1)
    up, down = (None, None) if above is None or below is None else (above.reshape(m.shape), below.reshape(m.shape))
    if xp is not np:  # copies: torch refuses to share the read-only parameter arrays
        m, s, a = (xp.from_numpy(t.copy()).to(dtype=x.dtype, device=x.device) for t in (m, s, a))
        if up is not None and down is not None:
            up, down = (xp.from_numpy(t.copy()).to(device=x.device) for t in (up, down))
    return xp, x, m, s, a, up, down
