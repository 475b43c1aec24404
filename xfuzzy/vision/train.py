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

import io
import json
import math
import shutil
import time
from collections.abc import Callable, Iterator, Mapping
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Final, NamedTuple

import numpy as np
import torch
from torch import nn
from tqdm import tqdm

from xfuzzy.bundle import is_bundle, load_bundle, load_tensors, save_bundle, save_tensors_atomic, write_json_atomic
from xfuzzy.vision.dataset import SECTORS, Dataset, load_dataset
from xfuzzy.vision.models import CNNConfig, DistanceCNN, combine_eq9

KINDS: Final = ("multitask", "regression")
TARGETS: Final = ("masked", "sentinel")
CHECKPOINT: Final = "checkpoint"
STATE: Final = "state.json"
METRICS: Final = "metrics.json"
CURVE: Final = "learning_curve.png"

EpochCallback = Callable[[int, Mapping[str, Any]], None]


class LossParts(NamedTuple):
    """The terms of eq. 8 for one batch (scalars)."""

    total: torch.Tensor
    regression: torch.Tensor  # mean squared error, m^2
    classification: torch.Tensor  # sum over labels of the mean binary cross-entropy (0 without a classifier)


def eq8_loss(
    regression: torch.Tensor,
    logits: torch.Tensor | None,
    distances: torch.Tensor,
    in_range: torch.Tensor,
    *,
    alpha: float,
    masked: bool,
) -> LossParts:
    """Eq. 8: regression error + alpha * sum of per-label binary cross-entropies.

    Arguments:
        regression: (B, 4) regression head, m.
        logits: (B, 4) classifier logits, or None (regression-only: no classification term).
        distances: (B, 4) targets, m (the sentinel where out of range).
        in_range: (B, 4) bool or 0/1 labels.
        alpha: weight of the classification term (0 for the regression-only model).
        masked: leave out-of-range sectors out of the regression error.

    >>> reg = torch.tensor([[1.0, 2.0, 3.0, 4.0]])
    >>> parts = eq8_loss(reg, torch.zeros(1, 4), torch.tensor([[1.5, 2.0, 10.0, 10.0]]),
    ...                  torch.tensor([[True, True, False, False]]), alpha=1.0, masked=True)
    >>> round(parts.regression.item(), 4), round(parts.classification.item(), 4)  # 0.25 / 2, 4 ln 2
    (0.125, 2.7726)
    """
    err = (regression - distances) ** 2  # (B, 4), m^2
    labels = in_range.to(regression.dtype)
    if masked:
        reg = (err * labels).sum() / labels.sum().clamp_min(1.0)
    else:
        reg = err.mean()
    if logits is None:
        cls = torch.zeros((), dtype=regression.dtype)
    else:
        bce = nn.functional.binary_cross_entropy_with_logits(logits, labels, reduction="none")  # (B, 4)
        cls = bce.mean(dim=0).sum()
    return LossParts(reg + alpha * cls, reg, cls)


def batch_images(images: np.ndarray, channels_last: bool = True) -> torch.Tensor:
    """uint8 frames (B, H, W, 3) -> float32 (B, 3, H, W) in [0, 1] (channels-last in memory by default)."""
    x = torch.from_numpy(np.ascontiguousarray(images)).permute(0, 3, 1, 2).float().div_(255.0)
    return x if channels_last else x.contiguous()


@dataclass(frozen=True)
class TrainResult:
    """What :func:`train_cnn` produced."""

    model: DistanceCNN
    metrics: dict[str, Any]
    folder: Path


# ----------------------------------------------------------------------------------------------
# Evaluation
# ----------------------------------------------------------------------------------------------


