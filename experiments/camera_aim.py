"""``python experiments/camera_aim.py``: how much of what S1..S4 measure can a camera aimed this way see?

For poses along noisy scripted wall-following runs in every shipped world, each lidar beam of S1..S4
that hits a wall within range marks the point the sector reads. The camera sits above the lidar, so
it sees that point (nothing occludes it, the beam found it first) exactly when the beam's direction
lies within its horizontal field of view and the wall's foot at that depth falls inside the image.
The printed table gives that visible fraction per sector for several aims and fields of view, and
the pixels per degree each spends; the default (45 degrees left, 90 degree FOV) is the narrowest
set-up that sees all four sectors whole.

A measurement, not world code: it lived in ``sim2d/aim.py`` before (``python -m sim2d.aim``).
"""

from __future__ import annotations

import argparse

import numpy as np

from sim2d.batch import BatchSim, start_poses
from sim2d.config import CameraConfig, LidarConfig
from sim2d.follower import scripted_steer
from sim2d.world import available_worlds, load_world


def sample_poses(steps: int = 600, every: int = 5, seed: int = 0) -> dict[str, np.ndarray]:
    """Poses (K, 3) per shipped world along noisy scripted runs from every start pose."""
    rng = np.random.default_rng(seed)
    out = {}
    for name in available_worlds():
        world = load_world(name)
        n = len(world.start_poses)
        sim = BatchSim(world, start_poses(world, n))
        obs, keep = sim.last, []
        for t in range(steps):
            obs = sim.step(scripted_steer(obs.lidar.sectors) + rng.normal(0, 0.6, n))
            if t % every == 0:
                keep.append(obs.poses[obs.alive])
        out[name] = np.concatenate(keep)
    return out


def visible_fraction(
    world_poses: dict[str, np.ndarray], cam: CameraConfig, lidar: LidarConfig | None = None
) -> np.ndarray:
    """Fraction (4,) of in-range S1..S4 beam hits that the camera shows with their wall foot."""
    lidar = lidar or LidarConfig()
    angles = lidar.beam_angles
    seen, total = np.zeros(4), np.zeros(4)
    f, h, half = cam.focal_px, cam.mount_height, cam.height / 2
    for name, poses in world_poses.items():
        world = load_world(name)
        sim = BatchSim(world, poses)
        ranges = sim.last.lidar.ranges  # (K, 180)
        for k in range(4):
            lo, hi = lidar.sector_edges[k], lidar.sector_edges[k + 1]
            rel = angles[lo:hi] - cam.yaw  # beam direction relative to the optical axis
            r = ranges[:, lo:hi]
            hit = np.isfinite(r)
            inside = np.abs(rel) <= cam.fov / 2
            depth = r * np.cos(rel)
            foot_in_image = f * h / np.maximum(depth, 1e-9) < half
            seen[k] += np.sum(hit & inside[None, :] & foot_in_image)
            total[k] += np.sum(hit)
    return seen / np.maximum(total, 1)


def main() -> None:
    argparse.ArgumentParser(description=__doc__.split("\n\n")[0]).parse_args()  # no options: --help
    poses = sample_poses()
    print(f"poses sampled: {sum(len(p) for p in poses.values())} in {len(poses)} worlds")
    print("yaw  fov   px/deg   visible S1    S2    S3    S4")
    for yaw, fov in [(0, 90), (0, 120), (30, 90), (30, 120), (45, 90), (45, 100), (60, 90)]:
        cam = CameraConfig(yaw_deg=yaw, fov_deg=fov)
        frac = visible_fraction(poses, cam)
        ppd = cam.width / fov
        print(f"{yaw:3d}  {fov:3d}   {ppd:5.2f}        " + "  ".join(f"{v:5.3f}" for v in frac))
    print(f"default: yaw {CameraConfig().yaw_deg:g} deg left, fov {CameraConfig().fov_deg:g} deg")


if __name__ == "__main__":
    main()
