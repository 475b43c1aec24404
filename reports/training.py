"""Figures of a training stage's folder (``baseline/``, ``hybrid_<kind>/``), drawn from its data files.

Learning code writes numbers (``history.json``, ``archive.npz``, ``training.json``); the CLI verb or
the pipeline that ran it draws the pictures afterwards with :func:`training_figures`.
"""

from __future__ import annotations

import json
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from reports.figures import pareto_figure, s_metric_figure


def training_figures(folder: str | Path, objective_names: Sequence[str]) -> list[Path]:
    """Draw ``s_metric.png`` (the archive's hypervolume per generation) and ``pareto.png`` (the final
    archive, the chosen controller starred when it came from the archive) into a training folder.

    Args:
        folder: a folder written by ``xfuzzy.control.train.train_fnn``.
        objective_names: the axis names of the three normalised objectives
            (``xfuzzy.control.train.OBJECTIVE_NAMES``).
    """
    folder = Path(folder)
    history = json.loads((folder / "history.json").read_text(encoding="utf-8"))
    training = json.loads((folder / "training.json").read_text(encoding="utf-8"))
    with np.load(folder / "archive.npz", allow_pickle=False) as archive:
        objectives = archive["objectives"]
    chosen = training["chosen"]
    star = chosen["archive_index"] if chosen["candidate"] == "archive" else None
    label = f"{training['inputs']} ({training['world']})"
    return [
        s_metric_figure({label: history["s_metric"]}, folder / "s_metric.png"),
        pareto_figure(objectives, star, folder / "pareto.png", objective_names),
    ]
