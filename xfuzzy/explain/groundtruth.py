"""Saliency maps checked against the renderer's ground truth: evidence masks and localisation metrics.

Masks come from :func:`sim2d.evidence.evidence_masks` (pure geometry: the pixels that show the wall
points each in-range sector's beams hit; the wall **face** and the **foot** band where wall meets
floor). :func:`write_masks` stores them next to a data set's ``data.safetensors``, computed from the
stored poses; :func:`load_masks` reads them back.

Localisation metrics (Arras, Osman, Samek 2022, CLEVR-XAI), per frame, head and sector, over the
pixels a map covers (the excluded sky rows are left out), with ``r`` the relevance of a pixel
(:func:`relevance`: the absolute attribution by default) and ``S`` the mask:

- relevance mass accuracy: ``sum(r in S) / sum(r)``;
- relevance rank accuracy: the share of the ``|S|`` most relevant pixels that lie in ``S``;
- pointing game: whether the most relevant pixel lies in ``S``.

Ties are broken at random in expectation (a tie at the rank cut or the maximum counts the tied
pixels' share in ``S``), so a constant map scores ``|S| / n`` on all three, the chance level. The
random map (i.i.d. uniform values, seeded) and the uniform map are scored the same way beside every
method. Frames whose sector has no mask (out of range, out of view) are left out of that sector.
"""

from __future__ import annotations

import json
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Final

import numpy as np

from sim2d.config import CameraConfig, LidarConfig
from sim2d.evidence import FOOT_BAND, evidence_masks
from sim2d.world import World, load_world
from xfuzzy.bundle import load_tensors
from xfuzzy.explain.maps import SaliencyMaps
from xfuzzy.fsio import camera_from_dict, save_tensors_atomic
from xfuzzy.fuzzy.names import LEFT_SECTORS

MASKS: Final = "masks.safetensors"
MASKS_FORMAT: Final = "xfuzzy-evidence-masks"
SECTORS: Final = LEFT_SECTORS
#: The localisation metrics, in table order.
METRICS: Final = ("mass", "rank", "pointing")
#: Mask kinds: the wall face and the foot band.
KINDS: Final = ("face", "foot")
#: Diagnostic regions (not evidence by themselves): the band around the wall's top edge in the
#: evidence columns, and the evidence columns' whole height below the sky rows.
DIAGNOSTIC_KINDS: Final = ("top", "columns")


# ----------------------------------------------------------------------------------------------
# Masks of a data set
# ----------------------------------------------------------------------------------------------


def _world_of(entry: Any) -> World:
    if isinstance(entry, Mapping):
        for key in ("source", "name"):
            if entry.get(key):
                try:
                    return load_world(str(entry[key]))
                except (OSError, ValueError):
                    continue
        raise ValueError(f"world {entry!r}: cannot be loaded")
    return load_world(str(entry))


def dataset_worlds(manifest: Mapping[str, Any]) -> list[World]:
    """The worlds of a data set manifest: ``worlds`` (format 2, one entry per index of the ``world``
    array) or the single ``world`` (format 1)."""
    if manifest.get("worlds"):
        return [_world_of(w) for w in manifest["worlds"]]
    return [_world_of(manifest["world"])]


def frame_masks(
    worlds: Sequence[World],
    poses: np.ndarray,
    camera: CameraConfig,
    world_index: np.ndarray | None = None,
    *,
    foot_band: float = FOOT_BAND,
) -> dict[str, np.ndarray]:
    """``face``, ``foot``, ``top``, ``columns`` (N, 4, H, W) bool and ``has_mask``, ``in_view`` (N, 4)
    of frames at ``poses`` (``columns``: every row of the evidence columns)."""
    poses = np.atleast_2d(np.asarray(poses, dtype=float))
    n, h, w = len(poses), camera.height, camera.width
    idx = np.zeros(n, dtype=np.int64) if world_index is None else np.asarray(world_index, dtype=np.int64)
    out = {k: np.zeros((n, 4, h, w), dtype=bool) for k in ("face", "foot", "top", "columns")}
    out["has_mask"] = np.zeros((n, 4), dtype=bool)
    out["in_view"] = np.zeros((n, 4), dtype=bool)
    for i in np.unique(idx):
        sel = np.flatnonzero(idx == i)
        m = evidence_masks(worlds[int(i)], poses[sel], camera, LidarConfig(), foot_band=foot_band)
        out["face"][sel], out["foot"][sel], out["top"][sel] = m.face, m.foot, m.top
        out["columns"][sel] = np.broadcast_to(m.columns[:, :, None, :], m.face.shape)
        out["has_mask"][sel], out["in_view"][sel] = m.has_mask, m.in_view
    return out


