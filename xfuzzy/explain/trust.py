"""Which saliency method can you trust here? The report's ground-truth check, as data.

For a few frames whose poses are known (the report renders them along the controller's evaluation
run), this module scores every chosen method's maps against the renderer's evidence masks
(:func:`xfuzzy.explain.groundtruth.frame_masks`, computed from the poses: the frames are not a data
set's, so no stored ``masks.safetensors`` applies) with the localisation metrics of
:mod:`xfuzzy.explain.groundtruth`, beside the random and the uniform map, and runs the
model-parameter randomisation test of :mod:`xfuzzy.explain.sanity` on a subset of them. It returns
plain data (numbers and arrays); :func:`reports.vision.truth_section` presents it.

The full table (200 frames of the training world and 200 of an unseen one) is the benchmark's
(``experiments/saliency_groundtruth.py``); the report's is a few frames, to stay affordable.

>>> from sim2d import Camera, CameraConfig, load_world
>>> from xfuzzy.vision.models import CNNConfig, DistanceCNN
>>> w = load_world("train")
>>> poses = np.array([[1.0, 1.0, 0.0], [2.0, 1.2, 0.3]])
>>> frames = Camera(w).render(poses)
>>> net = DistanceCNN(CNNConfig(filters=4, hidden=8))
>>> d = truth_data({"tiny": net}, frames, poses, w, CameraConfig(), np.arange(64) < 16, ["smoothgrad"])
>>> [(r["method"], r["head"]) for r in d["rows"]], d["frames"]
([('smoothgrad', 'regression'), ('smoothgrad', 'classification')], 2)
"""

from __future__ import annotations

import dataclasses
from collections.abc import Iterable, Mapping, Sequence
from typing import Any

import numpy as np

from sim2d.config import CameraConfig
from sim2d.world import World
from xfuzzy.explain.attribution import METHODS, explain_methods, parse_methods
from xfuzzy.explain.groundtruth import (
    KINDS,
    METRICS,
    SECTORS,
    baseline_scores,
    frame_masks,
    pooled,
    sector_scores,
    summarise,
)
from xfuzzy.explain.maps import SaliencyMaps
from xfuzzy.explain.sanity import FLAG_CORRELATION, randomisation_test
from xfuzzy.vision.models import DistanceCNN

#: Frames of the report's ground-truth table (``xfuzzy explain --truth-frames``).
TRUTH_FRAMES: int = 20
#: Of those, frames of the randomisation test (it recomputes every map once per layer step).
RANDOMISATION_FRAMES: int = 3
#: Frames (each with one of its masked sectors) in the figure of maps under mask outlines.
FIGURE_FRAMES: int = 3


def _subset(maps: SaliencyMaps, index: np.ndarray) -> SaliencyMaps:
    return dataclasses.replace(maps, maps=maps.maps[index], offset=maps.offset[index])


def _summaries(scores: Mapping[str, Mapping[str, np.ndarray]]) -> dict[str, dict[str, float | int]]:
    """Pooled mean, standard deviation and count of every metric over (frame, masked sector) pairs."""
    return {met: summarise(pooled(scores, met)).to_dict() for met in METRICS}


def spread_indices(n: int, k: int) -> np.ndarray:
    """``min(k, n)`` indices spread evenly over ``range(n)``.

    >>> spread_indices(10, 3).tolist(), spread_indices(2, 5).tolist()
    ([0, 4, 9], [0, 1])
    """
    k = min(k, n)
    return np.unique(np.linspace(0, n - 1, k).round().astype(int)) if k > 0 else np.zeros(0, dtype=int)


def figure_picks(has_mask: np.ndarray, count: int) -> list[tuple[int, int]]:
    """(frame, sector) pairs for the figure: frames spread over the run, each with a masked sector
    (cycling S1..S4 where the frame allows)."""
    frames = np.flatnonzero(has_mask.any(axis=1))
    picks: list[tuple[int, int]] = []
    for i in frames[spread_indices(len(frames), count)]:
        ks = np.flatnonzero(has_mask[i])
        want = len(picks) % has_mask.shape[1]
        picks.append((int(i), int(ks[np.argmin((ks - want) % has_mask.shape[1])])))
    return picks


def _rows(
    name: str,
    maps: Mapping[str, Mapping[str, SaliencyMaps]],
    masks: Mapping[str, np.ndarray],
    rand: Mapping[str, Any],
    random_mass: float,
) -> list[dict[str, Any]]:
    """One row per method and head of one CNN: its scores against the masks and its randomisation curve."""
    rows = []
    for m, heads in maps.items():
        for head, sm in heads.items():
            scores = {kind: _summaries(sector_scores(sm, masks[kind], masks["has_mask"])) for kind in KINDS}
            mass = scores["face"]["mass"]["mean"]
            rows.append(
                {
                    "cnn": name,
                    "method": m,
                    "title": METHODS[m].title,
                    "signed": METHODS[m].signed,
                    "head": head,
                    "scores": scores,
                    "mass_ratio": mass / random_mass if random_mass > 0 else float("nan"),
                    "randomisation": rand.get(m, {}).get(head),
                }
            )
    return rows


