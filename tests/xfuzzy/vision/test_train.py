"""Training: eq. 8 against a hand computation, determinism, resume after a kill, learning on a small set."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest
import torch

from sim2d.config import CameraConfig
from xfuzzy.bundle import load_bundle, load_tensors
from xfuzzy.vision import CollectSettings, eq8_loss
from xfuzzy.vision.dataset import collect_dataset, load_dataset
from xfuzzy.vision.models import DistanceCNN
from xfuzzy.vision.train import train_cnn

CAMERA = CameraConfig(width=32, height=32)


@pytest.fixture(scope="module")
def dataset(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A tiny data set (300 frames at 32x32) for the mechanics."""
    folder = tmp_path_factory.mktemp("train") / "tiny"
    settings = CollectSettings(robots=8, episode_steps=60, record_every=3)
    collect_dataset("train", 300, folder, seed=3, settings=settings, camera=CAMERA)
    return folder


@pytest.fixture(scope="module")
def small(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A small data set (2000 frames at 32x32, 67 episodes) that a few epochs can learn from."""
    folder = tmp_path_factory.mktemp("train") / "small"
    settings = CollectSettings(robots=32, episode_steps=90, record_every=3)
    collect_dataset("train", 2000, folder, seed=3, settings=settings, camera=CAMERA)
    return folder


def bce(logit: float, label: float) -> float:
    p = 1 / (1 + math.exp(-logit))
    return -(label * math.log(p) + (1 - label) * math.log(1 - p))


def test_eq8_loss_against_a_hand_computation() -> None:
    reg = torch.tensor([[1.0, 2.0, 2.5, 4.0], [0.5, 0.0, 9.0, 3.0]])
    dist = torch.tensor([[1.5, 2.0, 10.0, 10.0], [0.7, 1.0, 10.0, 2.0]])
    inr = torch.tensor([[True, True, False, False], [True, True, False, True]])
    logits = torch.tensor([[0.3, -1.2, 2.0, 0.0], [1.0, 0.5, -3.0, 4.0]])
    sq = [[0.25, 0.0, 56.25, 36.0], [0.04, 1.0, 1.0, 1.0]]
    labels = inr.float().tolist()
    cls = sum(
        sum(bce(logits[b, j].item(), labels[b][j]) for b in range(2)) / 2 for j in range(4)
    )  # mean over the batch, sum over the four labels
    masked_reg = (0.25 + 0.0 + 0.04 + 1.0 + 1.0) / 5  # in-range sectors only
    sentinel_reg = sum(map(sum, sq)) / 8
    for masked, expected_reg in ((True, masked_reg), (False, sentinel_reg)):
        parts = eq8_loss(reg, logits, dist, inr, alpha=0.7, masked=masked)
        assert parts.regression.item() == pytest.approx(expected_reg, rel=1e-6)
        assert parts.classification.item() == pytest.approx(cls, rel=1e-6)
        assert parts.total.item() == pytest.approx(expected_reg + 0.7 * cls, rel=1e-6)
    # regression only: alpha = 0 and no classifier term
    parts = eq8_loss(reg, None, dist, inr, alpha=0.0, masked=False)
    assert parts.total.item() == pytest.approx(sentinel_reg, rel=1e-6) and parts.classification.item() == 0.0
    # the gradient autograd takes of the masked loss ignores out-of-range sectors
    r = reg.clone().requires_grad_(True)
    eq8_loss(r, logits, dist, inr, alpha=1.0, masked=True).total.backward()
    assert r.grad is not None
    assert torch.equal(r.grad[~inr], torch.zeros(3))
    torch.testing.assert_close(r.grad[inr], 2 * (reg - dist)[inr] / 5)


def weights(folder: Path) -> dict[str, np.ndarray]:
    return load_tensors(folder / "weights.safetensors")


def test_same_seed_same_weights_and_resume_after_a_kill(dataset: Path, tmp_path: Path) -> None:
    common = {"seed": 5, "epochs": 3, "lr": 1e-3, "threads": 1, "progress": False}
    a = train_cnn(dataset, "multitask", tmp_path / "a", **common)
    train_cnn(dataset, "multitask", tmp_path / "b", **common)
    wa, wb = weights(tmp_path / "a"), weights(tmp_path / "b")
    assert all(np.array_equal(wa[k], wb[k]) for k in wa)
    other = train_cnn(dataset, "multitask", tmp_path / "c", **{**common, "seed": 6, "epochs": 1})
    assert not np.array_equal(weights(tmp_path / "c")["regression.bias"], wa["regression.bias"])
    assert other.metrics["epochs_run"] == 1

    class Killed(Exception):
        pass

    def kill(epoch: int, record: object) -> None:
        if epoch == 2:
            raise Killed

    with pytest.raises(Killed):
        train_cnn(dataset, "multitask", tmp_path / "k", **common, on_epoch=kill)
    state = json.loads((tmp_path / "k" / "checkpoint" / "state.json").read_text())
    assert state["epochs_done"] == 2
    assert not list((tmp_path / "k" / "checkpoint").glob("*.pt"))
    epochs: list[int] = []
    resumed = train_cnn(
        dataset, "multitask", tmp_path / "k", **common, resume=True, on_epoch=lambda e, r: epochs.append(e)
    )
    assert epochs == [3]
    wk = weights(tmp_path / "k")
    assert all(np.array_equal(wa[k], wk[k]) for k in wa)
    assert [h["val"] for h in resumed.metrics["history"]] == [h["val"] for h in a.metrics["history"]]
    assert not (tmp_path / "k" / "checkpoint").exists()
    assert sorted(p.name for p in (tmp_path / "k").iterdir()) == [
        "learning_curve.png",
        "metrics.json",
        "model.json",
        "weights.safetensors",
    ]
    with pytest.raises(ValueError, match="other settings"):
        (tmp_path / "k" / "checkpoint").mkdir()
        (tmp_path / "k" / "checkpoint" / "state.json").write_text(json.dumps({**state, "settings": {}}))
        train_cnn(dataset, "multitask", tmp_path / "k", **common, resume=True)


def test_a_small_data_set_trains_to_better_than_chance(small: Path, tmp_path: Path) -> None:
    # lr 1e-3 and batch 32 (not the paper's 1e-4 / 64) so that ten epochs of 1600 frames suffice
    result = train_cnn(
        small, "multitask", tmp_path / "cnn", seed=0, epochs=10, batch_size=32, lr=1e-3, threads=1, progress=False
    )
    data = load_dataset(small)
    test = data.in_range[data.indices("test")]
    chance = np.maximum(test.mean(axis=0), 1 - test.mean(axis=0))  # always guessing the commoner label
    acc = np.array(list(result.metrics["test"]["label_accuracy"].values()))
    assert acc.mean() > chance.mean() + 0.08, (acc, chance)  # measured: 0.975 against 0.807
    # the regression head beats predicting the training mean of the in-range distances
    train = data.indices("train")
    mae_mean = []
    for j in range(4):
        t = data.in_range[data.indices("test"), j]
        mean = data.distances[train][data.in_range[train, j], j].mean()
        mae_mean.append(np.abs(data.distances[data.indices("test"), j][t] - mean).mean())
    mae = np.array(list(result.metrics["test"]["mae_in_range"].values()))
    # measured 0.82x on an AVX2 CPU; the float rounding of another CPU's kernels takes the ten epochs
    # elsewhere (a head that learned nothing scores 1x or worse)
    assert mae.mean() < 0.9 * np.mean(mae_mean), (mae, mae_mean)
    loaded = load_bundle(tmp_path / "cnn")
    assert isinstance(loaded, DistanceCNN) and loaded.camera == CameraConfig(width=32, height=32)
    metrics = json.loads((tmp_path / "cnn" / "metrics.json").read_text())
    assert metrics["test"]["label_accuracy"] == result.metrics["test"]["label_accuracy"]


def test_regression_only_model_trains_with_the_sentinel(dataset: Path, tmp_path: Path) -> None:
    result = train_cnn(dataset, "regression", tmp_path / "reg", seed=0, epochs=1, lr=1e-3, threads=1, progress=False)
    assert result.metrics["settings"]["target"] == "sentinel" and result.metrics["settings"]["alpha"] == 0.0
    assert result.model.classifier is None
    assert result.metrics["test"]["classification_loss"] == 0.0


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"kind": "both"}, "kind"),
        ({"kind": "regression", "alpha": 1.0}, "alpha"),
        ({"kind": "regression", "target": "masked"}, "masked"),
        ({"target": "zero"}, "target"),
        ({"epochs": 0}, "epochs"),
        ({"lr": 0.0}, "lr"),
        ({"alpha": -1.0}, "alpha"),
        ({"precision": "fp16"}, "precision: expected one of"),
    ],
)
def test_bad_arguments(dataset: Path, tmp_path: Path, kwargs: dict, match: str) -> None:
    with pytest.raises(ValueError, match=match):
        train_cnn(dataset, out_dir=tmp_path / "x", **{"progress": False, **kwargs})


def test_refuses_to_replace_a_foreign_folder(dataset: Path, tmp_path: Path) -> None:
    (tmp_path / "notes.txt").write_text("mine")
    with pytest.raises(ValueError, match="neither a cnn bundle"):
        train_cnn(dataset, out_dir=tmp_path, epochs=1, progress=False)
    assert (tmp_path / "notes.txt").read_text() == "mine"


def test_precision_auto_is_bf16_exactly_where_the_cpu_has_it(monkeypatch: pytest.MonkeyPatch) -> None:
    import xfuzzy.vision.train as training

    for native in (True, False):
        monkeypatch.setattr(training, "cpu_supports_bf16", lambda native=native: native)
        assert training.training_precision("auto") == ("bf16" if native else "fp32")
        assert training.training_precision("fp32") == "fp32"
    with pytest.raises(ValueError, match="precision: 'bf16' needs a CPU with AVX-512 BF16 or AMX"):
        training.training_precision("bf16")  # the last setting: a CPU without native bf16


def test_bf16_training_is_recorded_learns_like_fp32_and_does_not_resume_an_fp32_run(
    dataset: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    # bf16 autocast runs on any CPU (emulated where it is not native): pretend it is native here
    import xfuzzy.vision.train as training

    monkeypatch.setattr(training, "cpu_supports_bf16", lambda: True)
    common = {"seed": 5, "epochs": 2, "lr": 1e-3, "threads": 1, "progress": False}
    fp32 = train_cnn(dataset, "multitask", tmp_path / "fp32", precision="fp32", **common)
    bf16 = train_cnn(dataset, "multitask", tmp_path / "bf16", precision="bf16", **common)
    assert fp32.metrics["settings"]["precision"] == "fp32" and bf16.metrics["settings"]["precision"] == "bf16"
    wf, wb = weights(tmp_path / "fp32"), weights(tmp_path / "bf16")
    assert all(wf[k].dtype == wb[k].dtype == np.float32 for k in wf)  # the weights stay fp32
    assert not np.array_equal(wf["trunk.0.weight"], wb["trunk.0.weight"])  # the arithmetic did change
    # same batches from the same initial weights: the training losses stay close
    for a, b in zip(fp32.metrics["history"], bf16.metrics["history"], strict=True):
        assert abs(a["train_loss"] - b["train_loss"]) < 0.05 * a["train_loss"], (a["train_loss"], b["train_loss"])

    # a checkpoint of an fp32 run is not continued in bf16
    class Killed(Exception):
        pass

    def kill(epoch: int, record: object) -> None:
        raise Killed

    with pytest.raises(Killed):
        train_cnn(dataset, "multitask", tmp_path / "k", precision="fp32", on_epoch=kill, **common)
    with pytest.raises(ValueError, match="other settings"):
        train_cnn(dataset, "multitask", tmp_path / "k", precision="bf16", resume=True, **common)
