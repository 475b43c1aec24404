"""Matplotlib figures drawn from plain data (lists and arrays), for the CLI and the report."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np


def s_metric_figure(curves: Mapping[str, Sequence[float]], path: str | Path, title: str = "s-metric") -> Path:
    """Save the s-metric (hypervolume) per generation of one or more runs as a PNG."""
    fig, ax = plt.subplots(figsize=(5.5, 3.4))
    for label, values in curves.items():
        ax.plot(np.arange(len(values)), values, marker="o", ms=2.5, lw=1.2, label=label)
    ax.set_xlabel("generation")
    ax.set_ylabel("hypervolume of the archive")
    ax.set_title(title, fontsize=10)
    ax.grid(alpha=0.3)
    if len(curves) > 1:
        ax.legend(fontsize=8)
    fig.tight_layout()
    out = Path(path)
    fig.savefig(out, dpi=110)
    plt.close(fig)
    return out


def pareto_figure(objectives: np.ndarray, chosen: int | None, path: str | Path, names: Sequence[str]) -> Path:
    """Save pairwise scatter plots of an archive's objectives (K, 3), the chosen member highlighted."""
    obj = np.asarray(objectives)
    pairs = [(0, 1), (0, 2), (1, 2)]
    fig, axes = plt.subplots(1, 3, figsize=(10, 3.2))
    for ax, (i, j) in zip(axes, pairs, strict=True):
        ax.scatter(obj[:, i], obj[:, j], s=12, alpha=0.7)
        if chosen is not None:
            ax.scatter(obj[chosen, i], obj[chosen, j], s=60, marker="*", color="crimson", label="chosen")
        ax.set_xlabel(names[i])
        ax.set_ylabel(names[j])
        ax.grid(alpha=0.3)
    axes[0].legend(fontsize=8)
    fig.suptitle("final archive (normalised objectives)", fontsize=10)
    fig.tight_layout()
    out = Path(path)
    fig.savefig(out, dpi=110)
    plt.close(fig)
    return out
