"""Which saliency method finds the evidence? Every method's maps checked against the renderer's ground truth.

For a trained multi-task CNN and test frames of the training world and of an unseen world, this
script computes every method's maps (:mod:`xfuzzy.explain.attribution`), the evidence masks of each
in-range sector (:mod:`sim2d.evidence`: the wall face and the foot band that the sector's beams hit),
the localisation metrics (:mod:`xfuzzy.explain.groundtruth`: relevance mass accuracy, relevance rank
accuracy, pointing game, beside a random and a uniform map) and the model-parameter randomisation
test (:mod:`xfuzzy.explain.sanity`). It trains nothing.

Frames: ``--frames`` test-split frames of the run's data set (``RUN/dataset``) for the training
world, or, with ``--collect`` or when the data set cannot be read, that many frames driven afresh
(``xfuzzy.vision.dataset.collect_dataset``, a seed the run did not use); the unseen world's frames are
always driven afresh.

Writes into ``--out``: ``saliency_groundtruth.json`` (every number, per sector too), ``table.md``
(method x metric, mean +- standard deviation over (frame, in-range sector) pairs),
``maps_regression.png`` and ``maps_classification.png`` (frames with the mask outlines over each
method's map) and ``randomisation.png`` (the Spearman curve per method and head).

    python experiments/saliency_groundtruth.py --run RUN --out RUN/saliency_gt

RUN is a finished demo run (``xfuzzy demo --out RUN``; the default, ``runs/demo``, is ``make demo``'s).
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
import os
import sys
import tempfile
import time
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np
import torch

from reports.figures import evidence_figure, randomisation_figure
from reports.vision import _cell as cell
from sim2d.camera import Camera
from sim2d.config import CameraConfig
from sim2d.world import load_world
from xfuzzy.bundle import load_bundle, load_tensors
from xfuzzy.explain.attribution import METHODS, explain_methods, parse_methods
from xfuzzy.explain.groundtruth import (
    DIAGNOSTIC_KINDS,
    KINDS,
    METRICS,
    baseline_scores,
    frame_masks,
    sector_scores,
    summarise,
)
from xfuzzy.explain.jsonable import jsonable
from xfuzzy.explain.maps import SaliencyMaps
from xfuzzy.explain.saliency import sky_rows_from_camera
from xfuzzy.explain.sanity import FLAG_CORRELATION, randomisation_test
from xfuzzy.explain.trust import _figure, _subset, _summaries, figure_picks
from xfuzzy.vision.models import DistanceCNN

# reports.vision._cell, reports.figures' two figures and xfuzzy.explain.trust's helpers (some private there) are
# the report's own: this script had copies of them.
Scores = dict[str, dict[str, np.ndarray]]  # sector -> metric -> (N,)
#: Methods that draw noise per call (seeded): their maps depend on which frames share a call.
NOISY = ("smoothgrad", "gradientshap")


@dataclasses.dataclass
class Frames:
    """Frames of one world: images (N, H, W, 3), poses (N, 3), the world's name, the camera, where from."""

    world: str
    images: np.ndarray
    poses: np.ndarray
    camera: CameraConfig
    source: str


def read_test_frames(folder: Path, n: int, seed: int) -> Frames:
    """``n`` test-split frames (seeded choice) of a data set folder (format 1 or 2; frames of its first world)."""
    manifest = json.loads((folder / "manifest.json").read_text(encoding="utf-8"))
    arrays = load_tensors(folder / "data.safetensors")
    camera = CameraConfig(**{k: v for k, v in manifest["camera"].items() if k != "recorded"})
    if manifest.get("worlds"):
        first = manifest["worlds"][0]
        world = first["name"] if isinstance(first, Mapping) else str(first)
        ok = arrays["world_index"] == 0
    else:
        world = manifest["world"]["name"]
        ok = np.ones(len(arrays["poses"]), dtype=bool)
    test = np.flatnonzero((arrays["split"] == manifest["splits"].index("test")) & ok)
    pick = np.sort(np.random.default_rng(seed).choice(test, size=min(n, len(test)), replace=False))
    return Frames(world, arrays["images"][pick], arrays["poses"][pick], camera, f"{folder} (test split)")