def write_masks(folder: Path | str, *, foot_band: float = FOOT_BAND, chunk: int = 2048) -> Path:
    """Compute the evidence masks of every frame of a data set folder and write ``masks.safetensors``.

    Reads ``manifest.json`` (camera, world or worlds) and the ``poses`` (and, format 2, ``world_index``)
    arrays of ``data.safetensors``; writes ``face``, ``foot`` and ``top`` bit-packed along the image width
    (``np.packbits(..., axis=-1)``, (N, 4, H, ceil(W / 8)) uint8), ``has_mask`` and ``in_view``
    (N, 4) bool. Returns the file's path. :func:`load_masks` unpacks them.
    """
    folder = Path(folder)
    manifest = json.loads((folder / "manifest.json").read_text(encoding="utf-8"))
    camera = camera_from_dict(manifest["camera"], folder / "manifest.json", "camera")
    arrays = load_tensors(folder / "data.safetensors")
    poses = arrays["poses"]
    world_index = arrays.get("world_index")  # format 2; format 1 data sets hold one world
    worlds = dataset_worlds(manifest)
    parts: dict[str, list[np.ndarray]] = {k: [] for k in ("face", "foot", "top", "has_mask", "in_view")}
    for s in range(0, len(poses), chunk):
        wi = None if world_index is None else world_index[s : s + chunk]
        m = frame_masks(worlds, poses[s : s + chunk], camera, wi, foot_band=foot_band)
        for k in ("face", "foot", "top"):
            parts[k].append(np.packbits(m[k], axis=-1))
        parts["has_mask"].append(m["has_mask"])
        parts["in_view"].append(m["in_view"])
    tensors = {k: np.concatenate(v) for k, v in parts.items()}
    meta = {
        "format": MASKS_FORMAT,
        "width": str(camera.width),
        "foot_band": repr(float(foot_band)),
        "sectors": ",".join(SECTORS),
        "packing": "np.packbits along the last (width) axis",
    }
    path = folder / MASKS
    save_tensors_atomic(path, tensors, meta)
    return path


def load_masks(folder: Path | str) -> dict[str, np.ndarray]:
    """Read ``masks.safetensors`` of a data set folder: ``face``, ``foot``, ``top`` (N, 4, H, W) bool,
    ``has_mask``, ``in_view`` (N, 4) bool."""
    import safetensors

    path = Path(folder) / MASKS
    with safetensors.safe_open(str(path), framework="numpy") as f:
        meta = f.metadata() or {}
    if meta.get("format") != MASKS_FORMAT:
        raise ValueError(f"{path}: not an evidence-mask file (metadata 'format' is {meta.get('format')!r})")
    width = int(meta["width"])
    t = load_tensors(path)
    return {
        **{k: np.unpackbits(t[k], axis=-1, count=width).astype(bool) for k in ("face", "foot", "top")},
        "has_mask": t["has_mask"].astype(bool),
        "in_view": t["in_view"].astype(bool),
    }


# ----------------------------------------------------------------------------------------------
# Localisation metrics
# ----------------------------------------------------------------------------------------------


def relevance(attribution: np.ndarray, mode: str = "abs") -> np.ndarray:
    """Per-pixel relevance of attributions: ``"abs"`` (magnitude, default) or ``"positive"`` (max(a, 0))."""
    if mode == "abs":
        return np.abs(attribution)
    if mode == "positive":
        return np.maximum(attribution, 0.0)
    raise ValueError(f"mode: expected 'abs' or 'positive', got {mode!r}")


