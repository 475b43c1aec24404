"""Training of the distance CNN (regression or multi-task) on a collected data set, with the loss of eq. 8.

Eq. 8: ``L = regression error + alpha * sum over the 4 labels of the binary cross-entropy``, with

- the regression error the mean squared error in m^2 (the paper's ``||y_r_hat - y_r||`` leaves the
  norm open; squared error is what "regression loss" values like the paper's 0.2482 suggest);
- the cross-entropy of each label averaged over the batch, then summed over the labels
  (``alpha = 0``, no classifier, for the regression-only model).

The regression target of an out-of-range sector is treated one of two ways (``target``):

- ``"sentinel"``: regress to the sentinel (10 m) like an in-range value. The only choice for the
  regression-only model, whose output then means "out of range" when it exceeds
  ``CNNConfig.regression_threshold`` (midway between max_range and the sentinel).
- ``"masked"``: leave out-of-range sectors out of the regression error (the mean is over in-range
  sectors only); eq. 9 takes "out of range" from the classifier, so the regression head only has to
  be right where a wall is in range. Multi-task only; the default there.

Measured on the default data set (20k frames of the "train" world, seed 0; 20 epochs, lr 1e-4,
batch 64, alpha 1, one thread), on the test split: ``masked`` gave in-range MAE S1..S4 of
0.068 / 0.069 / 0.060 / 0.112 m and label accuracy 0.9895; ``sentinel`` 0.252 / 0.189 / 0.282 /
0.485 m and 0.9869 (the squared error of a 10 m target swamps both the in-range distances and
the classifier's share of the loss).

Adam (default lr 1e-4, batch 64); validation each epoch; early stopping on the validation loss with
``patience`` epochs (the best epoch's weights are kept). Randomness comes only from ``seed``: the
initial weights from ``torch.Generator().manual_seed(seed)``, the order of epoch ``e`` from a
generator seeded by ``SeedSequence(seed, spawn_key=(3, e))``; deterministic algorithms are switched
on for the run (and restored after). The same seed, data and thread count give the same weights.

Each epoch ends with a checkpoint in ``out_dir/checkpoint/`` written atomically: one safetensors
file with the weights, the best weights and Adam's state tensors, and ``state.json`` (history,
counters, Adam's hyper-parameters) written last, naming that file. ``resume=True`` continues from it
and ends with the same weights as an uninterrupted run. Nothing is pickled.

The result is a cnn bundle in ``out_dir`` (``model.json``, ``weights.safetensors``) with
``metrics.json`` (per-epoch losses; on the held-out test split: losses, in-range MAE and label
accuracy per sector, eq. 9's output) and ``learning_curve.png``.
"""

from __future__ import annotations

import json
import shutil
import time
from collections.abc import Callable, Iterator, Mapping
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Final

import numpy as np
import torch
from tqdm import tqdm

from xfuzzy.bundle import is_bundle, load_bundle, load_tensors, save_bundle
from xfuzzy.progress import Progress, notify, shows_bar
from xfuzzy.vision.augment import ColorAugment, color_augment
from xfuzzy.vision.checkpoint import STATE, load_state, optimizer_from_data, save_checkpoint
from xfuzzy.vision.config import KINDS, PRECISIONS, TARGETS, CNNTrainConfig
from xfuzzy.vision.dataset import Dataset, load_dataset
from xfuzzy.vision.inference import cpu_supports_bf16
from xfuzzy.vision.losses import LossParts, batch_images, eq8_loss
from xfuzzy.vision.models import CNNConfig, DistanceCNN
from xfuzzy.vision.scores import curve_png, describe, evaluate, headline

__all__ = [
    "KINDS",
    "TARGETS",
    "CNNTrainConfig",
    "LossParts",
    "TrainResult",
    "batch_images",
    "describe",
    "eq8_loss",
    "evaluate",
    "train_cnn",
]

CHECKPOINT: Final = "checkpoint"
METRICS: Final = "metrics.json"
CURVE: Final = "learning_curve.png"

EpochCallback = Callable[[int, Mapping[str, Any]], None]


