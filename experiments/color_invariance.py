"""What colour augmentation does to the CNN in a world whose colours lie outside the training ranges.

One data set in the training worlds (half the episodes in random looks, as the demo collects it),
one in ``unseen_hex_green`` (colours outside :class:`sim2d.appearance.AppearanceRanges`) and one in
``unseen_hex`` (the same geometry in its own colours); then the multi-task CNN trained three ways
with the same seed, data and epochs:

- ``rgb``: the paper's network on the rendered frames;
- ``augment``: the same with :mod:`xfuzzy.vision.augment` on every batch (the demo's default);
- ``luma``: the frames turned grey (BT.601 luma in all three channels) in training and testing, the
  "colour-blind" alternative.

It prints, per variant and per sector, the in/out label accuracy and the in-range MAE on the test
split of the training-world data and on *every* frame of the two unseen data sets, and the ratio of
the green world's MAE to unseen_hex's (1.0: the colours do not matter).

    python experiments/color_invariance.py [--frames 6000] [--epochs 6] [--out runs/color_invariance]

Offline figures only: they say how well the CNN reads the green world's frames along scripted
drives, not whether a hybrid survives there (the demo's evaluation says that).
"""

from __future__ import annotations

import argparse
import json
import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

import numpy as np
import torch

import xfuzzy.vision.scores as scores
import xfuzzy.vision.train as training
from xfuzzy.vision import CollectSettings
from xfuzzy.vision.augment import LUMA
from xfuzzy.vision.dataset import collect_dataset, load_dataset
from xfuzzy.vision.losses import batch_images

VARIANTS = ("rgb", "augment", "luma")


def _grey(images: np.ndarray, channels_last: bool = True) -> torch.Tensor:
    x = batch_images(images, channels_last)
    y = (x * torch.tensor(LUMA).view(1, 3, 1, 1)).sum(1, keepdim=True).expand_as(x)
    return y.contiguous(memory_format=torch.channels_last) if channels_last else y.contiguous()


@contextmanager
def _frames_as(variant: str) -> Iterator[None]:
    """Inside: training and scoring see grey frames (``luma``) or the rendered ones."""
    fn: Callable[..., torch.Tensor] = _grey if variant == "luma" else batch_images
    saved = training.batch_images, scores.batch_images
    training.batch_images = scores.batch_images = fn
    try:
        yield
    finally:
        training.batch_images, scores.batch_images = saved


def _collect(out: Path, frames: int, seed: int) -> dict[str, Path]:
    sets = {
        "train worlds (test split)": (("train", "train_cross"), frames, 0.5, seed),
        "unseen_hex (all)": (("unseen_hex",), frames // 5, 0.0, seed + 1),
        "unseen_hex_green (all)": (("unseen_hex_green",), frames // 5, 0.0, seed + 1),
    }
    folders = {}
    for name, (worlds, n, share, s) in sets.items():
        folder = out / ("data_" + "_".join(worlds))
        if not (folder / "manifest.json").exists():
            collect_dataset(list(worlds), n, folder, seed=s, settings=CollectSettings(appearance=share))
        folders[name] = folder
    return folders


def _row(m: dict[str, Any]) -> str:
    acc = " ".join(f"{m['label_accuracy'][k]:.3f}" for k in ("S1", "S2", "S3", "S4"))
    mae = " ".join(
        f"{m['mae_in_range'][k]:.3f}" if m["mae_in_range"][k] is not None else "-" for k in m["mae_in_range"]
    )
    return f"acc {acc} | MAE {mae} (mean {m['mae_in_range_mean']:.3f} m)"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--frames", type=int, default=6000, help="frames of the training-world data set")
    ap.add_argument("--epochs", type=int, default=6)
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--out", default="runs/color_invariance")
    ap.add_argument("--threads", type=int, default=1)
    args = ap.parse_args()
    out = Path(args.out)
    torch.set_num_threads(args.threads)
    folders = _collect(out, args.frames, args.seed)
    train_set = next(iter(folders.values()))
    results: dict[str, dict[str, Any]] = {}
    for variant in VARIANTS:
        cfg = training.CNNTrainConfig(seed=0, epochs=args.epochs, lr=1e-3, color_augment=variant == "augment")
        t0 = time.perf_counter()
        with _frames_as(variant):
            res = training.train_cnn(train_set, out_dir=out / f"cnn_{variant}", config=cfg, progress=False)
            results[variant] = {"train_s": round(time.perf_counter() - t0, 1)}
            for name, folder in folders.items():
                d = load_dataset(folder)
                idx = d.indices("test") if folder == train_set else np.arange(len(d.distances))
                results[variant][name] = scores.evaluate(res.model, d, idx, alpha=1.0, masked=True)
    for variant, r in results.items():
        print(f"\n{variant} ({r['train_s']} s to train)")
        for name in folders:
            print(f"  {name:28s} {_row(r[name])}")
        ratio = r["unseen_hex_green (all)"]["mae_in_range_mean"] / r["unseen_hex (all)"]["mae_in_range_mean"]
        print(f"  green / unseen_hex in-range MAE: {ratio:.2f}x")
    keep = {
        v: {k: (x if k == "train_s" else {m: x[m] for m in ("label_accuracy", "mae_in_range")}) for k, x in r.items()}
        for v, r in results.items()
    }
    (out / "results.json").write_text(json.dumps(keep, indent=2) + "\n", encoding="utf-8")


if __name__ == "__main__":
    main()
