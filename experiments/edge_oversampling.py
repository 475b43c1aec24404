"""Does weighting the frames at a sector edge teach the CNN where the edges fall? One run, one seed.

    python experiments/edge_oversampling.py RUN --seed S --out OUT

RUN is a finished demo run made with ``--seed S`` (``xfuzzy demo --seed S --out RUN``; docs/experiments.md
used seed 0 of its 96-pixel runs, made with the flags of that section); OUT receives both CNNs.

A frame is *at a sector edge* when the lidar's own call of a sector changes as the sector's edges move
2 degrees in or out (:func:`xfuzzy.control.evaluate.edge_calls`, cast again at the frame's pose). The
run's scripted + baseline-driven data set is merged; its train-split frames at an edge are added
``--copies`` more times (val and test stay as they were). The run's multi-task CNN is then fine-tuned
``--epochs`` more epochs twice, with the same seed: on the merged data as it is (the control, same
epochs) and on the weighted data. The multi-task hybrid drives with its own CNN in the unseen worlds
from the run's evaluation starts, and both fine-tuned CNNs read the frames rendered again at every
4th step (:func:`xfuzzy.control.evaluate.replay_on_policy`). Prints agreement S1..S4 and agreement
off the edges for the hybrid's own CNN, the control and the weighted CNN.
"""

from __future__ import annotations

import argparse
import tempfile
from dataclasses import replace
from pathlib import Path

import numpy as np
from hybrid_aggregation_round import print_replay  # the script's folder is on the path

from sim2d import load_world
from sim2d.config import LidarConfig
from sim2d.sensors import read_lidar
from xfuzzy.bundle import load_bundle, save_tensors_atomic, write_json_atomic
from xfuzzy.control.on_policy import edge_calls
from xfuzzy.pipeline import UNSEEN
from xfuzzy.vision.aggregate import merge_datasets
from xfuzzy.vision.dataset import load_dataset
from xfuzzy.vision.dataset_format import ARRAYS, DATA, EXTRA_ARRAYS, MANIFEST, content_sha256, summary
from xfuzzy.vision.inference import DistanceEstimator
from xfuzzy.vision.train import train_cnn


def at_edge(folder: Path) -> np.ndarray:
    """(N,) bool: frames of the data set in ``folder`` with any of S1..S4 at a sector edge."""
    data = load_dataset(folder)
    lidar = replace(LidarConfig(), max_range=3.0)
    out = np.zeros(len(data), dtype=bool)
    for i, w in enumerate(data.manifest["worlds"]):
        idx = np.flatnonzero(data.world_index == i)
        ranges = read_lidar(data.poses[idx], load_world(w["name"]).segments, lidar).ranges
        out[idx] = edge_calls(ranges, lidar).any(axis=1)
    return out


def subset(folder: Path, keep: np.ndarray, out: Path) -> None:
    """The frames ``keep`` of the data set in ``folder`` as a data set of their own in ``out``."""
    merge_datasets([folder], out)  # the folder layout and manifest, then its arrays cut down
    data = load_dataset(out)
    arrays = {k: getattr(data, k)[keep] for k in (*ARRAYS, *EXTRA_ARRAYS)}
    save_tensors_atomic(out / DATA, arrays)
    manifest = dict(data.manifest)
    manifest.update(summary(arrays), n=int(keep.sum()), content_sha256=content_sha256(arrays))
    manifest["arrays"] = {k: {**v, "shape": list(arrays[k].shape)} for k, v in manifest["arrays"].items()}
    write_json_atomic(out / MANIFEST, manifest)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("run", type=Path)
    ap.add_argument("--seed", type=int, required=True, help="the run's seed (its held-out starts)")
    ap.add_argument("--out", type=Path, required=True)
    ap.add_argument("--copies", type=int, default=2, help="extra copies of each train-split frame at an edge")
    ap.add_argument("--epochs", type=int, default=2, help="fine-tuning epochs of both CNNs")
    args = ap.parse_args()
    run, seed = args.run, args.seed
    hyb = load_bundle(run / "hybrid_multitask" / "bundle", kind="hybrid")
    tuned = {}
    with tempfile.TemporaryDirectory() as tmp:
        merged = Path(tmp) / "all"
        merge_datasets([run / "dataset", run / "dataset_aggregated"], merged)
        edge = at_edge(merged)
        train = load_dataset(merged).split == 0
        print(f"{edge.sum()} of {len(edge)} frames at a sector edge; {(edge & train).sum()} in the train split")
        subset(merged, edge & train, Path(tmp) / "edges")
        weighted = Path(tmp) / "weighted"
        merge_datasets([merged, *[Path(tmp) / "edges"] * args.copies], weighted)
        for name, folder in (("control", merged), ("weighted", weighted)):
            tuned[name] = train_cnn(
                folder,
                "multitask",
                args.out / f"cnn_{name}",
                seed=seed,
                epochs=args.epochs,
                lr=1e-3,
                color_augment=True,
                progress=False,
                init=hyb.cnn,
            )
            acc = tuned[name].metrics["test"]["label_accuracy"]
            print(f"{name}: test split", " / ".join(f"{v:.3f}" for v in acc.values()))
    print_replay(hyb, seed, {k: DistanceEstimator(t.model) for k, t in tuned.items()}, UNSEEN[:2])


if __name__ == "__main__":
    main()
