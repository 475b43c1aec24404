"""How well could any reader of the camera image call S1..S4 in or out of range? A column oracle.

    python experiments/column_oracle.py RUN [RUN ...] --width 64 96 128

Each RUN is a finished demo run (``xfuzzy demo --seed S --out RUN``; docs/experiments.md pools the three
seeds of a preset, e.g. ``xfuzzy demo --full --seed S``).

At every step of each hybrid evaluation (``trajectory.json``), the oracle casts the camera's own column
rays (one per image column, the rays a supersample-1 frame is drawn from) at the recorded pose and
calls a sector in range when a column whose centre lies inside the sector's azimuth range sees a wall
within the lidar's range. It knows every column's exact wall distance, which no CNN does (the image
only shows the distance as the wall's height in whole pixels), so what it misses is what the image's
column grid alone costs: a wall corner between two column centres near a sector's edge. Its agreement
with the lidar bounds, from above and only for that reason, what a CNN reading frames of that width
can reach on the same steps; the CNN's own recorded agreement is printed beside it. The frames are
square (the CNN's input), so a width is also the height; only the columns matter here. ``--fov`` and
``--yaw`` set the frame (default: the default camera's, 90 degrees aimed 45 left).
"""

from __future__ import annotations

import argparse
import json
from dataclasses import replace
from itertools import pairwise
from pathlib import Path

import numpy as np

from sim2d import CameraConfig
from sim2d.camera import Camera
from sim2d.config import LidarConfig
from sim2d.world import load_world

LIDAR = LidarConfig()


def sector_azimuths(lidar: LidarConfig) -> list[tuple[float, float]]:
    """(left, right) edges in degrees left of the heading of S1..S4 (beam 0 is the leftmost)."""
    per_beam = np.degrees(lidar.fov) / lidar.n_beams
    edges = [np.degrees(lidar.fov) / 2 - e * per_beam for e in lidar.sector_edges[:5]]
    return list(pairwise(edges))


def recorded_steps(path: Path) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Poses (T, 3), lidar (T, 4) and the CNN's eq. 9 output (T, 4) of every run in a ``trajectory.json``."""
    runs = json.loads(path.read_text())["runs"]

    def stack(key: str) -> np.ndarray:
        return np.concatenate([np.asarray(r[key], float)[: int(r["steps"])] for r in runs])

    return stack("poses"), stack("lidar"), stack("sensor")


def oracle_calls(world: str, poses: np.ndarray, width: int, camera: CameraConfig | None = None) -> np.ndarray:
    """(N, 4) in-range calls of S1..S4 from the column rays of a ``width``-column ``camera`` (its aim)."""
    base = camera or CameraConfig()
    cam = Camera(load_world(world), replace(base, width=width, height=16, supersample=1))
    near = cam.wall_columns(poses)["distance"] <= LIDAR.max_range  # (N, W)
    azimuth = np.degrees(cam.cfg.yaw + cam.col_angles)  # (W,) left of the heading
    return np.stack(
        [near[:, (azimuth < left) & (azimuth >= right)].any(axis=1) for left, right in sector_azimuths(LIDAR)], 1
    )


def main(argv: list[str] | None = None) -> str:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("runs", nargs="+", help="demo run folders")
    ap.add_argument("--width", type=int, nargs="+", default=[64, 96, 128], help="image columns")
    ap.add_argument("--controller", default="hybrid_FNN_multitask", help="evaluation folder under RUN/eval")
    ap.add_argument("--fov", type=float, default=CameraConfig().fov_deg, help="field of view, degrees")
    ap.add_argument("--yaw", type=float, default=CameraConfig().yaw_deg, help="aim, degrees left")
    args = ap.parse_args(argv)
    camera = CameraConfig(fov_deg=args.fov, yaw_deg=args.yaw)
    worlds = sorted(
        {p.parent.name for run in args.runs for p in Path(run, "eval", args.controller).glob("*/trajectory.json")}
    )
    if not worlds:
        raise SystemExit(f"no {args.controller} trajectories under {args.runs}")
    head = " | ".join(f"oracle, {w} columns" for w in args.width)
    out = [
        f"{args.controller} over {len(args.runs)} run(s), mean over runs; agreement with the lidar S1..S4 "
        f"(frame {args.fov:g} degrees aimed {args.yaw:g} left)",
        "",
        f"| world | the CNN (recorded) | {head} |",
        "| --- | --- |" + " --- |" * len(args.width),
    ]
    for world in worlds:
        cnn, oracle = [], {w: [] for w in args.width}
        for run in args.runs:
            path = Path(run, "eval", args.controller, world, "trajectory.json")
            if not path.exists():
                continue
            poses, truth, est = recorded_steps(path)
            truth = truth < LIDAR.max_range
            cnn.append(((est <= LIDAR.max_range) == truth).mean(axis=0))  # eq. 9's call: not the sentinel
            for w in args.width:
                oracle[w].append((oracle_calls(world, poses, w, camera) == truth).mean(axis=0))

        def fmt(rows: list[np.ndarray]) -> str:
            return " / ".join(f"{v:.3f}" for v in np.mean(rows, axis=0))

        out.append(f"| {world} | {fmt(cnn)} | " + " | ".join(fmt(oracle[w]) for w in args.width) + " |")
    return "\n".join(out) + "\n"


if __name__ == "__main__":
    print(main())
