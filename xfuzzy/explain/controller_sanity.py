"""A sanity check of the whole controller: do its explanations change when the controller does?

The CNN's randomisation test (:mod:`xfuzzy.explain.sanity`) asks whether saliency maps depend on what
the network learnt. This asks the same of the explanations of the whole controller, after Adebayo et
al.'s idea: randomise a part and see whether the explanation follows. Two randomisations, each
against the trained controller on the same decisions:

- **the rules' consequents** (the antecedents kept): every consequent drawn again, uniformly within
  the training bounds (``ParticleBounds().consequents``), from a seeded generator;
- **the CNN** (a hybrid only): every layer re-initialised (the whole cascade of
  :func:`xfuzzy.explain.sanity.cascade`), so the rules read another network's eq. 9 distances.

Per randomisation: the share of decisions whose sentence (:mod:`xfuzzy.explain.why`) changed, whose
leading rule (the largest share of the pull) changed, the mean distance between the rules' shares of
the pull (half the L1 distance: 0 the same, 1 disjoint), the correlation of the commands, and for a
hybrid the median rank correlation of the chain's occlusion saliency of the steering
(:func:`xfuzzy.explain.timeline.chain_saliency`) with the trained controller's. An explanation that
did not change when the part it explains was randomised would be a result by construction.

Randomising the consequents keeps the firing strengths, so the *strongest* rule cannot change; the
shares of the pull (firing x consequent) and the sentence must.
"""

from __future__ import annotations

import copy
from typing import Any

import numpy as np
import torch
from numpy.typing import ArrayLike

from xfuzzy.explain.sanity import FLAG_CORRELATION, cascade, spearman_rows
from xfuzzy.explain.why import decision
from xfuzzy.fuzzy.particles import ParticleBounds
from xfuzzy.fuzzy.tsk import TSK
from xfuzzy.vision.models import DistanceCNN, init_layer


def randomised_consequents(tsk: TSK, seed: int = 0) -> TSK:
    """``tsk`` with every consequent drawn again, uniformly within the training bounds (antecedents kept).

    Args:
        tsk: one controller.
        seed: the generator's seed.

    Returns:
        The randomised rule base.
    """
    lo, hi = ParticleBounds().consequents
    rng = np.random.default_rng([seed, 7301])
    drawn = rng.uniform(lo, hi, tsk.n_rules)
    if tsk.first_order:  # the slopes too, within 1 rad/s per m (the constants within the bounds)
        drawn = np.c_[drawn, rng.uniform(-1.0, 1.0, (tsk.n_rules, tsk.n_inputs))]
    return TSK(tsk.centres, tsk.widths, drawn, tsk.input_names, tsk.output_name, tsk.shoulders, tsk.input_range)


def randomised_network(net: DistanceCNN, seed: int = 0) -> DistanceCNN:
    """A copy of ``net`` with every layer re-initialised (its own initial scheme, a seeded generator)."""
    out = copy.deepcopy(net)
    gen = torch.Generator().manual_seed(int(seed) + 7302)
    for _, modules in cascade(out):
        for m in modules:
            init_layer(m, gen)
    out.eval()
    return out


def _compare(tsk0: TSK, x0: np.ndarray, tsk1: TSK, x1: np.ndarray) -> dict[str, float]:
    """How the decisions' explanations differ between two (rule base, inputs) versions of the same steps."""
    a = [decision(tsk0, x) for x in x0]
    b = [decision(tsk1, x) for x in x1]
    lead = [(d.named() or [-1])[0] for d in a], [(d.named() or [-1])[0] for d in b]
    pull = np.array([0.5 * np.abs(p.pull - q.pull).sum() for p, q in zip(a, b, strict=True)])
    ca, cb = np.array([d.command for d in a]), np.array([d.command for d in b])
    corr = float(np.corrcoef(ca, cb)[0, 1]) if ca.std() > 0 and cb.std() > 0 else float("nan")
    return {
        "sentence_changed": float(np.mean([p.sentence() != q.sentence() for p, q in zip(a, b, strict=True)])),
        "leading_rule_changed": float(np.mean(np.array(lead[0]) != np.array(lead[1]))),
        "pull_distance": float(pull.mean()),
        "command_correlation": corr,
    }


