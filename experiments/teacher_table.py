"""The map-aware teacher driven from every start a controller's evaluation uses, and in more worlds.

    python experiments/teacher_table.py [--out FILE.json] [--held-out 8] [--steps 2000] [--training-range]

Drives :class:`xfuzzy.control.teacher.Teacher` (its defaults) in the five shipped worlds from the world
file's starts and ``--held-out`` more drawn from seed 0 + 104729 (as ``xfuzzy evaluate --held-out``),
and in the 20 generated evaluation worlds from their first two starts each (as every demo drives its
controllers there). ``--training-range`` adds 30 generated worlds of the range the training worlds are
drawn from (seeds 100000-100019 and 100100-100109, their first two starts and 4 random ones each).
Prints a Markdown table (starts, survived, survived and followed: S1 in 0.4-1.2 m on at least 90% of
the steps, the worst run's swings and mean |change|, the share of doomed decisions) and, with
``--out``, writes the rows as JSON.

What it can show: whether the teacher is good enough to teach, in every world a controller is
measured in. What it cannot: how well a student learns from it (the distillation measures that).
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np

from sim2d import available_worlds, load_world
from sim2d.generate import random_world
from sim2d.starts import wall_poses
from xfuzzy.control.evaluate import HELD_OUT_SEED_OFFSET, EvalConfig
from xfuzzy.control.following import FOLLOWING_TARGET
from xfuzzy.control.generated import STARTS, evaluation_worlds
from xfuzzy.control.rollout import RolloutConfig, start_set
from xfuzzy.control.teacher import Teacher, drive, evaluate_teacher


def _row(name: str, starts: int, survived: int, followed: int, swings: float, change: float, doomed: float) -> dict:
    return {
        "worlds": name,
        "starts": starts,
        "survived": survived,
        "followed": followed,
        "swing_rate_max": swings,
        "mean_abs_change_max": change,
        "doomed_share": doomed,
    }


def shipped(held_out: int, steps: int) -> list[dict]:
    rows = []
    for name in available_worlds():
        summary, _ = evaluate_teacher(
            Teacher(load_world(name)),
            EvalConfig(max_steps=steps, held_out=held_out, held_out_seed=HELD_OUT_SEED_OFFSET),
        )
        runs = summary["runs"]
        rows.append(
            _row(
                name,
                summary["starts"],
                summary["survived"],
                summary["followed"],
                max(r["swing_rate"] for r in runs),
                max(r["mean_abs_change"] for r in runs),
                summary["teacher"]["doomed_share"],
            )
        )
        print(f"  {name}: {rows[-1]}", flush=True)
    return rows


def generated(worlds: list, steps: int, extra: int = 0) -> dict:
    tot = {"starts": 0, "survived": 0, "followed": 0, "swings": 0.0, "change": 0.0, "doomed": 0, "decided": 0}
    failed = []
    for w in worlds:
        starts = start_set(w, STARTS)
        if extra:
            starts = np.concatenate([starts, wall_poses(w, extra, int(w.name.split("_")[1]))])
        run = drive(Teacher(w), starts, RolloutConfig(max_steps=steps))
        res = run.result
        survived = res.steps[0] >= steps
        followed = survived & (res.following[0] >= FOLLOWING_TARGET)
        tot["starts"] += len(starts)
        tot["survived"] += int(survived.sum())
        tot["followed"] += int(followed.sum())
        tot["swings"] = max(tot["swings"], float(res.swing_rate.max()))
        tot["change"] = max(tot["change"], float(res.mean_abs_change.max()))
        tot["doomed"] += int(run.doomed.sum())
        tot["decided"] += int(res.steps.sum())
        if not followed.all():
            failed.append(w.name)
    return {"tot": tot, "failed": failed}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=Path)
    ap.add_argument("--held-out", type=int, default=8)
    ap.add_argument("--steps", type=int, default=2000)
    ap.add_argument("--training-range", action="store_true")
    a = ap.parse_args()
    rows = shipped(a.held_out, a.steps)
    groups = {"20 generated evaluation worlds": (evaluation_worlds(), 0)}
    if a.training_range:
        seeds = [*range(100_000, 100_020), *range(100_100, 100_110)]
        groups["30 generated worlds of the training range"] = ([random_world(s) for s in seeds], 4)
    failed = {}
    for name, (worlds, extra) in groups.items():
        g = generated(worlds, a.steps, extra)
        t = g["tot"]
        doomed = t["doomed"] / max(t["decided"], 1)
        rows.append(_row(name, t["starts"], t["survived"], t["followed"], t["swings"], t["change"], doomed))
        failed[name] = g["failed"]
    print("| worlds | starts | survived | survived and followed | worst swings | worst mean abs change | doomed |")
    print("| --- | --- | --- | --- | --- | --- | --- |")
    for r in rows:
        print(
            f"| {r['worlds']} | {r['starts']} | {r['survived']} | {r['followed']} | {100 * r['swing_rate_max']:.1f}% "
            f"| {r['mean_abs_change_max']:.3f} rad/s | {100 * r['doomed_share']:.2f}% |"
        )
    for name, worlds in failed.items():
        if worlds:
            print(f"{name}: not every start followed in {', '.join(worlds)}")
    if a.out:
        a.out.write_text(json.dumps({"rows": rows, "failed": failed}, indent=1))


if __name__ == "__main__":
    main()
