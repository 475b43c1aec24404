"""Mean and spread over seeds of whole-pipeline runs (`xfuzzy demo [--full] --seed S --out RUN`), as a Markdown table.

    python experiments/seeds_table.py RUN [RUN ...]

Each RUN is a finished demo run of one seed (``xfuzzy demo [--full] --seed S --out RUN``).

Per controller and world: survival over every start (file + held-out) and over the held-out starts
alone, distance along the wall, coverage(0.1), worst-run swing rate, the CNN's on-policy in/out
agreement on its worst sector (eq. 9's call, recomputed from the trajectories); mean +- standard
deviation over the runs given (population std), and the lowest seed's survival.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np
from column_oracle import recorded_steps  # the script's folder is on the path

from xfuzzy.control.on_policy import on_policy_accuracy

MAX_RANGE = 3.0  # the lidar's range (sim2d.config.LidarConfig)


def eq9_agreement(run: Path, label: str, world: str) -> list[float] | None:
    """Per-sector agreement of eq. 9's in/out call (not the sentinel) with the lidar, from the run's
    ``trajectory.json`` of that controller and world: the call the evaluation records since
    2026-12-17 (before, a reading clipped to 3.0 m counted as out of range); None without one."""
    for metrics in Path(run, "eval").glob(f"*/{world}/metrics.json"):
        if json.loads(metrics.read_text()).get("label") != label:
            continue
        _, lid, est = recorded_steps(metrics.parent / "trajectory.json")
        return on_policy_accuracy(est, lid, MAX_RANGE)["agreement"]
    return None


def main(folders: list[str]) -> str:
    tables = [json.loads((Path(f) / "eval" / "table.json").read_text()) for f in folders]
    for f, table in zip(folders, tables, strict=True):
        for m in table:
            if m.get("on_policy"):
                m["on_policy"]["agreement"] = (
                    eq9_agreement(Path(f), m["label"], m["world"]) or m["on_policy"]["agreement"]
                )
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
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("runs", nargs="+", help="finished demo run folders, one per seed (xfuzzy demo --seed S --out RUN)")
    print(main(ap.parse_args().runs))
