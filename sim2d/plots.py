"""Matplotlib figures of a world: trajectories seen from above, and strips of camera frames."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np
from matplotlib.patches import Polygon as PolygonPatch

from sim2d.world import World


def draw_world(ax: plt.Axes, world: World) -> None:
    """Draw the arena, its walls and obstacles on a matplotlib axis (metres, equal aspect)."""
    x0, y0, x1, y1 = world.bounds
    ax.add_patch(PolygonPatch([[x0, y0], [x1, y0], [x1, y1], [x0, y1]], closed=True, fill=False, lw=2))
    for o in world.obstacles:
        ax.add_patch(PolygonPatch(o.polygon, closed=True, facecolor="0.85", edgecolor="k", lw=1.5))
    ax.set_xlim(x0 - 0.1, x1 + 0.1)
    ax.set_ylim(y0 - 0.1, y1 + 0.1)
    ax.set_aspect("equal")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")


def trajectory_figure(
    world: World,
    trajectories: Mapping[str, np.ndarray],
    path: str | Path,
    title: str | None = None,
) -> Path:
    """Save a top view with one line per named trajectory ((T, 3) or (T, 2) arrays) as PNG."""
    fig, ax = plt.subplots(figsize=(6, 6 * (world.bounds[3] - world.bounds[1]) / (world.bounds[2] - world.bounds[0])))
    draw_world(ax, world)
    for label, tr in trajectories.items():
        tr = np.asarray(tr)
        (line,) = ax.plot(tr[:, 0], tr[:, 1], lw=1.2, label=label)
        ax.plot(tr[0, 0], tr[0, 1], "o", color=line.get_color(), ms=5)
        ax.plot(tr[-1, 0], tr[-1, 1], "x", color=line.get_color(), ms=7)
    if len(trajectories) <= 12:
        ax.legend(loc="upper right", fontsize=7)
    ax.set_title(title or f"world '{world.name}' (o start, x end)")
    fig.tight_layout()
    out = Path(path)
    fig.savefig(out, dpi=110)
    plt.close(fig)
    return out


def frame_grid(
    images: np.ndarray,
    path: str | Path,
    captions: Sequence[str] | None = None,
    columns: int = 8,
    title: str | None = None,
) -> Path:
    """Save camera frames (N, H, W, 3) uint8 as a grid PNG, one optional caption under each."""
    n = len(images)
    rows = (n + columns - 1) // columns
    fig, axes = plt.subplots(rows, columns, figsize=(1.6 * columns, 1.75 * rows), squeeze=False)
    for i, ax in enumerate(axes.ravel()):
        ax.axis("off")
        if i < n:
            ax.imshow(images[i], interpolation="nearest")
            if captions is not None:
                ax.set_title(captions[i], fontsize=6)
    if title:
        fig.suptitle(title, fontsize=9)
    fig.tight_layout()
    out = Path(path)
    fig.savefig(out, dpi=110)
    plt.close(fig)
    return out