def drive_frames(world: str, n: int, seed: int, camera: CameraConfig) -> Frames:
    """``n`` frames driven afresh in ``world`` (many short episodes, so the frames are varied)."""
    from xfuzzy.vision import CollectSettings
    from xfuzzy.vision.dataset import collect_dataset

    robots = 50
    settings = CollectSettings(robots=robots, episode_steps=40, record_every=10)
    with tempfile.TemporaryDirectory() as tmp:
        collect_dataset(world, max(n, 30), tmp, seed=seed, settings=settings, camera=camera)
        arrays = load_tensors(Path(tmp) / "data.safetensors")
    return Frames(world, arrays["images"][:n], arrays["poses"][:n], camera, f"collected, seed {seed}")


def concat(parts: Sequence[SaliencyMaps]) -> SaliencyMaps:
    return dataclasses.replace(
        parts[0],
        maps=np.concatenate([p.maps for p in parts]),
        offset=np.concatenate([p.offset for p in parts]),
    )


def all_maps(
    net: DistanceCNN,
    frames: Frames,
    methods: Sequence[str],
    sky: np.ndarray,
    batch: int,
    seed: int,
    *,
    fast: bool = True,
    quiet: bool = False,
) -> tuple[dict[str, dict[str, SaliencyMaps]], dict[str, float]]:
    """Every method's maps of the frames, in batches of ``batch`` frames; seconds per method.

    ``fast=False`` is the path before the speed-up: the network as stored (not channels-last) and every
    Integrated Gradients step of a batch in one pass.
    """
    out: dict[str, dict[str, SaliencyMaps]] = {}
    seconds: dict[str, float] = {}
    options: dict[str, Any] = {} if fast else {"channels_last": False, "ig_batch": 10**9}
    for m in methods:
        t0, c0 = time.perf_counter(), time.process_time()
        parts = [
            explain_methods(net, frames.images[s : s + batch], [m], sky_rows=sky, seed=seed, **options)[m]
            for s in range(0, len(frames.images), batch)
        ]
        seconds[m] = time.perf_counter() - t0
        seconds[f"{m} (cpu)"] = time.process_time() - c0  # this process's CPU time: the load's share left out
        out[m] = {h: concat([p[h] for p in parts]) for h in parts[0]}
        if not quiet:
            print(
                f"  {m:13s} {seconds[m]:7.1f} s (cpu {seconds[f'{m} (cpu)']:6.1f} s) for {len(frames.images)} frames",
                flush=True,
            )
    return out, seconds


