"""Data aggregation from the command line, in fresh interpreters: collect along a saved controller's
trajectories (lidar and hybrid bundles), in several worlds and other looks, then fine-tune a CNN on
the original and the aggregated data together."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import torch

from sim2d import CameraConfig
from xfuzzy.bundle import save_bundle
from xfuzzy.control.hybrid import HybridController
from xfuzzy.fuzzy.tsk import TSK
from xfuzzy.vision.aggregate import merge_datasets
from xfuzzy.vision.dataset import load_dataset
from xfuzzy.vision.models import CNNConfig, DistanceCNN


def xfuzzy(*args: str | Path, cwd: Path) -> subprocess.CompletedProcess[str]:
    cmd = [sys.executable, "-m", "xfuzzy.cli", *map(str, args)]
    return subprocess.run(cmd, cwd=cwd, capture_output=True, text=True, timeout=300, check=False)


def test_collect_along_controllers_then_fine_tune_on_both(tmp_path: Path) -> None:
    camera = CameraConfig(width=16, height=16)
    tsk = TSK.uniform(np.random.default_rng(0))
    save_bundle(tsk, tmp_path / "tsk")
    net = DistanceCNN(CNNConfig(image_size=16, filters=4, hidden=8), generator=torch.Generator().manual_seed(0))
    net.camera = camera
    save_bundle(net, tmp_path / "cnn")
    save_bundle(HybridController(cnn=net, fnn=tsk, camera=camera), tmp_path / "hybrid")
    small = ["--n", "60", "--quiet", "--robots", "8", "--episode-steps", "40"]
    r = xfuzzy("collect", *small, "--out", tmp_path / "bad", "--controller-share", "0.5", cwd=tmp_path)
    assert r.returncode == 2 and "controller" in r.stderr and len(r.stderr.strip().splitlines()) == 1
    r = xfuzzy("collect", *small, "--appearance", "1.5", "--out", tmp_path / "bad", cwd=tmp_path)
    assert r.returncode == 2 and "--appearance" in r.stderr
    r = xfuzzy("collect", *small, "--controller", tmp_path / "cnn", "--out", tmp_path / "bad", cwd=tmp_path)
    assert r.returncode == 2 and "cnn" in r.stderr

    # the 64 x 64 default camera for the scripted data; drivers: the lidar TSK and the hybrid
    args = ["--world", "train", "--world", "train_cross", "--appearance", "0.5", "--seed", "1"]
    r = xfuzzy(
        "collect",
        *small,
        *args,
        "--out",
        tmp_path / "agg",
        "--controller",
        tmp_path / "tsk",
        "--controller",
        tmp_path / "hybrid",
        "--controller-share",
        "1",
        cwd=tmp_path,
    )
    assert r.returncode == 0, r.stderr
    agg = load_dataset(tmp_path / "agg")
    names = [d["name"] for d in agg.manifest["drivers"]]
    assert len(names) == 2 and names[0].startswith("lidar FNN") and names[1].startswith("hybrid FNN")
    assert set(np.unique(agg.driver).tolist()) == {0, 1}  # every episode driven, by both in turn
    assert [w["name"] for w in agg.manifest["worlds"]] == ["train", "train_cross"]

    r = xfuzzy("collect", *small, "--masks", "--out", tmp_path / "base", cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    from xfuzzy.explain.groundtruth import load_masks

    assert load_masks(tmp_path / "base")["face"].shape[:2] == (60, 4)  # the evidence masks, on request
    r = xfuzzy("collect", *small, "--out", tmp_path / "base", cwd=tmp_path)  # overwriting takes them away
    assert r.returncode == 0, r.stderr
    assert not (tmp_path / "base" / "masks.safetensors").exists()
    merged = merge_datasets([tmp_path / "base", tmp_path / "agg"], tmp_path / "merged")
    both = load_dataset(tmp_path / "merged")
    assert merged["n"] == 120 and len(both) == 120
    base = load_dataset(tmp_path / "base")
    np.testing.assert_array_equal(both.split[:60], base.split)  # every frame keeps its split
    np.testing.assert_array_equal(both.images[60:], agg.images)
    assert not set(both.episode[:60]) & set(both.episode[60:])
    np.testing.assert_array_equal(both.driver[60:], agg.driver)  # the drivers keep their indices

    out = tmp_path / "tuned"
    r = xfuzzy(
        "train-cnn",
        "--dataset",
        tmp_path / "base",
        "--dataset",
        tmp_path / "agg",
        "--epochs",
        "1",
        "--quiet",
        "--out",
        out,
        cwd=tmp_path,
    )
    assert r.returncode == 0, r.stderr
    first = json.loads((out / "metrics.json").read_text())
    assert first["settings"]["initialised_from"] is None
    assert first["settings"]["dataset_sha256"] == merged["content_sha256"]
    r = xfuzzy(
        "train-cnn",
        "--dataset",
        tmp_path / "agg",
        "--epochs",
        "1",
        "--quiet",
        "--init",
        out,
        "--color-augment",
        "--out",
        tmp_path / "tuned2",
        cwd=tmp_path,
    )
    assert r.returncode == 0, r.stderr
    again = json.loads((tmp_path / "tuned2" / "metrics.json").read_text())
    assert first["settings"]["color_augment"] is None
    assert again["settings"]["color_augment"]["probability"] == 0.8  # --color-augment: xfuzzy.vision.augment
    assert again["settings"]["initialised_from"] and again["settings"]["initialised_from"] != first["settings"].get(
        "initialised_from"
    )