def localisation(r: np.ndarray, s: np.ndarray) -> dict[str, np.ndarray]:
    """Mass, rank and pointing scores of relevance ``r`` against masks ``s``, both (M, P) (P pixels).

    Rows with an empty mask or no relevance get NaN. Ties are counted in expectation (module docstring).

    >>> r = np.array([[0.0, 1.0, 3.0, 0.0], [1.0, 1.0, 1.0, 1.0]])
    >>> s = np.array([[False, True, True, False], [True, False, False, False]])
    >>> {k: v.tolist() for k, v in localisation(r, s).items()}
    {'mass': [1.0, 0.25], 'rank': [1.0, 0.25], 'pointing': [1.0, 0.25]}
    """
    r = np.asarray(r, dtype=np.float64)
    s = np.asarray(s, dtype=bool)
    m, p = r.shape
    k = s.sum(axis=1)
    total = r.sum(axis=1)
    bad = (k == 0) | ~(total > 0)
    with np.errstate(invalid="ignore", divide="ignore"):
        mass = (r * s).sum(axis=1) / total
    # Rank: the k-th largest value is the cut; pixels above it count fully, tied ones by their share in S.
    order = -np.sort(-r, axis=1)
    cut = order[np.arange(m), np.clip(k - 1, 0, p - 1)][:, None]
    above = r > cut
    tied = r == cut
    slots = k - above.sum(axis=1)
    with np.errstate(invalid="ignore", divide="ignore"):
        tied_share = (tied & s).sum(axis=1) / tied.sum(axis=1)
        rank = ((above & s).sum(axis=1) + slots * tied_share) / k
        top = r == r.max(axis=1, keepdims=True)
        pointing = (top & s).sum(axis=1) / top.sum(axis=1)
    out = {"mass": mass, "rank": rank, "pointing": pointing}
    for v in out.values():
        v[bad] = np.nan
    return out


def _flat(maps: np.ndarray, valid_rows: np.ndarray) -> np.ndarray:
    """(..., H, W) -> (..., P) over the rows that are not excluded."""
    return maps[..., valid_rows, :].reshape(*maps.shape[:-2], -1)


def sector_scores(
    maps: SaliencyMaps,
    masks: np.ndarray,
    has_mask: np.ndarray,
    *,
    mode: str = "abs",
    sectors: Sequence[str] = SECTORS,
) -> dict[str, dict[str, np.ndarray]]:
    """Scores of one method's maps (N, K, H, W) against masks (N, 4, H, W): ``{sector: {metric: (N,)}}``,
    NaN where the sector has no mask."""
    valid = ~maps.excluded_rows
    out: dict[str, dict[str, np.ndarray]] = {}
    for j, name in enumerate(sectors):
        a = maps.attributions[:, maps.output_index(name)]  # (N, H, W)
        r = _flat(relevance(np.nan_to_num(a), mode), valid)
        s = _flat(masks[:, j], valid)
        sc = localisation(r, s)
        for v in sc.values():
            v[~has_mask[:, j]] = np.nan
        out[name] = sc
    return out


def baseline_scores(
    masks: np.ndarray, has_mask: np.ndarray, excluded_rows: np.ndarray, *, seed: int = 0
) -> dict[str, dict[str, dict[str, np.ndarray]]]:
    """Scores of the random map (i.i.d. uniform, seeded) and the uniform map: ``{"random"|"uniform":
    {sector: {metric: (N,)}}}``."""
    valid = ~np.asarray(excluded_rows, dtype=bool)
    rng = np.random.default_rng(seed)
    out: dict[str, dict[str, dict[str, np.ndarray]]] = {"random": {}, "uniform": {}}
    for j, name in enumerate(SECTORS[: masks.shape[1]]):
        s = _flat(masks[:, j], valid)
        for kind, r in (("random", rng.random(s.shape)), ("uniform", np.ones(s.shape))):
            sc = localisation(r, s)
            for v in sc.values():
                v[~has_mask[:, j]] = np.nan
            out[kind][name] = sc
    return out


@dataclass(frozen=True)
class Summary:
    """Mean, standard deviation over frames, frame count of one score."""

    mean: float
    std: float
    n: int

    def to_dict(self) -> dict[str, Any]:
        return {"mean": self.mean, "std": self.std, "n": self.n}


def summarise(values: np.ndarray) -> Summary:
    """Mean and spread of the finite values (NaN: no mask)."""
    v = np.asarray(values, dtype=np.float64)
    v = v[np.isfinite(v)]
    if not len(v):
        return Summary(float("nan"), float("nan"), 0)
    return Summary(float(v.mean()), float(v.std(ddof=1)) if len(v) > 1 else 0.0, len(v))


def pooled(scores: Mapping[str, Mapping[str, np.ndarray]], metric: str) -> np.ndarray:
    """One metric's scores of all sectors, concatenated (every (frame, in-range sector) pair once)."""
    return np.concatenate([np.asarray(scores[s][metric]) for s in scores])
