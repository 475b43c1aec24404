"""``python -m sim2d``: drive the scripted wall follower and save pictures of the world working.

Writes to ``--out`` (default ``runs/sim2d``): ``trajectory.png`` (top view of every start pose's
run), ``camera_strip.png`` (what the camera sees along the first run, with the lidar's S1..S4) and
prints a one-screen summary (steps survived, laps around the obstacle, failures).
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

from sim2d.batch import BatchSim, start_poses
from sim2d.follower import scripted_steer
from sim2d.plots import frame_grid, trajectory_figure
from sim2d.world import WorldError, load_world


def laps_around(trajectory: np.ndarray, centre: np.ndarray) -> np.ndarray:
    """Signed turns (counter-clockwise positive) that trajectories (T, N, 2+) make around a point."""
    ang = np.unwrap(np.arctan2(trajectory[..., 1] - centre[1], trajectory[..., 0] - centre[0]), axis=0)
    return np.asarray((ang[-1] - ang[0]) / (2 * np.pi))


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m sim2d", description=__doc__.splitlines()[0])
    ap.add_argument("--world", default="train", help="shipped world name or path to a world file")
    ap.add_argument("--steps", type=int, default=2000, help="control steps per run (default 2000)")
    ap.add_argument("--out", default="runs/sim2d", help="output folder")
    ap.add_argument("--frames", type=int, default=16, help="camera frames in the strip")
    args = ap.parse_args(argv)
    if args.steps < 1 or args.frames < 1:
        print("error: --steps and --frames must be positive", file=sys.stderr)
        return 2
    try:
        world = load_world(args.world)
    except WorldError as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    n = len(world.start_poses)
    sim = BatchSim(world, start_poses(world, n))
    t0 = time.perf_counter()
    poses, sectors = [sim.poses.copy()], [sim.last.lidar.sectors.copy()]
    obs = sim.last
    for _ in range(args.steps):
        obs = sim.step(scripted_steer(obs.lidar.sectors))
        poses.append(obs.poses.copy())
        sectors.append(obs.lidar.sectors.copy())
    elapsed = time.perf_counter() - t0
    traj = np.array(poses)  # (T+1, N, 3)
    laps = laps_around(traj, world.obstacle_centroid)
    trajectory_figure(
        world,
        {f"start {i}": traj[: int(obs.steps[i]) + 1, i] for i in range(n)},
        out / "trajectory.png",
        title=f"scripted wall follower in '{world.name}' ({args.steps} steps)",
    )
    picks = np.linspace(0, int(obs.steps[0]), args.frames).astype(int)
    frames = sim.camera.render(traj[picks, 0])
    caps = [f"t={t} S1-4=" + "/".join(f"{v:.1f}" for v in np.array(sectors)[t, 0, :4]) for t in picks]
    frame_grid(frames, out / "camera_strip.png", caps, title=f"camera of start 0 in '{world.name}'")
    print(f"world {world.name}: {n} robots x {args.steps} steps in {elapsed:.2f} s")
    for i in range(n):
        why = "collision" if obs.failure.collision[i] else "lost the wall" if obs.failure.lost_wall[i] else "-"
        print(f"  start {i}: survived {int(obs.steps[i])} steps, {laps[i]:+.2f} laps, failure: {why}")
    print(f"wrote {out / 'trajectory.png'} and {out / 'camera_strip.png'}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
