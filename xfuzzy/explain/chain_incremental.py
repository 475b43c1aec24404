"""The chain occlusion map of the steering, computed incrementally (fast enough for a live explorer).

:class:`xfuzzy.explain.chain.ChainOcclusion` runs Captum's occlusion of the whole decision
``steer = TSK(eq9(CNN(image)))``: one full forward pass of the network per patch position (256 of
them for a 64 x 64 frame at stride 4, about a second on one core). The network part of a patched
image differs from the unpatched one only by what the patch changes, which
:func:`xfuzzy.explain.incremental.patched_changes` propagates alone (as
:meth:`xfuzzy.explain.saliency.CNNOcclusion.attribute_all` does for the CNN's own maps). Here the
changed heads go on through eq. 9 and the rules, so each patch position gives the patched command,
and a pixel's value is Captum's: the mean over the patches covering it of
``steer(original) - steer(patch black)``, rad/s (positive: the region pushes the turn to the left).

The map equals :class:`~xfuzzy.explain.chain.ChainOcclusion`'s up to float rounding, except where
that rounding decides eq. 9's in-range switch for a patch (a logit within about 1e-6 of 0). Networks
that :func:`~xfuzzy.explain.incremental.conv_stack` does not take, or with non-linear heads, fall back
to :class:`~xfuzzy.explain.chain.ChainOcclusion`.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import torch
from numpy.typing import ArrayLike, NDArray

from xfuzzy.explain import incremental
from xfuzzy.explain.chain import ChainOcclusion, SteeringChain
from xfuzzy.explain.maps import OCCLUSION_WINDOW, as_image_batch, check_window, resolve_excluded_rows
from xfuzzy.fuzzy.tsk import TSK
from xfuzzy.vision.models import DistanceCNN, combine_eq9

FloatArray = NDArray[np.float64]


def chain_occlusion_maps(
    model: DistanceCNN,
    tsk: TSK,
    images: Any,
    *,
    stride: int = OCCLUSION_WINDOW,
    window: int = OCCLUSION_WINDOW,
    sky_rows: ArrayLike | int | None = None,
) -> FloatArray:
    """Return the chain occlusion maps (N, H, W) of uint8 frames (N, H, W, 3), NaN on the excluded rows.

    Args:
        model: the distance network.
        tsk: one controller reading its eq. 9 distances.
        images: uint8 frames (N, H, W, 3) or float (N, 3, H, W) in [0, 1].
        stride: patch step, pixels (1 <= stride <= window).
        window: patch side, pixels.
        sky_rows: rows excluded from the maps: a (H,) mask, a number of top rows, or None.

    >>> from xfuzzy.vision.models import CNNConfig
    >>> net = DistanceCNN(CNNConfig(image_size=32, filters=8, hidden=16))
    >>> frames = np.random.default_rng(0).integers(0, 255, (1, 32, 32, 3), dtype=np.uint8)
    >>> maps = chain_occlusion_maps(net, TSK.uniform(np.random.default_rng(0)), frames, sky_rows=8)
    >>> maps.shape, bool(np.isnan(maps[:, :8]).all()), bool(np.isfinite(maps[:, 8:]).all())
    ((1, 32, 32), True, True)
    """
    SteeringChain(model, tsk)  # checks the controller against the network
    x = as_image_batch(images, model)
    n, _, h, w = x.shape
    check_window(window, stride, h, w)
    stack = incremental.conv_stack(model.trunk)
    heads = [model.regression] + ([model.classifier] if model.classifier is not None else [])
    if stack is None or not all(isinstance(m, torch.nn.Linear) for m in heads):
        explained = ChainOcclusion(model, tsk, sky_rows).attribute(x, stride=stride, window=window)
        return np.asarray(explained.saliency.maps[:, 0], dtype=np.float64)
    excluded = resolve_excluded_rows(sky_rows, h)
    rows = incremental.patch_starts(h, window, stride)
    cols = incremental.patch_starts(w, window, stride)
    row_cover = incremental.coverage(h, rows, window)  # (R, H)
    needed = (row_cover.bool() & ~torch.from_numpy(excluded)[None, :]).any(dim=1)  # rows of patches that matter
    if not needed.any():
        needed[0] = True
    k = model.regression.out_features

    def steer(heads_out: torch.Tensor) -> np.ndarray:  # (..., 4 or 8) head outputs -> (...) commands
        flat = heads_out.reshape(-1, heads_out.shape[-1])
        d = combine_eq9(flat[:, :k], flat[:, k : 2 * k] if flat.shape[1] > k else None, model.cfg)
        return np.asarray(tsk.output(d.double().cpu().numpy())).reshape(heads_out.shape[:-1])

    with torch.inference_mode():
        base, change = incremental.patched_changes(*stack, heads, x, rows[needed], cols, window)
        original = steer(base)  # (N,): the unpatched forward pass (Captum's reference)
        patched = steer(base[:, None, None, :] + change)  # (N, R', Q): the command under each patch
    values = torch.zeros(n, len(rows), len(cols), 1, dtype=torch.float64)
    values[:, needed] = torch.from_numpy(original[:, None, None] - patched)[..., None]
    maps = incremental.patch_mean(values, row_cover, incremental.coverage(w, cols, window))[:, 0].numpy()
    maps[:, excluded, :] = np.nan
    return np.asarray(maps, dtype=np.float64)