def speed_check(
    net: DistanceCNN, frames: Frames, methods: Sequence[str], batch: int, seed: int, n: int
) -> dict[str, Any]:
    """Before/after timing in this process on ``n`` frames: the old path (as stored, IG steps in one pass,
    25 frames a call) against the current one, per method, and the largest map difference between them
    (relative to the map's largest magnitude)."""
    sub = dataclasses.replace(frames, images=frames.images[:n], poses=frames.poses[:n])
    sky = sky_rows_from_camera(Camera(load_world(frames.world), frames.camera))
    before, t_before = all_maps(net, sub, methods, sky, 25, seed, fast=False, quiet=True)
    after, t_after = all_maps(net, sub, methods, sky, batch, seed, quiet=True)
    rows: dict[str, dict[str, Any]] = {}
    for m in methods:
        diff: float | None = None  # SmoothGrad and GradientShap: other frames per call draw other noise
        if m not in NOISY:
            diff = 0.0
            for h in after[m]:
                a, b = np.nan_to_num(after[m][h].maps), np.nan_to_num(before[m][h].maps)
                scale = float(np.abs(b).max()) or 1.0
                diff = max(diff, float(np.abs(a - b).max()) / scale)
        cb, ca = t_before[f"{m} (cpu)"], t_after[f"{m} (cpu)"]
        rows[m] = {"before_s": t_before[m], "after_s": t_after[m], "before_cpu_s": cb, "after_cpu_s": ca}
        rows[m] |= {"ratio": t_before[m] / t_after[m], "cpu_ratio": cb / ca, "diff": diff}
        print(
            f"  {m:13s} before {t_before[m]:6.1f} s (cpu {cb:6.1f})  after {t_after[m]:6.1f} s (cpu {ca:6.1f})  "
            f"x{rows[m]['ratio']:.2f} (cpu x{cb / ca:.2f})  max map difference "
            + ("- (other noise draws)" if diff is None else f"{diff:.1e}"),
            flush=True,
        )
    total_b, total_a = (sum(v for k, v in t.items() if "(cpu)" not in k) for t in (t_before, t_after))
    cpu_b, cpu_a = (sum(v for k, v in t.items() if "(cpu)" in k) for t in (t_before, t_after))
    print(
        f"  all          before {total_b:6.1f} s (cpu {cpu_b:6.1f})  after {total_a:6.1f} s (cpu {cpu_a:6.1f})  "
        f"x{total_b / total_a:.2f} (cpu x{cpu_b / cpu_a:.2f})",
        flush=True,
    )
    return {
        "frames": len(sub.images),
        "methods": rows,
        "before_s": total_b,
        "after_s": total_a,
        "before_cpu_s": cpu_b,
        "after_cpu_s": cpu_a,
    }


def ig_convergence(net: DistanceCNN, frames: Frames, n: int, steps: Sequence[int] = (16, 32, 64)) -> dict[str, Any]:
    """Integrated Gradients' completeness gap |sum of attributions - (f(x) - f(black))| relative to
    |f(x) - f(black)|, per head over ``n`` frames and the four sectors (Captum's convergence delta)."""
    from captum.attr import IntegratedGradients

    from xfuzzy.explain.attribution import IG_BATCH, channels_last_copy, channels_last_images, model_heads
    from xfuzzy.explain.maps import smoothgrad_forward

    fast = channels_last_copy(net)
    x = channels_last_images(frames.images[:n], fast).requires_grad_(True)
    out: dict[str, Any] = {}
    for head in model_heads(net):
        forward = smoothgrad_forward(fast, head)
        with torch.no_grad():
            change = (forward(x) - forward(torch.zeros_like(x))).abs()  # (n, 4)
        ig = IntegratedGradients(forward)
        for k in steps:
            gaps = []
            for t in range(change.shape[1]):
                _, delta = ig.attribute(
                    x, baselines=0.0, target=t, n_steps=k, internal_batch_size=max(IG_BATCH, n),
                    return_convergence_delta=True,
                )  # fmt: skip
                gaps.append((delta.abs() / change[:, t].clamp_min(1e-12)).detach().numpy())
            rel = np.concatenate(gaps)
            out.setdefault(head, {})[str(k)] = {
                "median": float(np.median(rel)),
                "p95": float(np.quantile(rel, 0.95)),
                "max": float(rel.max()),
            }
            print(
                f"  IG {head:14s} n_steps {k:3d}: relative completeness gap median {np.median(rel):.2e}, "
                f"95th percentile {np.quantile(rel, 0.95):.2e}",
                flush=True,
            )
    return {"frames": n, "heads": out}


def summary_of(scores: Scores) -> dict[str, Any]:
    """Pooled (the report's :func:`xfuzzy.explain.trust._summaries`) and per-sector mean/std/n of every metric."""
    return {
        "all": _summaries(scores),
        "sectors": {s: {met: summarise(scores[s][met]).to_dict() for met in METRICS} for s in scores},
    }