@dataclass(frozen=True)
class TrainResult:
    """What :func:`train_cnn` produced."""

    model: DistanceCNN
    metrics: dict[str, Any]
    folder: Path


@contextmanager
def _torch_settings(threads: int | None) -> Iterator[None]:
    """Deterministic algorithms and a fixed thread count for the run; the caller's settings come back after."""
    was_det, was_threads = torch.are_deterministic_algorithms_enabled(), torch.get_num_threads()
    try:
        torch.use_deterministic_algorithms(True)
        if threads is not None:
            torch.set_num_threads(threads)
        yield
    finally:
        torch.use_deterministic_algorithms(was_det)
        torch.set_num_threads(was_threads)


def training_precision(precision: str) -> str:
    """``CNNTrainConfig.precision`` resolved on this machine: ``"bf16"`` or ``"fp32"``.

    ``"auto"`` is bf16 where the CPU does bf16 arithmetic natively
    (:func:`xfuzzy.vision.inference.cpu_supports_bf16`), else fp32; ``"bf16"`` on a CPU without it is
    refused (it would run, emulated, slower than fp32)."""
    if precision not in PRECISIONS:
        raise ValueError(f"precision: expected one of {PRECISIONS}, got {precision!r}")
    native = cpu_supports_bf16()
    if precision == "bf16" and not native:
        raise ValueError("precision: 'bf16' needs a CPU with AVX-512 BF16 or AMX; use 'auto' or 'fp32'")
    return "bf16" if precision == "bf16" or (precision == "auto" and native) else "fp32"


#: The colour augmentation of ``CNNTrainConfig.color_augment`` (recorded in the metrics, applied per batch).
AUGMENT: Final = ColorAugment()


def _epoch_generator(seed: int, epoch: int, stream: int = 3) -> torch.Generator:
    """The generator of one epoch's batch order (stream 3) or colour augmentation (stream 4)."""
    s = int(np.random.SeedSequence(seed, spawn_key=(stream, epoch)).generate_state(1, np.uint64)[0]) >> 1
    return torch.Generator().manual_seed(s)


# ----------------------------------------------------------------------------------------------
# The training run
# ----------------------------------------------------------------------------------------------


