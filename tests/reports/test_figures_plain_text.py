"""Every figure draws user strings (world, rule, input and curve names) as plain text: no mathtext, no TeX."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path
from typing import Any

import matplotlib.pyplot as plt
import numpy as np
import pytest
from matplotlib.text import Text

from reports import figures
from sim2d import plots
from sim2d.world import load_world

NAME = r"$x^2$ a $\undefined{$ 50% & #1 ~ \textbf{x} _{y}^z"
UNDERSCORE = "_hidden by matplotlib unless escaped"


def _draws(path: Path) -> dict[str, Callable[[], Any]]:
    """Each figure function, called with the nasty name wherever a user string goes."""
    world = load_world("train")
    images = np.zeros((2, 16, 16, 3), np.uint8)
    x = np.linspace(0, 10, 11)
    return {
        "trajectory": lambda: plots.trajectory_figure(
            world, {NAME: np.zeros((3, 3)), UNDERSCORE: np.ones((3, 3))}, path
        ),
        "trajectory title": lambda: plots.trajectory_figure(world, {"a": np.zeros((3, 3))}, path, title=NAME),
        "frame_grid": lambda: plots.frame_grid(images, path, captions=[NAME, UNDERSCORE], columns=2, title=NAME),
        "s_metric": lambda: figures.s_metric_figure({NAME: [0.1, 0.2], UNDERSCORE: [0.3, 0.4]}, path, title=NAME),
        "pareto": lambda: figures.pareto_figure(np.random.default_rng(0).random((5, 3)), 0, path, [NAME, "b", "c"]),
        "membership": lambda: figures.membership_figure(
            x, np.zeros((1, 2, 11)), [NAME], [[NAME, UNDERSCORE]], path, bands=[(NAME, 0.0, 2.0)]
        ),
        "firing": lambda: figures.firing_figure(np.zeros((4, 2)), np.zeros(4), path, [NAME, UNDERSCORE]),
        "saliency": lambda: figures.saliency_grid(
            images, np.zeros((2, 1, 16, 16)), [NAME], path, title=NAME, row_titles=[NAME, UNDERSCORE]
        ),
        "curves": lambda: figures.curves_figure(
            {NAME: ([0, 1], [0, 1]), UNDERSCORE: ([0, 1], [1, 0])}, path, NAME, NAME, NAME
        ),
    }


@pytest.mark.parametrize("which", list(_draws(Path("x.png"))))
def test_every_text_of_the_figure_is_plain(tmp_path: Path, monkeypatch: pytest.MonkeyPatch, which: str) -> None:
    closed: list[Any] = []
    real_close = plt.close

    def close(fig: Any = None) -> None:
        closed.append(fig)
        real_close(fig)

    monkeypatch.setattr(plt, "close", close)
    path = tmp_path / "f.png"
    _draws(path)[which]()  # a mathtext parse of NAME would raise here
    assert path.read_bytes().startswith(b"\x89PNG")
    (fig,) = closed
    texts = [t for t in fig.findobj(Text) if t.get_text()]
    assert texts and all(not t.get_parse_math() for t in texts), [t.get_text() for t in texts if t.get_parse_math()]
    shown = {t.get_text().strip() for t in texts}
    assert any(NAME in s for s in shown), shown
    legends = [t.get_text() for ax in fig.axes if ax.get_legend() for t in ax.get_legend().get_texts()]
    if which in ("trajectory", "s_metric", "membership", "curves"):
        assert UNDERSCORE in {s.strip() for s in legends}, legends  # not dropped from the legend
