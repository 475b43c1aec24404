"""The TSK's maths (eqs. 2-4 and the input gradient), written once for numpy and torch.

``xp`` is the numpy or the torch module; the log-space evaluation and the cap on ``|z|`` are
explained in :mod:`xfuzzy.fuzzy.tsk` ("Numerics"). :class:`xfuzzy.fuzzy.tsk.TSK` is the public face.
"""

from __future__ import annotations

import math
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


def _gradient(z: Any, s: Any, w: Any, a: Any, y: Any, cap: float) -> Any:
    """d y / d d_j = sum_i w_i (a_i - y) d log Phi_i / d d_j, with d log Phi_i / d d_j = -2 z_ij / s_ij."""
    dlog = -2.0 * z / s  # lead + batch + (R, n); 0 where a shoulder holds mu at 1 (z is 0 there)
    dlog = dlog * ((z < cap) & (z > -cap))  # the cap is flat: no slope beyond it
    coeff = w * (a - y[..., None])  # lead + batch + (R,)
    return (coeff[..., None] * dlog).sum(-2)  # lead + batch + (n,)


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
