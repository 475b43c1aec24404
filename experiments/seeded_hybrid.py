"""The default's hybrid training on a finished run's CNN and baseline, seeded or from scratch.

    python experiments/seeded_hybrid.py RUN --out DIR [--scratch] [--generations 12 --max-generations 24]

Trains the hybrid FNN of the default preset (its budget, starts and verification) with RUN's
multi-task CNN in the loop, its swarm started from RUN's lidar baseline (or from scratch), then drives
it in every shipped world from the world file's and 4 held-out starts, and prints survival,
following and the rule figures per world. The study behind the default's ``hybrid_from_baseline``
(docs/experiments.md, "The hybrid seeded with the baseline's rules"). One seed per call: what it
shows is how one seed's CNN and baseline fare, not the spread (the seeds table gives that).
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import time
from pathlib import Path

from sim2d import SimConfig, load_world
from xfuzzy.bundle import load_bundle
from xfuzzy.control.evaluate import HELD_OUT_SEED_OFFSET, EvalConfig, evaluate
from xfuzzy.control.hybrid import HybridController
from xfuzzy.control.rollout import RolloutConfig
from xfuzzy.control.train import train_fnn

SHIPPED = ("train", "train_cross", "unseen_l", "unseen_hex", "unseen_hex_green")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("run", type=Path, help="a finished demo run folder (cnn_multitask/, baseline/)")
    ap.add_argument("--out", type=Path, required=True)
    ap.add_argument("--scratch", action="store_true", help="train from scratch (the paper's way)")
    ap.add_argument("--generations", type=int, default=None)
    ap.add_argument("--max-generations", type=int, default=None)
    args = ap.parse_args()
    config = json.loads((args.run / "config.json").read_text())
    seed = int(config["seed"])
    from xfuzzy.pipeline import PRESETS

    stage = PRESETS["default"].hybrid
    changes = {"generations": args.generations, "max_generations": args.max_generations}
    stage = dataclasses.replace(stage, **{k: v for k, v in changes.items() if v is not None})
    baseline = load_bundle(args.run / "baseline" / "bundle", kind="tsk")
    net = load_bundle(args.run / "cnn_multitask")
    probe = HybridController(cnn=net, fnn=baseline, camera=net.camera)

    def package(tsk: object) -> HybridController:
        return HybridController(cnn=net, fnn=tsk, camera=net.camera, selection="see training.json")

    t0 = time.perf_counter()
    summary = train_fnn(
        [load_world(w) for w in config["worlds"]],
        args.out,
        config=stage.config(seed, net.camera),
        source=probe.source(),
        seed=seed,
        initial=None if args.scratch else baseline,
        metadata=None if args.scratch else {"initialised_from": "baseline/bundle (the lidar FNN)"},
        package=package,
    )
    print(f"trained in {time.perf_counter() - t0:.0f} s: {json.dumps(summary['generations'])}")
    hybrid = load_bundle(args.out / "bundle", kind="hybrid")
    print(f"rules identical to the baseline's: {hybrid.fnn == baseline}")
    cfg = EvalConfig(
        max_steps=2000,
        held_out=4,
        held_out_seed=seed + HELD_OUT_SEED_OFFSET,
        rollout=RolloutConfig(sim=SimConfig(camera=net.camera)),
    )
    for name in SHIPPED:
        s, _ = evaluate(hybrid.fnn, load_world(name), hybrid.source(), cfg)
        i = s["interpretability"]
        print(
            f"{name}: survived {s['survived']}/{s['starts']}, followed {s['followed']}, "
            f"contour coverage {s['mean']['contour_coverage']:.2f}, coverage(0.1) {i['coverage']['0.1']:.2f}, "
            f"coverage(0.5) {i['coverage']['0.5']:.2f}, rules owning {i['rules_owning']}, "
            f"swings {i['swing_rate_max']:.1%}, mean |change| {i['mean_abs_change_max']:.3f} rad/s"
        )


if __name__ == "__main__":
    main()
