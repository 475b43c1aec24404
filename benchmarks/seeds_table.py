"""Mean and spread over seeds of whole-pipeline runs (`xfuzzy demo [--full] --seed S --out DIR`), as a Markdown table.

    python benchmarks/seeds_table.py runs/demo runs/demo_s1 runs/demo_s2

Per controller and world: survival over every start (file + held-out) and over the held-out starts
alone, distance along the wall, coverage(0.1), worst-run swing rate, the CNN's on-policy in/out
agreement on its worst sector; mean +- standard deviation over the runs given (population std), and
the lowest seed's survival.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

import numpy as np


def main(folders: list[str]) -> str:
    tables = [json.loads((Path(f) / "eval" / "table.json").read_text()) for f in folders]
    configs = [json.loads((Path(f) / "config.json").read_text()) for f in folders]
    seeds = [c["seed"] for c in configs]
    presets = sorted({c["preset"]["name"] for c in configs})
    rows: dict[tuple[str, str], list[dict]] = {}
    for table in tables:
        for m in table:
            rows.setdefault((m["label"], m["world"]), []).append(m)
    out = [
        f"Over seeds {', '.join(map(str, seeds))} of the whole {' + '.join(presets)} pipeline "
        "(mean +- std; worst seed):",
        "",
        "| controller | world | survived, all starts | worst seed | survived, held out | along wall (m) | "
        "coverage 0.1 | swings (worst run) | on-policy agreement (worst sector) |",
        "| --- | --- | --- | --- | --- | --- | --- | --- | --- |",
    ]

    def ms(values: list[float], fmt: str) -> str:
        return f"{format(float(np.mean(values)), fmt)} +- {format(float(np.std(values)), fmt)}"

    for (label, world), ms_ in rows.items():
        surv = [m["survived"] / m["starts"] for m in ms_]
        held = [m["survived_held_out"] / m["held_out_starts"] for m in ms_ if m.get("held_out_starts")]
        along = [m["mean"]["distance_along_wall"] for m in ms_]
        cov = [m["interpretability"]["coverage"]["0.1"] for m in ms_]
        swing = [m["interpretability"]["swing_rate_max"] for m in ms_]
        agree = [min(m["on_policy"]["agreement"]) for m in ms_ if m.get("on_policy")]
        out.append(
            f"| {label} | {world} | {ms(surv, '.0%')} | {min(surv):.0%} | {ms(held, '.0%') if held else '-'} | "
            f"{ms(along, '.1f')} | {ms(cov, '.2f')} | {ms(swing, '.1%')} | {ms(agree, '.3f') if agree else '-'} |"
        )
    return "\n".join(out) + "\n"


if __name__ == "__main__":
    print(main(sys.argv[1:]))
