"""The hybrid controller: camera image -> CNN (eq. 9) -> four distances -> TSK -> steering.

During training and evaluation the whole batch of running robots is rendered and passed through the
CNN as one batch per control step (:class:`CNNInput`). A hybrid bundle holds everything needed to
drive from images alone:

    hybrid/
      model.json   kind "hybrid": camera settings, which CNN output feeds which input, selection rule
      cnn/         the CNN bundle (kind "cnn")
      fnn/         the TSK bundle (kind "tsk")
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import torch

import xfuzzy
from sim2d import BatchSim, CameraConfig, Observation
from xfuzzy.bundle import BundleError, BundleKind, load_bundle, save_bundle
from xfuzzy.fsio import camera_from_dict
from xfuzzy.fuzzy.tsk import TSK
from xfuzzy.vision.models import DistanceCNN

Estimator = Callable[[np.ndarray], np.ndarray]
"""Maps camera images (N, H, W, 3) uint8 to eq. 9 distances (N, 4) in metres."""


def torch_estimator(net: DistanceCNN) -> Estimator:
    """Plain fp32 eager inference of eq. 9 for uint8 images (the reference path)."""
    net.eval()

    def estimate(images: np.ndarray) -> np.ndarray:
        x = torch.from_numpy(np.ascontiguousarray(images)).permute(0, 3, 1, 2).float().div_(255.0)
        with torch.inference_mode():
            return net.distances(x).double().numpy()

    return estimate


class CNNInput:
    """Inputs from the camera through the CNN: renders every running robot and runs one CNN batch.

    The frames are drawn into one buffer reused from step to step (the estimator gets a view of it
    and must copy what it wants to keep).

    Args:
        estimator: images (N, H, W, 3) uint8 -> distances (N, 4) (eq. 9).
        name: how the source is called in files and reports.
    """

    def __init__(self, estimator: Estimator, name: str = "cnn") -> None:
        self.estimator = estimator
        self.name = name
        self.frames = 0
        self._images: np.ndarray | None = None  # frames are drawn into this buffer, reused every step

    def _frames(self, sim: BatchSim, n: int) -> np.ndarray:
        cfg = sim.camera.cfg
        shape = (cfg.height, cfg.width, 3)
        if self._images is None or len(self._images) < n or self._images.shape[1:] != shape:
            self._images = np.empty((n, *shape), dtype=np.uint8)
        return self._images[:n]

    def __call__(self, sim: BatchSim, obs: Observation, running: np.ndarray) -> np.ndarray:
        out = np.zeros((len(running), 4))
        idx = np.flatnonzero(running)
        if len(idx):
            images = sim.camera.render(obs.poses[idx], out=self._frames(sim, len(idx)))
            out[idx] = self.estimator(images)  # the estimator must not keep ``images``: the next step redraws them
            self.frames += len(idx)
        return out


@dataclass(frozen=True, eq=False)
class HybridController:
    """A CNN and a TSK that together drive from camera images alone."""

    cnn: DistanceCNN
    fnn: TSK
    camera: CameraConfig
    selection: str = ""

    def source(self, estimator: Estimator | None = None) -> CNNInput:
        """The input source that feeds this controller's FNN (default: the CNN in its bundle's own
        arithmetic, :func:`xfuzzy.vision.inference.estimator_for`)."""
        from xfuzzy.vision.inference import estimator_for

        kind = "multitask" if self.cnn.cfg.multitask else "regression"
        return CNNInput(estimator or estimator_for(self.cnn), name=f"cnn-{kind}")


def _write_hybrid(model: HybridController, folder: Path, *, metadata: Mapping[str, Any] | None = None) -> dict:
    cnn_camera = getattr(model.cnn, "camera", None)
    if cnn_camera is not None and cnn_camera != model.camera:
        raise ValueError("hybrid: the CNN was trained on images of another camera than the controller's")
    save_bundle(model.cnn, folder / "cnn")
    save_bundle(model.fnn, folder / "fnn", metadata={**dict(metadata or {}), "inputs": "cnn"}, input_range=(0.0, 10.0))
    return {
        "created_by": f"xfuzzy {xfuzzy.__version__}",
        "config": {"camera": dataclasses.asdict(model.camera)},
        "pipeline": "camera image -> cnn/ (eq. 9: sentinel where out of range) -> S1..S4 -> fnn/ (TSK; "
        + (
            f"inputs clamped to [{model.fnn.input_range[0]:g}, {model.fnn.input_range[1]:g}] m"
            if model.fnn.input_range is not None
            else "inputs unclamped"
        )
        + ") -> steer",
        "selection": model.selection,
        "files": {"cnn": "cnn", "fnn": "fnn"},
        "metadata": dict(metadata or {}),
    }


def _read_hybrid(folder: Path, data: Mapping[str, Any]) -> HybridController:
    path = folder / "model.json"
    config = data.get("config")
    if not isinstance(config, dict):
        raise BundleError(path, "config", "missing or not an object")
    cam = config.get("camera")
    if not isinstance(cam, dict):
        raise BundleError(path, "config.camera", "missing or not an object")
    camera = camera_from_dict(cam, path, "config.camera", error=BundleError)
    selection = data.get("selection", "")
    if not isinstance(selection, str):
        raise BundleError(path, "selection", "expected a string")
    cnn = load_bundle(folder / "cnn", kind="cnn")
    cnn_camera = getattr(cnn, "camera", None)
    if cnn_camera is not None and cnn_camera != camera:
        raise BundleError(path, "config.camera", "differs from the camera the CNN in cnn/ was trained on")
    fnn = load_bundle(folder / "fnn", kind="tsk")
    if fnn.n_inputs != cnn.cfg.outputs:
        raise BundleError(path, "fnn", f"the FNN reads {fnn.n_inputs} inputs, the CNN gives {cnn.cfg.outputs}")
    return HybridController(cnn=cnn, fnn=fnn, camera=camera, selection=selection)


#: The "hybrid" kind (:mod:`xfuzzy.bundle` names it "xfuzzy.control.hybrid:HYBRID_KIND").
HYBRID_KIND = BundleKind("hybrid", HybridController, _write_hybrid, _read_hybrid)
