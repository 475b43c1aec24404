"""Rule bases taught by DAgger from the map-aware teacher, lidar inputs, over seeds and rule counts.

    python experiments/taught_rules.py [--seeds 0 1 2] [--generated 8] [--rules 20] [--order 1] [--out FILE.json]

For each seed, :func:`xfuzzy.control.distill.distill` teaches a rule base (its defaults, with the
given rules and order) in the shipped training pair and the seed's ``--generated`` generated training
worlds (:func:`xfuzzy.control.generated.training_world_names`: never the evaluation worlds), then
drives it in the five shipped worlds (the world file's and 4 held-out starts each, as the demo
evaluates) and in the 20 generated evaluation worlds (2 starts each). Prints one line per seed and
the totals: starts survived and followed (S1 in 0.4-1.2 m on >= 90% of the steps), rules owning >= 5%
of the shipped training worlds' steps, the strongest firing >= 0.5, worst swings and mean |change|,
and the teaching's time.

What it can show: whether teaching alone (no swarm) gives a controller that takes every corner and
generalises, over seeds. What it cannot: the hybrid (the CNN in the loop: the demo measures that), or
the swarm's refinement (item 4 of issue 38, not built yet).
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np

from sim2d import available_worlds, load_world
from xfuzzy.control.distill import DistillConfig, distill
from xfuzzy.control.evaluate import HELD_OUT_SEED_OFFSET, EvalConfig, evaluate
from xfuzzy.control.generated import evaluate_generated, training_world_names
from xfuzzy.control.rollout import LidarInput, RolloutConfig
from xfuzzy.fuzzy.interpretability import measure


def one_seed(seed: int, generated: int, rules: int, order: int) -> dict:
    worlds = [load_world("train"), load_world("train_cross")] + [
        load_world(n) for n in training_world_names(generated, seed)
    ]
    t0 = time.perf_counter()
    taught = distill(worlds, config=DistillConfig(rules=rules, order=order, seed=seed))
    seconds = time.perf_counter() - t0
    shipped = {}
    own_inputs = []
    worst_swing = worst_change = 0.0
    for name in available_worlds():
        cfg = EvalConfig(held_out=4, held_out_seed=seed + HELD_OUT_SEED_OFFSET)
        summary, res = evaluate(taught.tsk, load_world(name), LidarInput(), cfg)
        shipped[name] = (summary["survived"], summary["followed"], summary["starts"])
        worst_swing = max(worst_swing, max(r["swing_rate"] for r in summary["runs"]))
        worst_change = max(worst_change, max(r["mean_abs_change"] for r in summary["runs"]))
        if name in ("train", "train_cross"):
            assert res.inputs is not None
            own_inputs += [res.inputs[: r["steps"], k] for k, r in enumerate(summary["runs"])]
    steer = [np.zeros(len(x)) for x in own_inputs]
    owning = measure(taught.tsk, own_inputs, steer).to_dict()
    gen = evaluate_generated(taught.tsk, LidarInput(), EvalConfig(rollout=RolloutConfig()))
    return {
        "seed": seed,
        "teach_seconds": round(seconds, 1),
        "shipped": shipped,
        "generated": [gen["survived"], gen["followed"], gen["starts"]],
        "rules_owning": owning.get("rules_owning"),
        "strongest_fires_0.5": owning["coverage"]["0.5"],
        "swing_rate_max": worst_swing,
        "mean_abs_change_max": worst_change,
        "rounds": taught.rounds,
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2])
    ap.add_argument("--generated", type=int, default=8)
    ap.add_argument("--rules", type=int, default=DistillConfig().rules)
    ap.add_argument("--order", type=int, default=DistillConfig().order)
    ap.add_argument("--out", type=Path)
    a = ap.parse_args()
    rows = []
    for seed in a.seeds:
        row = one_seed(seed, a.generated, a.rules, a.order)
        rows.append(row)
        s = row["shipped"]
        print(
            f"seed {seed}: shipped followed {sum(v[1] for v in s.values())}/{sum(v[2] for v in s.values())} "
            f"({', '.join(f'{k} {v[1]}/{v[2]}' for k, v in s.items())}); generated followed {row['generated'][1]}/"
            f"{row['generated'][2]}; rules owning {row['rules_owning']}, strongest >= 0.5 on "
            f"{row['strongest_fires_0.5']:.2f}; worst swings {100 * row['swing_rate_max']:.1f}%, mean |change| "
            f"{row['mean_abs_change_max']:.3f}; taught in {row['teach_seconds']} s",
            flush=True,
        )
    if a.out:
        a.out.write_text(json.dumps({"args": vars(a) | {"out": str(a.out)}, "rows": rows}, indent=1))


if __name__ == "__main__":
    main()
