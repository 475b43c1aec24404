"""Seeing distances: the camera data set, the Table I CNN, its training and its inference.

- :mod:`~xfuzzy.vision.dataset`: the data set folder (:func:`collect_dataset`, :func:`load_dataset`; its
  format in :mod:`~xfuzzy.vision.dataset_format`);
  :mod:`~xfuzzy.vision.driving`: how robots are driven while it is recorded; :mod:`~xfuzzy.vision.aggregate`:
  data sets merged for data aggregation;
- :mod:`~xfuzzy.vision.models`: :class:`DistanceCNN`; :mod:`~xfuzzy.vision.io`: its bundle kind;
- :mod:`~xfuzzy.vision.train`: :func:`train_cnn` (settings :class:`CNNTrainConfig` in
  :mod:`~xfuzzy.vision.config`, which imports no torch; eq. 8 in :mod:`~xfuzzy.vision.losses`);
- :mod:`~xfuzzy.vision.inference`: batched inference in the bundle's arithmetic (:func:`estimator_for`).

The names below are imported on first use (:func:`xfuzzy.lazy_exports`): importing the package, its
config or its data set imports no torch.
"""

# the imports under TYPE_CHECKING are for type checkers; __getattr__ gives the same names at run time
# ruff: noqa: F401

from __future__ import annotations

from typing import TYPE_CHECKING

from xfuzzy import lazy_exports

if TYPE_CHECKING:
    from xfuzzy.vision.aggregate import merge_datasets
    from xfuzzy.vision.augment import ColorAugment
    from xfuzzy.vision.config import KINDS, PRECISIONS, CNNTrainConfig
    from xfuzzy.vision.dataset import Dataset, DatasetError, collect_dataset, load_dataset
    from xfuzzy.vision.driving import CollectSettings, ControllerDriver, Driver
    from xfuzzy.vision.inference import DistanceEstimator, configure_allocator, cpu_supports_bf16, estimator_for
    from xfuzzy.vision.losses import eq8_loss
    from xfuzzy.vision.models import CNNConfig, DistanceCNN, flops_per_image, parameter_count
    from xfuzzy.vision.train import TrainResult, train_cnn

#: Where each public name lives (tests/test_structure.py checks it against the imports above).
_EXPORTS: dict[str, tuple[str, ...]] = {
    "config": ("KINDS", "PRECISIONS", "CNNTrainConfig"),
    "dataset": ("Dataset", "DatasetError", "collect_dataset", "load_dataset"),
    "driving": ("CollectSettings", "ControllerDriver", "Driver"),
    "aggregate": ("merge_datasets",),
    "models": ("CNNConfig", "DistanceCNN", "flops_per_image", "parameter_count"),
    "augment": ("ColorAugment",),
    "losses": ("eq8_loss",),
    "train": ("TrainResult", "train_cnn"),
    "inference": ("DistanceEstimator", "configure_allocator", "cpu_supports_bf16", "estimator_for"),
}

__getattr__, __dir__, __all__ = lazy_exports(__name__, _EXPORTS)