def evaluate_world(
    net: DistanceCNN, frames: Frames, methods: Sequence[str], batch: int, seed: int
) -> tuple[dict[str, Any], dict[str, dict[str, SaliencyMaps]], dict[str, np.ndarray], np.ndarray]:
    world = load_world(frames.world)
    sky = sky_rows_from_camera(Camera(world, frames.camera))
    masks = frame_masks([world], frames.poses, frames.camera)
    with torch.no_grad():
        x = torch.from_numpy(np.ascontiguousarray(frames.images.transpose(0, 3, 1, 2))).float().div(255)
        _, logits = net(x)
    predicted_in = (logits > 0).numpy() if logits is not None else None
    maps, seconds = all_maps(net, frames, methods, sky, batch, seed)
    result: dict[str, Any] = {
        "world": frames.world,
        "source": frames.source,
        "frames": len(frames.images),
        "excluded_rows": int(sky.sum()),
        "in_range_sectors": int(masks["in_view"].sum()),
        "sectors_with_mask": int(masks["has_mask"].sum()),
        "mask_share_of_pixels": {
            k: float(masks[k][masks["has_mask"]][:, ~sky].mean()) if masks["has_mask"].any() else None
            for k in (*KINDS, *DIAGNOSTIC_KINDS)
        },
        "classifier_says_in_range_where_masked": (
            float(predicted_in[masks["has_mask"]].mean()) if predicted_in is not None else None
        ),
        "seconds": seconds,
        "methods": {},
        "baselines": {},
    }
    for kind in (*KINDS, *DIAGNOSTIC_KINDS):
        base = baseline_scores(masks[kind], masks["has_mask"], sky, seed=seed)
        for b, sc in base.items():
            result["baselines"].setdefault(b, {})[kind] = summary_of(sc)
        for m in methods:
            for head, sm in maps[m].items():
                sc = sector_scores(sm, masks[kind], masks["has_mask"])
                result["methods"].setdefault(m, {}).setdefault(head, {})[kind] = summary_of(sc)
    return result, maps, masks, sky


# ----------------------------------------------------------------------------------------------
# Output
# ----------------------------------------------------------------------------------------------