# long: the signature and the docstring give each of its 19 parameters a line (50 lines); the body is 38
def train_cnn(
    dataset_dir: Path | str,
    kind: str = "multitask",
    out_dir: Path | str = "cnn",
    seed: int = 0,
    epochs: int = 20,
    batch_size: int = 64,
    lr: float = 1e-4,
    alpha: float | None = None,
    *,
    target: str | None = None,
    patience: int = 5,
    threads: int | None = None,
    channels_last: bool = True,
    color_augment: bool = False,
    precision: str = "auto",
    resume: bool = False,
    progress: Progress[Mapping[str, Any]] = True,
    on_epoch: EpochCallback | None = None,
    init: DistanceCNN | None = None,
    config: CNNTrainConfig | None = None,
) -> TrainResult:
    """Train the Table I network on a data set and write a cnn bundle with metrics; return the result.

    Args:
        dataset_dir: a folder written by :func:`xfuzzy.vision.dataset.collect_dataset`.
        kind: ``"multitask"`` (regression + in-range classifier) or ``"regression"``.
        out_dir: the bundle folder to write (``checkpoint/`` lives inside it during training).
        seed: seed of the initial weights and the batch order.
        epochs: most epochs (fewer if early stopping triggers).
        batch_size: frames per Adam step (the paper's 64).
        lr: Adam learning rate (the paper's 1e-4).
        alpha: weight of eq. 8's classification term (None: 1 for multitask, 0 for regression).
        target: out-of-range regression target, ``"masked"`` or ``"sentinel"`` (None: by ``kind``).
        patience: stop after this many epochs without a lower validation loss.
        channels_last: channels-last memory layout (faster on CPU, same result).
        color_augment: photometric colour augmentation of every batch (:mod:`xfuzzy.vision.augment`).
        precision: the passes' arithmetic, ``"auto"`` (bf16 autocast where native, else fp32), ``"fp32"``
            or ``"bf16"``.
        threads: torch threads for the run (default: leave torch's setting); resume with the same.
        resume: continue from ``out_dir/checkpoint`` (same data and settings only); a finished run
            with the same settings is returned as it is.
        progress: ``True``: a tqdm bar per epoch with the running loss and a line per epoch; a callable:
            called with each epoch's record after its checkpoint (:mod:`xfuzzy.progress`).
        on_epoch: called as ``on_epoch(epoch, record)`` after each epoch's checkpoint is written.
        init: start from this network's weights (fine-tuning, e.g. after data aggregation) instead
            of a seeded initialisation; it must have the same architecture and head. ``metrics.json``
            records a hash of its weights under ``settings.initialised_from``.
        config: the run's settings as one object.
    """
    c = config or CNNTrainConfig(
        kind, seed, epochs, batch_size, lr, alpha, target, patience, channels_last, color_augment, precision
    )
    c.validate()
    if threads is not None and (isinstance(threads, bool) or not isinstance(threads, int) or threads < 1):
        raise ValueError(f"threads: expected a positive integer or None, got {threads!r}")
    data = load_dataset(dataset_dir)
    cfg, settings = _net_config(data, c, init)
    out = Path(out_dir)
    ckpt = out / CHECKPOINT
    if out.exists() and not out.is_dir():
        raise ValueError(f"out_dir: {out} exists and is not a folder")
    if out.is_dir() and any(out.iterdir()) and not (is_bundle(out) or ckpt.is_dir()):
        raise ValueError(f"out_dir: {out} is a non-empty folder that is neither a cnn bundle nor a training run")
    if resume and not ckpt.is_dir() and (out / METRICS).is_file() and is_bundle(out):
        done = json.loads((out / METRICS).read_text(encoding="utf-8"))
        if done.get("settings") == settings and done.get("epochs_requested") == c.epochs:
            return TrainResult(load_bundle(out, kind="cnn"), done, out)
    if not resume:
        shutil.rmtree(ckpt, ignore_errors=True)
    with _torch_settings(threads):
        net = DistanceCNN(cfg, generator=torch.Generator().manual_seed(c.seed))
        if init is not None:
            net.load_state_dict(init.state_dict())
        net.camera = data.camera
        net.inference = training_precision(c.precision)  # the bundle is run in the arithmetic it was trained in
        net.channels_last(c.channels_last)
        run = _Run(c, data, net, torch.optim.Adam(net.parameters(), lr=c.lr), settings, ckpt, progress)
        if resume and (ckpt / STATE).is_file():
            run.restore()
        while run.epoch < c.epochs and run.state["bad_epochs"] < c.patience:
            record = run.train_epoch()
            if on_epoch is not None:
                on_epoch(run.epoch, record)
            notify(progress, record)
        metrics = run.finish(threads, str(Path(dataset_dir)))
    _save(net, out, c, settings, metrics)
    return TrainResult(net, metrics, out)


def _save(net: DistanceCNN, out: Path, c: CNNTrainConfig, settings: dict[str, Any], metrics: dict[str, Any]) -> None:
    """The cnn bundle with its metrics and learning curve."""
    title = f"{c.kind} ({c.loss_target}), alpha {c.loss_alpha:g}, lr {c.lr:g}, batch {c.batch_size}, seed {c.seed}"
    attachments = {
        METRICS: (json.dumps(metrics, indent=2, allow_nan=False) + "\n").encode(),
        CURVE: curve_png(metrics["history"], title) if metrics["history"] else b"",
    }
    meta = {
        "training": settings,
        "dataset": metrics["dataset"],
        "best_epoch": metrics["best_epoch"],
        "test": headline(metrics["test"]),
    }
    save_bundle(net.eval(), out, force=True, metadata=meta, attachments=attachments)


