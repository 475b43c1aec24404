"""Which in/out calls does the frame itself leave open? The camera's pixel rows, column by column.

    python experiments/row_oracle.py RUN [RUN ...]

Each RUN is a finished demo run (``xfuzzy demo --seed S --out RUN``, one per seed, all with one camera).

A supersample-1 frame shows a wall in a column as the rows whose centres lie between the wall's top
(``cy - f * (wall height - mount) / depth``) and its foot (``cy + f * mount / depth``). Whole rows only:
every depth that puts the top and the foot in the same rows gives the same wall pixels in that column.
At 64 pixels (f = 32 px, mount 0.3 m, walls 0.4 m) a column's wall pixels are the same for every depth
from 2.74 to 3.84 m, so a wall there is in or out of the lidar's 3 m range as far as that column shows.

At every step of each hybrid evaluation (``trajectory.json``) this casts the camera's column rays at
the recorded pose, turns each column's wall rows back into the interval of distances that give those
rows (the perpendicular depth over the column's cosine, as the lidar measures along its beam), and
calls a sector (its columns, as in ``column_oracle.py``) "open" when the nearest column's interval
straddles the range: the frame fits a wall in range and one out of it. Per world and sector it prints
the share of open steps, the CNN's recorded agreement on the open and on the settled steps, and the
share of its disagreements that are open.

What it can and cannot show: a reader who looks at one column at a time cannot settle an open step
from the wall's rows. A CNN sees more (the wall's foot slanting across columns where the wall is
oblique, the floor tiles the wall hides, the shade), so open steps are not impossible for it, only
left to such cues or to the prior of its training data; the settled share is not a bound.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np
from column_oracle import recorded_steps, sector_azimuths  # the script's folder is on the path

from sim2d import CameraConfig
from sim2d.camera import Camera
from sim2d.config import LidarConfig
from sim2d.world import load_world
from xfuzzy.bundle import load_bundle

LIDAR = LidarConfig()


def _sectors(cam: Camera) -> list[np.ndarray]:
    """Column masks of S1..S4 (columns whose centre lies inside the sector's azimuth range)."""
    azimuth = np.degrees(cam.cfg.yaw + cam.col_angles)
    return [(azimuth < left) & (azimuth >= right) for left, right in sector_azimuths(LIDAR)]


def open_calls(world: str, poses: np.ndarray, camera: CameraConfig) -> tuple[np.ndarray, np.ndarray]:
    """(N, 4) bool each: the sector is open (the rows fit in and out of range), settled in range."""
    cam = Camera(load_world(world), camera)
    if cam.cfg.supersample != 1:
        raise SystemExit("row_oracle: only supersample-1 frames show walls in whole rows")
    cols = cam.wall_columns(poses)
    dist, seg = cols["distance"], cols["segment"]
    hit = (seg >= 0) & np.isfinite(dist)
    seg = np.where(hit, seg, -1)
    lo, hi = cam.depth_interval(np.where(hit, dist * cam.col_cos[None, :], np.inf), seg)
    lo, hi = lo / cam.col_cos[None, :], hi / cam.col_cos[None, :]  # along the column's ray, as a beam
    lo, hi = np.where(hit, lo, np.inf), np.where(hit, hi, np.inf)
    near_lo = np.stack([lo[:, s].min(axis=1) for s in _sectors(cam)], 1)
    near_hi = np.stack([hi[:, s].min(axis=1) for s in _sectors(cam)], 1)
    rng = LIDAR.max_range
    return (near_lo < rng) & (near_hi >= rng), near_hi < rng


def main(argv: list[str] | None = None) -> str:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("runs", nargs="+", help="demo run folders")
    ap.add_argument("--controller", default="hybrid_FNN_multitask", help="evaluation folder under RUN/eval")
    args = ap.parse_args(argv)
    kind = args.controller.rsplit("_", 1)[-1]  # hybrid_FNN_multitask -> the run's cnn_multitask
    cameras = {run: load_bundle(Path(run, f"cnn_{kind}"), kind="cnn").camera for run in args.runs}
    if len(set(cameras.values())) > 1:
        raise SystemExit("row_oracle: the runs' CNNs have different cameras; pool runs of one camera")
    camera = next(iter(cameras.values()))
    worlds = sorted(
        {p.parent.name for run in args.runs for p in Path(run, "eval", args.controller).glob("*/trajectory.json")}
    )
    if not worlds:
        raise SystemExit(f"no {args.controller} trajectories under {args.runs}")
    out = [
        f"{args.controller} over {len(args.runs)} run(s) at {camera.width} px, vertical zoom "
        f"{camera.vertical_zoom:g}; all steps pooled; S1..S4",
        "",
        "| world | open steps | CNN agreement, open steps | CNN agreement, settled steps | "
        "open share of the CNN's disagreements |",
        "| --- | --- | --- | --- | --- |",
    ]
    for world in worlds:
        opened, right = [], []
        for run in args.runs:
            path = Path(run, "eval", args.controller, world, "trajectory.json")
            if not path.exists():
                continue
            poses, lid, est = recorded_steps(path)
            right.append((est <= LIDAR.max_range) == (lid < LIDAR.max_range))  # eq. 9's call: not the sentinel
            opened.append(open_calls(world, poses, camera)[0])
        o, r = np.concatenate(opened), np.concatenate(right)

        def fmt(values: list[float | None], f: str) -> str:
            return " / ".join("-" if v is None else format(v, f) for v in values)

        def share(mask: np.ndarray, of: np.ndarray) -> list[float | None]:
            return [float(mask[of[:, j], j].mean()) if of[:, j].any() else None for j in range(4)]

        out.append(
            f"| {world} | {fmt(list(o.mean(axis=0)), '.3f')} | {fmt(share(r, o), '.3f')} | "
            f"{fmt(share(r, ~o), '.3f')} | {fmt(share(o, ~r), '.2f')} |"
        )
    return "\n".join(out) + "\n"


if __name__ == "__main__":
    print(main())
