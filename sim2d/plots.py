"""Matplotlib figures of a world: trajectories seen from above, and strips of camera frames.

Every string drawn is plain text (:func:`plain_text`): a world named ``$x^2$`` shows the dollar signs,
never mathtext or TeX.
"""

from __future__ import annotations

from collections.abc import Iterator, Mapping, Sequence
from contextlib import contextmanager
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np
from matplotlib.patches import Polygon as PolygonPatch

from sim2d.world import World


@contextmanager
def plain_text() -> Iterator[None]:
    """Draw every string made inside as written: no mathtext for ``$...$``, no TeX (names come from files).

    Use it around the whole drawing (or as a decorator, ``@plain_text()``): a text's parse_math is fixed
    when the text is made.
    """
    with matplotlib.rc_context({"text.parse_math": False, "text.usetex": False}):
        yield


def legend_label(text: str) -> str:
    """A legend entry shown as written (matplotlib leaves out labels that start with an underscore)."""
    return f" {text}" if text.startswith("_") else text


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


@plain_text()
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
        (line,) = ax.plot(tr[:, 0], tr[:, 1], lw=1.2, label=legend_label(label))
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


@plain_text()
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
