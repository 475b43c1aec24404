"""More saliency methods through Captum's own classes, and the registry behind ``--methods``.

Every method explains, for each head, the same function as SmoothGrad (:func:`smoothgrad_forward`):
the distance ``f_k`` (regression) and the out-of-range probability ``1 - sigma(l_k)``
(classification), one Captum call per sector. Maps are :class:`SaliencyMaps` with the sky rows
excluded (NaN).

- ``saliency``: ``captum.attr.Saliency``, ``|d g_k / d x|`` (Simonyan et al.), channels by maximum.
- ``ig``: ``captum.attr.IntegratedGradients`` from the black image, ``n_steps`` points of the
  Gauss-Legendre rule (Captum's default); signed, channels summed (completeness holds per pixel
  sum). The path points go through the network :data:`IG_BATCH` images at a time (Captum's
  ``internal_batch_size``: the same points, the same sum, a batch that stays in the CPU's cache).
- ``gradientshap``: ``captum.attr.GradientShap`` against a black and a white baseline plus
  ``n_baselines - 2`` uniform-noise images, ``n_samples`` random points per image with
  ``stdevs`` Gaussian noise; signed, channels summed. Seeded: torch's generator through
  ``torch.random.fork_rng`` and numpy's global one (Captum draws the points on the path with
  ``np.random.uniform``), both restored afterwards.
- ``gradcam``: ``captum.attr.LayerGradCam`` on the output of the last convolution's ReLU (the
  4 x 4 feature maps of the Table I network for 64 x 64 frames), ReLU applied to the map as in
  Grad-CAM, upsampled bilinearly to the image (``LayerAttribution.interpolate``). Being
  class-discriminative and positive only, it explains the in-range probability ``sigma(l_k)`` for
  the classification head (the class whose evidence the masks show), not the out-of-range one.
- ``occlusion`` and ``smoothgrad``: the paper's, :class:`CNNOcclusion` (4 x 4 black patch, all
  outputs of both heads in one pass) and :class:`CNNSmoothGrad` (10 samples).

:data:`METHODS` is the one registry of methods: :func:`explainer_for` turns a name into its explainer
and :func:`method_maps` runs it, for :func:`explain_methods` (every method and head at once) and for
the report (:func:`xfuzzy.explain.report_data.saliency_data`, which keeps each explainer for the
faithfulness checks); :func:`parse_methods` checks the value of ``xfuzzy explain --methods``.
:func:`explain_methods` runs every method on a channels-last copy of the network and of the images
(:func:`channels_last_copy`): oneDNN's CPU convolutions run 2-3 times faster on that layout (forward
and backward), and the numbers are the same to float rounding.

>>> parse_methods("occlusion, ig,gradcam")
('occlusion', 'ig', 'gradcam')
"""

from __future__ import annotations

import copy
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
import torch
from captum.attr import GradientShap, IntegratedGradients, LayerAttribution, LayerGradCam, Saliency
from numpy.typing import ArrayLike

from xfuzzy.explain.maps import (
    HEADS,
    OCCLUSION_WINDOW,
    CNNExplainer,
    SaliencyMaps,
    _check_head,
    _targets,
    as_image_batch,
    reduce_channels,
    resolve_excluded_rows,
    saliency_maps,
    smoothgrad_forward,
)
from xfuzzy.explain.saliency import CNNOcclusion, CNNSmoothGrad
from xfuzzy.fuzzy.names import default_input_names
from xfuzzy.vision.models import DistanceCNN

#: Integrated Gradients: points of the path integral.
IG_STEPS: int = 32
#: Integrated Gradients: images per forward-backward pass along the path (Captum's internal_batch_size;
#: at least the number of frames explained at once). 32-64 images keep the Table I network's
#: activations in a CPU's cache: 2.1 ms per image forward and backward, 2.6 ms at 256 or more.
IG_BATCH: int = 64
#: GradientShap: random points per image and baselines (black, white, then uniform noise).
SHAP_SAMPLES: int = 16
SHAP_BASELINES: int = 8
SHAP_STDEV: float = 0.05


@dataclass(frozen=True)
class Method:
    """One saliency method of the registry: its name, what it computes, its map's sign."""

    name: str
    title: str
    signed: bool  # the map has both signs (the localisation metrics use its absolute value)
    captum: str  # the Captum class(es)


