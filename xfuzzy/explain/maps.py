"""The data of a saliency map and what every explainer shares: sky rows, input images, the explained
functions of both heads, :class:`SaliencyMaps`, Captum's occlusion geometry.

Split out of :mod:`xfuzzy.explain.saliency` (which re-exports every name here), so the occlusion and
SmoothGrad explainers there and the gradient methods of :mod:`xfuzzy.explain.attribution` build on
the same pieces.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import torch
from numpy.typing import ArrayLike, NDArray

from sim2d.camera import Camera
from sim2d.config import FailureConfig
from xfuzzy.explain.jsonable import jsonable
from xfuzzy.vision.models import DistanceCNN

BoolArray = NDArray[np.bool_]
FloatArray = NDArray[np.floating[Any]]

#: The two heads of the multi-task network.
HEADS: tuple[str, ...] = ("regression", "classification")
#: SmoothGrad defaults of the paper: 10 noisy copies, Gaussian noise of variance 0.125.
SMOOTHGRAD_SAMPLES: int = 10
SMOOTHGRAD_STDEV: float = math.sqrt(0.125)
#: The occlusion patch of the paper: 4 x 4 pixels, black.
OCCLUSION_WINDOW: int = 4
#: Images per forward pass the batched paths aim for (perturbations x images).
FORWARD_BATCH: int = 256
#: Engines of :meth:`CNNOcclusion.attribute_all`.
OCCLUSION_ENGINES: tuple[str, ...] = ("incremental", "captum")

# What each map measures, by (method, head).
QUANTITIES: Mapping[tuple[str, str], str] = {
    ("occlusion", "regression"): "squared change of the distance when the patch is black, m^2",
    ("occlusion", "classification"): "in-range probability with the patch black",
    ("smoothgrad", "regression"): "mean |d distance / d pixel| over noisy copies, m per unit intensity",
    ("smoothgrad", "classification"): "mean |d out-of-range probability / d pixel| over noisy copies",
}


# ----------------------------------------------------------------------------------------------
# Sky rows
# ----------------------------------------------------------------------------------------------


def top_rows_mask(height: int, n_rows: int) -> BoolArray:
    """Return a (height,) mask that is True on the top ``n_rows`` rows.

    >>> top_rows_mask(6, 2).tolist()
    [True, True, False, False, False, False]
    """
    if not 0 <= n_rows <= height:
        raise ValueError(f"n_rows: expected 0 <= n_rows <= height={height}, got {n_rows}")
    return np.arange(height) < n_rows


def sky_rows_from_camera(camera: Camera, min_depth: float | None = None) -> BoolArray:
    """Return the (H,) mask of rows that show only sky for every pose a run can reach.

    Args:
        camera: the renderer (its world gives the tallest wall, its config the geometry).
        min_depth: the smallest perpendicular depth of a visible wall, m. Default: the collision
            distance of :class:`sim2d.FailureConfig` times ``cos(fov / 2)`` (a live robot keeps every
            wall in its front half-plane at least the collision distance away).

    >>> from sim2d import Camera, load_world
    >>> int(sky_rows_from_camera(Camera(load_world("train"))).sum()) >= 16
    True
    """
    if min_depth is None:
        min_depth = FailureConfig().collision_distance * math.cos(camera.cfg.fov / 2)
    if not min_depth > 0:
        raise ValueError(f"min_depth: expected a positive depth in metres, got {min_depth}")
    return top_rows_mask(camera.cfg.height, camera.always_sky_rows(min_depth))


def sky_rows_from_images(images: ArrayLike) -> BoolArray:
    """Return the (H,) mask of rows whose every pixel is the same in every image of a data set.

    Args:
        images: (N, H, W, 3) or (N, H, W) images, any dtype; N >= 2 for the answer to mean anything.

    >>> imgs = np.zeros((3, 4, 2, 3), np.uint8); imgs[1, 2:] = 9
    >>> sky_rows_from_images(imgs).tolist()
    [True, True, False, False]
    """
    x = np.asarray(images)
    if x.ndim not in (3, 4) or len(x) == 0:
        raise ValueError(f"images: expected (N, H, W, 3) or (N, H, W), got shape {x.shape}")
    first = x[:1]
    same = x == first  # (N, H, W[, 3])
    return same.reshape(x.shape[0], x.shape[1], -1).all(axis=(0, 2))


def resolve_excluded_rows(sky_rows: ArrayLike | int | None, height: int) -> BoolArray:
    """Return the (height,) exclusion mask from a mask, a number of top rows, or None (no rows).

    >>> resolve_excluded_rows(1, 3).tolist(), resolve_excluded_rows(None, 2).tolist()
    ([True, False, False], [False, False])
    """
    if sky_rows is None:
        return np.zeros(height, dtype=bool)
    if isinstance(sky_rows, int | np.integer):
        return top_rows_mask(height, int(sky_rows))
    mask = np.asarray(sky_rows, dtype=bool)
    if mask.shape != (height,):
        raise ValueError(f"sky_rows: expected a ({height},) mask for images of height {height}, got {mask.shape}")
    return mask


# ----------------------------------------------------------------------------------------------
# Images and the explained functions
# ----------------------------------------------------------------------------------------------


def model_dtype(model: torch.nn.Module) -> tuple[torch.dtype, torch.device]:
    """Return the dtype and device of a model's first parameter."""
    p = next(model.parameters())
    return p.dtype, p.device


