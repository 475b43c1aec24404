"""reports.training draws a training folder's figures from its files alone, as train_fnn did."""

import json

import numpy as np

from reports.training import training_figures
from xfuzzy.fsio import write_json_atomic, write_npz_atomic


def test_training_figures_from_the_files(tmp_path):
    rng = np.random.default_rng(0)
    write_json_atomic(tmp_path / "history.json", {"s_metric": [0.1, 0.2, 0.25]})
    write_npz_atomic(tmp_path / "archive.npz", {"positions": rng.random((5, 90)), "objectives": rng.random((5, 3))})
    chosen = {"archive_index": 2, "candidate": "archive", "objectives": [0.5, 0.5, 0.5]}
    (tmp_path / "training.json").write_text(json.dumps({"inputs": "lidar", "world": "train", "chosen": chosen}))
    paths = training_figures(tmp_path, ("f1n", "f2n", "f3n"))
    assert [p.name for p in paths] == ["s_metric.png", "pareto.png"]
    assert all(p.stat().st_size > 5_000 for p in paths)
