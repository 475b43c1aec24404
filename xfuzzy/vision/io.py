"""The ``"cnn"`` bundle kind: a :class:`~xfuzzy.vision.models.DistanceCNN` saved as plain data.

A cnn bundle folder holds:

- ``model.json``: ``schema_version``, ``kind`` = ``"cnn"``, ``config`` (every :class:`CNNConfig`
  field), ``architecture`` (Table I in words), ``input`` (tensor layout, image size, normalisation,
  the camera settings the images came from), ``outputs`` (the regression head: S1..S4 in metres;
  the classifier head: in-range probabilities; eq. 9's rule with the sentinel), ``weights`` (the
  tensor manifest: file, names, dtypes, shapes), ``files``, ``metadata`` (training settings);
- ``weights.safetensors``: the ``state_dict`` of the network, float32;
- optional attachments written by training (``metrics.json``, ``learning_curve.png``).

Loading reads JSON and safetensors only (never pickle), rebuilds the network from ``config``, and
checks every tensor's name, dtype and shape against both the manifest and the network; every
failure is a :class:`~xfuzzy.bundle.BundleError` naming the file and the field.
:mod:`xfuzzy.bundle` knows the kind by name and imports this module when it first needs it.

>>> import tempfile
>>> from pathlib import Path
>>> from xfuzzy.bundle import load_bundle, save_bundle
>>> net = DistanceCNN(CNNConfig(image_size=16))
>>> with tempfile.TemporaryDirectory() as tmp:
...     folder = save_bundle(net, Path(tmp) / "cnn")
...     loaded = load_bundle(folder, kind="cnn")
>>> x = torch.rand(2, 3, 16, 16, generator=torch.Generator().manual_seed(0))
>>> bool(torch.equal(loaded(x)[0], net(x)[0]))
True
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping
from pathlib import Path
from typing import Any, Final

import torch

import xfuzzy
from sim2d.config import CameraConfig
from xfuzzy.bundle import (
    MODEL_JSON,
    SCHEMA_VERSION,
    WEIGHTS,
    BundleError,
    BundleKind,
    _get,
    load_checked_tensors,
    save_tensors_atomic,
)
from xfuzzy.fsio import camera_from_dict
from xfuzzy.fuzzy.names import LEFT_SECTORS
from xfuzzy.vision.models import CNNConfig, DistanceCNN

KIND: Final = "cnn"
SECTOR_NAMES: Final = LEFT_SECTORS
ARCHITECTURE: Final = (
    "Table I: 4 x Conv2D(filters, 4x4, stride 2, same padding, ReLU) -> Flatten -> Dense(hidden, ReLU) -> "
    "regression Dense(outputs, linear) [+ classifier Dense(outputs, sigmoid) if multitask]"
)
_INT_FIELDS: Final = ("image_size", "channels", "filters", "hidden", "outputs")
_FLOAT_FIELDS: Final = ("sentinel", "max_range")
#: Largest accepted value of each integer field: a bundle may not make the loader allocate gigabytes.
_INT_LIMITS: Final = {"image_size": 1024, "channels": 4, "filters": 1024, "hidden": 65536, "outputs": 64}


def _camera_dict(camera: CameraConfig | None) -> dict[str, Any]:
    cam = camera if camera is not None else CameraConfig()
    return {"recorded": camera is not None, **dataclasses.asdict(cam)}


def _outputs(cfg: CNNConfig) -> dict[str, Any]:
    """model.json's ``outputs``: the regression head, the classifier (multi-task only) and how eq. 9 combines them."""
    s = cfg.sentinel
    classifier = (
        {
            "names": list(SECTOR_NAMES[: cfg.outputs]),
            "meaning": "probability that the sector's nearest wall is within max_range (sigmoid of the logit)",
            "unit": "probability",
            "threshold": 0.5,
        }
        if cfg.multitask
        else None
    )
    rule = (
        f"eq. 9: sentinel {s:g} where the in-range probability < 0.5, else the regression value clipped to "
        f"[0, max_range]"
        if cfg.multitask
        else f"sentinel {s:g} where the regression value > {cfg.regression_threshold:g} (midway from max_range to "
        f"the sentinel), else the value clipped to [0, max_range]"
    )
    return {
        "regression": {
            "names": list(SECTOR_NAMES[: cfg.outputs]),
            "meaning": "left lidar sectors S1 (side-most) .. S4: distance to the nearest wall",
            "unit": "m",
        },
        "classifier": classifier,
        "combined": {
            "rule": rule,
            "sentinel": s,
            "max_range": cfg.max_range,
            "regression_threshold": None if cfg.multitask else cfg.regression_threshold,
            "unit": "m",
        },
    }