def evaluate(
    net: DistanceCNN,
    data: Dataset,
    indices: np.ndarray,
    *,
    alpha: float,
    masked: bool,
    batch_size: int = 256,
    channels_last: bool = True,
) -> dict[str, Any]:
    """Losses and per-sector metrics of ``net`` on frames ``indices`` of ``data`` (fp32, no gradients).

    Returns a dict: ``loss``, ``regression_loss``, ``classification_loss`` (eq. 8 terms, means over
    the frames); ``mae_in_range`` per sector (regression head on frames whose sector is in range, m);
    ``label_accuracy`` per sector (eq. 9's in/out decision against the lidar's label; for the
    regression-only model "in range" means regression <= cfg.regression_threshold); ``eq9_mae_both_in_range`` per
    sector (eq. 9's output where both truth and prediction are in range); counts.
    """
    cfg = net.cfg
    regs, logs = [], []
    totals = np.zeros(3)
    net.eval()
    with torch.inference_mode():
        for s in range(0, len(indices), batch_size):
            idx = indices[s : s + batch_size]
            reg, logits = net(batch_images(data.images[idx], channels_last))
            d = torch.from_numpy(data.distances[idx])
            r = torch.from_numpy(data.in_range[idx])
            parts = eq8_loss(reg, logits, d, r, alpha=alpha, masked=masked)
            if masked:  # re-weight the masked mean by this batch's in-range count
                w = float(r.sum())
                totals[1] += parts.regression.item() * w
            else:
                totals[1] += parts.regression.item() * len(idx)
            totals[2] += parts.classification.item() * len(idx)
            regs.append(reg)
            logs.append(logits if logits is not None else torch.zeros(0))
    reg = torch.cat(regs)  # (K, 4)
    logits = torch.cat(logs) if cfg.multitask else None
    truth = data.in_range[indices]  # (K, 4)
    dist = data.distances[indices]
    n = len(indices)
    reg_loss = totals[1] / (max(float(truth.sum()), 1.0) if masked else max(n, 1))
    cls_loss = totals[2] / max(n, 1)
    eq9 = combine_eq9(reg, logits, cfg).numpy()
    pred_in = eq9 < cfg.sentinel  # (K, 4)
    reg_np = reg.numpy()
    out: dict[str, Any] = {
        "frames": n,
        "loss": reg_loss + alpha * cls_loss,
        "regression_loss": reg_loss,
        "classification_loss": cls_loss,
        "mae_in_range": {},
        "label_accuracy": {},
        "eq9_mae_both_in_range": {},
        "in_range_frames": {},
        "false_in_range": {},
        "false_out_of_range": {},
    }
    for j, name in enumerate(SECTORS):
        t, p = truth[:, j], pred_in[:, j]
        out["mae_in_range"][name] = float(np.abs(reg_np[t, j] - dist[t, j]).mean()) if t.any() else None
        out["label_accuracy"][name] = float((t == p).mean()) if n else None
        both = t & p
        out["eq9_mae_both_in_range"][name] = float(np.abs(eq9[both, j] - dist[both, j]).mean()) if both.any() else None
        out["in_range_frames"][name] = int(t.sum())
        out["false_in_range"][name] = int((~t & p).sum())
        out["false_out_of_range"][name] = int((t & ~p).sum())
    acc = [v for v in out["label_accuracy"].values() if v is not None]
    mae = [v for v in out["mae_in_range"].values() if v is not None]
    out["label_accuracy_mean"] = float(np.mean(acc)) if acc else None
    out["mae_in_range_mean"] = float(np.mean(mae)) if mae else None
    return out


# ----------------------------------------------------------------------------------------------
# Checkpoints: safetensors for every tensor, JSON for the rest
# ----------------------------------------------------------------------------------------------


def _state_tensors(prefix: str, state: Mapping[str, torch.Tensor]) -> dict[str, np.ndarray]:
    return {f"{prefix}.{k}": v.detach().cpu().contiguous().numpy() for k, v in state.items()}


def _optimizer_to_data(opt: torch.optim.Optimizer) -> tuple[dict[str, np.ndarray], dict[str, Any]]:
    """Adam's state as flat tensors ``optim.<param>.<key>`` plus JSON-able hyper-parameters."""
    sd = opt.state_dict()
    tensors, keys = {}, {}
    for pid, st in sd["state"].items():
        keys[str(pid)] = sorted(st)
        for key, value in st.items():
            tensors[f"optim.{pid}.{key}"] = torch.as_tensor(value).detach().cpu().contiguous().numpy()
    groups = [{k: list(v) if isinstance(v, tuple) else v for k, v in g.items()} for g in sd["param_groups"]]
    return tensors, {"param_groups": groups, "state_keys": keys}