def markdown(report: Mapping[str, Any]) -> str:
    lines = [
        "# Saliency maps against the renderer's ground truth",
        "",
        f"Model: `{report['model']}`. Relevance = |attribution|; mean ± standard deviation over the "
        "(frame, in-range sector with a mask) pairs; chance (uniform map) = the mask's share of the pixels.",
        "",
    ]
    rand = report.get("randomisation", {}).get("methods", {})
    for w in report["worlds"]:
        lines += [
            f"## {w['world']} ({w['frames']} frames, {w['sectors_with_mask']} sector masks; {w['source']}; "
            f"all methods {sum(v for k, v in w['seconds'].items() if '(cpu)' not in k):.0f} s, CPU "
            f"{sum(v for k, v in w['seconds'].items() if '(cpu)' in k):.0f} s, load average "
            f"{w.get('load_average', [math.nan])[0]:.1f})",
            "",
            "| method | head | face mass | face rank | face pointing | foot mass | foot rank | foot pointing "
            "| mass / random | ρ random net | s |",
            "|---|---|---|---|---|---|---|---|---|---|---|",
        ]
        rnd_mass = w["baselines"]["random"]["face"]["all"]["mass"]["mean"]
        for m, heads in w["methods"].items():
            for h, kinds in heads.items():
                vals = [cell(kinds[k]["all"][met]) for k in KINDS for met in METRICS]
                ratio = kinds["face"]["all"]["mass"]["mean"] / rnd_mass if rnd_mass else math.nan
                rho = rand.get(m, {}).get(h, {}).get("final")
                flag = " ⚠" if rho is not None and rho > FLAG_CORRELATION else ""
                rho_s = "" if rho is None else f"{rho:.2f}{flag}"
                lines.append(f"| {m} | {h} | {' | '.join(vals)} | {ratio:.1f}x | {rho_s} | {w['seconds'][m]:.0f} |")
        for b in ("random", "uniform"):
            vals = [cell(w["baselines"][b][k]["all"][met]) for k in KINDS for met in METRICS]
            lines.append(f"| *{b} map* | – | {' | '.join(vals)} | {'1.0x' if b == 'random' else ''} | | |")
        regions = (*KINDS, *DIAGNOSTIC_KINDS)
        lines += [
            "",
            "Where the relevance goes (relevance mass accuracy; `top`: the band around the wall's top edge "
            "in the evidence columns, `columns`: the evidence columns' whole height; uniform = the region's "
            "share of the pixels):",
            "",
            "| method | head | " + " | ".join(regions) + " |",
            "|---|---|" + "---|" * len(regions),
        ]
        for m, heads in w["methods"].items():
            for h, kinds in heads.items():
                lines.append(f"| {m} | {h} | " + " | ".join(cell(kinds[k]["all"]["mass"]) for k in regions) + " |")
        uni = " | ".join(cell(w["baselines"]["uniform"][k]["all"]["mass"]) for k in regions)
        lines += [f"| *uniform map* | – | {uni} |", ""]
    speed = report.get("speed_check")
    if speed:
        lines += [
            f"## Speed: before and after, this process ({speed['frames']} frames, "
            f"{report['torch_threads']} torch thread(s), load average at start "
            f"{report['load_average_at_start'][0]:.1f} on {report['cpus']} CPUs)",
            "",
            "Before: the network as stored, every IG step of a call in one pass, 25 frames a call. After: "
            "channels-last copies of the network and the frames, IG in passes of 64 images, "
            f"{report.get('batch', '?')} frames a call. The same maps (largest difference relative to the map's "
            "largest magnitude), but for SmoothGrad and GradientShap, which draw their (seeded) noise per call: "
            "other frames per call, other draws. CPU: this process's CPU time (what an idle core would take).",
            "",
            "| method | before (s) | after (s) | speed-up | CPU before (s) | CPU after (s) | CPU speed-up "
            "| largest map difference |",
            "|---|---|---|---|---|---|---|---|",
        ]
        for m, v in speed["methods"].items():
            diff = "other noise draws" if v["diff"] is None else f"{v['diff']:.1e}"
            cpu = (
                f"{v['before_cpu_s']:.1f} | {v['after_cpu_s']:.1f} | {v['cpu_ratio']:.2f}x"
                if "before_cpu_s" in v
                else "| |"
            )
            lines.append(f"| {m} | {v['before_s']:.1f} | {v['after_s']:.1f} | {v['ratio']:.2f}x | {cpu} | {diff} |")
        ratio = speed["before_s"] / speed["after_s"]
        cpu_all = (
            f"{speed['before_cpu_s']:.1f} | {speed['after_cpu_s']:.1f} | "
            f"{speed['before_cpu_s'] / speed['after_cpu_s']:.2f}x"
            if "before_cpu_s" in speed
            else "| |"
        )
        lines += [f"| all | {speed['before_s']:.1f} | {speed['after_s']:.1f} | {ratio:.2f}x | {cpu_all} | |", ""]
    conv = report.get("ig_convergence")
    if conv:
        lines += [
            f"## Integrated Gradients' convergence ({conv['frames']} frames x 4 sectors)",
            "",
            "|sum of attributions - (f(x) - f(black))| / |f(x) - f(black)| (Captum's convergence delta, "
            "Gauss-Legendre points):",
            "",
            "| head | n_steps | median | 95th percentile | max |",
            "|---|---|---|---|---|",
        ]
        for h, by_steps in conv["heads"].items():
            for k, v in by_steps.items():
                lines.append(f"| {h} | {k} | {v['median']:.2e} | {v['p95']:.2e} | {v['max']:.2e} |")
        lines.append("")
    if rand:
        r = report["randomisation"]
        lines += [
            f"## Randomisation test ({r['frames']} frames of {r['world']}, cascading from the top)",
            "",
            "Mean Spearman rank correlation of |attribution| with the trained network's maps, after each "
            f"step (⚠: above {FLAG_CORRELATION} with every layer re-initialised).",
            "",
            "| method | head | " + " | ".join(r["steps"][1:]) + " |",
            "|---|---|" + "---|" * (len(r["steps"]) - 1),
        ]
        for m, heads in rand.items():
            for h, v in heads.items():
                curve = " | ".join(f"{x:.2f}" for x in v["mean"][1:])
                lines.append(f"| {m} | {h}{' ⚠' if v['flagged'] else ''} | {curve} |")
        lines.append("")
    return "\n".join(lines)


