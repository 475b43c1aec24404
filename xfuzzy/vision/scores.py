"""The CNN's test metrics: eq. 8 losses, in-range MAE and eq. 9's in/out accuracy per sector, and the
learning curve figure (``xfuzzy.vision.train`` writes both into the bundle's metrics)."""

from __future__ import annotations

import io
from collections.abc import Mapping
from typing import Any

import numpy as np
import torch

from xfuzzy.vision.dataset import Dataset
from xfuzzy.vision.dataset_format import SECTORS
from xfuzzy.vision.losses import batch_images, eq8_loss
from xfuzzy.vision.models import DistanceCNN, combine_eq9


def _forward(
    net: DistanceCNN,
    data: Dataset,
    indices: np.ndarray,
    alpha: float,
    masked: bool,
    batch_size: int,
    channels_last: bool,
) -> tuple[torch.Tensor, torch.Tensor | None, np.ndarray]:
    """Both heads' outputs on the frames, in batches, and eq. 8's summed terms ``totals[1:]`` (regression
    weighted by each batch's in-range count where masked, else by its frames; classification by frames)."""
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
            totals[1] += parts.regression.item() * (float(r.sum()) if masked else len(idx))
            totals[2] += parts.classification.item() * len(idx)
            regs.append(reg)
            logs.append(logits if logits is not None else torch.zeros(0))
    return torch.cat(regs), (torch.cat(logs) if net.cfg.multitask else None), totals


def _per_sector(
    truth: np.ndarray, pred_in: np.ndarray, reg: np.ndarray, eq9: np.ndarray, dist: np.ndarray
) -> dict[str, dict[str, Any]]:
    """Each sector's scores by name: regression MAE in range, label accuracy, eq. 9's MAE where both are in
    range, and the counts (in range, false in-range, false out-of-range calls)."""
    out: dict[str, dict[str, Any]] = {
        k: {}
        for k in (
            "mae_in_range", "label_accuracy", "eq9_mae_both_in_range", "in_range_frames", "false_in_range",
            "false_out_of_range",
        )
    }  # fmt: skip
    for j, name in enumerate(SECTORS):
        t, p = truth[:, j], pred_in[:, j]
        out["mae_in_range"][name] = float(np.abs(reg[t, j] - dist[t, j]).mean()) if t.any() else None
        out["label_accuracy"][name] = float((t == p).mean()) if len(t) else None
        both = t & p
        out["eq9_mae_both_in_range"][name] = float(np.abs(eq9[both, j] - dist[both, j]).mean()) if both.any() else None
        out["in_range_frames"][name] = int(t.sum())
        out["false_in_range"][name] = int((~t & p).sum())
        out["false_out_of_range"][name] = int((t & ~p).sum())
    return out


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
    reg, logits, totals = _forward(net, data, indices, alpha, masked, batch_size, channels_last)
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
        **_per_sector(truth, pred_in, reg_np, eq9, dist),
    }
    acc = [v for v in out["label_accuracy"].values() if v is not None]
    mae = [v for v in out["mae_in_range"].values() if v is not None]
    out["label_accuracy_mean"] = float(np.mean(acc)) if acc else None
    out["mae_in_range_mean"] = float(np.mean(mae)) if mae else None
    return out


def curve_png(history: list[dict[str, Any]], title: str) -> bytes:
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


def headline(m: Mapping[str, Any]) -> dict[str, Any]:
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