def _optimizer_from_data(
    opt: torch.optim.Optimizer, tensors: Mapping[str, np.ndarray], meta: Mapping[str, Any]
) -> None:
    state = {
        int(pid): {key: torch.from_numpy(np.array(tensors[f"optim.{pid}.{key}"])) for key in keys}
        for pid, keys in meta["state_keys"].items()
    }
    groups = [{k: tuple(v) if k == "betas" else v for k, v in g.items()} for g in meta["param_groups"]]
    opt.load_state_dict({"state": state, "param_groups": groups})


def _load_state(net: nn.Module, tensors: Mapping[str, np.ndarray], prefix: str) -> dict[str, torch.Tensor]:
    n = len(prefix) + 1
    return {k[n:]: torch.from_numpy(np.array(v)) for k, v in tensors.items() if k.startswith(prefix + ".")}


def _save_checkpoint(
    folder: Path, epoch: int, net: nn.Module, best: Mapping[str, torch.Tensor], opt: torch.optim.Optimizer, state: dict
) -> None:
    folder.mkdir(parents=True, exist_ok=True)
    name = f"epoch-{epoch:04d}.safetensors"
    optim_tensors, optim_meta = _optimizer_to_data(opt)
    tensors = {**_state_tensors("model", net.state_dict()), **_state_tensors("best", best), **optim_tensors}
    save_tensors_atomic(folder / name, tensors)
    write_json_atomic(folder / STATE, {**state, "epochs_done": epoch, "tensors": name, "optim": optim_meta})
    for old in folder.glob("epoch-*.safetensors"):
        if old.name != name:
            old.unlink(missing_ok=True)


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


def _epoch_generator(seed: int, epoch: int) -> torch.Generator:
    s = int(np.random.SeedSequence(seed, spawn_key=(3, epoch)).generate_state(1, np.uint64)[0]) >> 1
    return torch.Generator().manual_seed(s)


def _curve_png(history: list[dict[str, Any]], title: str) -> bytes:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    ep = [h["epoch"] for h in history]
    fig, (ax, ax2) = plt.subplots(1, 2, figsize=(9, 3.4))
    ax.plot(ep, [h["train_loss"] for h in history], "o-", label="train (running mean)")
    ax.plot(ep, [h["val"]["loss"] for h in history], "s-", label="validation")
    ax.set_xlabel("epoch")
    ax.set_ylabel("eq. 8 loss")
    ax.set_yscale("log")
    ax.legend(fontsize=8)
    for name in SECTORS:
        ax2.plot(ep, [h["val"]["label_accuracy"][name] for h in history], ".-", label=name)
    ax2.set_xlabel("epoch")
    ax2.set_ylabel("validation in-range accuracy")
    ax2.legend(fontsize=8)
    fig.suptitle(title, fontsize=9)
    fig.tight_layout()
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=100)
    plt.close(fig)
    return buf.getvalue()


