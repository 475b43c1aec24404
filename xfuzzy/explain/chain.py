"""Why did it turn: the steering command explained end to end, image -> CNN -> eq. 9 -> TSK -> steer.

The paper explains the CNN and the fuzzy controller apart; here the whole decision is one function
``steer(image) = TSK(eq9(CNN(image)))`` (:class:`SteeringChain`) and is attributed to the pixels:

- :class:`ChainOcclusion`: Captum occlusion of the chain (black patch). Captum's attribution is kept
  as is: ``mean over the patches P covering p of steer(x) - steer(x with P black)``, rad/s, so a
  positive pixel is one whose region pushes the command to the left (positive steer), a negative
  one pushes it to the right. Hiding a region can flip eq. 9's in-range decision, so occlusion also
  sees the classifier.
- :class:`ChainGradient`: Captum ``Saliency`` (signed) of the chain, summed over the colour
  channels. Eq. 9 is a hard switch: a sector judged out of range reads the sentinel 10 and passes no
  gradient, and an in-range value clipped to ``[0, max_range]`` passes none beyond the clip. The
  gradient therefore only flows through the branch eq. 9 selected; :attr:`ChainTrace.gradient_flows`
  says which sectors those are, and ``sector_maps`` splits the map into the part that flows through
  each sector (``d steer / d S_k * d f_k / d pixel``; the parts sum to the map: the chain rule).

The decision's sensitivity to its distance inputs (:func:`decision_sensitivity`):
``d steer / d S_k`` from :meth:`TSK.input_gradient`, and the smallest change of one input that flips
the turn direction (the sign of steer), searched on a grid over ``[0, 10]`` and refined by bisection.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np
import torch
from captum.attr import Occlusion, Saliency
from numpy.typing import ArrayLike, NDArray
from torch import nn

from xfuzzy.explain.jsonable import jsonable
from xfuzzy.explain.saliency import (
    OCCLUSION_WINDOW,
    SaliencyMaps,
    as_image_batch,
    batched_perturbations,
    check_window,
    occlusion_patches,
    reduce_channels,
    resolve_excluded_rows,
    saliency_maps,
)
from xfuzzy.fuzzy.names import SENTINEL_UNIVERSE
from xfuzzy.fuzzy.tsk import TSK
from xfuzzy.vision.models import DistanceCNN, combine_eq9

FloatArray = NDArray[np.float64]
BoolArray = NDArray[np.bool_]

#: Default search interval of the flip search: the distances the controller can read, m.
FLIP_RANGE: tuple[float, float] = SENTINEL_UNIVERSE

GRADIENT_NOTE = (
    "Gradient through the branch eq. 9 selected: sectors judged out of range read the sentinel and "
    "pass no gradient, nor do in-range distances clipped to [0, max_range]; see gradient_flows."
)
OCCLUSION_NOTE = (
    "Occlusion of the whole chain: steer(original) - steer(patch black), averaged over the patches "
    "covering each pixel; positive pushes the turn to the left. A patch may flip eq. 9's in-range decision."
)


class SteeringChain(nn.Module):
    """The decision as one differentiable function: images (B, 3, H, W) -> steer (B,), rad/s.

    Args:
        model: the distance network (eq. 9 combines its two heads; see ``combine_eq9``).
        tsk: one TSK controller reading the four eq. 9 distances.

    >>> tsk = TSK.uniform(np.random.default_rng(0))
    >>> SteeringChain(DistanceCNN(), tsk)(torch.zeros(2, 3, 64, 64)).shape
    torch.Size([2])
    """

    def __init__(self, model: DistanceCNN, tsk: TSK) -> None:
        super().__init__()
        if tsk.is_swarm:
            raise ValueError("tsk: the chain needs one controller, not a swarm; use tsk.controller(p)")
        if tsk.n_inputs != model.cfg.outputs:
            raise ValueError(f"tsk: expected {model.cfg.outputs} inputs (the CNN's outputs), got {tsk.n_inputs}")
        self.model = model
        self.tsk = tsk

    def distances(self, images: torch.Tensor) -> torch.Tensor:
        """Eq. 9 distances (B, 4), m: the sentinel where out of range."""
        regression, logits = self.model(images)
        return combine_eq9(regression, logits, self.model.cfg)

    def forward(self, images: torch.Tensor) -> torch.Tensor:
        return self.tsk.output(self.distances(images))  # (B,), eq. 3 on eq. 9


@dataclass(frozen=True, eq=False)
class ChainTrace:
    """The forward chain of N images, as plain arrays.

    Attributes:
        regression: (N, 4) regression head, m.
        in_range_probability: (N, 4) classifier's in-range probability (NaN for a regression-only net).
        in_range: (N, 4) eq. 9 judged the sector in range.
        distances: (N, 4) eq. 9 output, the TSK's inputs, m.
        steer: (N,) the command, rad/s, positive turns left.
        input_gradient: (N, 4) d steer / d S_k at the distances (TSK.input_gradient), rad/s per m.
        gradient_flows: (N, 4) whether pixel gradients pass through sector k (in range and not clipped).
    """

    regression: FloatArray
    in_range_probability: FloatArray
    in_range: BoolArray
    distances: FloatArray
    steer: FloatArray
    input_gradient: FloatArray
    gradient_flows: BoolArray

    def to_dict(self) -> dict[str, Any]:
        """Return JSON-ready data."""
        return jsonable(self)


def chain_trace(model: DistanceCNN, tsk: TSK, images: Any) -> ChainTrace:
    """Run the chain on images (uint8 (N, H, W, 3) or float (N, 3, H, W)) and record every stage."""
    chain = SteeringChain(model, tsk)
    x = as_image_batch(images, model)
    with torch.no_grad():
        regression, logits = model(x)
        distances = combine_eq9(regression, logits, model.cfg)
    reg = regression.double().cpu().numpy()
    d = distances.double().cpu().numpy()
    prob = torch.sigmoid(logits).double().cpu().numpy() if logits is not None else np.full_like(reg, np.nan)
    in_range = d != model.cfg.sentinel
    flows = in_range & (reg >= 0.0) & (reg <= model.cfg.max_range)  # torch.clamp passes gradient on [lo, hi]
    return ChainTrace(
        regression=reg,
        in_range_probability=prob,
        in_range=in_range,
        distances=d,
        steer=np.asarray(chain.tsk.output(d), dtype=np.float64),
        input_gradient=np.asarray(tsk.input_gradient(d), dtype=np.float64),
        gradient_flows=flows,
    )


@dataclass(frozen=True, eq=False)
class ChainExplanation:
    """Pixel attribution of the steering command plus the chain it went through.

    Attributes:
        saliency: (N, 1, H, W) map of the command (head ``"steer"``), NaN on the excluded rows.
        sector_maps: (N, 4, H, W) the gradient's part through each sector (gradient method), else None.
        trace: the chain's stages for each image.
        note: what the map is, in words (for the figure's caption).
    """

    saliency: SaliencyMaps
    sector_maps: SaliencyMaps | None
    trace: ChainTrace
    note: str

    def to_dict(self) -> dict[str, Any]:
        """Return JSON-ready data (NaN -> None)."""
        return jsonable(self)


class ChainOcclusion:
    """Occlusion of the whole decision steer = TSK(eq9(CNN(image))), with Captum.

    Args:
        model: the distance network.
        tsk: one controller.
        sky_rows: rows excluded from every map: a (H,) mask, a number of top rows, or None.

    >>> from xfuzzy.vision.models import CNNConfig
    >>> net = DistanceCNN(CNNConfig(image_size=32, filters=8, hidden=16))
    >>> occ = ChainOcclusion(net, TSK.uniform(np.random.default_rng(0)), sky_rows=8)
    >>> e = occ.attribute(torch.rand(1, 3, 32, 32, generator=torch.Generator().manual_seed(0)), stride=4)
    >>> e.saliency.maps.shape, e.saliency.outputs
    ((1, 1, 32, 32), ('steer',))
    """

    def __init__(self, model: DistanceCNN, tsk: TSK, sky_rows: ArrayLike | int | None = None) -> None:
        self.chain = SteeringChain(model, tsk)
        self.sky_rows = sky_rows

    def attribute(
        self,
        images: Any,
        *,
        stride: int = OCCLUSION_WINDOW,
        window: int = OCCLUSION_WINDOW,
        perturbations_per_eval: int | None = None,
    ) -> ChainExplanation:
        """Return the chain's occlusion map (N, 1, H, W) and trace.

        Args:
            images: uint8 frames (N, H, W, 3) or float (N, 3, H, W) in [0, 1].
            stride: patch step in pixels, 1 <= stride <= window (default 4).
            window: patch side in pixels (default 4).
            perturbations_per_eval: patches per forward pass (default: about 256 images per pass).
        """
        model = self.chain.model
        x = as_image_batch(images, model)
        n, c, h, w = x.shape
        check_window(window, stride, h, w)
        if perturbations_per_eval is None:
            perturbations_per_eval = batched_perturbations(n, occlusion_patches(h, w, window, stride))
        raw = Occlusion(self.chain).attribute(
            x,
            sliding_window_shapes=(c, window, window),
            strides=(c, stride, stride),
            baselines=0.0,
            perturbations_per_eval=perturbations_per_eval,
        )[:, :1]  # (N, 1, H, W): the channels are equal
        maps = saliency_maps(
            raw,
            torch.zeros(n, 1, dtype=raw.dtype),
            resolve_excluded_rows(self.sky_rows, h),
            method="occlusion",
            head="steer",
            outputs=("steer",),
            quantity="steer(original) - steer(patch black), rad/s, mean over covering patches",
            params={"stride": stride, "window": window},
        )
        return ChainExplanation(maps, None, chain_trace(model, self.chain.tsk, x), OCCLUSION_NOTE)


class ChainGradient:
    """Gradient of the decision steer = TSK(eq9(CNN(image))) w.r.t. the pixels (Captum ``Saliency``).

    Args:
        model: the distance network.
        tsk: one controller.
        sky_rows: rows excluded from every map: a (H,) mask, a number of top rows, or None.
    """

    def __init__(self, model: DistanceCNN, tsk: TSK, sky_rows: ArrayLike | int | None = None) -> None:
        self.chain = SteeringChain(model, tsk)
        self.sky_rows = sky_rows

    def attribute(self, images: Any, *, channels: str = "sum") -> ChainExplanation:
        """Return d steer / d pixel (N, 1, H, W), its split over the sectors (N, 4, H, W), and the trace.

        Args:
            images: uint8 frames (N, H, W, 3) or float (N, 3, H, W) in [0, 1].
            channels: ``"sum"`` (default: the derivative for brightening a pixel in all channels),
                ``"mean"`` or ``"max"``.
        """
        model, tsk = self.chain.model, self.chain.tsk
        x = as_image_batch(images, model).detach().clone().requires_grad_()  # never the caller's tensor
        n, _, h, _ = x.shape
        trace = chain_trace(model, tsk, x.detach())
        total = Saliency(self.chain).attribute(x, abs=False)  # (N, 3, H, W), d steer / d x
        regression = Saliency(lambda z: model(z)[0])
        weight = torch.as_tensor(trace.input_gradient * trace.gradient_flows, dtype=x.dtype)  # (N, 4)
        parts = [
            weight[:, k, None, None, None] * regression.attribute(x, target=k, abs=False)
            for k in range(weight.shape[1])
        ]  # chain rule through eq. 9's selected branch: d steer / d S_k * d f_k / d x
        excluded = resolve_excluded_rows(self.sky_rows, h)
        params: Mapping[str, Any] = {"channels": channels}
        maps = saliency_maps(
            reduce_channels(total, channels)[:, None],
            torch.zeros(n, 1, dtype=total.dtype),
            excluded,
            method="gradient",
            head="steer",
            outputs=("steer",),
            quantity="d steer / d pixel intensity, rad/s per unit intensity",
            params=params,
        )
        sector_maps = saliency_maps(
            torch.stack([reduce_channels(p, channels) for p in parts], dim=1),
            torch.zeros(n, len(parts), dtype=total.dtype),
            excluded,
            method="gradient",
            head="steer",
            outputs=tsk.input_names,
            quantity="part of d steer / d pixel that flows through each sector, rad/s per unit intensity",
            params=params,
        )
        return ChainExplanation(maps, sector_maps, trace, GRADIENT_NOTE)


# ----------------------------------------------------------------------------------------------
# Sensitivity of the decision to its distance inputs
# ----------------------------------------------------------------------------------------------


@dataclass(frozen=True, eq=False)
class DecisionSensitivity:
    """How each decision depends on each distance input.

    Attributes:
        inputs: (T, n) the distances, m.
        steer: (T,) the command, rad/s.
        gradient: (T, n) d steer / d S_k, rad/s per m.
        flip_delta: (T, n) the smallest signed change of S_k alone (others fixed) that flips the sign
            of steer, m; NaN where none exists within the search interval (or steer is exactly 0).
        flip_value: (T, n) ``inputs + flip_delta``, m (NaN where no flip).
        search_range: the interval the flipped input stays in, m.
        resolution: grid step of the search, m (sign changes narrower than it can be missed).
    """

    inputs: FloatArray
    steer: FloatArray
    gradient: FloatArray
    flip_delta: FloatArray
    flip_value: FloatArray
    search_range: tuple[float, float]
    resolution: float

    def to_dict(self) -> dict[str, Any]:
        """Return JSON-ready data (no flip -> None)."""
        return jsonable(self)


def _flip_one_input(tsk: TSK, x: FloatArray, j: int, grid: FloatArray, tol: float) -> FloatArray:
    """Smallest signed change (T,) of input j flipping sign(steer), NaN if none on the grid."""
    t = len(x)
    y0 = np.asarray(tsk.output(x))
    s0 = np.sign(y0)  # (T,)
    v = x[:, j]
    probe = np.repeat(x[:, None, :], len(grid), axis=1)  # (T, G, n)
    probe[:, :, j] = grid
    opposite = s0[:, None] * np.asarray(tsk.output(probe)) < 0  # (T, G)
    best = np.full(t, np.nan)
    g = len(grid)
    for side in (1, -1):
        beyond = grid[None, :] > v[:, None] if side > 0 else grid[None, :] < v[:, None]
        cand = opposite & beyond  # (T, G)
        found = cand.any(axis=1)
        if side > 0:
            idx = np.argmax(cand, axis=1)  # nearest above
            prev = np.clip(idx - 1, 0, g - 1)
            a = np.where((idx > 0) & (grid[prev] > v), grid[prev], v)
        else:
            idx = g - 1 - np.argmax(cand[:, ::-1], axis=1)  # nearest below
            nxt = np.clip(idx + 1, 0, g - 1)
            a = np.where((idx < g - 1) & (grid[nxt] < v), grid[nxt], v)
        b = grid[idx]
        a, b = a[found], b[found]  # a: not flipped, b: flipped
        rows = np.flatnonzero(found)
        while a.size and np.max(np.abs(b - a)) > tol:
            m = 0.5 * (a + b)
            probe1 = x[rows].copy()
            probe1[:, j] = m
            flipped = s0[rows] * np.asarray(tsk.output(probe1)) < 0
            b = np.where(flipped, m, b)
            a = np.where(flipped, a, m)
        delta = b - v[rows]
        current = best[rows]
        better = np.isnan(current) | (np.abs(delta) < np.abs(current))
        best[rows[better]] = delta[better]
    return best


def decision_sensitivity(
    tsk: TSK,
    inputs: ArrayLike,
    *,
    search_range: tuple[float, float] = FLIP_RANGE,
    resolution: float = 0.01,
    tol: float = 1e-9,
    chunk: int = 64,
) -> DecisionSensitivity:
    """Return d steer / d S_k and the smallest one-input change that flips the turn, for each decision.

    The flip search evaluates steer along input k on a grid of step ``resolution`` over
    ``search_range`` (the other inputs fixed), takes the grid point nearest to the current value on
    each side where the sign of steer is opposite, and bisects between it and its neighbour to
    ``tol``. The returned change lands on the flipped side: ``steer(inputs + flip_delta e_k)`` has
    the opposite sign, and a change ``tol`` smaller does not.

    Args:
        tsk: one controller.
        inputs: (T, n) or (n,) distances, m.
        search_range: interval the changed input stays in, m (default [0, 10]).
        resolution: grid step, m (default 0.01).
        tol: bisection tolerance, m (default 1e-9).
        chunk: decisions per vectorised batch (bounds memory).

    >>> tsk = TSK(centres=[[0.0], [2.0]], widths=[[1.0], [1.0]], consequents=[1.0, -1.0])
    >>> s = decision_sensitivity(tsk, [[0.5]])
    >>> round(float(s.flip_delta[0, 0]), 6), round(float(s.flip_value[0, 0]), 6)  # steer = 0 at d = 1
    (0.5, 1.0)
    """
    if tsk.is_swarm:
        raise ValueError("tsk: decision_sensitivity needs one controller; use tsk.controller(p)")
    x = np.atleast_2d(np.asarray(inputs, dtype=np.float64))
    lo, hi = map(float, search_range)
    if not (math.isfinite(lo) and math.isfinite(hi) and lo < hi) or not 0 < resolution <= hi - lo:
        raise ValueError(
            f"search_range and resolution: expected lo < hi and 0 < resolution <= hi - lo, got "
            f"{search_range}, {resolution}"
        )
    grid = np.linspace(lo, hi, math.ceil((hi - lo) / resolution) + 1)  # (G,)
    delta = np.full(x.shape, np.nan)
    for start in range(0, len(x), chunk):
        part = x[start : start + chunk]
        for j in range(x.shape[1]):
            delta[start : start + chunk, j] = _flip_one_input(tsk, part, j, grid, tol)
    return DecisionSensitivity(
        inputs=x,
        steer=np.asarray(tsk.output(x), dtype=np.float64),
        gradient=np.asarray(tsk.input_gradient(x), dtype=np.float64),
        flip_delta=delta,
        flip_value=x + delta,
        search_range=(lo, hi),
        resolution=float(grid[1] - grid[0]),
    )


def smallest_flip(tsk: TSK, inputs: ArrayLike, input_index: int, **search: Any) -> float | None:
    """Return the smallest signed change of one input that flips the sign of steer, or None.

    Args:
        tsk: one controller.
        inputs: (n,) distances, m.
        input_index: which input to change (0 for S1).
        **search: ``search_range``, ``resolution``, ``tol`` of :func:`decision_sensitivity`.

    >>> tsk = TSK(centres=[[0.0], [2.0]], widths=[[1.0], [1.0]], consequents=[1.0, 1.0])
    >>> smallest_flip(tsk, [0.5], 0) is None  # both rules turn left: nothing flips it
    True
    """
    x = np.asarray(inputs, dtype=np.float64)
    if x.ndim != 1 or not 0 <= input_index < x.size:
        raise ValueError(f"inputs (n,) and 0 <= input_index < n expected, got shape {x.shape}, {input_index}")
    d = decision_sensitivity(tsk, x[None], **search).flip_delta[0, input_index]
    return None if np.isnan(d) else float(d)