def _figure(
    name: str,
    maps: Mapping[str, Mapping[str, SaliencyMaps]],
    masks: Mapping[str, np.ndarray],
    images: np.ndarray,
    picks: Sequence[tuple[int, int]],
) -> dict[str, Any]:
    """The figure data of one CNN: the picked frames, their sector's masks and every map's relevance."""
    columns = []
    for m, heads in maps.items():
        for head, sm in heads.items():
            rel = np.stack([np.abs(sm.attributions[i, sm.output_index(SECTORS[k])]) for i, k in picks])
            columns.append((m, head, rel))
    return {
        "cnn": name,
        "picks": [(i, SECTORS[k]) for i, k in picks],
        "images": images[[i for i, _ in picks]],
        "face": np.stack([masks["face"][i, k] for i, k in picks]),
        "foot": np.stack([masks["foot"][i, k] for i, k in picks]),
        "columns": columns,
    }


# long: the signature and the docstring give each of its 10 parameters a line (33 lines); the body is 39
def truth_data(
    nets: Mapping[str, DistanceCNN],
    images: np.ndarray,
    poses: np.ndarray,
    world: World,
    camera: CameraConfig,
    sky: np.ndarray,
    methods: str | Iterable[str],
    *,
    seed: int = 0,
    randomisation_frames: int = RANDOMISATION_FRAMES,
    figure_frames: int = FIGURE_FRAMES,
) -> dict[str, Any]:
    """Ground-truth localisation and randomisation test of every chosen method, head and CNN.

    Args:
        nets: the CNNs by name (each is left as it is).
        images: (N, H, W, 3) uint8 frames rendered at ``poses`` (N, 3) in ``world`` by ``camera``.
        sky: (H,) rows excluded from every map.
        methods: names of :data:`xfuzzy.explain.attribution.METHODS`.
        randomisation_frames: frames of the randomisation test (spread over the N; 0 skips it).
        figure_frames: frames of the figure data.

    Returns a dict: ``frames``, ``world``, ``in_view`` (in-range sectors whose hits are in view),
    ``sectors_with_mask``, ``mask_share`` (the face mask's mean share of the pixels, the uniform map's
    score), ``baselines`` (``{"random"|"uniform": {kind: {metric: summary}}}``), ``rows`` (one per CNN,
    method and head: ``cnn``, ``method``, ``title``, ``signed``, ``head``, ``scores`` ``{kind: {metric:
    summary}}``, ``mass_ratio`` (face mass over the random map's), ``randomisation`` (``steps``,
    ``mean``, ``std``, ``final``, ``flagged``; None when skipped)), ``randomisation_frames``,
    ``flag_threshold`` and ``figures`` (one per CNN: ``cnn``, ``picks`` (frame, sector name),
    ``images``, ``face``, ``foot`` (F, H, W), ``columns`` (list of (method, head, (F, H, W) relevance,
    NaN on the sky rows))). A summary is ``{"mean", "std", "n"}`` over (frame, masked sector) pairs.
    """
    chosen = parse_methods(methods)
    poses = np.atleast_2d(np.asarray(poses, dtype=float))
    sky = np.asarray(sky, dtype=bool)
    masks = frame_masks([world], poses, camera)
    has = masks["has_mask"]
    baselines: dict[str, dict[str, Any]] = {"random": {}, "uniform": {}}
    for kind in KINDS:
        for b, sc in baseline_scores(masks[kind], has, sky, seed=seed).items():
            baselines[b][kind] = _summaries(sc)
    random_mass = baselines["random"]["face"]["mass"]["mean"]
    rand_index = spread_indices(len(images), randomisation_frames)
    picks = figure_picks(has, figure_frames)
    rows: list[dict[str, Any]] = []
    figures: list[dict[str, Any]] = []
    steps: list[str] = []
    for name, net in nets.items():
        maps = explain_methods(net, images, chosen, sky_rows=sky, seed=seed)
        rand: dict[str, Any] = {}
        if len(rand_index):
            reference = {m: {h: _subset(v, rand_index) for h, v in heads.items()} for m, heads in maps.items()}
            rr = randomisation_test(net, images[rand_index], chosen, sky_rows=sky, seed=seed, reference=reference)
            steps = list(rr.steps)
            rand = rr.to_dict()["methods"]
        rows += _rows(name, maps, masks, rand, random_mass)
        if picks:
            figures.append(_figure(name, maps, masks, images, picks))
    return {
        "frames": len(images),
        "world": world.name,
        "in_view": int(masks["in_view"].sum()),
        "sectors_with_mask": int(has.sum()),
        "mask_share": baselines["uniform"]["face"]["mass"]["mean"],
        "baselines": baselines,
        "rows": rows,
        "steps": steps,
        "randomisation_frames": len(rand_index),
        "flag_threshold": FLAG_CORRELATION,
        "figures": figures,
    }


def flagged(data: Mapping[str, Any]) -> list[tuple[str, str, str]]:
    """(cnn, method, head) of the rows whose maps keep a rank correlation above the threshold with a
    fully randomised network."""
    return [
        (r["cnn"], r["method"], r["head"]) for r in data["rows"] if r["randomisation"] and r["randomisation"]["flagged"]
    ]


__all__: Sequence[str] = (
    "FIGURE_FRAMES",
    "RANDOMISATION_FRAMES",
    "TRUTH_FRAMES",
    "figure_picks",
    "flagged",
    "spread_indices",
    "truth_data",
)