# ----------------------------------------------------------------------------------------------
# The training run
# ----------------------------------------------------------------------------------------------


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
    resume: bool = False,
    progress: bool = True,
    on_epoch: EpochCallback | None = None,
    init: DistanceCNN | None = None,
) -> TrainResult:
    """Train the Table I network on a data set and write a cnn bundle with metrics; return the result.

    Arguments:
        dataset_dir: a folder written by :func:`xfuzzy.vision.dataset.collect_dataset`.
        kind: ``"multitask"`` (regression + in-range classifier) or ``"regression"``.
        out_dir: the bundle folder to write (``checkpoint/`` lives inside it during training).
        seed: the only source of randomness (initial weights, batch order).
        epochs: most epochs to run (fewer if early stopping triggers).
        batch_size: frames per Adam step (default 64, the paper's).
        lr: Adam learning rate (default 1e-4, the paper's).
        alpha: weight of the classification term of eq. 8 (default 1 for multitask; must be 0 or
            None for regression).
        target: regression target of out-of-range sectors, ``"masked"`` or ``"sentinel"`` (default:
            masked for multitask, sentinel for regression, the only option there).
        patience: stop after this many epochs without a lower validation loss.
        threads: torch threads for the run (default: leave torch's setting); resume with the same.
        channels_last: keep images and weights channels-last in memory (faster on CPU, same result).
        resume: continue from ``out_dir/checkpoint`` (same data and settings only); a finished run
            with the same settings is returned as it is.
        progress: show a tqdm bar per epoch with the running loss.
        on_epoch: called as ``on_epoch(epoch, record)`` after each epoch's checkpoint is written.
        init: start from this network's weights (fine-tuning, e.g. after data aggregation) instead
            of a seeded initialisation; it must have the same architecture and head. ``metrics.json``
            records a hash of its weights under ``settings.initialised_from``.
    """
    if kind not in KINDS:
        raise ValueError(f"kind: expected one of {KINDS}, got {kind!r}")
    multitask = kind == "multitask"
    if alpha is None:
        alpha = 1.0 if multitask else 0.0
    if not multitask and alpha != 0:
        raise ValueError(f"alpha: the regression-only model has no classifier, so alpha must be 0, got {alpha}")
    if not (isinstance(alpha, int | float) and math.isfinite(alpha) and alpha >= 0):
        raise ValueError(f"alpha: expected a finite number >= 0, got {alpha!r}")
    target = target or ("masked" if multitask else "sentinel")
    if target not in TARGETS:
        raise ValueError(f"target: expected one of {TARGETS}, got {target!r}")
    if target == "masked" and not multitask:
        raise ValueError("target: 'masked' needs the classifier of the multitask model; use 'sentinel'")
    for name, value in (("epochs", epochs), ("batch_size", batch_size), ("patience", patience)):
        if isinstance(value, bool) or not isinstance(value, int) or value < 1:
            raise ValueError(f"{name}: expected a positive integer, got {value!r}")
    if not (isinstance(lr, int | float) and 0 < lr < 1):
        raise ValueError(f"lr: expected a learning rate in (0, 1), got {lr!r}")
    if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
        raise ValueError(f"seed: expected a non-negative integer, got {seed!r}")
    if threads is not None and (isinstance(threads, bool) or not isinstance(threads, int) or threads < 1):
        raise ValueError(f"threads: expected a positive integer or None, got {threads!r}")

    data = load_dataset(dataset_dir)
    h, w = data.images.shape[1:3]
    if h != w or h % 16:
        raise ValueError(f"dataset: images must be square with a side divisible by 16, got {h}x{w}")
    lidar = data.manifest.get("lidar", {})
    cfg = CNNConfig(
        image_size=int(h),
        multitask=multitask,
        sentinel=float(lidar.get("sentinel", CNNConfig.sentinel)),
        max_range=float(lidar.get("max_range", CNNConfig.max_range)),
    )
    train_idx, val_idx, test_idx = (data.indices(s) for s in ("train", "val", "test"))
    if len(val_idx) == 0 or len(test_idx) == 0:
        raise ValueError("dataset: needs non-empty val and test splits")
    masked = target == "masked"
    settings = {
        "kind": kind,
        "target": target,
        "alpha": float(alpha),
        "lr": float(lr),
        "batch_size": batch_size,
        "seed": seed,
        "channels_last": channels_last,
        "optimizer": "Adam",
        "dataset_sha256": data.manifest.get("content_sha256"),  # the data itself, wherever it lies
        "initialised_from": None if init is None else _weights_sha256(init),
    }
    if init is not None:  # fine-tuning keeps the architecture of the network it starts from
        same = (init.cfg.image_size, init.cfg.multitask, init.cfg.sentinel, init.cfg.max_range) == (
            cfg.image_size,
            cfg.multitask,
            cfg.sentinel,
            cfg.max_range,
        )
        if not same:
            raise ValueError(
                f"init: the network to start from ({init.cfg.image_size} px, multitask {init.cfg.multitask}) does not "
                f"fit this data set and kind ({cfg.image_size} px, multitask {cfg.multitask})"
            )
        cfg = init.cfg

    out = Path(out_dir)
    ckpt = out / CHECKPOINT
    if out.exists() and not out.is_dir():
        raise ValueError(f"out_dir: {out} exists and is not a folder")
    if out.is_dir() and any(out.iterdir()) and not (is_bundle(out) or ckpt.is_dir()):
        raise ValueError(f"out_dir: {out} is a non-empty folder that is neither a cnn bundle nor a training run")
    if resume and not ckpt.is_dir() and (out / METRICS).is_file() and is_bundle(out):
        done = json.loads((out / METRICS).read_text(encoding="utf-8"))
        if done.get("settings") == settings and done.get("epochs_requested") == epochs:
            net = load_bundle(out, kind="cnn")
            return TrainResult(net, done, out)
    if not resume:
        shutil.rmtree(ckpt, ignore_errors=True)

    with _torch_settings(threads):
        net = DistanceCNN(cfg, generator=torch.Generator().manual_seed(seed))
        if init is not None:
            net.load_state_dict(init.state_dict())
        net.camera = data.camera
        net.channels_last(channels_last)
        opt = torch.optim.Adam(net.parameters(), lr=lr)
        best_state = {k: v.detach().clone() for k, v in net.state_dict().items()}
        state: dict[str, Any] = {
            "settings": settings,
            "history": [],
            "best_loss": None,
            "best_epoch": None,
            "bad_epochs": 0,
            "train_seconds": 0.0,
        }
        start = 0
        if resume and (ckpt / STATE).is_file():
            saved = json.loads((ckpt / STATE).read_text(encoding="utf-8"))
            if saved.get("settings") != settings:
                raise ValueError(f"resume: {ckpt} belongs to a run with other settings or data")
            tensors = load_tensors(ckpt / saved["tensors"])
            net.load_state_dict(_load_state(net, tensors, "model"))
            best_state = _load_state(net, tensors, "best")
            _optimizer_from_data(opt, tensors, saved["optim"])
            start = int(saved["epochs_done"])
            state = {k: saved[k] for k in state}

        stopped_early = state["bad_epochs"] >= patience
        for epoch in range(start, epochs):
            if stopped_early:
                break
            t0 = time.perf_counter()
            net.train()
            order = train_idx[torch.randperm(len(train_idx), generator=_epoch_generator(seed, epoch)).numpy()]
            running, seen = 0.0, 0
            bar = tqdm(
                range(0, len(order), batch_size),
                desc=f"{kind} epoch {epoch + 1}/{epochs}",
                unit="batch",
                disable=not progress,
                leave=False,
            )
            for s in bar:
                idx = np.sort(order[s : s + batch_size])  # sorted: faster gathers, same batch
                x = batch_images(data.images[idx], channels_last)  # (B, 3, H, W)
                reg, logits = net(x)
                parts = eq8_loss(
                    reg,
                    logits,
                    torch.from_numpy(data.distances[idx]),
                    torch.from_numpy(data.in_range[idx]),
                    alpha=float(alpha),
                    masked=masked,
                )
                opt.zero_grad(set_to_none=True)
                parts.total.backward()
                opt.step()
                running += parts.total.item() * len(idx)
                seen += len(idx)
                bar.set_postfix(loss=f"{running / seen:.4f}")
            bar.close()
            train_time = time.perf_counter() - t0
            val = evaluate(net, data, val_idx, alpha=float(alpha), masked=masked, channels_last=channels_last)
            record = {
                "epoch": epoch + 1,
                "train_loss": running / max(seen, 1),
                "train_seconds": train_time,
                "train_samples_per_second": seen / train_time,
                "val": val,
            }
            state["history"].append(record)
            state["train_seconds"] += train_time
            if state["best_loss"] is None or val["loss"] < state["best_loss"]:
                state["best_loss"], state["best_epoch"], state["bad_epochs"] = val["loss"], epoch + 1, 0
                best_state = {k: v.detach().clone() for k, v in net.state_dict().items()}
            else:
                state["bad_epochs"] += 1
            if progress:
                acc = val["label_accuracy_mean"]
                tqdm.write(
                    f"{kind} epoch {epoch + 1}: train {record['train_loss']:.4f}  val {val['loss']:.4f}"
                    + (f"  val acc {acc:.4f}" if multitask and acc is not None else "")
                    + f"  val in-range MAE {val['mae_in_range_mean']:.3f} m"
                )
            _save_checkpoint(ckpt, epoch + 1, net, best_state, opt, state)
            if on_epoch is not None:
                on_epoch(epoch + 1, record)
            stopped_early = state["bad_epochs"] >= patience

        net.load_state_dict(best_state)
        net.channels_last(False)
        test = evaluate(net, data, test_idx, alpha=float(alpha), masked=masked, channels_last=channels_last)
        val = evaluate(net, data, val_idx, alpha=float(alpha), masked=masked, channels_last=channels_last)
    history = state["history"]
    metrics = {
        "kind": kind,
        "settings": settings,
        "dataset": str(Path(dataset_dir)),
        "epochs_requested": epochs,
        "epochs_run": len(history),
        "best_epoch": state["best_epoch"],
        "stopped_early": bool(stopped_early and len(history) < epochs),
        "threads": threads if threads is not None else torch.get_num_threads(),
        "train_seconds": state["train_seconds"],
        "train_samples_per_second": (
            float(np.mean([h["train_samples_per_second"] for h in history])) if history else None
        ),
        "splits": {"train": len(train_idx), "val": len(val_idx), "test": len(test_idx)},
        "history": history,
        "val": val,
        "test": test,
        "loss_terms": "regression: mean squared error (m^2"
        + (", in-range sectors only" if masked else ", out-of-range sectors regress to the sentinel")
        + "); classification: sum over S1..S4 of the mean binary cross-entropy",
    }
    title = f"{kind} ({target}), alpha {alpha:g}, lr {lr:g}, batch {batch_size}, seed {seed}"
    attachments = {
        METRICS: (json.dumps(metrics, indent=2, allow_nan=False) + "\n").encode(),
        CURVE: _curve_png(history, title) if history else b"",
    }
    meta = {
        "training": settings,
        "dataset": str(Path(dataset_dir)),
        "best_epoch": state["best_epoch"],
        "test": _headline(test),
    }
    save_bundle(net.eval(), out, force=True, metadata=meta, attachments=attachments)
    return TrainResult(net, metrics, out)


