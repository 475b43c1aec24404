"""A second data-aggregation round driven by a run's multi-task hybrid, its rules kept.

    python experiments/hybrid_aggregation_round.py RUN --seed S --out OUT

RUN is a finished demo run made with ``--seed S`` (``xfuzzy demo --seed S --out RUN``; docs/experiments.md
used a ``--full`` run and a 96-pixel one); OUT receives the new data set and CNN.

Collects 4k frames in both training worlds with the hybrid driving 60% of the episodes (the rest
scripted, half in random looks), fine-tunes the run's multi-task CNN 2 epochs on the scripted +
baseline-aggregated + hybrid-aggregated frames, then evaluates the hybrid's unchanged rules with the
new CNN from the same starts as the run's own evaluation (file + 4 held-out). Prints, per world,
survival and the on-policy in/out agreement S1..S4 before (the run's metrics.json) and after.

``--replay`` measures the CNN instead of the loop: the hybrid drives with its own CNN from the same
starts, and the new CNN reads frames rendered again at every 4th step of those trajectories
(:func:`xfuzzy.control.evaluate.replay_on_policy`, the hybrid's own CNN beside it on the same steps).
So both CNNs are scored on the frames of the controller they would serve, rules and trajectories
unchanged; ``--worlds`` picks the worlds (default: the unseen ones, which neither collection visits).

    python experiments/hybrid_aggregation_round.py RUN --seed S --replay --out OUT
"""

from __future__ import annotations

import argparse
import json
import tempfile
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from sim2d import SimConfig, load_world
from xfuzzy.bundle import load_bundle
from xfuzzy.control.evaluate import HELD_OUT_SEED_OFFSET, EvalConfig, evaluate
from xfuzzy.control.on_policy import replay_on_policy
from xfuzzy.control.rollout import RolloutConfig
from xfuzzy.pipeline import AGGREGATE_SEED_OFFSET, TRAIN_WORLDS, UNSEEN
from xfuzzy.vision.aggregate import merge_datasets
from xfuzzy.vision.dataset import collect_dataset
from xfuzzy.vision.driving import CollectSettings, ControllerDriver
from xfuzzy.vision.inference import DistanceEstimator
from xfuzzy.vision.train import train_cnn


def evaluation_config(hyb: Any, seed: int) -> EvalConfig:
    """The run's own evaluation (2000 steps, file + 4 held-out starts), rendered with its CNN's camera
    (a 96-pixel CNN needs 96-pixel frames)."""
    return EvalConfig(
        max_steps=2000,
        held_out=4,
        held_out_seed=seed + HELD_OUT_SEED_OFFSET,
        rollout=RolloutConfig(sim=SimConfig(camera=hyb.cnn.camera)),
    )


def print_replay(hyb: Any, seed: int, estimators: dict[str, Any], worlds: Sequence[str]) -> None:
    """The hybrid drives with its own CNN in each world; ``estimators`` read the frames of every 4th step
    again (:func:`replay_on_policy`). Prints agreement S1..S4 and off the edges, its own CNN first."""
    cfg = evaluation_config(hyb, seed)
    for wname in worlds:
        w = load_world(wname)
        _, roll = evaluate(hyb.fnn, w, hyb.source(DistanceEstimator(hyb.cnn)), cfg)
        replay = replay_on_policy(estimators, w, hyb.cnn.camera, roll)
        for label in ("recorded", *estimators):
            m = replay[label]
            agree = " / ".join(f"{a:.3f}" for a in m["agreement"])
            off = " / ".join("-" if a is None else f"{a:.3f}" for a in m["agreement_off_edge"])
            print(f"{wname} {label} ({m['steps']} steps): agreement {agree}; off the edges {off}")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("run", type=Path)
    ap.add_argument("--seed", type=int, required=True, help="the run's seed (its held-out starts)")
    ap.add_argument("--out", type=Path, required=True)
    ap.add_argument("--frames", type=int, default=4000, help="frames of the hybrid-driven collection")
    ap.add_argument("--epochs", type=int, default=2, help="fine-tuning epochs")
    ap.add_argument("--replay", action="store_true", help="score the new CNN on the old CNN's trajectories")
    ap.add_argument("--worlds", nargs="+", help="worlds of the evaluation (default: all; with --replay the unseen)")
    args = ap.parse_args()
    run, seed = args.run, args.seed
    hyb = load_bundle(run / "hybrid_multitask" / "bundle", kind="hybrid")
    driver = ControllerDriver(
        hyb.fnn, hyb.source(DistanceEstimator(hyb.cnn)), "multi-task hybrid", camera=hyb.cnn.camera
    )
    settings = CollectSettings(appearance=0.5).with_controller_share(0.6)
    worlds = [load_world(w) for w in TRAIN_WORLDS]
    agg = args.out / "dataset_hybrid"
    collect_dataset(
        worlds,
        args.frames,
        agg,
        seed=seed + 2 * AGGREGATE_SEED_OFFSET,
        settings=settings,
        camera=hyb.cnn.camera,  # the run's data sets' camera (merged below)
        drivers=[driver],
        overwrite=True,
    )
    with tempfile.TemporaryDirectory() as tmp:
        merged = Path(tmp) / "all"
        merge_datasets([run / "dataset", run / "dataset_aggregated", agg], merged)
        tuned = train_cnn(
            merged,
            "multitask",
            args.out / "cnn_round2",
            seed=seed,
            epochs=args.epochs,
            lr=1e-3,
            color_augment=True,
            progress=False,
            init=hyb.cnn,
        )
    print("test split after:", {k: round(v, 3) for k, v in tuned.metrics["test"]["label_accuracy"].items()})
    if args.replay:
        print_replay(hyb, seed, {"round 2": DistanceEstimator(tuned.model)}, args.worlds or UNSEEN)
        return
    cfg = evaluation_config(hyb, seed)
    for wname in args.worlds or (*TRAIN_WORLDS, *UNSEEN):
        before = json.loads((run / "eval" / "hybrid_FNN_multitask" / wname / "metrics.json").read_text())
        after, _ = evaluate(hyb.fnn, load_world(wname), hyb.source(DistanceEstimator(tuned.model)), cfg)
        for label, m in (("before", before), ("after", after)):
            agree = " / ".join(f"{a:.3f}" for a in m["on_policy"]["agreement"])
            print(f"{wname} {label}: survived {m['survived']}/{m['starts']}, agreement {agree}")


if __name__ == "__main__":
    main()