def figures(
    out: Path,
    suffix: str,
    frames: Frames,
    maps: Mapping[str, Mapping[str, SaliencyMaps]],
    masks: Mapping[str, np.ndarray],
    sky: np.ndarray,
    count: int,
) -> None:
    """``maps_{head}{suffix}.png``: ``count`` frames, each with one masked sector, under the outlines of that
    sector's evidence, one column per method: the report's figure (:func:`xfuzzy.explain.trust.figure_picks`
    spreads the frames evenly, :func:`xfuzzy.explain.trust._figure` gathers the data,
    :func:`reports.figures.evidence_figure` draws it, the sky rows hatched). The copies this script had
    drew the same figure from frames picked at random."""
    picks = figure_picks(masks["has_mask"], count)
    if not picks:
        return
    data = _figure(frames.world, maps, masks, frames.images, picks)
    for h in sorted({h for _, h, _ in data["columns"]}, key=["regression", "classification"].index):
        evidence_figure(
            data["images"],
            data["face"],
            data["foot"],
            [(m, rel) for m, head, rel in data["columns"] if head == h],
            out / f"maps_{h}{suffix}.png",
            int(sky.sum()),
            row_titles=[f"frame {i}, {k}" for i, k in data["picks"]],
            title=f"{h} head: |attribution| of the named sector; wall face solid, foot band dashed",
        )


def randomisation_png(path: Path, rand: Mapping[str, Any]) -> None:
    """The randomisation curves, one panel per head (the report's :func:`reports.figures.randomisation_figure`)."""
    panels: dict[str, dict[str, tuple[Sequence[float], Sequence[float]]]] = {}
    for h in ("regression", "classification"):
        for m, v in rand["methods"].items():
            if h in v:
                panels.setdefault(f"{h} head", {})[m] = (v[h]["mean"], v[h]["std"])
    randomisation_figure(rand["steps"], panels, FLAG_CORRELATION, path)


