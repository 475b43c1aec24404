"""The settings of a CNN training run (:class:`CNNTrainConfig`), apart from :mod:`xfuzzy.vision.train` so
that reading them (the CLI's defaults) imports no torch."""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING, Final

if TYPE_CHECKING:
    from sim2d import CameraConfig

#: The CNN variants: regression + in-range classifier, or regression alone.
KINDS: Final = ("multitask", "regression")
#: What an out-of-range sector's regression target is (see :mod:`xfuzzy.vision.train`).
TARGETS: Final = ("masked", "sentinel")
#: The arithmetic of the training steps: bf16 autocast where the CPU has it ("auto"), or as named.
PRECISIONS: Final = ("auto", "fp32", "bf16")
#: The bearings, degrees left of the heading, that S1..S4 cover: a CNN's camera must see all of them.
SECTORS_VIEW_DEG: Final = (0.0, 90.0)


def check_cnn_camera(camera: CameraConfig) -> None:
    """Refuse, in one line, a camera a CNN cannot learn the sector distances from.

    The camera's own limits are :class:`sim2d.CameraConfig`'s; a CNN needs on top a square frame whose
    side is a multiple of 16 (it halves the frame four times) and a view that holds every bearing of
    S1..S4 (:data:`SECTORS_VIEW_DEG`).

    Args:
        camera: the camera of a data set, and so of the CNN and its hybrid.

    Raises:
        sim2d.config.CameraError: naming the field (``width``, ``fov_deg``) and what was expected.

    >>> from sim2d import CameraConfig
    >>> try:
    ...     check_cnn_camera(CameraConfig(yaw_deg=0.0))
    ... except ValueError as e:
    ...     print(e.field, "|", e.problem[:48])
    fov_deg | the frame sees -45 to 45 degrees left of the hea
    """
    from sim2d.config import CameraError

    if camera.width != camera.height:
        raise CameraError("height", f"expected a square frame ({camera.width} wide), got {camera.height}")
    if camera.width < 16 or camera.width % 16:
        raise CameraError("width", f"expected a multiple of 16 pixels (the CNN halves it 4 times), got {camera.width}")
    right, left = camera.view_deg
    lo, hi = SECTORS_VIEW_DEG
    if right > lo or left < hi:
        raise CameraError(
            "fov_deg",
            f"the frame sees {right:g} to {left:g} degrees left of the heading, and the CNN must see all of "
            f"S1..S4 ({lo:g} to {hi:g}); widen the field of view or aim it (yaw_deg)",
        )


@dataclass(frozen=True)
class CNNTrainConfig:
    """Everything that defines a CNN training run besides its data, output folder and machine."""

    kind: str = "multitask"  # "multitask" (regression + in-range classifier) or "regression"
    seed: int = 0  # initial weights and batch order
    epochs: int = 20  # most epochs (fewer if early stopping triggers)
    batch_size: int = 64  # frames per Adam step (the paper's)
    lr: float = 1e-4  # Adam learning rate (the paper's)
    alpha: float | None = None  # weight of eq. 8's classification term (None: 1 multitask, 0 regression)
    target: str | None = None  # out-of-range regression target, "masked" / "sentinel" (None: by kind)
    patience: int = 5  # stop after this many epochs without a lower validation loss
    channels_last: bool = True  # memory layout (faster on CPU, same result)
    color_augment: bool = False  # photometric colour augmentation of every batch (xfuzzy.vision.augment)
    precision: str = "auto"  # the passes' arithmetic: "auto" (bf16 autocast where native, else fp32), "fp32", "bf16"

    @property
    def multitask(self) -> bool:
        return self.kind == "multitask"

    @property
    def loss_alpha(self) -> float:
        return float(self.alpha if self.alpha is not None else (1.0 if self.multitask else 0.0))

    @property
    def loss_target(self) -> str:
        return self.target or ("masked" if self.multitask else "sentinel")

    def validate(self) -> None:
        """Raise a one-line ValueError naming the first setting out of its range."""
        if self.kind not in KINDS:
            raise ValueError(f"kind: expected one of {KINDS}, got {self.kind!r}")
        alpha = self.loss_alpha
        if not self.multitask and alpha != 0:
            raise ValueError(f"alpha: the regression-only model has no classifier, so alpha must be 0, got {alpha}")
        if not (isinstance(self.alpha, int | float | None) and math.isfinite(alpha) and alpha >= 0):
            raise ValueError(f"alpha: expected a finite number >= 0, got {self.alpha!r}")
        if self.precision not in PRECISIONS:
            raise ValueError(f"precision: expected one of {PRECISIONS}, got {self.precision!r}")
        if self.loss_target not in TARGETS:
            raise ValueError(f"target: expected one of {TARGETS}, got {self.target!r}")
        if self.loss_target == "masked" and not self.multitask:
            raise ValueError("target: 'masked' needs the classifier of the multitask model; use 'sentinel'")
        for name in ("epochs", "batch_size", "patience"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int) or value < 1:
                raise ValueError(f"{name}: expected a positive integer, got {value!r}")
        if not (isinstance(self.lr, int | float) and 0 < self.lr < 1):
            raise ValueError(f"lr: expected a learning rate in (0, 1), got {self.lr!r}")
        if isinstance(self.seed, bool) or not isinstance(self.seed, int) or self.seed < 0:
            raise ValueError(f"seed: expected a non-negative integer, got {self.seed!r}")