#: Every method, in the order of the tables. ``xfuzzy explain --methods`` takes these names.
METHODS: Mapping[str, Method] = {
    m.name: m
    for m in (
        Method("occlusion", "Occlusion (4x4 black, paper)", False, "Occlusion"),
        Method("smoothgrad", "SmoothGrad (10 samples, paper)", False, "NoiseTunnel(Saliency)"),
        Method("saliency", "Saliency (|gradient|)", False, "Saliency"),
        Method("ig", "Integrated Gradients (black baseline)", True, "IntegratedGradients"),
        Method("gradientshap", "GradientShap", True, "GradientShap"),
        Method("gradcam", "Grad-CAM (last conv, upsampled)", False, "LayerGradCam"),
    )
}
#: The paper's two, the default of ``xfuzzy explain``.
DEFAULT_METHODS: tuple[str, ...] = ("occlusion", "smoothgrad")
ALIASES: Mapping[str, str] = {
    "integrated_gradients": "ig",
    "integratedgradients": "ig",
    "gradient_shap": "gradientshap",
    "shap": "gradientshap",
    "layergradcam": "gradcam",
    "grad-cam": "gradcam",
    "gradient": "saliency",
}

QUANTITIES: Mapping[tuple[str, str], str] = {
    ("saliency", "regression"): "|d distance / d pixel|, m per unit intensity",
    ("saliency", "classification"): "|d out-of-range probability / d pixel|",
    ("ig", "regression"): "integrated gradient of the distance from black, m (sums to f(x) - f(black))",
    ("ig", "classification"): "integrated gradient of the out-of-range probability from black",
    ("gradientshap", "regression"): "expected gradient x (input - baseline) of the distance, m",
    ("gradientshap", "classification"): "expected gradient x (input - baseline) of the out-of-range probability",
    ("gradcam", "regression"): "Grad-CAM of the distance on the last conv features, upsampled",
    ("gradcam", "classification"): "Grad-CAM of the in-range probability on the last conv features, upsampled",
}


def parse_methods(value: str | Iterable[str]) -> tuple[str, ...]:
    """Return the method names of a comma-separated list (or an iterable), checked, aliases resolved.

    ``"all"`` gives every method. Raises ValueError naming the unknown ones.
    """
    items = value.split(",") if isinstance(value, str) else list(value)
    names = [s.strip().lower() for s in items if s.strip()]
    if names == ["all"]:
        return tuple(METHODS)
    out: list[str] = []
    for s in names:
        name = ALIASES.get(s, s)
        if name not in METHODS:
            raise ValueError(f"methods: unknown method {s!r}; expected some of {', '.join(METHODS)} (or 'all')")
        if name not in out:
            out.append(name)
    if not out:
        raise ValueError("methods: expected at least one method")
    return tuple(out)


def last_conv_layer(model: DistanceCNN) -> torch.nn.Module:
    """The module whose output Grad-CAM uses: the ReLU after the last convolution of the trunk."""
    modules = list(model.trunk)
    convs = [i for i, m in enumerate(modules) if isinstance(m, torch.nn.Conv2d)]
    if not convs:
        raise ValueError("gradcam: the network has no convolution")
    i = convs[-1]
    nxt = modules[i + 1] if i + 1 < len(modules) else None
    return nxt if isinstance(nxt, torch.nn.ReLU) else modules[i]


class CNNAttribution(CNNExplainer):
    """Saliency, Integrated Gradients, GradientShap and Grad-CAM maps of a :class:`DistanceCNN`.

    >>> from xfuzzy.vision.models import CNNConfig
    >>> net = DistanceCNN(CNNConfig(image_size=32, filters=8, hidden=16))
    >>> m = CNNAttribution(net, sky_rows=8).attribute(torch.rand(2, 3, 32, 32), "gradcam", head="regression")
    >>> m.maps.shape, m.method
    ((2, 4, 32, 32), 'gradcam')
    """

    def attribute(
        self,
        images: Any,
        method: str,
        *,
        head: str = "regression",
        targets: Sequence[int] | None = None,
        seed: int = 0,
        ig_steps: int = IG_STEPS,
        shap_samples: int = SHAP_SAMPLES,
        shap_baselines: int = SHAP_BASELINES,
        internal_batch_size: int | None = None,
    ) -> SaliencyMaps:
        """Return the maps of one method (``saliency``, ``ig``, ``gradientshap``, ``gradcam``) and head.

        ``internal_batch_size``: images per pass of Integrated Gradients (default :data:`IG_BATCH`, at
        least the number of images).
        """
        _check_head(self.model, head)
        if method not in ("saliency", "ig", "gradientshap", "gradcam"):
            raise ValueError(f"method: expected saliency, ig, gradientshap or gradcam, got {method!r}")
        x = as_image_batch(images, self.model).detach().requires_grad_(True)
        forward = smoothgrad_forward(self.model, head)
        with torch.no_grad():
            n_outputs = forward(x[:1]).shape[1]
        chosen = _targets(targets, n_outputs)
        params: dict[str, Any] = {"targets": tuple(chosen)}
        if method == "saliency":
            compute = _saliency(forward, x)
            params["channels"] = "max"
        elif method == "ig":
            compute = _integrated_gradients(forward, x, ig_steps, max(internal_batch_size or IG_BATCH, len(x)))
            params.update(n_steps=ig_steps, baseline="black", channels="sum")
        elif method == "gradientshap":
            compute = _gradientshap(forward, x, seed, shap_samples, shap_baselines)
            params.update(n_samples=shap_samples, baselines=shap_baselines, stdevs=SHAP_STDEV, seed=seed)
            params["channels"] = "sum"
        else:
            compute = _gradcam(self.model, head, x)
            params.update(layer="ReLU after the last conv", upsample="bilinear")
        raw = torch.stack([compute(k).detach() for k in chosen], dim=1)  # (N, K, H, W)
        names = tuple(default_input_names(n_outputs)[k] for k in chosen)
        excluded = resolve_excluded_rows(self.sky_rows, x.shape[2])
        offset = torch.zeros(raw.shape[:2], dtype=raw.dtype)
        return saliency_maps(
            raw,
            offset,
            excluded,
            method=method,
            head=head,
            outputs=names,
            params=params,
            quantity=QUANTITIES[(method, head)],
        )


