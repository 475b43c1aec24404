"""Captum's two metrics of a saliency map, seeded: the normalised ``infidelity`` and ``sensitivity_max``
(what they measure: :mod:`xfuzzy.explain.faithfulness`, which reports them beside the deletion curves).

Every random draw comes from an explicit seed (a ``torch.Generator``, or ``fork_rng`` around
Captum's global draws), so the caller's random state is untouched.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
import torch
from captum.metrics import infidelity, sensitivity_max
from numpy.typing import NDArray

from xfuzzy.explain.saliency import OCCLUSION_WINDOW

FloatArray = NDArray[np.float64]
#: g(images, reference) -> (B,): the function a map explains; reference is (B, 4) regression outputs.
ExplainedFunction = Callable[[torch.Tensor, torch.Tensor], torch.Tensor]


def valid_maps(values: np.ndarray) -> np.ndarray:
    """``values`` as float64 with NaN (pixels a map does not cover) read as 0."""
    return np.nan_to_num(np.asarray(values, dtype=np.float64), nan=0.0)


def _pixel_perturbation(
    kind: str, excluded_rows: np.ndarray | None, window: int, noise_std: float, generator: torch.Generator
) -> Callable[[torch.Tensor], tuple[torch.Tensor, torch.Tensor]]:
    """Captum perturb_func: inputs (B, C, H, W) -> (I, inputs - I), I equal in every channel."""

    def perturb(inputs: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        b, _, h, w = inputs.shape
        keep_rows = torch.ones(h, dtype=inputs.dtype, device=inputs.device)
        if excluded_rows is not None:
            keep_rows[torch.as_tensor(np.asarray(excluded_rows, dtype=bool))] = 0.0
        if kind == "square":
            r = torch.randint(0, h - window + 1, (b,), generator=generator)
            c = torch.randint(0, w - window + 1, (b,), generator=generator)
            rows = torch.arange(h)[None, :]
            cols = torch.arange(w)[None, :]
            in_r = (rows >= r[:, None]) & (rows < r[:, None] + window)  # (B, H)
            in_c = (cols >= c[:, None]) & (cols < c[:, None] + window)  # (B, W)
            mask = (in_r[:, :, None] & in_c[:, None, :]).to(inputs.dtype)  # (B, H, W)
            pert = inputs * (mask * keep_rows[None, :, None])[:, None]  # black square: I = x there
        else:
            noise = torch.randn((b, 1, h, w), generator=generator).to(inputs.dtype) * noise_std
            pert = noise * keep_rows[None, None, :, None]
            pert = pert.expand_as(inputs).clone()
        return pert, inputs - pert

    return perturb


def infidelity_scores(
    function: ExplainedFunction,
    images: torch.Tensor,
    reference: torch.Tensor,
    maps: np.ndarray,
    *,
    perturbation: str = "square",
    window: int = OCCLUSION_WINDOW,
    noise_std: float = 0.1,
    excluded_rows: np.ndarray | None = None,
    n_perturb_samples: int = 32,
    seed: int = 0,
) -> tuple[FloatArray, FloatArray, FloatArray]:
    """Return Captum's normalised infidelity (N,) of pixel maps (N, H, W), relative to a zero map and
    to a uniform map (each (N,); see the module docstring).

    Args:
        function: ``g(images, reference) -> (B,)`` the explained function.
        images: (N, 3, H, W) the originals.
        reference: (N, 4) passed to ``g`` as an additional forward argument.
        maps: (N, H, W) attributions (Captum's sign convention; NaN counts as 0).
        perturbation: ``"square"`` (random black ``window`` square) or ``"noise"`` (Gaussian, ``noise_std``).
        excluded_rows: (H,) rows never perturbed.
        n_perturb_samples: perturbations per image.
        seed: seed of the perturbations (the same ones for the map and for the zero map).
    """
    if perturbation not in ("square", "noise"):
        raise ValueError(f"perturbation: expected 'square' or 'noise', got {perturbation!r}")
    c = images.shape[1]
    attr = torch.as_tensor(valid_maps(maps), dtype=images.dtype, device=images.device)
    attr = (attr / c)[:, None].expand_as(images).contiguous()  # spread over the channels

    def run(a: torch.Tensor) -> FloatArray:
        gen = torch.Generator().manual_seed(seed)
        perturb = _pixel_perturbation(perturbation, excluded_rows, window, noise_std, gen)
        value = infidelity(
            function,
            perturb,
            images,
            a,
            additional_forward_args=(reference,),
            n_perturb_samples=n_perturb_samples,
            normalize=True,
        )
        return value.double().cpu().numpy()

    score = run(attr)
    nothing = run(torch.zeros_like(attr))
    valid = torch.as_tensor(np.isfinite(np.asarray(maps, dtype=np.float64)), dtype=images.dtype)
    if excluded_rows is not None:
        valid = valid * torch.as_tensor(~np.asarray(excluded_rows, dtype=bool), dtype=images.dtype)[None, :, None]
    uniform = run((valid / c)[:, None].expand_as(images).contiguous().to(images.device))
    relative = np.divide(score, nothing, out=np.zeros_like(score), where=nothing > 0)
    vs_uniform = np.divide(score, uniform, out=np.full_like(score, np.nan), where=uniform > 0)
    return score, relative, vs_uniform


def sensitivity_scores(
    explain: Callable[[torch.Tensor], torch.Tensor],
    images: torch.Tensor,
    *,
    perturb_radius: float = 0.02,
    n_perturb_samples: int = 10,
    seed: int = 0,
) -> FloatArray:
    """Return Captum's sensitivity_max (N,) of an explanation function.

    Args:
        explain: images (B, 3, H, W) -> maps (B, H, W) (no NaN).
        images: (N, 3, H, W).
        perturb_radius: L-infinity radius of Captum's uniform perturbations.
        n_perturb_samples: perturbed copies per image.
        seed: seeds torch's generator for Captum's draws inside ``fork_rng``.
    """
    devices = [images.device.index or 0] if images.device.type == "cuda" else []

    def explain_one(z: torch.Tensor | tuple[torch.Tensor, ...]) -> tuple[torch.Tensor]:
        # Captum passes the originals as a 1-tuple and iterates over what comes back: keep tuples
        return (explain(z[0] if isinstance(z, tuple) else z),)

    with torch.random.fork_rng(devices=devices):
        torch.manual_seed(seed)
        value = sensitivity_max(explain_one, images, perturb_radius=perturb_radius, n_perturb_samples=n_perturb_samples)
    return value.double().cpu().numpy()