def as_image_batch(images: Any, model: torch.nn.Module | None = None) -> torch.Tensor:
    """Return images as the network's input: a float tensor (N, 3, H, W) in [0, 1].

    Args:
        images: uint8 camera frames (N, H, W, 3) or one frame (H, W, 3) (divided by 255), or a
            float tensor / array (N, 3, H, W) already in [0, 1] (used as is).
        model: if given, the result gets its dtype and device.

    >>> as_image_batch(np.full((2, 4, 4, 3), 255, np.uint8)).shape
    torch.Size([2, 3, 4, 4])
    """
    if isinstance(images, torch.Tensor):
        x = images
        if not x.is_floating_point():
            raise ValueError("images: a tensor must be float (N, 3, H, W) in [0, 1]; pass uint8 frames as numpy")
    else:
        a = np.asarray(images)
        if a.dtype == np.uint8:
            if a.ndim == 3:
                a = a[None]
            if a.ndim != 4 or a.shape[-1] != 3:
                raise ValueError(f"images: expected uint8 frames (N, H, W, 3), got shape {a.shape}")
            x = torch.from_numpy(np.ascontiguousarray(a.transpose(0, 3, 1, 2))).float().div(255.0)
        else:
            x = torch.as_tensor(a, dtype=torch.float32)
    if x.ndim != 4 or x.shape[1] != 3:
        raise ValueError(f"images: expected (N, 3, H, W), got shape {tuple(x.shape)}")
    if model is not None:
        dtype, device = model_dtype(model)
        x = x.to(dtype=dtype, device=device)
    return x


def _check_head(model: DistanceCNN, head: str) -> None:
    if head not in HEADS:
        raise ValueError(f"head: expected one of {HEADS}, got {head!r}")
    if head == "classification" and model.classifier is None:
        raise ValueError("head: 'classification' needs a multi-task network (cfg.multitask is True)")


def occlusion_forward(model: DistanceCNN, head: str) -> Callable[[torch.Tensor, torch.Tensor], torch.Tensor]:
    """Return the forward ``F(images, reference) -> (B, 4)`` whose Captum occlusion is the paper's map.

    regression: ``-(f(x') - reference)^2`` with ``reference`` the outputs on the original images;
    classification: ``-sigma(logits(x'))`` (``reference`` unused; add back the original probability).
    See the module docstring for why these give the paper's definitions.
    """
    _check_head(model, head)

    def forward(images: torch.Tensor, reference: torch.Tensor) -> torch.Tensor:
        regression, logits = model(images)
        if head == "regression":
            return -((regression - reference) ** 2)  # (B, 4)
        assert logits is not None
        return -torch.sigmoid(logits)  # (B, 4)

    return forward


def occlusion_forward_all(model: DistanceCNN) -> Callable[[torch.Tensor, torch.Tensor], torch.Tensor]:
    """Return ``F(images, reference) -> (B, 8)``: both heads' occlusion forwards from one network pass."""
    heads = [h for h in HEADS if h == "regression" or model.classifier is not None]

    def forward(images: torch.Tensor, reference: torch.Tensor) -> torch.Tensor:
        regression, logits = model(images)
        parts = [-((regression - reference) ** 2)]  # (B, 4)
        if "classification" in heads:
            assert logits is not None
            parts.append(-torch.sigmoid(logits))  # (B, 4)
        return torch.cat(parts, dim=1)

    return forward


def smoothgrad_forward(
    model: DistanceCNN, head: str, *, in_range: bool = False
) -> Callable[[torch.Tensor], torch.Tensor]:
    """Return the explained outputs ``g(images) -> (B, 4)`` of SmoothGrad for a head.

    regression: the distances; classification: the out-of-range probability ``1 - sigma(logit)``
    (the in-range probability ``sigma(logit)`` with ``in_range=True``).
    """
    _check_head(model, head)
    sign = 1.0 if in_range else -1.0

    def forward(images: torch.Tensor) -> torch.Tensor:
        regression, logits = model(images)
        if head == "regression":
            return regression
        assert logits is not None
        return torch.sigmoid(sign * logits)  # sigma(-l) = 1 - sigma(l), the out-of-range probability

    return forward


# ----------------------------------------------------------------------------------------------
# The result
# ----------------------------------------------------------------------------------------------


class CNNExplainer:
    """What every explainer of a :class:`DistanceCNN` holds: the network (left as it is: no mode change,
    no hooks) and the rows its maps exclude (``sky_rows``: a (H,) mask, a number of top rows, or None)."""

    def __init__(self, model: DistanceCNN, sky_rows: ArrayLike | int | None = None) -> None:
        self.model = model
        self.sky_rows = sky_rows


