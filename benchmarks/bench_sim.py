"""Batched lidar + auxiliary sensor + physics for N robots, against a plain pymunk ray loop.

Both sides step the same pymunk physics; the baseline reads the 180 lidar beams and 4 auxiliary
beams with one ``Space.segment_query_first`` call each, the project path with ``BatchSim`` and its
ray caster: the numpy reference and the compiled numba caster (the default), measured in the same
run. The three are timed in turn, ``--repeats`` times, and each keeps its best time, so a burst of
load on a shared machine does not land on one side only. Prints robot-steps per second of each and
the ratios (target: >= 60x at N = 50 for the default caster). Robot-steps count every robot every
step, as the baseline reads every robot every step; the share of them by robots still running
(a failed robot stops and is not read again) is printed too.

    python benchmarks/bench_sim.py [--robots 50] [--steps 200] [--repeats 3]
"""

from __future__ import annotations

import argparse
import time

import numpy as np
import pymunk

from sim2d.batch import BatchSim, start_poses
from sim2d.config import SimConfig
from sim2d.follower import scripted_steer
from sim2d.physics import RobotSpace, build_static_space
from sim2d.raycast import numba_available
from sim2d.robot import body_velocity, wheel_speeds
from sim2d.sensors import check_failure, sector_values
from sim2d.world import load_world


def pymunk_loop(world, poses, steps, cfg: SimConfig) -> tuple[float, np.ndarray]:
    """Same physics, sensors read by one pymunk query per beam; returns (seconds, final sectors)."""
    space = RobotSpace(world, poses, cfg.robot)
    walls = build_static_space(world)  # walls only: robots do not see each other
    filt = pymunk.ShapeFilter()
    lid, aux = cfg.lidar, cfg.aux
    rel = np.concatenate([lid.beam_angles, aux.angles])

    def read(pose: np.ndarray) -> np.ndarray:
        ranges = np.empty((len(poses), len(rel)))
        for i, (x, y, th) in enumerate(pose):
            for j, a in enumerate(rel):
                reach = lid.max_range if j < lid.n_beams else aux.max_range
                end = (x + reach * np.cos(th + a), y + reach * np.sin(th + a))
                q = walls.segment_query_first((x, y), end, 0.0, filt)
                ranges[i, j] = np.inf if q is None else q.alpha * reach
        return ranges

    t0 = time.perf_counter()
    sectors, _ = sector_values(read(space.state())[:, : lid.n_beams], lid)
    alive = ~check_failure(sectors, space.contact, cfg.failure).any
    for _ in range(steps):
        steer = scripted_steer(sectors)
        v, w = body_velocity(*wheel_speeds(steer, cfg.robot), cfg.robot)
        pose = space.step(np.where(alive, v, 0), np.where(alive, w, 0))
        ranges = read(pose)
        sectors, _ = sector_values(ranges[:, : lid.n_beams], lid)
        _aux = np.minimum(ranges[:, lid.n_beams :], aux.max_range)
        alive &= ~check_failure(sectors, space.contact, cfg.failure).any
    return time.perf_counter() - t0, sectors


def batched(world, poses, steps, backend: str | None = None) -> tuple[float, np.ndarray, float]:
    """(seconds, final sectors, share of robot-steps by running robots) of ``steps`` BatchSim steps."""
    sim = BatchSim(world, poses, backend=backend)
    obs = sim.last
    t0 = time.perf_counter()
    for _ in range(steps):
        obs = sim.step(scripted_steer(obs.lidar.sectors))
    return time.perf_counter() - t0, obs.lidar.sectors, float(obs.steps.sum()) / (len(poses) * steps)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--robots", type=int, default=50)
    ap.add_argument("--steps", type=int, default=200)
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--world", default="train")
    args = ap.parse_args()
    world = load_world(args.world)
    poses = start_poses(world, args.robots)
    rng = np.random.default_rng(0)
    poses = poses + np.column_stack([rng.normal(0, 0.05, (len(poses), 2)), rng.normal(0, 0.05, len(poses))])
    backends = ["numpy"] + (["numba"] if numba_available() else [])
    base_steps = max(args.steps // 10, 5)
    for b in backends:
        batched(world, poses, 5, b)  # warm-up (and the compiled caster's first call)
        _, sb_short, _ = batched(world, poses, base_steps, b)
        _, sp = pymunk_loop(world, poses, base_steps, SimConfig())
        assert np.allclose(sp, sb_short, atol=1e-9), f"the pymunk loop and the {b} caster disagree"
    best = {b: np.inf for b in [*backends, "pymunk"]}
    running = 1.0
    for _ in range(args.repeats):
        best["pymunk"] = min(best["pymunk"], pymunk_loop(world, poses, base_steps, SimConfig())[0])
        for b in backends:
            t, _, running = batched(world, poses, args.steps, b)
            best[b] = min(best[b], t)
    rp = args.robots * base_steps / best["pymunk"]
    beams = "184 beams each (180 lidar + 4 auxiliary)"
    print(f"world {args.world}, N = {args.robots} robots, {beams}, best of {args.repeats}")
    print(f"  pymunk segment_query_first loop : {rp:10.0f} robot-steps/s  ({base_steps} steps)")
    for b in backends:
        rb = args.robots * args.steps / best[b]
        print(f"  BatchSim, {b:5} caster          : {rb:10.0f} robot-steps/s  ({args.steps} steps), {rb / rp:6.1f}x")
    if len(backends) == 2:
        print(f"  numba vs numpy caster           : {best['numpy'] / best['numba']:10.1f}x")
    ratio = args.robots * args.steps / best[backends[-1]] / rp
    print(f"  ratio (default caster)          : {ratio:10.1f}x  (target >= 60x)")
    print(f"  robot-steps by running robots   : {running:10.0%}")


if __name__ == "__main__":
    main()
