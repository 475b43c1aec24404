"""The CNN on its own controller's frames, per world and sector, over whole-pipeline runs.

    python experiments/on_policy_table.py RUN [RUN ...]

Each RUN is a finished demo run (``xfuzzy demo --seed S --out RUN``, one per seed).

Recomputed from each hybrid evaluation's ``trajectory.json`` (the CNN's eq. 9 output and the lidar at
every step) with :func:`xfuzzy.control.evaluate.on_policy_accuracy`, checked against the agreement its
``metrics.json`` recorded (to 0.002: the trajectory is rounded), so runs made before the far-wall and
saturated figures existed get them too; the sector-edge figures come from the lidar cast again at the
recorded poses (:func:`xfuzzy.control.evaluate.edge_calls`). Per controller and world, mean over the
runs: in/out agreement (eq. 9's call: not the sentinel; beside it the call the runs before 2026-12-17
recorded, which counted eq. 9's clipped 3.0 m as out of range), the share of disagreements at a far
wall (the lidar in range within 1 m of its range), the share of steps at a sector edge and of the
disagreements there, the agreement off the edges, in-range MAE over the test split's, and the MAE
of what the saturated rules read. A second table splits the disagreements by the edge they sit at
(``edge_calls(side=...)``): a sector's left edge (its larger bearing) and its right edge (S4's is
straight ahead, where the default 90-degree frame ends).
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np

from sim2d.config import LidarConfig
from sim2d.sensors import read_lidar
from sim2d.world import load_world
from xfuzzy.control.on_policy import edge_calls, edge_sides, on_policy_accuracy

LIDAR = LidarConfig()
MAX_RANGE = LIDAR.max_range


def recompute(folder: Path) -> dict[str, object]:
    t = json.loads((folder / "trajectory.json").read_text())
    est = np.concatenate([np.asarray(r["sensor"], float)[: int(r["steps"])] for r in t["runs"]])
    lid = np.concatenate([np.asarray(r["lidar"], float)[: int(r["steps"])] for r in t["runs"]])
    poses = np.concatenate([np.asarray(r["poses"], float)[: int(r["steps"])] for r in t["runs"]])
    ranges = read_lidar(poses, load_world(t["world"]).segments, LIDAR).ranges
    got = on_policy_accuracy(est, lid, MAX_RANGE, edge_calls(ranges, LIDAR), sides=edge_sides(ranges, LIDAR))
    for side, shares in got["side_disagreements"].items():
        got[f"{side}_edge_disagreements"] = shares
    recorded = json.loads((folder / "metrics.json").read_text())
    # trajectory.json rounds to 1e-5 m, which moves a reading of 2.999996 m onto the range. Runs made
    # before 2026-12-17 recorded the old call, which counted eq. 9's clipped 3.0 m as out of range.
    old = ((est < MAX_RANGE) == (lid < MAX_RANGE)).mean(axis=0)
    got["agreement_old_call"] = [float(v) for v in old]
    if not any(np.allclose(a, recorded["on_policy"]["agreement"], atol=2e-3) for a in (got["agreement"], old)):
        raise SystemExit(f"{folder}: the trajectory does not give the recorded agreement")
    offline = recorded.get("offline", {}).get("in_range_mae") or [None] * len(got["agreement"])
    got["mae_ratio"] = [
        None if a is None or b is None else a / b for a, b in zip(got["in_range_mae"], offline, strict=True)
    ]
    return got


def main(runs: list[str]) -> str:
    rows: dict[tuple[str, str], list[dict]] = {}
    for run in runs:
        for folder in sorted(Path(run, "eval").glob("hybrid_*/*")):
            if (folder / "trajectory.json").exists():
                rows.setdefault((folder.parent.name, folder.name), []).append(recompute(folder))

    def mean(key: str, rs: list[dict]) -> list[float | None]:
        cols = list(zip(*(r[key] for r in rs), strict=True))
        kept = [[v for v in c if v is not None] for c in cols]  # a run without a disagreement has no share
        return [float(np.mean(c)) if c else None for c in kept]

    def fmt(values: list[float | None], f: str) -> str:
        return " / ".join("-" if v is None else format(v, f) for v in values)

    out = [
        f"Over {len(runs)} run(s): {', '.join(runs)} (mean over runs)",
        "",
        "| controller | world | agreement S1..S4 | old call (3.0 m out) | far-wall share of disagreements | "
        "steps at a sector edge | sector-edge share of disagreements | agreement off the edges | "
        "in-range MAE / test MAE | what the rules read: MAE (m) |",
        "| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |",
    ]
    for (label, world), rs in rows.items():
        out.append(
            f"| {label} | {world} | {fmt(mean('agreement', rs), '.3f')} | "
            f"{fmt(mean('agreement_old_call', rs), '.3f')} | "
            f"{fmt(mean('far_disagreements', rs), '.2f')} | {fmt(mean('edge_share', rs), '.2f')} | "
            f"{fmt(mean('edge_disagreements', rs), '.2f')} | {fmt(mean('agreement_off_edge', rs), '.3f')} | "
            f"{fmt(mean('mae_ratio', rs), '.2f')} | {fmt(mean('saturated_mae', rs), '.3f')} |"
        )
    out += [
        "",
        "| controller | world | share of disagreements at the left edge S1..S4 | at the right edge S1..S4 |",
        "| --- | --- | --- | --- |",
    ]
    for (label, world), rs in rows.items():
        left, right = (fmt(mean(f"{side}_edge_disagreements", rs), ".2f") for side in ("left", "right"))
        out.append(f"| {label} | {world} | {left} | {right} |")
    return "\n".join(out) + "\n"


if __name__ == "__main__":
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("runs", nargs="+", help="finished demo run folders (xfuzzy demo --out RUN)")
    print(main(ap.parse_args().runs))