def main(argv: Sequence[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--run", type=Path, default=Path("runs/demo"), help="run folder (cnn_multitask/, dataset/)")
    p.add_argument("--model", type=Path, default=None, help="CNN bundle (default RUN/cnn_multitask)")
    p.add_argument("--dataset", type=Path, default=None, help="data set folder (default RUN/dataset)")
    p.add_argument("--collect", action="store_true", help="drive the training world's frames afresh too")
    p.add_argument("--unseen", default="unseen_hex", help="the unseen world ('' for none)")
    p.add_argument("--frames", type=int, default=200, help="frames per world")
    p.add_argument("--methods", default="all", help="comma-separated methods (default all)")
    p.add_argument("--randomisation-frames", type=int, default=24, help="frames of the randomisation test (0: skip)")
    p.add_argument(
        "--randomisation-from",
        type=Path,
        default=None,
        help="take the randomisation test from an earlier saliency_groundtruth.json (same model, frames, seed)",
    )
    p.add_argument("--batch", type=int, default=4, help="frames per explanation call (4: passes of 40-64 images)")
    p.add_argument(
        "--speed-frames",
        type=int,
        default=20,
        help="frames of the before/after timing of the speed-up, in this process (0: skip)",
    )
    p.add_argument("--delta-frames", type=int, default=8, help="frames of IG's convergence check (0: skip)")
    p.add_argument("--figure-frames", type=int, default=4)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--out", type=Path, required=True)
    args = p.parse_args(argv)
    methods = parse_methods(args.methods)
    model_path = args.model or args.run / "cnn_multitask"
    net = load_bundle(model_path)
    net.eval()
    camera = net.camera or CameraConfig()
    dataset = args.dataset or args.run / "dataset"
    worlds: list[Frames] = []
    if not args.collect and (dataset / "data.safetensors").is_file():
        worlds.append(read_test_frames(dataset, args.frames, args.seed))
    else:
        worlds.append(drive_frames("train", args.frames, 10_000 + args.seed, camera))
    if args.unseen:
        worlds.append(drive_frames(args.unseen, args.frames, 20_000 + args.seed, camera))
    args.out.mkdir(parents=True, exist_ok=True)
    report: dict[str, Any] = {
        "model": str(model_path),
        "methods": {m: dataclasses.asdict(METHODS[m]) for m in methods},
        "relevance": "absolute attribution",
        "torch_threads": torch.get_num_threads(),
        "load_average_at_start": list(os.getloadavg()),
        "cpus": os.cpu_count(),
        "batch": args.batch,
        "worlds": [],
    }
    if args.speed_frames > 0:
        print(f"speed check on {min(args.speed_frames, len(worlds[0].images))} frames of {worlds[0].world}:")
        report["speed_check"] = speed_check(net, worlds[0], methods, args.batch, args.seed, args.speed_frames)
    if args.delta_frames > 0 and "ig" in methods:
        print(f"Integrated Gradients' convergence on {min(args.delta_frames, len(worlds[0].images))} frames:")
        report["ig_convergence"] = ig_convergence(net, worlds[0], args.delta_frames)
    first: tuple[dict[str, dict[str, SaliencyMaps]], dict[str, np.ndarray], np.ndarray] | None = None
    for fr in worlds:
        print(f"{fr.world}: {len(fr.images)} frames ({fr.source})", flush=True)
        res, maps, masks, sky = evaluate_world(net, fr, methods, args.batch, args.seed)
        res["load_average"] = list(os.getloadavg())
        wall = sum(v for k, v in res["seconds"].items() if "(cpu)" not in k)
        cpu = sum(v for k, v in res["seconds"].items() if "(cpu)" in k)
        print(f"  all methods  {wall:7.1f} s (cpu {cpu:6.1f} s; load average {os.getloadavg()[0]:.1f})")
        report["worlds"].append(res)
        figures(args.out, "" if fr is worlds[0] else f"_{fr.world}", fr, maps, masks, sky, args.figure_frames)
        if first is None:
            first = (maps, masks, sky)
    if args.randomisation_from is not None:
        earlier = json.loads(args.randomisation_from.read_text(encoding="utf-8"))
        if earlier.get("model") != report["model"] or "randomisation" not in earlier:
            raise SystemExit(f"--randomisation-from {args.randomisation_from}: no randomisation test of this model")
        report["randomisation"] = {**earlier["randomisation"], "from": str(args.randomisation_from)}
        randomisation_png(args.out / "randomisation.png", report["randomisation"])
    elif args.randomisation_frames > 0 and first is not None:
        maps, _, sky = first
        k = min(args.randomisation_frames, len(worlds[0].images))
        print(f"randomisation test on {k} frames of {worlds[0].world}", flush=True)
        t0 = time.perf_counter()
        reference = {m: {h: _subset(v, np.arange(k)) for h, v in heads.items()} for m, heads in maps.items()}
        rr = randomisation_test(net, worlds[0].images[:k], methods, sky_rows=sky, seed=args.seed, reference=reference)
        report["randomisation"] = {
            **rr.to_dict(),
            "world": worlds[0].world,
            "frames": k,
            "seconds": time.perf_counter() - t0,
            "flagged": [list(x) for x in rr.flagged()],
        }
        randomisation_png(args.out / "randomisation.png", report["randomisation"])
    text = json.dumps(jsonable(report), indent=1, allow_nan=False)
    (args.out / "saliency_groundtruth.json").write_text(text + "\n", encoding="utf-8")
    table = markdown(report)
    (args.out / "table.md").write_text(table + "\n", encoding="utf-8")
    print(table)
    return 0


if __name__ == "__main__":
    sys.exit(main())