def _net_config(data: Dataset, c: CNNTrainConfig, init: DistanceCNN | None) -> tuple[CNNConfig, dict[str, Any]]:
    """The network's configuration for this data set (or the one ``init`` has) and the run's settings."""
    h, w = data.images.shape[1:3]
    if h != w or h % 16:
        raise ValueError(f"dataset: images must be square with a side divisible by 16, got {h}x{w}")
    if len(data.indices("val")) == 0 or len(data.indices("test")) == 0:
        raise ValueError("dataset: needs non-empty val and test splits")
    lidar = data.manifest.get("lidar", {})
    cfg = CNNConfig(
        image_size=int(h),
        multitask=c.multitask,
        sentinel=float(lidar.get("sentinel", CNNConfig.sentinel)),
        max_range=float(lidar.get("max_range", CNNConfig.max_range)),
    )
    settings = {
        "kind": c.kind,
        "target": c.loss_target,
        "alpha": c.loss_alpha,
        "lr": float(c.lr),
        "batch_size": c.batch_size,
        "seed": c.seed,
        "channels_last": c.channels_last,
        "optimizer": "Adam",
        "dataset_sha256": data.manifest.get("content_sha256"),  # the data itself, wherever it lies
        "initialised_from": None if init is None else _weights_sha256(init),
        "color_augment": AUGMENT.to_dict() if c.color_augment else None,
        "precision": training_precision(c.precision),
    }
    if init is None:
        return cfg, settings
    # fine-tuning keeps the architecture of the network it starts from
    wanted = (cfg.image_size, cfg.multitask, cfg.sentinel, cfg.max_range)
    if (init.cfg.image_size, init.cfg.multitask, init.cfg.sentinel, init.cfg.max_range) != wanted:
        raise ValueError(
            f"init: the network to start from ({init.cfg.image_size} px, multitask {init.cfg.multitask}) does not "
            f"fit this data set and kind ({cfg.image_size} px, multitask {cfg.multitask})"
        )
    return init.cfg, settings


