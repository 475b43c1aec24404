"""The "cnn" bundle kind: round trip, and malformed files raise BundleError naming file and field."""

from __future__ import annotations

import json
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import torch

from sim2d.config import CameraConfig
from xfuzzy.bundle import BundleError, load_bundle, load_tensors, save_bundle, save_tensors_atomic
from xfuzzy.vision.models import CNNConfig, DistanceCNN


def network(multitask: bool = True, seed: int = 1) -> DistanceCNN:
    net = DistanceCNN(CNNConfig(image_size=32, multitask=multitask), generator=torch.Generator().manual_seed(seed))
    net.camera = CameraConfig(width=32, height=32)
    return net


@pytest.fixture
def saved(tmp_path: Path) -> Path:
    return save_bundle(network(), tmp_path / "cnn", metadata={"seed": 1})


def edit_json(folder: Path, change: Callable[[dict[str, Any]], None]) -> None:
    path = folder / "model.json"
    data = json.loads(path.read_text())
    change(data)
    path.write_text(json.dumps(data))


@pytest.mark.parametrize("multitask", [True, False])
def test_round_trip_gives_identical_outputs(tmp_path: Path, multitask: bool) -> None:
    net = network(multitask)
    folder = save_bundle(net, tmp_path / "cnn", metadata={"seed": 1}, attachments={"notes.txt": b"hi"})
    loaded = load_bundle(folder, kind="cnn")
    assert isinstance(loaded, DistanceCNN) and loaded.cfg == net.cfg and loaded.camera == net.camera
    x = torch.rand(6, 3, 32, 32, generator=torch.Generator().manual_seed(0))
    with torch.no_grad():
        (r0, l0), (r1, l1) = net(x), loaded(x)
    assert torch.equal(r0, r1)
    assert (l0 is None and l1 is None) or (l0 is not None and l1 is not None and torch.equal(l0, l1))
    data = json.loads((folder / "model.json").read_text())
    assert data["kind"] == "cnn" and data["schema_version"] == 1
    assert data["config"]["multitask"] is multitask and data["config"]["sentinel"] == 10.0
    assert data["outputs"]["regression"]["unit"] == "m"
    assert (data["outputs"]["classifier"] is None) is (not multitask)
    assert data["input"]["camera"]["yaw_deg"] == 45.0 and data["metadata"] == {"seed": 1}
    assert (folder / "notes.txt").read_bytes() == b"hi"
    assert not any(p.suffix in (".pt", ".pkl", ".pth") for p in folder.iterdir())


def test_loading_never_touches_the_global_generator(saved: Path) -> None:
    before = torch.random.get_rng_state()
    load_bundle(saved)
    assert torch.equal(before, torch.random.get_rng_state())


@pytest.mark.parametrize(
    ("change", "field"),
    [
        (lambda d: d["config"].update(image_size="64"), "config.image_size"),
        (lambda d: d["config"].update(image_size=40), "config.image_size"),
        (lambda d: d["config"].pop("hidden"), "config.hidden"),
        (lambda d: d["config"].update(multitask=1), "config.multitask"),
        (lambda d: d["config"].update(sentinel=1.0), "config.sentinel"),
        (lambda d: d.pop("config"), "config"),
        (lambda d: d["input"]["camera"].update(fov_deg="wide"), "input.camera.fov_deg"),
        (
            lambda d: d["weights"]["tensors"]["regression.weight"].update(shape=[4, 255]),
            "weights.tensors.regression.weight.shape",
        ),
        (lambda d: d["weights"]["tensors"].pop("classifier.bias"), "weights.tensors"),
        (lambda d: d.update(schema_version=99), "schema_version"),
    ],
)
def test_malformed_model_json_names_the_field(
    saved: Path, change: Callable[[dict[str, Any]], None], field: str
) -> None:
    edit_json(saved, change)
    with pytest.raises(BundleError) as info:
        load_bundle(saved)
    assert info.value.field == field
    assert "model.json" in str(info.value)


def test_config_that_disagrees_with_the_weights_is_rejected(saved: Path) -> None:
    # A consistent model.json for a bigger hidden layer than the weights file holds.
    def grow(d: dict[str, Any]) -> None:
        d["config"]["hidden"] = 128

    edit_json(saved, grow)
    with pytest.raises(BundleError, match=r"weights\.tensors"):
        load_bundle(saved)


@pytest.mark.parametrize("problem", ["missing", "nan", "dtype", "extra"])
def test_bad_weights_file_names_the_file_and_tensor(saved: Path, problem: str) -> None:
    path = saved / "weights.safetensors"
    tensors = load_tensors(path)
    if problem == "missing":
        tensors.pop("regression.bias")
    elif problem == "nan":
        tensors["regression.bias"][0] = np.nan
    elif problem == "dtype":
        tensors["regression.bias"] = tensors["regression.bias"].astype(np.float64)
    else:
        tensors["extra"] = np.zeros(1, np.float32)
    save_tensors_atomic(path, tensors)
    with pytest.raises(BundleError) as info:
        load_bundle(saved)
    assert info.value.file == str(path)
    if problem in ("nan", "dtype"):
        assert info.value.field == "regression.bias"


def test_not_json_and_wrong_kind(saved: Path) -> None:
    (saved / "model.json").write_text("{not json")
    with pytest.raises(BundleError, match="not valid JSON"):
        load_bundle(saved)
    edit_json_ok = {"schema_version": 1, "kind": "tsk"}
    (saved / "model.json").write_text(json.dumps(edit_json_ok))
    with pytest.raises(BundleError, match="expected 'cnn'"):
        load_bundle(saved, kind="cnn")
