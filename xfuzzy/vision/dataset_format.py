"""The CNN data set folder's format (:mod:`xfuzzy.vision.dataset` writes and reads it): the file names,
the arrays and their types, the splits and sectors; and what the manifest says of the arrays (counts
and label balance: :func:`summary`), their content hash, the split by episode and the samples picture.
"""

from __future__ import annotations

import hashlib
from collections.abc import Mapping
from pathlib import Path
from typing import Any, Final

import numpy as np

from xfuzzy.fuzzy.names import LEFT_SECTORS
from xfuzzy.vision.driving import MODES

FORMAT: Final = "xfuzzy-cnn-dataset"
FORMAT_VERSION: Final = 2
READABLE_VERSIONS: Final = (1, 2)
MANIFEST: Final = "manifest.json"
DATA: Final = "data.safetensors"
SAMPLES: Final = "samples.png"
MASKS: Final = "masks.safetensors"  # evidence masks, on request (xfuzzy.explain.groundtruth.write_masks)
PARTS: Final = "parts"
SPLITS: Final = ("train", "val", "test")
SECTORS: Final = LEFT_SECTORS
ARRAYS: Final[Mapping[str, tuple[str, str]]] = {
    "images": ("uint8", "camera frames (N, H, W, 3), RGB"),
    "distances": ("float32", "S1..S4 (N, 4), m; the sentinel where out of range"),
    "in_range": ("bool", "S1..S4 (N, 4): a wall within the lidar's max_range"),
    "poses": ("float64", "robot pose (N, 3): x, y (m), heading (rad)"),
    "episode": ("int64", "episode id (N,)"),
    "step": ("int32", "control step within the episode (N,)"),
    "mode": ("uint8", "driving policy (N,): index into manifest.modes"),
    "split": ("uint8", "(N,) index into manifest.splits"),
}
#: Arrays of format 2 (a format 1 data set reads as: its world's own look, world 0, no driver).
EXTRA_ARRAYS: Final[Mapping[str, tuple[str, str]]] = {
    "look": ("float32", "look of each frame (N, 15): sim2d.appearance.LOOK_FIELDS"),
    "world_index": ("uint8", "(N,) index into manifest.worlds"),
    "driver": ("int16", "(N,) index into manifest.drivers; -1 a scripted policy"),
}


def content_sha256(arrays: Mapping[str, np.ndarray]) -> str:
    """The SHA-256 of the arrays' bytes in :data:`ARRAYS` order (then the format 2 ones there are)."""
    h = hashlib.sha256()
    for key in (*ARRAYS, *(k for k in EXTRA_ARRAYS if k in arrays)):
        h.update(key.encode())
        h.update(np.ascontiguousarray(arrays[key]).tobytes())
    return h.hexdigest()


def assign_splits(episode: np.ndarray, shares: tuple[float, float, float], seed: int) -> np.ndarray:
    """Split (N,) uint8 of frames by episode: test first, then val, the rest train, in a seeded order."""
    ids, counts = np.unique(episode, return_counts=True)
    rng = np.random.default_rng(np.random.SeedSequence(seed, spawn_key=(1,)))
    order = rng.permutation(len(ids))
    n = len(episode)
    label = np.zeros(len(ids), dtype=np.uint8)
    k = 0
    for split, share in ((2, shares[2]), (1, shares[1])):
        goal, got = share * n, 0
        while share > 0 and got < goal and k < len(ids) - 1:
            label[order[k]] = split
            got += counts[order[k]]
            k += 1
    for split in (1, 2):
        if shares[split] > 0 and not (label == split).any():
            raise ValueError(f"n: too few episodes ({len(ids)}) to fill train, val and test; collect more frames")
    return label[np.searchsorted(ids, episode)]


def label_balance(in_range: np.ndarray) -> dict[str, float]:
    """The share of frames (N, 4) whose sector is in range, by sector name."""
    frac = in_range.mean(axis=0) if len(in_range) else np.zeros(4)
    return {name: round(float(v), 4) for name, v in zip(SECTORS, frac, strict=True)}


def summary(arrays: Mapping[str, np.ndarray]) -> dict[str, Any]:
    """The manifest's account of the arrays: counts by split and mode, label balance, in-range distances."""
    split, mode = arrays["split"], arrays["mode"]
    by_split = {}
    for i, name in enumerate(SPLITS):
        m = split == i
        by_split[name] = {"frames": int(m.sum()), "episodes": len(np.unique(arrays["episode"][m]))}
    dist = arrays["distances"]
    inr = arrays["in_range"]
    stats = {}
    for j, name in enumerate(SECTORS):
        d = dist[inr[:, j], j]
        stats[name] = {
            "mean": round(float(d.mean()), 4) if len(d) else None,
            "min": round(float(d.min()), 4) if len(d) else None,
            "max": round(float(d.max()), 4) if len(d) else None,
        }
    return {
        "counts": {
            "frames": len(split),
            "episodes": len(np.unique(arrays["episode"])),
            "by_split": by_split,
            "by_mode": {name: int((mode == i).sum()) for i, name in enumerate(MODES)},
        },
        "label_balance": {
            "meaning": "fraction of frames whose sector is in range",
            "all": label_balance(inr),
            **{name: label_balance(inr[split == i]) for i, name in enumerate(SPLITS)},
            "by_mode": {name: label_balance(inr[mode == i]) for i, name in enumerate(MODES)},
        },
        "in_range_distances": stats,
    }


def sample_grid(arrays: Mapping[str, np.ndarray], path: Path, seed: int, count: int = 32) -> None:
    """Draw ``count`` seeded frames with their S1..S4 labels as a grid picture at ``path``."""
    from sim2d.plots import frame_grid  # matplotlib only when a picture is drawn

    rng = np.random.default_rng(np.random.SeedSequence(seed, spawn_key=(2,)))
    pick = np.sort(rng.choice(len(arrays["images"]), size=min(count, len(arrays["images"])), replace=False))
    captions = []
    for i in pick:
        vals = ["out" if not arrays["in_range"][i, j] else f"{arrays['distances'][i, j]:.2f}" for j in range(4)]
        captions.append(f"{MODES[arrays['mode'][i]]}\nS1-4: {' '.join(vals)}")
    frame_grid(
        arrays["images"][pick], path, captions, columns=8, title="data set samples (S1..S4, m; out = out of range)"
    )
