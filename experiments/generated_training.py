"""The lidar baseline trained on the shipped worlds, on shipped + generated worlds, or on generated alone.

    python experiments/generated_training.py --out DIR [--seeds 0 1] [--generated 4] [--variants shipped mixed]

Trains the default preset's lidar FNN (its budget, starts and verification per world) on each
variant's worlds, then drives it in the 20 generated evaluation worlds
(:mod:`xfuzzy.control.generated`, seeds 900000-900019, never trained on) and in the shipped unseen
worlds from the world file's and 4 held-out starts. Prints one line per variant and seed and writes
``DIR/<variant>_seed<k>/`` (the training run) and ``DIR/results.json``.

Variants: ``shipped`` (train, train_cross: the default's), ``mixed`` (those and ``--generated`` worlds
of :func:`xfuzzy.control.generated.training_world_names`), ``generated`` (those generated worlds alone).
Every world gives the preset's starts, so a variant with more worlds spends more episodes: the time
is printed beside the figures. What it can show: whether training on generated worlds helps the
baseline in generated worlds it never saw, over a few seeds. What it cannot: the hybrid (its CNN
data come from the same worlds; the demo measures that).
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

from sim2d import load_world
from xfuzzy.bundle import load_bundle
from xfuzzy.control.evaluate import HELD_OUT_SEED_OFFSET, EvalConfig, evaluate
from xfuzzy.control.generated import evaluate_generated, evaluation_worlds, training_world_names
from xfuzzy.control.rollout import LidarInput
from xfuzzy.control.train import train_fnn
from xfuzzy.pipeline import PRESETS, TRAIN_WORLDS, UNSEEN


def worlds_of(variant: str, seed: int, generated: int) -> list[str]:
    """The training worlds' names of a variant."""
    drawn = training_world_names(generated, seed)
    return {"shipped": list(TRAIN_WORLDS), "mixed": [*TRAIN_WORLDS, *drawn], "generated": drawn}[variant]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--out", type=Path, required=True)
    ap.add_argument("--seeds", type=int, nargs="+", default=[0, 1])
    ap.add_argument("--generated", type=int, default=4, help="generated training worlds (mixed, generated)")
    ap.add_argument("--variants", nargs="+", default=["shipped", "mixed", "generated"])
    args = ap.parse_args()
    stage = PRESETS["default"].baseline
    held = evaluation_worlds()
    results_path = args.out / "results.json"
    results = json.loads(results_path.read_text()) if results_path.exists() else {}
    for seed in args.seeds:
        for variant in args.variants:
            key = f"{variant}_seed{seed}"
            if key in results:
                print(key, "(kept)", json.dumps(results[key]))
                continue
            names = worlds_of(variant, seed, args.generated)
            t0 = time.perf_counter()
            summary = train_fnn([load_world(w) for w in names], args.out / key, config=stage.config(seed), seed=seed)
            seconds = time.perf_counter() - t0
            tsk = load_bundle(args.out / key / "bundle", kind="tsk")
            cfg = EvalConfig(max_steps=2000, held_out=4, held_out_seed=seed + HELD_OUT_SEED_OFFSET)
            gen = evaluate_generated(tsk, LidarInput(), cfg, held)
            unseen = {}
            for name in UNSEEN:
                s, _ = evaluate(tsk, load_world(name), LidarInput(), cfg)
                unseen[name] = f"{s['survived']}/{s['starts']} followed {s['followed']}"
            row = {
                "worlds": names,
                "train_s": round(seconds, 1),
                "generations": summary["generations"]["used"],
                "status": summary["generations"]["status"],
                "generated_survived": f"{gen['survived']}/{gen['starts']}",
                "generated_followed": gen["followed"],
                "block_coverage": round(gen["block_coverage"], 3),
                "worst_world": gen["worst_world"],
                "unseen": unseen,
            }
            results[key] = row
            args.out.mkdir(parents=True, exist_ok=True)
            results_path.write_text(json.dumps(results, indent=1))
            print(key, json.dumps(row), flush=True)


if __name__ == "__main__":
    main()