@dataclass(frozen=True, eq=False)
class SaliencyMaps:
    """Saliency maps of N images for K outputs, as plain data.

    Attributes:
        maps: (N, K, H, W) float, NaN on the excluded rows.
        method: ``"occlusion"``, ``"smoothgrad"`` or ``"gradient"``.
        head: ``"regression"``, ``"classification"`` or ``"steer"`` (the whole chain).
        outputs: K names, e.g. ``("S1", "S2", "S3", "S4", "mean")``.
        quantity: what one map value measures, in words (with units).
        excluded_rows: (H,) True on the rows left out of every map (the sky).
        offset: (N, K) value added to Captum's attribution (``maps = attribution + offset``), 0
            except for the classification occlusion (the original in-range probability).
        params: the keyword arguments of the call that made the maps (stride, window, seed, ...).
    """

    maps: FloatArray
    method: str
    head: str
    outputs: tuple[str, ...]
    quantity: str
    excluded_rows: BoolArray
    offset: FloatArray
    params: Mapping[str, Any] = field(default_factory=dict)

    @property
    def excluded_mask(self) -> BoolArray:
        """(H, W) True where a map is excluded."""
        return np.broadcast_to(self.excluded_rows[:, None], self.maps.shape[-2:]).copy()

    @property
    def attributions(self) -> FloatArray:
        """Captum's attributions (N, K, H, W): ``maps - offset``, NaN on the excluded rows."""
        return self.maps - self.offset[:, :, None, None]

    def output_index(self, name: str) -> int:
        """Return the index of an output by name."""
        if name not in self.outputs:
            raise ValueError(f"output: expected one of {self.outputs}, got {name!r}")
        return self.outputs.index(name)

    def to_dict(self) -> dict[str, Any]:
        """Return JSON-ready data (NaN -> None)."""
        return jsonable(self)


def saliency_maps(
    raw: torch.Tensor,
    offset: torch.Tensor,
    excluded: BoolArray,
    *,
    method: str,
    head: str,
    outputs: tuple[str, ...],
    params: Mapping[str, Any],
    quantity: str | None = None,
) -> SaliencyMaps:
    """Build :class:`SaliencyMaps` from Captum attributions (N, K, H, W): add ``offset`` (N, K), NaN the excluded rows.

    ``quantity`` defaults to the description of (method, head) in :data:`QUANTITIES`.
    """
    maps = (raw + offset[:, :, None, None]).detach().cpu().numpy().astype(np.float64)
    maps[:, :, excluded, :] = np.nan
    return SaliencyMaps(
        maps=maps,
        method=method,
        head=head,
        outputs=outputs,
        quantity=quantity if quantity is not None else QUANTITIES[(method, head)],
        excluded_rows=excluded.copy(),
        offset=offset.detach().cpu().numpy().astype(np.float64),
        params=dict(params),
    )


def _targets(targets: Sequence[int] | None, n_outputs: int) -> list[int]:
    chosen = list(range(n_outputs)) if targets is None else [int(t) for t in targets]
    if not chosen or any(not 0 <= t < n_outputs for t in chosen):
        raise ValueError(f"targets: expected indices in [0, {n_outputs}), got {targets}")
    return chosen


def check_window(window: int, stride: int, height: int, width: int) -> None:
    """Raise ValueError unless 1 <= stride <= window <= min(height, width) (Captum's occlusion limits)."""
    if not 1 <= window <= min(height, width):
        raise ValueError(f"window: expected 1 <= window <= {min(height, width)} pixels, got {window}")
    if not 1 <= stride <= window:
        raise ValueError(f"stride: expected 1 <= stride <= window={window}, got {stride}")


def occlusion_patches(height: int, width: int, window: int, stride: int) -> int:
    """Return how many patch positions Captum's occlusion uses on an image (border patches cut off).

    >>> occlusion_patches(64, 64, 4, 1), occlusion_patches(64, 64, 4, 4)
    (3721, 256)
    """
    return (math.ceil((height - window) / stride) + 1) * (math.ceil((width - window) / stride) + 1)


def batched_perturbations(n_images: int, n_patches: int, batch: int = FORWARD_BATCH) -> int:
    """Return the patches per forward pass so that one pass holds about ``batch`` images."""
    return max(1, min(n_patches, batch // max(n_images, 1)))


def reduce_channels(values: torch.Tensor, how: str) -> torch.Tensor:
    """Reduce (N, C, H, W) to (N, H, W) over the channels by ``"max"``, ``"sum"`` or ``"mean"``."""
    if how == "max":
        return values.amax(dim=1)
    if how == "sum":
        return values.sum(dim=1)
    if how == "mean":
        return values.mean(dim=1)
    raise ValueError(f"channels: expected 'max', 'sum' or 'mean', got {how!r}")