class _Run:
    """One training run's moving parts: the epochs, early stopping, checkpoints, the final metrics."""

    def __init__(
        self,
        c: CNNTrainConfig,
        data: Dataset,
        net: DistanceCNN,
        opt: torch.optim.Optimizer,
        settings: dict[str, Any],
        ckpt: Path,
        progress: Progress[Mapping[str, Any]],
    ) -> None:
        self.c, self.data, self.net, self.opt, self.ckpt, self.progress = c, data, net, opt, ckpt, progress
        self.masked = c.loss_target == "masked"
        self.bf16 = settings["precision"] == "bf16"
        self.best = {k: v.detach().clone() for k, v in net.state_dict().items()}
        self.epoch = 0
        self.state: dict[str, Any] = {
            "settings": settings,
            "history": [],
            "best_loss": None,
            "best_epoch": None,
            "bad_epochs": 0,
            "train_seconds": 0.0,
        }

    def restore(self) -> None:
        saved = json.loads((self.ckpt / STATE).read_text(encoding="utf-8"))
        if saved.get("settings") != self.state["settings"]:
            raise ValueError(f"resume: {self.ckpt} belongs to a run with other settings or data")
        tensors = load_tensors(self.ckpt / saved["tensors"])
        self.net.load_state_dict(load_state(self.net, tensors, "model"))
        self.best = load_state(self.net, tensors, "best")
        optimizer_from_data(self.opt, tensors, saved["optim"])
        self.epoch = int(saved["epochs_done"])
        self.state = {k: saved[k] for k in self.state}

    def _score(self, split: str) -> dict[str, Any]:
        c = self.c
        idx = self.data.indices(split)
        return evaluate(self.net, self.data, idx, alpha=c.loss_alpha, masked=self.masked, channels_last=c.channels_last)

    def train_epoch(self) -> dict[str, Any]:
        """One pass over the training split, validation, the best weights and a checkpoint."""
        c, data, net, epoch = self.c, self.data, self.net, self.epoch
        t0 = time.perf_counter()
        net.train()
        train_idx = data.indices("train")
        order = train_idx[torch.randperm(len(train_idx), generator=_epoch_generator(c.seed, epoch)).numpy()]
        running, seen = 0.0, 0
        colors = _epoch_generator(c.seed, epoch, stream=4) if c.color_augment else None
        desc = f"{c.kind} epoch {epoch + 1}/{c.epochs}"
        batches = range(0, len(order), c.batch_size)
        bar = tqdm(batches, desc=desc, unit="batch", disable=not shows_bar(self.progress), leave=False)
        for s in bar:
            idx = np.sort(order[s : s + c.batch_size])  # sorted: faster gathers, same batch
            x = batch_images(data.images[idx], c.channels_last)  # (B, 3, H, W) in [0, 1]
            if colors is not None:
                x = color_augment(x, colors, AUGMENT)
                x = x.contiguous(memory_format=torch.channels_last) if c.channels_last else x.contiguous()
            with torch.autocast("cpu", dtype=torch.bfloat16, enabled=self.bf16):
                reg, logits = net(x)
            reg, logits = reg.float(), None if logits is None else logits.float()  # eq. 8 in fp32
            distances, in_range = torch.from_numpy(data.distances[idx]), torch.from_numpy(data.in_range[idx])
            parts = eq8_loss(reg, logits, distances, in_range, alpha=c.loss_alpha, masked=self.masked)
            self.opt.zero_grad(set_to_none=True)
            parts.total.backward()
            self.opt.step()
            running += parts.total.item() * len(idx)
            seen += len(idx)
            bar.set_postfix(loss=f"{running / seen:.4f}")
        bar.close()
        train_time = time.perf_counter() - t0
        val = self._score("val")
        record = {
            "epoch": epoch + 1,
            "train_loss": running / max(seen, 1),
            "train_seconds": train_time,
            "train_samples_per_second": seen / train_time,
            "val": val,
        }
        st = self.state
        st["history"].append(record)
        st["train_seconds"] += train_time
        if st["best_loss"] is None or val["loss"] < st["best_loss"]:
            st["best_loss"], st["best_epoch"], st["bad_epochs"] = val["loss"], epoch + 1, 0
            self.best = {k: v.detach().clone() for k, v in net.state_dict().items()}
        else:
            st["bad_epochs"] += 1
        if shows_bar(self.progress):
            acc = val["label_accuracy_mean"]
            tqdm.write(
                f"{c.kind} epoch {epoch + 1}: train {record['train_loss']:.4f}  val {val['loss']:.4f}"
                + (f"  val acc {acc:.4f}" if c.multitask and acc is not None else "")
                + f"  val in-range MAE {val['mae_in_range_mean']:.3f} m"
            )
        self.epoch = epoch + 1
        save_checkpoint(self.ckpt, self.epoch, net, self.best, self.opt, st)
        return record

    def finish(self, threads: int | None, dataset: str) -> dict[str, Any]:
        """The best epoch's weights, scored on the test and validation splits: the run's metrics."""
        self.net.load_state_dict(self.best)
        self.net.channels_last(False)
        test, val = self._score("test"), self._score("val")
        history, c = self.state["history"], self.c
        return {
            "kind": c.kind,
            "settings": self.state["settings"],
            "dataset": dataset,
            "epochs_requested": c.epochs,
            "epochs_run": len(history),
            "best_epoch": self.state["best_epoch"],
            "stopped_early": bool(self.state["bad_epochs"] >= c.patience and len(history) < c.epochs),
            "threads": threads if threads is not None else torch.get_num_threads(),
            "train_seconds": self.state["train_seconds"],
            "train_samples_per_second": (
                float(np.mean([h["train_samples_per_second"] for h in history])) if history else None
            ),
            "splits": {name: len(self.data.indices(name)) for name in ("train", "val", "test")},
            "history": history,
            "val": val,
            "test": test,
            "loss_terms": "regression: mean squared error (m^2"
            + (", in-range sectors only" if self.masked else ", out-of-range sectors regress to the sentinel")
            + "); classification: sum over S1..S4 of the mean binary cross-entropy",
        }


def _weights_sha256(net: DistanceCNN) -> str:
    """A hash of a network's weights (names, shapes and values)."""
    import hashlib

    h = hashlib.sha256()
    for name, t in sorted(net.state_dict().items()):
        h.update(name.encode())
        h.update(t.detach().contiguous().cpu().float().numpy().tobytes())
    return h.hexdigest()