def _saliency(forward: Callable[[torch.Tensor], torch.Tensor], x: torch.Tensor) -> Callable[[int], torch.Tensor]:
    """|gradient| of one target, channels by maximum."""
    sal = Saliency(forward)

    def compute(k: int) -> torch.Tensor:
        return reduce_channels(sal.attribute(x, target=k, abs=True), "max")

    return compute


def _integrated_gradients(
    forward: Callable[[torch.Tensor], torch.Tensor], x: torch.Tensor, steps: int, batch: int
) -> Callable[[int], torch.Tensor]:
    """Integrated Gradients of one target from the black image (channels summed), ``batch`` points per pass."""
    ig = IntegratedGradients(forward)

    def compute(k: int) -> torch.Tensor:
        return ig.attribute(x, baselines=0.0, target=k, n_steps=steps, internal_batch_size=batch).sum(dim=1)

    return compute


def _gradcam(model: DistanceCNN, head: str, x: torch.Tensor) -> Callable[[int], torch.Tensor]:
    """Grad-CAM of one target's in-range probability (or distance) on the last conv, upsampled to the image."""
    cam = LayerGradCam(smoothgrad_forward(model, head, in_range=True), last_conv_layer(model))
    size = (x.shape[2], x.shape[3])

    def compute(k: int) -> torch.Tensor:
        a = cam.attribute(x, target=k, relu_attributions=True)  # (N, 1, h, w)
        return LayerAttribution.interpolate(a, size, interpolate_mode="bilinear")[:, 0]

    return compute


def _gradientshap(
    forward: Callable[[torch.Tensor], torch.Tensor], x: torch.Tensor, seed: int, samples: int, n_baselines: int
) -> Callable[[int], torch.Tensor]:
    """GradientShap of one target (channels summed), against black, white and ``n_baselines - 2`` noise images."""
    shap = GradientShap(forward)
    gen = torch.Generator().manual_seed(seed)
    noise = torch.rand(max(n_baselines - 2, 0), *x.shape[1:], generator=gen)
    base = torch.cat([torch.zeros(1, *x.shape[1:]), torch.ones(1, *x.shape[1:]), noise])
    base = base.to(dtype=x.dtype, device=x.device)
    if x.is_contiguous(memory_format=torch.channels_last):  # the points between keep x's layout
        base = base.contiguous(memory_format=torch.channels_last)
    devices = [x.device.index or 0] if x.device.type == "cuda" else []

    def compute(k: int) -> torch.Tensor:
        # Captum draws the baselines with torch and the points between baseline and input with numpy's
        # global generator: both seeded here, both left as they were
        state = np.random.get_state()  # noqa: NPY002 (the global generator Captum draws from)
        try:
            with torch.random.fork_rng(devices=devices):
                torch.manual_seed(seed)
                np.random.seed(seed)  # noqa: NPY002
                a = shap.attribute(x, baselines=base, n_samples=samples, stdevs=SHAP_STDEV, target=k)
        finally:
            np.random.set_state(state)  # noqa: NPY002
        return a.sum(dim=1)

    return compute


def channels_last_copy(model: DistanceCNN) -> DistanceCNN:
    """A copy of ``model`` with its convolution weights stored channels-last (the model is left as it is)."""
    net = copy.deepcopy(model)
    net.channels_last(True)
    return net


