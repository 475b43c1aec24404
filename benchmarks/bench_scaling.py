"""How the batched world's cost grows: robot-steps/s against the number of robots and of wall segments.

Every robot turns in place at full wheel speed (one wheel forward, one back: no forward motion), so
all N robots stay alive, in free space, for every step, and each step does the full work: physics,
180 lidar beams, 4 auxiliary beams and the failure check (lost-wall disabled, as a spinning robot
sweeps away from its wall). The robot table uses the shipped ``train`` world; the wall table uses
mazes generated here (thin wall pieces on a grid of 1.5 m cells, 4 segments each, plus the 4 outer
walls), with N robots at cell centres. Each table prints throughput relative to its first row, measured
in the same run.

    python benchmarks/bench_scaling.py [--steps 200] [--repeats 5] [--robots 50] [--backend numba|numpy]
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from sim2d.batch import BatchSim
from sim2d.config import FailureConfig, SimConfig
from sim2d.world import Obstacle, Pose, World, load_world

CELL = 1.5  # m, maze cell
THICK = 0.1  # m, wall piece thickness
GAP = 0.1  # m, gap left at each end of a wall piece (so pieces never touch)
CONFIG = SimConfig(failure=FailureConfig(lost_distance=1e9))
SPIN = 1e3  # steering command far beyond what the wheels can do: they clip to +-max, turning in place


def maze_world(n_pieces: int, seed: int = 0) -> World:
    """A maze of ``n_pieces`` wall pieces (4 * n_pieces + 4 segments) on the smallest square grid that
    holds them: a random spanning tree's walls, minus random ones until ``n_pieces`` remain."""
    m = 2
    while (m - 1) ** 2 < n_pieces:
        m += 1
    rng = np.random.default_rng(seed)
    # walls between neighbouring cells: ("v", i, j) right of cell (i, j), ("h", i, j) above it
    walls = {("v", i, j) for i in range(m - 1) for j in range(m)} | {
        ("h", i, j) for i in range(m) for j in range(m - 1)
    }
    seen, stack = {(0, 0)}, [(0, 0)]
    while stack:  # randomised depth-first search carves the passages of a perfect maze
        i, j = stack[-1]
        nxt = [(i + di, j + dj) for di, dj in ((1, 0), (-1, 0), (0, 1), (0, -1))]
        nxt = [(a, b) for a, b in nxt if 0 <= a < m and 0 <= b < m and (a, b) not in seen]
        if not nxt:
            stack.pop()
            continue
        a, b = nxt[rng.integers(len(nxt))]
        walls.discard(("v", min(i, a), j) if a != i else ("h", i, min(j, b)))
        seen.add((a, b))
        stack.append((a, b))
    kept = sorted(walls)
    kept = [kept[k] for k in sorted(rng.choice(len(kept), size=n_pieces, replace=False))]
    obstacles = []
    for k, (kind, i, j) in enumerate(kept):
        if kind == "v":  # vertical piece on x = (i + 1) * CELL, along cell row j
            x, y0 = (i + 1) * CELL, j * CELL + GAP
            poly = [
                [x - THICK / 2, y0],
                [x + THICK / 2, y0],
                [x + THICK / 2, y0 + CELL - 2 * GAP],
                [x - THICK / 2, y0 + CELL - 2 * GAP],
            ]
        else:
            y, x0 = (j + 1) * CELL, i * CELL + GAP
            poly = [
                [x0, y - THICK / 2],
                [x0 + CELL - 2 * GAP, y - THICK / 2],
                [x0 + CELL - 2 * GAP, y + THICK / 2],
                [x0, y + THICK / 2],
            ]
        obstacles.append(Obstacle(f"wall{k}", np.array(poly, dtype=float), 0.5))
    starts = [Pose((i + 0.5) * CELL, (j + 0.5) * CELL, 0.0) for i in range(m) for j in range(m)]
    # Built directly: the pieces are valid by construction (World.from_dict's pairwise overlap check
    # would take long for hundreds of obstacles).
    return World(
        name=f"maze{4 * n_pieces + 4}",
        bounds=(0.0, 0.0, m * CELL, m * CELL),
        outer_walls=True,
        wall_height=0.5,
        obstacles=tuple(obstacles),
        tile_size=0.5,
        floor_colors=((150, 150, 150), (90, 90, 90)),
        wall_color=(255, 255, 255),
        sky_color=(135, 190, 235),
        start_poses=tuple(starts),
    )


def spin_poses(world: World, n: int, seed: int = 0) -> np.ndarray:
    """``n`` poses near the world's start poses (cycling), 5 cm jitter, random headings."""
    rng = np.random.default_rng(seed)
    p = np.array([[s.x, s.y] for s in world.start_poses])[np.arange(n) % len(world.start_poses)]
    return np.column_stack([p + rng.uniform(-0.05, 0.05, (n, 2)), rng.uniform(-np.pi, np.pi, n)])


def throughput(world: World, n: int, steps: int, backend: str | None, repeats: int = 1) -> float:
    """Robot-steps per second of ``steps`` steps of n spinning robots (after 3 warm-up steps), best of
    ``repeats`` runs."""
    sim = BatchSim(world, spin_poses(world, n), CONFIG, backend=backend)
    steer = np.where(np.arange(n) % 2 == 0, SPIN, -SPIN)
    for _ in range(3):
        obs = sim.step(steer)
    dt = np.inf
    for _ in range(repeats):
        t0 = time.perf_counter()
        for _ in range(steps):
            obs = sim.step(steer)
        dt = min(dt, time.perf_counter() - t0)
    if not obs.alive.all():
        raise RuntimeError(
            f"{world.name}: {int((~obs.alive).sum())} of {n} robots failed; the benchmark needs all alive"
        )
    return n * steps / dt


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--steps", type=int, default=200)
    ap.add_argument("--robots", type=int, default=50, help="robots in the wall-count table")
    ap.add_argument("--repeats", type=int, default=5, help="each row keeps its best of this many runs")
    ap.add_argument("--backend", default=None, help="ray caster: numba (default where installed) or numpy")
    args = ap.parse_args()

    train = load_world("train")
    throughput(train, 2, 2, args.backend)  # compile / warm caches
    print(f"robots (train world, {len(train.segments)} segments), backend {args.backend or 'default'}:")
    print(f"  {'N':>5} {'robot-steps/s':>14} {'vs N=1':>8}")
    base = 0.0
    for n in (1, 10, 50, 200, 500):
        steps = max(20, min(args.steps * 10, args.steps * 500 // n))  # about the same robot-steps per row
        r = throughput(train, n, steps, args.backend, args.repeats)
        base = base or r
        print(f"  {n:>5} {r:>14.0f} {r / base:>7.1f}x")

    print(f"wall segments (mazes, N = {args.robots}):")
    print(f"  {'segments':>8} {'arena':>9} {'robot-steps/s':>14} {'vs 8':>6}")
    rates = {}
    for pieces in (1, 12, 49, 199):
        world = maze_world(pieces)
        r = throughput(world, args.robots, args.steps, args.backend, args.repeats)
        rates[len(world.segments)] = r
        size = world.bounds[2]
        first = next(iter(rates.values()))
        print(f"  {len(world.segments):>8} {size:>4.1f} m sq {r:>14.0f} {r / first:>5.0%}")
    lo, hi = min(rates), max(rates)
    print(f"  ratio {hi}-segment / {lo}-segment throughput: {rates[hi] / rates[lo]:.0%}  (target >= 40%)")


if __name__ == "__main__":
    main()