def _headline(m: Mapping[str, Any]) -> dict[str, Any]:
    return {k: m[k] for k in ("label_accuracy", "mae_in_range", "label_accuracy_mean", "mae_in_range_mean")}


def describe(metrics: Mapping[str, Any]) -> str:
    """A few lines of text summarising a run's test metrics (for logs and reports)."""
    t = metrics["test"]
    acc = " ".join(f"{t['label_accuracy'][s]:.4f}" for s in SECTORS)
    mae = " ".join(f"{t['mae_in_range'][s]:.3f}" if t["mae_in_range"][s] is not None else "-" for s in SECTORS)
    e9 = " ".join(
        f"{t['eq9_mae_both_in_range'][s]:.3f}" if t["eq9_mae_both_in_range"][s] is not None else "-" for s in SECTORS
    )
    parts = f"regression {t['regression_loss']:.4f}, classification {t['classification_loss']:.4f}"
    return (
        f"{metrics['kind']} ({metrics['settings']['target']}): {metrics['epochs_run']} epochs, "
        f"best {metrics['best_epoch']}\n"
        f"  test label accuracy S1..S4: {acc}  (mean {t['label_accuracy_mean']:.4f})\n"
        f"  test in-range MAE   S1..S4: {mae} m (regression head)\n"
        f"  test eq. 9 MAE (both in range): {e9} m\n"
        f"  test loss {t['loss']:.4f} ({parts})"
    )


def _weights_sha256(net: DistanceCNN) -> str:
    """A hash of a network's weights (names, shapes and values)."""
    import hashlib

    h = hashlib.sha256()
    for name, t in sorted(net.state_dict().items()):
        h.update(name.encode())
        h.update(t.detach().contiguous().cpu().float().numpy().tobytes())
    return h.hexdigest()
