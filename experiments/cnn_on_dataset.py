"""Saved CNNs measured on every frame of a data set, per world and sector: eq. 9's in/out agreement with
the lidar's label and the in-range MAE, with the counts of each kind of miss.

The data set is meant to be one the CNNs never saw, for example frames where a saved controller drives
in the unseen worlds (closer to a controller's own distribution than the scripted test split):

    xfuzzy collect --world unseen_l --world unseen_hex --controller RUN/baseline/bundle \\
        --controller-share 1 --seed 77 --out DATA   # same camera flags as the CNNs
    python experiments/cnn_on_dataset.py DATA RUN_A/cnn_multitask RUN_B/cnn_multitask

RUN, RUN_A and RUN_B are finished demo runs (``xfuzzy demo --out RUN``); any CNN bundle folder will do.

A CNN whose camera differs from the data set's is refused. Offline figures: they rank CNNs on the same
frames; they do not say how a hybrid that drives with one of them would do (its evaluation says that).
"""

from __future__ import annotations

import argparse
import sys

import numpy as np

from xfuzzy.bundle import load_bundle
from xfuzzy.vision.dataset import load_dataset
from xfuzzy.vision.dataset_format import SECTORS
from xfuzzy.vision.scores import evaluate


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("dataset", help="a data set folder from xfuzzy collect")
    ap.add_argument("cnn", nargs="+", help="CNN bundle folders")
    args = ap.parse_args(argv)
    data = load_dataset(args.dataset)
    names = [w["name"] for w in data.manifest["worlds"]]
    groups = [("all", np.arange(len(data)))]
    groups += [(n, np.flatnonzero(data.world_index == i)) for i, n in enumerate(names)]
    print(f"{args.dataset}: {len(data)} frames, camera {data.camera}")
    print("| CNN | world | frames | agreement S1..S4 | in-range MAE S1..S4 (m) | false out S1..S4 | false in S1..S4 |")
    print("| --- | --- | --- | --- | --- | --- | --- |")
    for path in args.cnn:
        net = load_bundle(path, kind="cnn")
        if net.camera is not None and net.camera != data.camera:
            print(f"{path}: camera {net.camera} differs from the data set's {data.camera}", file=sys.stderr)
            return 2
        for world, idx in groups:
            if not len(idx):
                continue
            m = evaluate(net, data, idx, alpha=1.0, masked=True)

            def row(key: str, fmt: str, m: dict = m) -> str:
                return " / ".join("-" if m[key][s] is None else format(m[key][s], fmt) for s in SECTORS)

            print(
                f"| {path} | {world} | {len(idx)} | {row('label_accuracy', '.3f')} | {row('mae_in_range', '.3f')} "
                f"| {row('false_out_of_range', 'd')} | {row('false_in_range', 'd')} |"
            )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
