"""The map-aware teacher's label against the simulator's step, per robot, in one run.

The teacher (``xfuzzy.control.teacher``) labels every state a learner visits, so its cost is paid once
per robot-step beside the simulator's own step (physics, 180 lidar beams, the auxiliary sensor). Both
are timed on the same N robots in the same world, in turn, ``--repeats`` times, each keeping its best
time (a burst of load on a shared machine then lands on neither alone). The robots drive the teacher's
own commands, so the labels are those of states a wall follower meets (beside walls, at corners).
Prints microseconds per robot of each and the ratio (target: label <= 3x a step); also the one-off
cost of the world's distance field.

    python benchmarks/bench_teacher.py [--world train_cross] [--robots 32] [--steps 100] [--repeats 3]
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from sim2d import BatchSim, load_world
from sim2d.starts import wall_poses
from xfuzzy.control.teacher import Teacher


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--world", default="train_cross", help="a shipped world, random_<seed> or a file")
    ap.add_argument("--robots", type=int, default=32)
    ap.add_argument("--steps", type=int, default=100)
    ap.add_argument("--repeats", type=int, default=3)
    a = ap.parse_args()
    world = load_world(a.world)
    t0 = time.perf_counter()
    teacher = Teacher(world)
    field_s = time.perf_counter() - t0
    starts = wall_poses(world, a.robots, seed=0)
    teacher.label(starts)  # compile (or load the compiled kernels from numba's cache)
    # The states: a drive of the teacher's own, recorded, so both sides see the same poses.
    sim = BatchSim(world, starts)
    states, commands = [], []
    obs = sim.last
    for _ in range(a.steps):
        steer, _ = teacher.label(obs.poses)
        states.append(obs.poses.copy())
        commands.append(np.where(obs.alive, steer, 0.0))
        obs = sim.step(commands[-1])
    best_step = best_label = np.inf
    for _ in range(a.repeats):
        sim = BatchSim(world, starts)
        t0 = time.perf_counter()
        for u in commands:
            sim.step(u)
        best_step = min(best_step, time.perf_counter() - t0)
        t0 = time.perf_counter()
        for p in states:
            teacher.label(p)
        best_label = min(best_label, time.perf_counter() - t0)
    per = a.robots * a.steps
    step_us, label_us = 1e6 * best_step / per, 1e6 * best_label / per
    print(f"world {world.name}: {a.robots} robots x {a.steps} steps, best of {a.repeats}")
    print(f"  simulator step: {step_us:.1f} us per robot")
    arcs = f"{len(teacher.config.commands)} arcs x {teacher.config.horizon} steps"
    print(f"  teacher label:  {label_us:.1f} us per robot ({arcs})")
    print(f"  label / step: {label_us / step_us:.2f}x (target <= 3x)")
    print(f"  distance field ({teacher.field.nx} x {teacher.field.ny} nodes): {field_s:.2f} s once per world")


if __name__ == "__main__":
    main()
