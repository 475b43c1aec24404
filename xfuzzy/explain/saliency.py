"""Saliency maps of the distance CNN (paper, step 7): occlusion of both heads and SmoothGrad, via Captum.

Every map is plain data (:class:`SaliencyMaps`): ``maps`` (images, outputs, H, W), NaN on the
excluded sky rows, plus what was explained and how.

Occlusion (``captum.attr.Occlusion``, black ``window`` x ``window`` patch over all three channels,
``stride`` a parameter). Captum computes, for every pixel p and forward function F,
``A(p) = mean over the patches P that cover p of [F(x) - F(x with P black)]`` (the final patch in a
direction may be cut off at the border; every pixel is covered by at least one patch). The paper
defines the maps as a function of the *patched* output, so the forward handed to Captum is chosen to
make ``A`` equal it:

- regression head, output k: ``F(x') = -(f_k(x') - f_k(x))^2`` with ``f_k(x)`` the output on the
  original image, passed to Captum as an additional forward argument (Captum repeats it alongside
  the batched perturbations). ``F(x) = 0``, so ``A(p) = mean_P (f_k(x_P) - f_k(x))^2``: the squared
  difference between patched and original output (paper), averaged over the patches covering p
  (with ``stride == window`` exactly one patch covers p). The ``mean`` map is the mean of the four.
- classification head, output k: ``F(x') = -sigma(l_k(x'))``, the negated in-range probability.
  ``A(p) = mean_P p_k(x_P) - p_k(x)``; the map is ``A + p_k(x)`` (stored as ``offset``), i.e. the
  in-range probability with the patch applied at that place (paper), averaged over the patches that
  cover p.

SmoothGrad (``captum.attr.NoiseTunnel`` over ``captum.attr.Saliency``, ``nt_type="smoothgrad"``,
10 samples, noise standard deviation ``sqrt(0.125)``, i.e. variance 0.125 on pixels in [0, 1]):
``mean over the noisy copies x + e of |d g_k / d x|`` (Captum's ``Saliency`` takes the absolute
value per sample; ``absolute=False`` keeps the sign), reduced over the colour channels by their
maximum (Simonyan et al.). ``g_k`` is the out-of-range probability ``1 - sigma(l_k)`` for the
classification head (paper) and the distance ``f_k`` for the regression head. Captum draws the noise
from torch's global generator: each call runs inside ``torch.random.fork_rng`` seeded with ``seed``
(every output sees the same noisy copies), so the caller's random state is untouched.

Speed: :meth:`CNNOcclusion.attribute` is the plain use, one Captum call per output.
:meth:`CNNOcclusion.attribute_all` gives all outputs of both heads at once. Its default engine,
``"incremental"`` (:mod:`xfuzzy.explain.incremental`), propagates only the change each patch makes
through the part of each feature map it can reach (a 4 x 4 window of every map of the Table I
network), for all patch positions in large channels-last batches, then averages as Captum does
(over the patches that cover each pixel); patches that cover only excluded (sky) rows are skipped, as
they only touch excluded pixels. The change of each output comes with a rounding error proportional
to the change rather than to the output, so these maps are at least as close to the exact ones as
Captum's own fp32 maps. Engine ``"captum"`` is one Captum call whose forward returns the 8 values
above at once, ``perturbations_per_eval`` patches per forward pass. All give the same maps (to float
rounding); ``benchmarks/bench_explain.py`` measures them against each other.

Sky rows: rows that only ever show sky carry no information; they are excluded from every map (set
to NaN and listed in ``excluded_rows``, not cropped). Find them from the camera geometry
(:func:`sky_rows_from_camera`) or from a data set (:func:`sky_rows_from_images`).

The shared pieces (sky rows, images, the explained functions, :class:`SaliencyMaps`) live in
:mod:`xfuzzy.explain.maps` and are re-exported here; Saliency, Integrated Gradients, GradientShap and
LayerGradCam are in :mod:`xfuzzy.explain.attribution`, the method registry of ``--methods`` too.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from typing import Any

import torch
from captum.attr import NoiseTunnel, Occlusion, Saliency

from xfuzzy.explain import incremental
from xfuzzy.explain.maps import (
    FORWARD_BATCH,
    HEADS,
    OCCLUSION_ENGINES,
    OCCLUSION_WINDOW,
    QUANTITIES,
    SMOOTHGRAD_SAMPLES,
    SMOOTHGRAD_STDEV,
    BoolArray,
    CNNExplainer,
    FloatArray,
    SaliencyMaps,
    _check_head,
    _targets,
    as_image_batch,
    batched_perturbations,
    check_window,
    model_dtype,
    occlusion_forward,
    occlusion_forward_all,
    occlusion_patches,
    reduce_channels,
    resolve_excluded_rows,
    saliency_maps,
    sky_rows_from_camera,
    sky_rows_from_images,
    smoothgrad_forward,
    top_rows_mask,
)
from xfuzzy.fuzzy.names import default_input_names

__all__ = [
    "FORWARD_BATCH",
    "HEADS",
    "OCCLUSION_ENGINES",
    "OCCLUSION_WINDOW",
    "QUANTITIES",
    "SMOOTHGRAD_SAMPLES",
    "SMOOTHGRAD_STDEV",
    "BoolArray",
    "CNNOcclusion",
    "CNNSmoothGrad",
    "FloatArray",
    "SaliencyMaps",
    "as_image_batch",
    "batched_perturbations",
    "check_window",
    "model_dtype",
    "occlusion_forward",
    "occlusion_forward_all",
    "occlusion_patches",
    "reduce_channels",
    "resolve_excluded_rows",
    "saliency_maps",
    "sky_rows_from_camera",
    "sky_rows_from_images",
    "smoothgrad_forward",
    "top_rows_mask",
]


# ----------------------------------------------------------------------------------------------
# The explainers
# ----------------------------------------------------------------------------------------------


class CNNOcclusion(CNNExplainer):
    """Occlusion maps (black square patch) of every output of both heads of a :class:`DistanceCNN`.

    Args:
        model: the network (left as it is: no mode change, no hooks).
        sky_rows: rows excluded from every map: a (H,) mask, a number of top rows, or None.

    >>> import numpy as np
    >>> from xfuzzy.vision.models import CNNConfig, DistanceCNN
    >>> net = DistanceCNN(CNNConfig(image_size=32, filters=8, hidden=16))
    >>> occ = CNNOcclusion(net, sky_rows=8)
    >>> m = occ.attribute(torch.zeros(1, 3, 32, 32), head="classification", stride=4, perturbations_per_eval=64)
    >>> m.maps.shape, m.outputs, bool(np.isnan(m.maps[..., :8, :]).all())
    ((1, 4, 32, 32), ('S1', 'S2', 'S3', 'S4'), True)
    """

    def _prepare(self, images: Any, window: int, stride: int) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        x = as_image_batch(images, self.model)  # (N, 3, H, W)
        check_window(window, stride, x.shape[2], x.shape[3])
        with torch.no_grad():
            regression, logits = self.model(x)  # (N, 4) each
        in_range = torch.sigmoid(logits) if logits is not None else torch.zeros_like(regression)
        return x, regression, in_range

    def _occlude(
        self,
        forward: Callable[[torch.Tensor, torch.Tensor], torch.Tensor],
        x: torch.Tensor,
        reference: torch.Tensor,
        *,
        target: int | None,
        window: int,
        stride: int,
        perturbations_per_eval: int,
    ) -> torch.Tensor:
        c = x.shape[1]
        return Occlusion(forward).attribute(
            x,
            sliding_window_shapes=(c, window, window),  # one square over all colour channels
            strides=(c, stride, stride),
            baselines=0.0,  # black
            target=target,
            additional_forward_args=(reference,),
            perturbations_per_eval=perturbations_per_eval,
        )

    def attribute(
        self,
        images: Any,
        *,
        head: str = "regression",
        targets: Sequence[int] | None = None,
        stride: int = OCCLUSION_WINDOW,
        window: int = OCCLUSION_WINDOW,
        perturbations_per_eval: int = 1,
    ) -> SaliencyMaps:
        """Return the occlusion maps of one head, one Captum call per output (the plain use).

        Args:
            images: uint8 frames (N, H, W, 3) or float (N, 3, H, W) in [0, 1].
            head: ``"regression"`` (squared change; a ``mean`` map is appended) or
                ``"classification"`` (in-range probability with the patch applied).
            targets: sector indices to explain (default all four).
            stride: patch step in pixels, 1 <= stride <= window (default 4).
            window: patch side in pixels (default 4, the paper's).
            perturbations_per_eval: patches per forward pass, Captum's batching (default 1).

        Returns (N, K, H, W) maps; K is the number of targets (+1 for the regression mean).
        """
        _check_head(self.model, head)
        x, regression, in_range = self._prepare(images, window, stride)
        chosen = _targets(targets, regression.shape[1])
        forward = occlusion_forward(self.model, head)
        per_target = [
            self._occlude(
                forward,
                x,
                regression,
                target=k,
                window=window,
                stride=stride,
                perturbations_per_eval=perturbations_per_eval,
            )[:, 0]  # (N, H, W): every channel holds the same value (the patch spans them all)
            for k in chosen
        ]
        raw = torch.stack(per_target, dim=1)  # (N, K, H, W)
        params = {"stride": stride, "window": window, "targets": tuple(chosen)}
        return self._result(raw, head, chosen, x, in_range, params)

    def attribute_all(
        self,
        images: Any,
        *,
        stride: int = OCCLUSION_WINDOW,
        window: int = OCCLUSION_WINDOW,
        perturbations_per_eval: int | None = None,
        engine: str = "incremental",
    ) -> dict[str, SaliencyMaps]:
        """Return the maps of every output of both heads from one pass over the patches (the fast path).

        Args:
            images: uint8 frames (N, H, W, 3) or float (N, 3, H, W) in [0, 1], as in :meth:`attribute`.
            stride: patch step in pixels, 1 <= stride <= window (default 4).
            window: patch side in pixels (default 4, the paper's).
            perturbations_per_eval: patch positions per batch (default: about
                :data:`FORWARD_BATCH` images per pass for ``"captum"``, :data:`incremental.CHUNK`
                for ``"incremental"``).
            engine: ``"incremental"`` (default; propagates only what each patch changes, see the
                module docstring; networks :func:`incremental.conv_stack` does not take, or with
                non-linear heads, fall back to ``"captum"``) or ``"captum"`` (one Captum call whose
                forward returns all 8 values, :func:`occlusion_forward_all`).

        The maps equal :meth:`attribute`'s (to float rounding). Returns
        ``{"regression": ..., "classification": ...}`` (only regression for a regression-only network).
        """
        if engine not in OCCLUSION_ENGINES:
            raise ValueError(f"engine: expected one of {OCCLUSION_ENGINES}, got {engine!r}")
        x, regression, in_range = self._prepare(images, window, stride)
        n, _, h, w = x.shape
        stack = incremental.conv_stack(self.model.trunk)
        heads = [self.model.regression] + ([self.model.classifier] if self.model.classifier is not None else [])
        linear_heads = [m for m in heads if isinstance(m, torch.nn.Linear)]
        if engine == "incremental" and stack is not None and len(linear_heads) == len(heads):
            raw = self._incremental(x, in_range, stack, linear_heads, window, stride, perturbations_per_eval)
        else:
            if perturbations_per_eval is None:
                perturbations_per_eval = batched_perturbations(n, occlusion_patches(h, w, window, stride))
            raw = self._occlude(
                occlusion_forward_all(self.model),
                x,
                regression,
                target=None,
                window=window,
                stride=stride,
                perturbations_per_eval=perturbations_per_eval,
            )  # (N * n_outputs, C, H, W): Captum attributes every element of the (N, n_outputs) output
            raw = raw[:, 0].reshape(n, -1, h, w)  # (N, 4 or 8, H, W)
        k = regression.shape[1]
        params = {"stride": stride, "window": window, "targets": tuple(range(k))}
        out = {"regression": self._result(raw[:, :k], "regression", list(range(k)), x, in_range, params)}
        if self.model.classifier is not None:
            out["classification"] = self._result(
                raw[:, k : 2 * k], "classification", list(range(k)), x, in_range, params
            )
        return out

    def _incremental(
        self,
        x: torch.Tensor,
        in_range: torch.Tensor,
        stack: tuple[list[torch.nn.Conv2d], list[torch.nn.Module]],
        heads: list[torch.nn.Linear],
        window: int,
        stride: int,
        perturbations_per_eval: int | None,
    ) -> torch.Tensor:
        """Captum's attributions (N, 4 or 8, H, W) of both heads, from :mod:`xfuzzy.explain.incremental`."""
        n, _, h, w = x.shape
        convs, tail = stack
        rows = incremental.patch_starts(h, window, stride)
        cols = incremental.patch_starts(w, window, stride)
        excluded = torch.from_numpy(resolve_excluded_rows(self.sky_rows, h))
        row_cover = incremental.coverage(h, rows, window)  # (R, H)
        # A patch whose rows are all excluded only changes excluded pixels: skip it.
        needed = (row_cover.bool() & ~excluded[None, :]).any(dim=1)
        if not needed.any():
            needed[0] = True  # keep one row of patches: every map is NaN anyway
        chunk = max(1, perturbations_per_eval or max(1, incremental.CHUNK // n)) * n
        with torch.inference_mode():
            base, change = incremental.patched_changes(
                convs, tail, heads, x, rows[needed].to(x.device), cols.to(x.device), window, chunk=chunk
            )  # (N, 4 or 8), (N, R', Q, 4 or 8)
            k = self.model.regression.out_features
            values = [change[..., :k] ** 2]  # squared change of the distance
            if len(heads) > 1:  # in-range probability with the patch
                values.append(torch.sigmoid(base[:, None, None, k : 2 * k] + change[..., k : 2 * k]))
            v = torch.cat(values, dim=-1).cpu()
            full = v.new_zeros(n, len(rows), len(cols), v.shape[-1])
            full[:, needed] = v  # skipped rows add only to excluded pixels
            means = incremental.patch_mean(full, row_cover, incremental.coverage(w, cols, window))  # (N, K, H, W)
            if len(heads) > 1:  # Captum's attribution of -p is mean(p patched) - p(original)
                means[:, k:] -= in_range.cpu().to(means.dtype)[:, :, None, None]
        return means.clone()  # a normal tensor, outside inference mode

    def _result(
        self,
        raw: torch.Tensor,
        head: str,
        chosen: list[int],
        x: torch.Tensor,
        in_range: torch.Tensor,
        params: Mapping[str, Any],
    ) -> SaliencyMaps:
        names = tuple(default_input_names(in_range.shape[1])[k] for k in chosen)
        if head == "regression":
            raw = torch.cat([raw, raw.mean(dim=1, keepdim=True)], dim=1)  # + the mean map
            names = (*names, "mean")
            offset = torch.zeros(raw.shape[:2], dtype=raw.dtype)
        else:
            offset = in_range[:, chosen].to(raw.dtype)  # maps = A + p(original)
        excluded = resolve_excluded_rows(self.sky_rows, x.shape[2])
        return saliency_maps(raw, offset, excluded, method="occlusion", head=head, outputs=names, params=params)


class CNNSmoothGrad(CNNExplainer):
    """SmoothGrad maps (Captum NoiseTunnel over Saliency) of the outputs of a :class:`DistanceCNN`.

    Args:
        model: the network (left as it is).
        sky_rows: rows excluded from every map: a (H,) mask, a number of top rows, or None.

    >>> from xfuzzy.vision.models import CNNConfig, DistanceCNN
    >>> sg = CNNSmoothGrad(DistanceCNN(CNNConfig(image_size=32, filters=8, hidden=16)), sky_rows=8)
    >>> images = torch.rand(1, 3, 32, 32, generator=torch.Generator().manual_seed(0))
    >>> before = torch.get_rng_state()
    >>> m = sg.attribute(images, head="classification", targets=[0], seed=3)
    >>> m.maps.shape, bool(torch.equal(before, torch.get_rng_state()))
    ((1, 1, 32, 32), True)
    """

    # long: the signature and the docstring give each of its 9 parameters a line (26 lines); the body is 39
    def attribute(
        self,
        images: Any,
        *,
        head: str = "classification",
        targets: Sequence[int] | None = None,
        nt_samples: int = SMOOTHGRAD_SAMPLES,
        stdev: float = SMOOTHGRAD_STDEV,
        seed: int = 0,
        absolute: bool = True,
        channels: str = "max",
        nt_samples_batch_size: int | None = None,
    ) -> SaliencyMaps:
        """Return SmoothGrad maps of one head, one Captum call per output.

        Args:
            images: uint8 frames (N, H, W, 3) or float (N, 3, H, W) in [0, 1].
            head: ``"classification"`` (out-of-range probability, the paper's) or ``"regression"``.
            targets: sector indices (default all four).
            nt_samples: noisy copies per image (default 10).
            stdev: noise standard deviation on [0, 1] pixels (default sqrt(0.125)).
            seed: seeds torch's generator inside a ``fork_rng`` block, per output (same noise for all).
            absolute: average |gradient| (Captum's default) or the signed gradient.
            channels: how the three colour channels become one map: ``"max"``, ``"sum"`` or ``"mean"``.
            nt_samples_batch_size: noisy copies per backward pass (default all at once).
        """
        _check_head(self.model, head)
        if channels not in ("max", "sum", "mean"):
            raise ValueError(f"channels: expected 'max', 'sum' or 'mean', got {channels!r}")
        if nt_samples < 1 or not stdev >= 0:
            raise ValueError(f"nt_samples >= 1 and stdev >= 0 expected, got {nt_samples}, {stdev}")
        x = as_image_batch(images, self.model)  # (N, 3, H, W)
        forward = smoothgrad_forward(self.model, head)
        with torch.no_grad():
            n_outputs = forward(x[:1]).shape[1]
        chosen = _targets(targets, n_outputs)
        tunnel = NoiseTunnel(Saliency(forward))
        devices = [x.device.index or 0] if x.device.type == "cuda" else []
        per_target = []
        for k in chosen:
            with torch.random.fork_rng(devices=devices):
                torch.manual_seed(seed)
                grads = tunnel.attribute(
                    x,
                    nt_type="smoothgrad",
                    nt_samples=nt_samples,
                    nt_samples_batch_size=nt_samples_batch_size,
                    stdevs=float(stdev),
                    target=k,
                    abs=absolute,
                )  # (N, 3, H, W)
            per_target.append(reduce_channels(grads, channels))
        raw = torch.stack(per_target, dim=1)  # (N, K, H, W)
        names = tuple(default_input_names(n_outputs)[k] for k in chosen)
        params = {
            "targets": tuple(chosen),
            "nt_samples": nt_samples,
            "stdev": float(stdev),
            "seed": seed,
            "absolute": absolute,
            "channels": channels,
        }
        excluded = resolve_excluded_rows(self.sky_rows, x.shape[2])
        offset = torch.zeros(raw.shape[:2], dtype=raw.dtype)
        return saliency_maps(raw, offset, excluded, method="smoothgrad", head=head, outputs=names, params=params)