def _write_cnn(
    net: DistanceCNN,
    folder: Path,
    *,
    metadata: Mapping[str, Any] | None = None,
    attachments: Mapping[str, bytes] | None = None,
) -> dict[str, Any]:
    """Write weights.safetensors (+ attachments); return model.json's fields for a DistanceCNN.

    Args:
        net: the network; ``net.camera`` (if set) is recorded as the input's camera settings.
        folder: the (temporary) bundle folder.
        metadata: JSON-able facts kept verbatim (training settings, data set, seed).
        attachments: extra files ``{name: bytes}`` stored beside the weights (e.g. metrics.json).
    """
    cfg = net.cfg
    tensors = {k: v.detach().cpu().contiguous().numpy() for k, v in net.state_dict().items()}
    save_tensors_atomic(folder / WEIGHTS, tensors, {"kind": KIND, "schema_version": str(SCHEMA_VERSION)})
    files = {"weights": WEIGHTS}
    for name, data in (attachments or {}).items():
        if Path(name).name != name or name in (MODEL_JSON, WEIGHTS):
            raise ValueError(f"attachments: {name!r} must be a plain file name other than {MODEL_JSON}/{WEIGHTS}")
        (folder / name).write_bytes(data)
        files[Path(name).stem] = name
    return {
        "created_by": f"xfuzzy {xfuzzy.__version__}",
        "config": {**dataclasses.asdict(cfg), "kind": cfg.kind},
        "architecture": ARCHITECTURE,
        "input": {
            "layout": "NCHW float32",
            "image_size": [cfg.image_size, cfg.image_size],
            "channels": "RGB",
            "normalisation": "pixel value / 255, in [0, 1]; no mean or std subtraction",
            "camera": _camera_dict(net.camera),
        },
        # the arithmetic of the forward pass every command uses (xfuzzy.vision.inference.estimator_for)
        "inference": {"precision": net.inference},
        "outputs": _outputs(cfg),
        "weights": {
            "file": WEIGHTS,
            "tensors": {k: {"dtype": "float32", "shape": list(v.shape)} for k, v in tensors.items()},
        },
        "files": files,
        "metadata": dict(metadata or {}),
    }


def _read_config(data: Mapping[str, Any], path: Path) -> CNNConfig:
    config = _get(data, "config", dict, path)
    values: dict[str, Any] = {k: _get(config, k, int, path, "config") for k in _INT_FIELDS}
    for key in _FLOAT_FIELDS:
        v = config.get(key)
        if not isinstance(v, int | float) or isinstance(v, bool):
            raise BundleError(path, f"config.{key}", "expected a number")
        values[key] = float(v)
    values["multitask"] = _get(config, "multitask", bool, path, "config")
    for key in _INT_FIELDS:
        if not 1 <= values[key] <= _INT_LIMITS[key]:
            raise BundleError(path, f"config.{key}", f"must be 1..{_INT_LIMITS[key]}, got {values[key]}")
    for key in _FLOAT_FIELDS:
        if not math.isfinite(values[key]) or values[key] <= 0:
            raise BundleError(path, f"config.{key}", f"expected a positive finite number, got {values[key]}")
    if values["image_size"] % 16:
        raise BundleError(path, "config.image_size", f"expected a multiple of 16, got {values['image_size']}")
    if not values["sentinel"] > values["max_range"] > 0:
        raise BundleError(path, "config.sentinel", "expected sentinel > max_range > 0")
    return CNNConfig(**values)


def _read_camera(data: Mapping[str, Any], path: Path) -> CameraConfig | None:
    inp = _get(data, "input", dict, path)
    cam = _get(inp, "camera", dict, path, "input")
    camera = camera_from_dict(cam, path, "input.camera", error=BundleError)
    return camera if cam.get("recorded", True) else None


def _read_cnn(folder: Path, data: Mapping[str, Any]) -> DistanceCNN:
    """Validate a "cnn" bundle and return its network (in eval mode)."""
    path = folder / MODEL_JSON
    cfg = _read_config(data, path)
    camera = _read_camera(data, path)
    net = DistanceCNN(cfg)
    expected = {k: list(v.shape) for k, v in net.state_dict().items()}
    weights = _get(data, "weights", dict, path)
    if _get(weights, "file", str, path, "weights") != WEIGHTS:
        raise BundleError(path, "weights.file", f"expected {WEIGHTS!r}")
    tensors = load_checked_tensors(folder, data, expected, "float32")
    state = {key: torch.from_numpy(tensors[key]) for key in expected}
    net.load_state_dict(state)
    net.camera = camera
    net.inference = _read_inference(data, path)
    return net.eval()


def _read_inference(data: Mapping[str, Any], path: Path) -> str:
    """The forward pass's arithmetic; "fp32" for a bundle written before it was recorded."""
    inf = data.get("inference", {"precision": "fp32"})
    if not isinstance(inf, dict):
        raise BundleError(path, "inference", "expected an object")
    precision = inf.get("precision")
    if precision not in INFERENCE_PRECISIONS:
        raise BundleError(
            path, "inference.precision", f"expected one of {INFERENCE_PRECISIONS}, got {str(precision)[:40]!r}"
        )
    return str(precision)


#: The arithmetic a bundle's CNN can be run in.
INFERENCE_PRECISIONS = ("fp32", "bf16")


#: The "cnn" kind (:mod:`xfuzzy.bundle` names it "xfuzzy.vision.io:CNN_KIND" and imports it on first use).
CNN_KIND: Final = BundleKind(KIND, DistanceCNN, _write_cnn, _read_cnn)
