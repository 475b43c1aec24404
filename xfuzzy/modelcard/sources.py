"""The files a model card is generated from: the bundle, the files next to it, evaluations, the CNN's metrics."""

from __future__ import annotations

import hashlib
from collections.abc import Iterable, Mapping
from pathlib import Path
from typing import Any, Final

import numpy as np

from xfuzzy.bundle import read_model_json
from xfuzzy.modelcard.text import _meta, _read_json
from xfuzzy.pipeline.layout import RunLayout

CARD: Final = "README.md"


EVALUATIONS: Final = "evaluations.json"


def bundle_label(folder: Path, model: Mapping[str, Any] | None = None) -> str:
    """The controller's name as the evaluation tables write it ("lidar FNN", "hybrid FNN (cnn-multitask)")."""
    model = model if model is not None else read_model_json(folder)
    meta = _meta(model)
    kind = model.get("kind")
    if kind == "cnn":
        return f"CNN ({model.get('config', {}).get('kind', 'multitask')})"
    if kind == "hybrid":
        return f"hybrid FNN ({meta.get('inputs', 'cnn')})"
    return "lidar FNN" if meta.get("inputs", "lidar") == "lidar" else f"FNN ({meta.get('inputs')})"


def _run_root(folder: Path) -> Path | None:
    """The demo run folder (config.json + eval/) that holds this bundle, if any."""
    for p in (folder.parent, folder.parent.parent):
        if RunLayout(p).config.is_file() and RunLayout(p).eval.is_dir():
            return p
    return None


def _inputs_of(model: Mapping[str, Any]) -> str:
    meta = _meta(model)
    if model.get("kind") == "cnn":
        return f"cnn-{model.get('config', {}).get('kind', 'multitask')}"
    return str(meta.get("inputs", "lidar"))


def run_evaluations(folder: str | Path) -> list[Path]:
    """The demo's evaluation folders (``RUN/eval/*/*/metrics.json``) of the bundle at ``folder``.

    A controller matches the evaluations of its input source (``metrics.json`` ``inputs``); only a
    bundle directly in a run's stage folder (``RUN/baseline/bundle``, ``RUN/cnn_multitask``) has any, so
    the Fig. 5 controllers in ``RUN/generalisation/`` are not credited with the originals' results.
    A CNN gets the evaluations of the hybrids it feeds (for its on-policy accuracy).
    """
    folder = Path(folder)
    run = _run_root(folder)
    if run is None:
        return []
    inputs = _inputs_of(read_model_json(folder))
    found = []
    for m in sorted(RunLayout(run).eval.glob("*/*/metrics.json")):
        data = _read_json(m)
        if isinstance(data, dict) and data.get("inputs") == inputs:
            found.append(m.parent)
    return found


def _trim(summary: Mapping[str, Any], source: Path | None) -> dict[str, Any]:
    """An evaluation summary without per-step data; each run gains its final pose from trajectory.json."""
    out = {k: v for k, v in summary.items() if k != "runs"}
    runs = [dict(r) for r in summary.get("runs", [])]
    traj = _read_json(source / "trajectory.json") if source is not None else None
    if isinstance(traj, dict) and len(traj.get("runs", [])) == len(runs):
        for r, t in zip(runs, traj["runs"], strict=True):
            if t.get("poses"):
                r["final_pose"] = t["poses"][-1]
    out["runs"] = runs
    if source is not None:
        out["source"] = str(source / "metrics.json")
    return out


def _load_evaluation(item: str | Path | Mapping[str, Any]) -> dict[str, Any] | None:
    if isinstance(item, Mapping):
        src = item.get("source")
        return _trim(item, Path(src).parent if src else None)
    p = Path(item)
    folder = p.parent if p.name == "metrics.json" else p
    data = _read_json(folder / "metrics.json")
    return _trim(data, folder) if isinstance(data, dict) else None


def _key(e: Mapping[str, Any]) -> tuple[str, str, str]:
    return (str(e.get("label", e.get("inputs", ""))), str(e.get("world", "")), str(e.get("source", "")))


def collect_evaluations(
    folder: Path, evaluations: Iterable[str | Path | Mapping[str, Any]] | None
) -> list[dict[str, Any]]:
    """The bundle's recorded evaluations (re-read where the source still exists), then ``evaluations``
    (folders with metrics.json, metrics.json paths, or summaries); one per (label, world, source)."""
    merged: dict[tuple[str, str, str], dict[str, Any]] = {}
    recorded = _read_json(folder / EVALUATIONS)
    for e in recorded if isinstance(recorded, list) else []:
        if not isinstance(e, dict):
            continue
        src = e.get("source")
        fresh = _load_evaluation(Path(src)) if src and Path(src).is_file() else None
        e = fresh or e
        merged[_key(e)] = e
    for item in evaluations or []:
        e = _load_evaluation(item)
        if e is not None:
            merged[_key(e)] = e
    return sorted(merged.values(), key=lambda e: (str(e.get("world")), str(e.get("label", ""))))


def _tensor_digest(path: Path) -> str:
    """A digest of a safetensors file's tensors (names, dtypes, shapes, values), not of its header's order."""
    from xfuzzy.bundle import load_tensors

    h = hashlib.sha256()
    for name, t in sorted(load_tensors(path).items()):
        h.update(f"{name}:{t.dtype}:{t.shape}".encode())
        h.update(np.ascontiguousarray(t).tobytes())
    return h.hexdigest()


def _find_cnn_metrics(cnn_folder: Path, run: Path | None) -> dict[str, Any] | None:
    """The CNN's metrics.json: in its folder, else the run's cnn_<kind>/ whose weights are the same bytes."""
    own = _read_json(cnn_folder / "metrics.json")
    if isinstance(own, dict):
        return own
    if run is None or not (cnn_folder / "weights.safetensors").is_file():
        return None
    digest = _tensor_digest(cnn_folder / "weights.safetensors")
    for cand in sorted(run.glob("cnn_*")):
        w = cand / "weights.safetensors"
        if w.is_file() and _tensor_digest(w) == digest:
            data = _read_json(cand / "metrics.json")
            return data if isinstance(data, dict) else None
    return None


def _find_dataset(path: Any, folder: Path) -> dict[str, Any] | None:
    if not path:
        return None
    p = Path(str(path))
    cands = [p, *(q / p.name for q in (folder.parent, folder.parent.parent, folder.parent.parent.parent))]
    for c in cands:
        m = _read_json(c / "manifest.json")
        if isinstance(m, dict):
            return m
    return None
