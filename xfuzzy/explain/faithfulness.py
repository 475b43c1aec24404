"""Faithfulness of the saliency maps, measured: deletion curves, Captum's infidelity and sensitivity_max.

For a map of output k the *explained function* ``g`` is the one Captum attributed (see
:mod:`xfuzzy.explain.saliency`): ``-(f_k(x') - f_k(x))^2`` for the regression occlusion (its mean
over k for the ``mean`` map), ``-sigma(l_k(x'))`` for the classification occlusion, the out-of-range
probability or the distance for SmoothGrad; ``attribution = map - offset`` is Captum's attribution
of ``g``.

- Deletion curve: delete (set to black in all channels) the pixels in order of decreasing
  ``|attribution|`` (the size of their effect; Captum's sign says only its direction), a fraction
  at a time, and record ``|g(x_deleted) - g(x)|``; the same with pixels in random order.
  A faithful map changes the output sooner: its area under the curve (trapezoid over the fraction
  deleted) is larger than the random order's. The excluded (sky) rows are never deleted; fractions
  count the remaining pixels.
- ``captum.metrics.infidelity`` (normalised, so invariant to the scale of the map): the mean squared
  error between ``attribution . I`` and ``g(x) - g(x - I)`` over random perturbations ``I``. The
  pixel maps are spread evenly over the three channels and the perturbations are the same in every
  channel, so ``attribution . I`` is the map's first-order prediction for the change. Perturbations:
  ``"square"`` (black out a random ``window`` square, the occlusion's own perturbation) or ``"noise"``
  (Gaussian noise). ``infidelity_relative`` divides by the infidelity of an all-zero map (the mean of
  ``(g(x) - g(x - I))^2`` on the same perturbations; it equals 1 - rho^2 with rho the uncentred
  correlation of the two, so it is small for most positive maps), and ``infidelity_vs_uniform`` by
  the infidelity of a uniform map over the same pixels: below 1 the map predicts the output's changes
  better than "every pixel matters the same".
- ``captum.metrics.sensitivity_max``: the largest relative change of the attribution (``map -
  offset``) when the image moves within an L-infinity ball of ``perturb_radius`` (the map recomputed
  on each perturbed image).

Every random draw comes from an explicit seed (a ``torch.Generator``, or ``fork_rng`` around
Captum's global draws), so the caller's random state is untouched. The two Captum metrics are run by
:mod:`xfuzzy.explain.captum_metrics`; this module holds what a map explains, the deletion curves and
:func:`evaluate_faithfulness`, which reports all three.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
import torch
from numpy.typing import NDArray

from xfuzzy.explain.attribution import CNNAttribution
from xfuzzy.explain.captum_metrics import (
    ExplainedFunction,
    FloatArray,
    infidelity_scores,
    sensitivity_scores,
    valid_maps,
)
from xfuzzy.explain.jsonable import jsonable
from xfuzzy.explain.saliency import (
    OCCLUSION_WINDOW,
    CNNOcclusion,
    CNNSmoothGrad,
    SaliencyMaps,
    as_image_batch,
    occlusion_forward,
    smoothgrad_forward,
)
from xfuzzy.vision.models import DistanceCNN

#: Methods whose maps deletion and infidelity accept (sensitivity_max: the paper's two only).
_METHODS = ("occlusion", "smoothgrad", "saliency", "ig", "gradientshap", "gradcam")


# ----------------------------------------------------------------------------------------------
# What a map explains
# ----------------------------------------------------------------------------------------------


def explained_function(model: DistanceCNN, maps: SaliencyMaps, output: int) -> ExplainedFunction:
    """Return ``g(images, reference) -> (B,)``, the function Captum attributed for map ``output``.

    Args:
        model: the network the maps were made from.
        maps: occlusion or SmoothGrad maps of the CNN.
        output: index into ``maps.outputs``.
    """
    if maps.head not in ("regression", "classification") or maps.method not in _METHODS:
        raise ValueError(f"maps: expected CNN maps of {', '.join(_METHODS)}, got {maps.method}/{maps.head}")
    name = maps.outputs[output]
    targets = list(maps.params["targets"])
    if maps.method == "occlusion":
        occluded = occlusion_forward(model, maps.head)
        if name == "mean":
            return lambda x, ref: occluded(x, ref)[:, targets].mean(dim=1)
        k = targets[output]
        return lambda x, ref: occluded(x, ref)[:, k]
    smooth = smoothgrad_forward(model, maps.head, in_range=maps.method == "gradcam")  # Grad-CAM: in-range p
    k = targets[output]
    return lambda x, ref: smooth(x)[:, k]


def _reference(model: DistanceCNN, x: torch.Tensor) -> torch.Tensor:
    with torch.no_grad():
        return model(x)[0]  # (N, 4) regression on the originals


# ----------------------------------------------------------------------------------------------
# Deletion curves
# ----------------------------------------------------------------------------------------------


@dataclass(frozen=True, eq=False)
class DeletionCurves:
    """Output change as pixels are deleted, most salient first vs random order.

    Attributes:
        fractions: (F,) fraction of the (non-excluded) pixels deleted.
        saliency: (N, F) ``|g(x_deleted) - g(x)|``, most salient pixels first.
        random: (N, F) the same in random order (mean over ``n_random`` orders).
        auc_saliency: (N,) area under the saliency-order curve (trapezoid over the fractions).
        auc_random: (N,) area under the random-order curve (trapezoid over the fractions).
    """

    fractions: FloatArray
    saliency: FloatArray
    random: FloatArray
    auc_saliency: FloatArray
    auc_random: FloatArray

    @property
    def faster(self) -> NDArray[np.bool_]:
        """(N,) whether deleting by saliency changed the output faster than random order."""
        return self.auc_saliency > self.auc_random

    def to_dict(self) -> dict[str, Any]:
        """Return JSON-ready data."""
        return jsonable(self)


def _output_change(
    function: ExplainedFunction,
    x: torch.Tensor,
    ref: torch.Tensor,
    y0: np.ndarray,
    orders: list[np.ndarray],
    frac: np.ndarray,
    baseline: float,
    batch_size: int,
) -> np.ndarray:
    """|g(deleted) - g(original)| (N, F): per image, its flat pixel ``orders`` deleted up to each fraction."""
    n, _, h, w = x.shape
    batch, owners = [], []
    for i, order in enumerate(orders):
        for f in frac:
            k = round(f * len(order))
            keep = torch.ones(h * w, dtype=x.dtype, device=x.device)
            keep[torch.as_tensor(order[:k], dtype=torch.long)] = 0.0
            keep = keep.reshape(1, h, w)
            batch.append(x[i] * keep + baseline * (1.0 - keep))
            owners.append(i)
    out = []
    who = torch.as_tensor(owners, dtype=torch.long, device=x.device)
    with torch.no_grad():
        for s in range(0, len(batch), batch_size):
            z = torch.stack(batch[s : s + batch_size])
            out.append(function(z, ref[who[s : s + batch_size]]).double().cpu().numpy())
    y = np.concatenate(out).reshape(n, len(frac))
    return np.abs(y - y0[:, None])


# long: the signature and the docstring give each of its 10 parameters a line (34 lines); the body is 31
def deletion_curves(
    function: ExplainedFunction,
    images: torch.Tensor,
    maps: np.ndarray,
    *,
    reference: torch.Tensor | None = None,
    fractions: Sequence[float] | None = None,
    excluded_rows: np.ndarray | None = None,
    n_random: int = 3,
    seed: int = 0,
    baseline: float = 0.0,
    batch_size: int = 256,
) -> DeletionCurves:
    """Delete pixels in order of decreasing |map| and at random; return the output-change curves.

    Args:
        function: ``g(images, reference) -> (B,)`` the explained output, evaluated per image.
        images: (N, 3, H, W) the originals, in the function's dtype.
        maps: (N, H, W) saliency (NaN on excluded pixels, which are never deleted).
        reference: (N, ...) per-image values handed to ``g`` with each image (default: an empty (N, 0)).
        fractions: fractions of pixels deleted (default 0, 0.05, ..., 1: 21 points).
        excluded_rows: (H,) rows never deleted (in addition to NaN pixels).
        n_random: random orders averaged for the baseline curve.
        seed: seed of the random orders.
        baseline: value a deleted pixel gets (default 0, black, as the occlusion patch).
        batch_size: images per forward pass.

    >>> f = lambda x, ref: x[:, 0, 0, 0] + 0.0 * x.sum(dim=(1, 2, 3))  # only pixel (0, 0) matters
    >>> x = torch.ones(1, 3, 2, 2)
    >>> m = np.array([[[1.0, 0.0], [0.0, 0.0]]])
    >>> d = deletion_curves(f, x, m, fractions=[0.0, 0.25, 1.0], n_random=1)
    >>> d.saliency.tolist(), bool(d.faster[0])
    ([[0.0, 1.0, 1.0]], True)
    """
    x = images
    n, _, h, w = x.shape
    m = np.asarray(maps, dtype=np.float64)
    if m.shape != (n, h, w):
        raise ValueError(f"maps: expected ({n}, {h}, {w}), got {m.shape}")
    frac = np.linspace(0.0, 1.0, 21) if fractions is None else np.asarray(fractions, dtype=np.float64)
    if frac.ndim != 1 or np.any((frac < 0) | (frac > 1)):
        raise ValueError(f"fractions: expected values in [0, 1], got {frac}")
    valid = np.isfinite(m)  # (N, H, W)
    if excluded_rows is not None:
        valid &= ~np.asarray(excluded_rows, dtype=bool)[None, :, None]
    rng = np.random.default_rng(seed)
    ref = reference if reference is not None else torch.zeros((n, 0), dtype=x.dtype, device=x.device)
    with torch.no_grad():
        y0 = function(x, ref).double().cpu().numpy()  # (N,)

    def curve(orders: list[np.ndarray]) -> np.ndarray:
        return _output_change(function, x, ref, y0, orders, frac, baseline, batch_size)

    by_map = []
    for i in range(n):
        idx = np.flatnonzero(valid[i].reshape(-1))
        values = np.abs(m[i].reshape(-1)[idx])
        by_map.append(idx[np.argsort(-values, kind="stable")])
    saliency = curve(by_map)
    random = np.mean(
        [curve([rng.permutation(np.flatnonzero(valid[i].reshape(-1))) for i in range(n)]) for _ in range(n_random)],
        axis=0,
    )
    auc = (lambda a: np.trapezoid(a, frac, axis=1)) if len(frac) > 1 else (lambda a: a[:, 0])
    return DeletionCurves(frac, saliency, random, auc(saliency), auc(random))


# ----------------------------------------------------------------------------------------------
# Everything for one set of maps
# ----------------------------------------------------------------------------------------------


@dataclass(frozen=True, eq=False)
class FaithfulnessReport:
    """Faithfulness of one set of maps (one method, one head), per output.

    Attributes:
        method: the saliency method that made the maps.
        head: the network head the maps explain (``"regression"`` or ``"classification"``).
        outputs: names of the outputs evaluated.
        deletion: per output, the deletion curves.
        infidelity: per output, (N,) Captum's normalised infidelity of the maps.
        infidelity_relative: per output, (N,) that infidelity divided by an all-zero map's (0 where
            the zero map's is 0).
        infidelity_vs_uniform: per output, (N,) that infidelity divided by a uniform map's over the
            same pixels (NaN where the uniform map's is 0).
        sensitivity: per output, (N,) Captum's sensitivity_max, or None if not computed.
        params: the settings used.
    """

    method: str
    head: str
    outputs: tuple[str, ...]
    deletion: dict[str, DeletionCurves]
    infidelity: dict[str, FloatArray]
    infidelity_relative: dict[str, FloatArray]
    infidelity_vs_uniform: dict[str, FloatArray]
    sensitivity: dict[str, FloatArray] | None
    params: dict[str, Any]

    def summary(self) -> dict[str, Any]:
        """Return the numbers for the report: per output and averaged over the outputs."""
        per: dict[str, dict[str, float]] = {}
        for name in self.outputs:
            d = self.deletion[name]
            row = {
                "deletion_auc_saliency": float(d.auc_saliency.mean()),
                "deletion_auc_random": float(d.auc_random.mean()),
                "deletion_faster_share": float(d.faster.mean()),
                "infidelity": float(self.infidelity[name].mean()),
                "infidelity_relative": float(self.infidelity_relative[name].mean()),
                "infidelity_vs_uniform": float(np.nanmean(self.infidelity_vs_uniform[name])),
            }
            if self.sensitivity is not None:
                row["sensitivity_max"] = float(self.sensitivity[name].mean())
            per[name] = row
        keys = next(iter(per.values())).keys() if per else []
        mean = {k: float(np.mean([per[o][k] for o in self.outputs])) for k in keys}
        return {"method": self.method, "head": self.head, "outputs": per, "mean": mean, "params": dict(self.params)}

    def to_dict(self) -> dict[str, Any]:
        """Return JSON-ready data (curves and per-image numbers)."""
        return jsonable(self)


# long: the signature and the docstring give each of its 12 parameters a line (34 lines); the body is 48
def evaluate_faithfulness(
    explainer: CNNOcclusion | CNNSmoothGrad | CNNAttribution,
    images: Any,
    maps: SaliencyMaps,
    *,
    outputs: Sequence[str] | None = None,
    fractions: Sequence[float] | None = None,
    n_random: int = 3,
    perturbation: str = "square",
    n_perturb_samples: int = 32,
    sensitivity: bool = True,
    sensitivity_samples: int = 5,
    perturb_radius: float = 0.02,
    seed: int = 0,
) -> FaithfulnessReport:
    """Measure deletion curves, infidelity and (optionally) sensitivity_max of CNN maps.

    Args:
        explainer: the explainer that made ``maps`` (sensitivity recomputes maps with it, with the
            same settings, on perturbed images; the paper's two methods only).
        images: the images the maps explain (uint8 (N, H, W, 3) or float (N, 3, H, W)).
        maps: the maps (one head, one method).
        outputs: names of the outputs to evaluate (default all in ``maps.outputs``).
        fractions: fractions of pixels deleted, as in :func:`deletion_curves` (default 0, 0.05, ..., 1).
        n_random: random orders averaged for the baseline deletion curve (:func:`deletion_curves`).
        perturbation: the infidelity's perturbation, ``"square"`` or ``"noise"`` (:func:`infidelity_scores`).
        n_perturb_samples: perturbations per image of the infidelity (:func:`infidelity_scores`).
        sensitivity: whether to compute sensitivity_max (costs ``sensitivity_samples`` explanations
            per image and output).
        sensitivity_samples: perturbed copies per image of sensitivity_max (``n_perturb_samples`` of
            :func:`sensitivity_scores`).
        perturb_radius: L-infinity radius of sensitivity_max's perturbations (:func:`sensitivity_scores`).
        seed: seed of every random draw.
    """
    model = explainer.model
    if sensitivity and isinstance(explainer, CNNAttribution):
        raise ValueError(f"sensitivity: computed for occlusion and SmoothGrad maps only, not {maps.method}")
    x = as_image_batch(images, model)
    ref = _reference(model, x)
    names = tuple(maps.outputs if outputs is None else outputs)
    window = int(maps.params.get("window", OCCLUSION_WINDOW))
    deletion, infid, infid_rel, infid_uni, sens = {}, {}, {}, {}, {}
    for name in names:
        j = maps.output_index(name)
        g = explained_function(model, maps, j)
        attribution = maps.attributions[:, j]  # (N, H, W), NaN on excluded rows
        deletion[name] = deletion_curves(
            g,
            x,
            attribution,
            reference=ref,
            fractions=fractions,
            excluded_rows=maps.excluded_rows,
            n_random=n_random,
            seed=seed,
        )
        infid[name], infid_rel[name], infid_uni[name] = infidelity_scores(
            g,
            x,
            ref,
            attribution,
            perturbation=perturbation,
            window=window,
            excluded_rows=maps.excluded_rows,
            n_perturb_samples=n_perturb_samples,
            seed=seed,
        )
        if sensitivity and not isinstance(explainer, CNNAttribution):
            sens[name] = sensitivity_scores(
                _re_explainer(explainer, maps, j),
                x,
                perturb_radius=perturb_radius,
                n_perturb_samples=sensitivity_samples,
                seed=seed,
            )
    params: dict[str, Any] = {"fractions": None if fractions is None else list(fractions), "n_random": n_random}
    params |= {"perturbation": perturbation, "n_perturb_samples": n_perturb_samples}
    params |= {"sensitivity_samples": sensitivity_samples if sensitivity else 0, "perturb_radius": perturb_radius}
    params["seed"] = seed
    return FaithfulnessReport(
        maps.method, maps.head, names, deletion, infid, infid_rel, infid_uni, sens if sensitivity else None, params
    )


def _re_explainer(
    explainer: CNNOcclusion | CNNSmoothGrad, maps: SaliencyMaps, output: int
) -> Callable[[torch.Tensor], torch.Tensor]:
    """Return images -> (B, H, W) attribution ``output`` (map - offset) recomputed with the settings of ``maps``."""
    params = {k: v for k, v in maps.params.items() if k != "targets"}
    targets = list(maps.params["targets"])
    mean = maps.outputs[output] == "mean"
    chosen = targets if mean else [targets[output]]

    def explain(z: torch.Tensor) -> torch.Tensor:
        if isinstance(explainer, CNNOcclusion):
            out = explainer.attribute(z, head=maps.head, targets=chosen, perturbations_per_eval=64, **params)
        else:
            out = explainer.attribute(z, head=maps.head, targets=chosen, **params)
        values = out.attributions[:, -1] if mean else out.attributions[:, 0]
        return torch.as_tensor(valid_maps(values), dtype=z.dtype)

    return explain
