"""Data aggregation: several data sets as one (``xfuzzy train-cnn`` with several ``--dataset``)."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from xfuzzy.bundle import save_tensors_atomic, write_json_atomic
from xfuzzy.vision.dataset import Dataset, load_dataset
from xfuzzy.vision.dataset_format import (
    ARRAYS,
    DATA,
    EXTRA_ARRAYS,
    FORMAT_VERSION,
    MANIFEST,
    SAMPLES,
    content_sha256,
    sample_grid,
    summary,
)
from xfuzzy.vision.driving import MODES

Arrays = dict[str, np.ndarray]


def _renumbered(sets: Sequence[Dataset]) -> tuple[list[dict[str, Any]], list[dict[str, Any]], list[Arrays]]:
    """Every data set's arrays with episodes numbered on from the previous set's and world and driver
    indices into the merged lists (each world and driver listed once); returns (worlds, drivers, arrays)."""
    worlds: list[dict[str, Any]] = []
    drivers: list[dict[str, Any]] = []
    parts: list[dict[str, np.ndarray]] = []
    offset = 0
    for d in sets:
        w_map = []
        for w in d.manifest.get("worlds") or [d.manifest["world"]]:
            if w not in worlds:
                worlds.append(w)
            w_map.append(worlds.index(w))
        d_map = []
        for x in d.manifest.get("drivers") or []:
            if x not in drivers:
                drivers.append(x)
            d_map.append(drivers.index(x))
        arrays = {k: getattr(d, k) for k in (*ARRAYS, *EXTRA_ARRAYS)}
        _, episode = np.unique(arrays["episode"], return_inverse=True)
        arrays["episode"] = (episode + offset).astype(np.int64)
        offset += int(episode.max()) + 1 if len(episode) else 0
        arrays["world_index"] = np.asarray(w_map, np.uint8)[arrays["world_index"]]
        arrays["driver"] = np.where(
            arrays["driver"] >= 0, np.asarray([*d_map, -1], np.int16)[arrays["driver"]], -1
        ).astype(np.int16)
        parts.append(arrays)
    return worlds, drivers, parts


def merge_datasets(folders: Sequence[Path | str], out_dir: Path | str, *, overwrite: bool = False) -> dict[str, Any]:
    """One data set of several (data aggregation): every frame keeps its split, episodes are numbered
    anew, worlds and drivers are listed once; the camera and the lidar must be the same. Returns the
    manifest written to ``out_dir``."""
    if len(folders) < 1:
        raise ValueError("merge: expected at least one data set folder")
    sets = [load_dataset(f) for f in folders]
    first = sets[0].manifest
    for f, d in zip(folders, sets, strict=True):
        if d.manifest["camera"] != first["camera"] or d.manifest.get("lidar") != first.get("lidar"):
            raise ValueError(f"merge: {f} was recorded with another camera or lidar than {folders[0]}")
    out = Path(out_dir)
    if out.is_dir() and any(out.iterdir()):
        if not overwrite:
            raise ValueError(f"out_dir: {out} is not empty; pass overwrite=True to replace")
        if not {p.name for p in out.iterdir()} <= {MANIFEST, DATA, SAMPLES}:
            raise ValueError(f"out_dir: {out} holds files that are not a data set's; refusing to overwrite")
    worlds, drivers, parts = _renumbered(sets)
    merged = {k: np.concatenate([a[k] for a in parts]) for k in parts[0]}
    out.mkdir(parents=True, exist_ok=True)
    save_tensors_atomic(out / DATA, merged)
    sample_grid(merged, out / SAMPLES, int(first["seed"]))
    kept: dict[str, Any] = {
        k: first[k] for k in ("format", "camera", "lidar", "failure", "splits", "seed") if k in first
    }
    manifest: dict[str, Any] = {
        **kept,
        "modes": list(MODES),
        "format_version": FORMAT_VERSION,
        "world": worlds[0],
        "worlds": worlds,
        "drivers": drivers,
        "n": len(merged["images"]),
        "merged_from": [
            {"folder": str(f), "content_sha256": d.manifest.get("content_sha256"), "frames": len(d)}
            for f, d in zip(folders, sets, strict=True)
        ],
        "split": {"by": "episode", "kept": "every frame keeps the split of its source data set"},
        "files": {"data": DATA, "samples": SAMPLES},
        "arrays": {
            k: {"dtype": dt, "shape": list(merged[k].shape), "meaning": meaning}
            for k, (dt, meaning) in {**ARRAYS, **EXTRA_ARRAYS}.items()
        },
        **summary(merged),
        "content_sha256": content_sha256(merged),
    }
    write_json_atomic(out / MANIFEST, manifest)
    return manifest