def _saliency_rho(
    net0: DistanceCNN, tsk0: TSK, net1: DistanceCNN, tsk1: TSK, frames: np.ndarray, sky: Any, stride: int
) -> float:
    """Median over the frames of the rank correlation of two chains' |occlusion maps| (sky rows out)."""
    from xfuzzy.explain.timeline import chain_saliency

    m0, _ = chain_saliency(net0, tsk0, frames, method="occlusion", stride=stride, window=stride, sky_rows=sky)
    m1, _ = chain_saliency(net1, tsk1, frames, method="occlusion", stride=stride, window=stride, sky_rows=sky)
    keep = ~np.isnan(m0[0])
    rho = spearman_rows(np.abs(m0[:, keep]), np.abs(m1[:, keep]))
    return float(np.nanmedian(rho)) if np.isfinite(rho).any() else float("nan")


def controller_sanity(
    tsk: TSK,
    inputs: ArrayLike,
    *,
    net: DistanceCNN | None = None,
    frames: np.ndarray | None = None,
    sky: Any = None,
    seed: int = 0,
    stride: int = 8,
    saliency_frames: int = 4,
) -> dict[str, Any]:
    """Randomise the consequents (and a hybrid's CNN) and measure how the explanations change (module doc).

    Args:
        tsk: the controller's rule base.
        inputs: (T, n) the decisions' inputs (a lidar controller's; a hybrid's come from ``frames``).
        net: a hybrid's CNN (None: a lidar controller).
        frames: (T, H, W, 3) uint8 frames of the same decisions (a hybrid).
        sky: the rows the saliency maps leave out (a mask or a number of top rows).
        seed: the randomisations' seed.
        stride: occlusion patch side and step of the saliency comparison, pixels.
        saliency_frames: frames the saliency comparison uses (evenly spaced).

    Returns:
        ``decisions``, ``flag_correlation``, ``consequents`` and (a hybrid) ``cnn``: each the measures of
        :func:`_compare` (and ``saliency_rho``), and ``sentence``: the verdict in words.
    """
    from xfuzzy.explain.chain import chain_trace

    x = np.atleast_2d(np.asarray(inputs, dtype=np.float64))
    if net is not None:
        if frames is None:
            raise ValueError("frames: a hybrid's check needs the decisions' frames")
        x = chain_trace(net, tsk, frames).distances
    rules = randomised_consequents(tsk, seed)
    out: dict[str, Any] = {"decisions": len(x), "flag_correlation": FLAG_CORRELATION}
    out["consequents"] = _compare(tsk, x, rules, x)
    if net is not None and frames is not None:
        pick = np.unique(np.linspace(0, len(frames) - 1, min(saliency_frames, len(frames))).round().astype(int))
        other = randomised_network(net, seed)
        out["consequents"]["saliency_rho"] = _saliency_rho(net, tsk, net, rules, frames[pick], sky, stride)
        out["cnn"] = _compare(tsk, x, tsk, chain_trace(other, tsk, frames).distances)
        out["cnn"]["saliency_rho"] = _saliency_rho(net, tsk, other, tsk, frames[pick], sky, stride)
    out["sentence"] = sanity_sentence(out)
    return out


def _part(name: str, m: dict[str, float], flag: float) -> tuple[str, list[str]]:
    """One randomisation in words, and what barely changed under it."""
    rho = m.get("saliency_rho")
    text = (
        f"randomising {name} changed the sentence of {m['sentence_changed']:.0%} of the decisions and their "
        f"leading rule on {m['leading_rule_changed']:.0%}, moved the rules' shares of the pull by "
        f"{m['pull_distance']:.2f} (0: the same, 1: disjoint)"
        + (
            f", and left the chain saliency a rank correlation of {rho:.2f} with the trained one's"
            if rho is not None
            else ""
        )
    )
    kept = []
    if m["sentence_changed"] < 0.5:
        kept.append(f"the sentences under randomised {name}")
    if rho is not None and rho > flag:
        kept.append(f"the chain saliency under randomised {name} (rho {rho:.2f} > {flag:g})")
    return text, kept


def sanity_sentence(data: dict[str, Any]) -> str:
    """The verdict of :func:`controller_sanity` in one sentence."""
    flag = float(data["flag_correlation"])
    parts = [_part("the rule consequents", data["consequents"], flag)]
    if "cnn" in data:
        parts.append(_part("the CNN", data["cnn"], flag))
    kept = [k for _, ks in parts for k in ks]
    verdict = (
        "the explanations follow the controller (they are not a result by construction)"
        if not kept
        else "barely changed: " + "; ".join(kept) + " (read it as showing the input more than this part)"
    )
    return f"Over {data['decisions']} decisions, " + "; ".join(t for t, _ in parts) + f": {verdict}."
