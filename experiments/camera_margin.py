"""A CNN trained with another camera aim or field of view, against a control, on a hybrid's own steps.

    python experiments/camera_margin.py RUN --control CNN --fov 100 --out OUT

RUN is a finished demo run (``xfuzzy demo --out RUN``; docs/experiments.md used the 96-pixel runs of its
section, made with the flags given there); CNN a multi-task CNN bundle trained with RUN's camera on a
data set of its own and no aggregation (``xfuzzy collect --out DATA`` and ``xfuzzy train-cnn DATA --out
CNN`` with RUN's camera flags); OUT receives the new data set and CNN.

Collects a scripted data set in the training worlds with the control CNN's camera but ``--fov`` /
``--yaw`` (the same frames, seed, appearance share and size as the control's data set: ``--images``),
trains a multi-task CNN on it the way the control was trained (``--epochs``, lr 1e-3, colour
augmentation), then lets the run's multi-task hybrid drive with its own CNN from its evaluation's
starts (file + 4 held out) in each world. Every 4th step is rendered again with each camera and read
by the control and by the new CNN; both are compared with the lidar at the same pose. Printed per
world and CNN: the in/out agreement S1..S4, the agreement off the sector edges, and where the misses of
S3 and S4 lie: at the sector's left edge (its larger bearing: S3's 40 degrees, S4's 20), at its right
edge (S3's 20 degrees, S4's straight ahead, where a 90-degree frame aimed 45 degrees left ends), each
moved alone (:func:`xfuzzy.control.evaluate.edge_sides`), or off the edges
(:func:`xfuzzy.control.evaluate.replay_on_policy` renders each CNN's own camera at the same poses).

What it can show: whether a frame that ends at a sector's edge costs the CNN that edge, on the steps
of the controller the CNN serves. What it cannot: the rules were trained with the run's CNN, so a
hybrid trained with the new camera drives elsewhere (run the pipeline with ``xfuzzy demo
--camera-fov``); one training seed per camera, and the control must have been trained on the same
recipe (its own data set, no aggregation) for the comparison to be about the camera.
"""

from __future__ import annotations

import argparse
import time
from dataclasses import replace
from pathlib import Path

from hybrid_aggregation_round import evaluation_config  # the script's folder is on the path

from sim2d import load_world
from sim2d.config import LidarConfig
from xfuzzy.bundle import load_bundle
from xfuzzy.control.evaluate import evaluate
from xfuzzy.control.on_policy import replay_on_policy
from xfuzzy.pipeline import TRAIN_WORLDS, UNSEEN
from xfuzzy.vision.dataset import collect_dataset
from xfuzzy.vision.driving import CollectSettings
from xfuzzy.vision.inference import DistanceEstimator
from xfuzzy.vision.train import train_cnn


def misses_by_side(m: dict) -> str:
    """Where S3's and S4's disagreements lie (counts): at the left edge, at the right edge (each moved
    alone), and off the edges (both moved together: the steps ``agreement_off_edge`` counts)."""
    lidar, parts = LidarConfig(), []
    for j in (2, 3):
        n = m["disagreements"][j]
        left, right = (round((m["side_disagreements"][s][j] or 0.0) * n) for s in ("left", "right"))
        both = round((m["edge_disagreements"][j] or 0.0) * n)
        lo, hi = lidar.sector_edges[j], lidar.sector_edges[j + 1]
        parts.append(f"S{j + 1} misses {n}: at beam {lo} {left}, at beam {hi} {right}, off the edges {n - both}")
    return "; ".join(parts)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("run", type=Path, help="a demo run (its multi-task hybrid drives)")
    ap.add_argument("--control", type=Path, required=True, help="a CNN bundle trained with the run's camera")
    ap.add_argument("--fov", type=float, help="field of view of the new camera, degrees (default: the control's)")
    ap.add_argument("--yaw", type=float, help="aim of the new camera, degrees left (default: the control's)")
    ap.add_argument("--images", type=int, default=36000)
    ap.add_argument("--epochs", type=int, default=8)
    ap.add_argument("--seed", type=int, default=0, help="the run's seed (its held-out starts) and the data's")
    ap.add_argument("--out", type=Path, required=True)
    ap.add_argument("--worlds", nargs="+", default=[*UNSEEN, *TRAIN_WORLDS])
    args = ap.parse_args()
    hyb = load_bundle(args.run / "hybrid_multitask" / "bundle", kind="hybrid")
    control = DistanceEstimator(args.control)
    old = control.model.camera
    assert old is not None
    cam = replace(old, fov_deg=args.fov or old.fov_deg, yaw_deg=old.yaw_deg if args.yaw is None else args.yaw)
    right, left = cam.view_deg
    print(f"camera: {cam.fov_deg:g} degrees aimed {cam.yaw_deg:g} left; the frame sees {right:g} to {left:g} left")
    t = time.perf_counter()
    if not (args.out / "cnn" / "model.json").exists():
        collect_dataset(
            list(TRAIN_WORLDS),
            args.images,
            args.out / "dataset",
            seed=args.seed,
            settings=CollectSettings(appearance=0.5),
            camera=cam,
            overwrite=True,
        )
        res = train_cnn(
            args.out / "dataset", "multitask", args.out / "cnn", seed=args.seed, epochs=args.epochs, lr=1e-3,
            color_augment=True, progress=False,
        )  # fmt: skip
        print(f"trained in {time.perf_counter() - t:.0f} s; test split", res.metrics["test"]["label_accuracy"])
    new = DistanceEstimator(args.out / "cnn")
    cfg = evaluation_config(hyb, args.seed)
    label = f"fov {cam.fov_deg:g} yaw {cam.yaw_deg:g}"
    for wname in args.worlds:
        w = load_world(wname)
        _, roll = evaluate(hyb.fnn, w, hyb.source(DistanceEstimator(hyb.cnn)), cfg)
        replay = replay_on_policy({"control": control, label: new}, w, old, roll, cameras={label: cam})
        for name in ("control", label):
            m = replay[name]
            agree = " / ".join(f"{a:.3f}" for a in m["agreement"])
            off = " / ".join("-" if a is None else f"{a:.3f}" for a in m["agreement_off_edge"])
            print(f"{wname} {name} ({m['steps']} steps): agreement {agree}; off the edges {off}")
            print(f"    {misses_by_side(m)}", flush=True)


if __name__ == "__main__":
    main()