def channels_last_images(images: Any, model: DistanceCNN) -> torch.Tensor:
    """The network's input (:func:`as_image_batch`), stored channels-last (the same values)."""
    return as_image_batch(images, model).contiguous(memory_format=torch.channels_last)


def model_heads(model: DistanceCNN) -> tuple[str, ...]:
    """The heads a network has: both for a multi-task network, else regression only."""
    return HEADS if model.classifier is not None else ("regression",)


def explain_methods(
    model: DistanceCNN,
    images: Any,
    methods: str | Iterable[str] = DEFAULT_METHODS,
    *,
    heads: Sequence[str] | None = None,
    sky_rows: ArrayLike | int | None = None,
    stride: int = OCCLUSION_WINDOW,
    seed: int = 0,
    channels_last: bool = True,
    ig_batch: int | None = None,
) -> dict[str, dict[str, SaliencyMaps]]:
    """Maps of every chosen method and head: ``{method: {head: SaliencyMaps}}`` (what ``--methods`` runs).

    The occlusion maps of the regression head carry a fifth ``mean`` map (see :class:`CNNOcclusion`).

    Args:
        model: the CNN (left as it is).
        images: uint8 frames (N, H, W, 3) or float (N, 3, H, W) in [0, 1].
        methods: names of :data:`METHODS` (a comma-separated string or a list); default the paper's two.
        heads: heads to explain (default every head the network has).
        sky_rows: rows excluded from every map (mask, number of top rows, or None).
        stride: occlusion stride (the paper's 4 by default).
        seed: seed of SmoothGrad's and GradientShap's noise.
        channels_last: run on channels-last copies of the network and the images (default; the same
            maps to float rounding, 2-3 times faster on a CPU); False runs on ``model`` as it is.
        ig_batch: images per pass of Integrated Gradients (default :data:`IG_BATCH`).

    Returns:
        method -> head -> :class:`SaliencyMaps`, in the order of ``methods`` and ``heads``.
    """
    chosen = parse_methods(methods)
    have = model_heads(model)
    use = tuple(have if heads is None else heads)
    for h in use:
        _check_head(model, h)
    if channels_last:
        model = channels_last_copy(model)
        images = channels_last_images(images, model)
    out: dict[str, dict[str, SaliencyMaps]] = {}
    for name in chosen:
        explainer = explainer_for(model, name, sky_rows=sky_rows)
        out[name] = method_maps(explainer, name, images, use, stride=stride, seed=seed, ig_batch=ig_batch)
    return out


Explainer = CNNOcclusion | CNNSmoothGrad | CNNAttribution


def explainer_for(model: DistanceCNN, method: str, *, sky_rows: ArrayLike | int | None = None) -> Explainer:
    """The explainer behind one method of :data:`METHODS` (the one place a method name becomes a class).

    Args:
        model: the CNN (the explainer holds it as it is).
        method: a name of :data:`METHODS`.
        sky_rows: rows excluded from every map (mask, number of top rows, or None).

    Returns:
        :class:`CNNOcclusion`, :class:`CNNSmoothGrad` or :class:`CNNAttribution`.
    """
    if method not in METHODS:
        raise ValueError(f"methods: unknown method {method!r}; expected one of {', '.join(METHODS)}")
    if method == "occlusion":
        return CNNOcclusion(model, sky_rows)
    if method == "smoothgrad":
        return CNNSmoothGrad(model, sky_rows)
    return CNNAttribution(model, sky_rows)


def method_maps(
    explainer: Explainer,
    method: str,
    images: Any,
    heads: Sequence[str],
    *,
    stride: int = OCCLUSION_WINDOW,
    seed: int = 0,
    ig_batch: int | None = None,
) -> dict[str, SaliencyMaps]:
    """The maps of one method for each of ``heads``, from the explainer :func:`explainer_for` made.

    Args:
        explainer: the method's explainer.
        method: its name in :data:`METHODS`.
        images: uint8 frames (N, H, W, 3) or float (N, 3, H, W) in [0, 1].
        heads: the heads to explain.
        stride: occlusion stride.
        seed: seed of SmoothGrad's and GradientShap's noise.
        ig_batch: images per pass of Integrated Gradients (default :data:`IG_BATCH`).

    Returns:
        head -> :class:`SaliencyMaps`, in the order of ``heads``.
    """
    if isinstance(explainer, CNNOcclusion):  # every head from one pass over the patches (the incremental engine)
        maps = explainer.attribute_all(images, stride=stride)
        return {h: maps[h] for h in heads}
    if isinstance(explainer, CNNSmoothGrad):
        return {h: explainer.attribute(images, head=h, seed=seed) for h in heads}
    return {h: explainer.attribute(images, method, head=h, seed=seed, internal_batch_size=ig_batch) for h in heads}
