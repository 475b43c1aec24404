"""Evaluation in generated worlds: a fixed set of seeded random worlds no training run draws from.

The shipped worlds are five; a controller tuned on two of them can pass the other three by luck.
:func:`evaluate_generated` drives a controller in :data:`EVALUATION_WORLDS` worlds of
:func:`sim2d.generate.random_world` (seeds from :data:`EVALUATION_SEED`, a range kept apart from every
seed a data set, a training run or a start pose is drawn from) from the first :data:`STARTS` start
poses of each, and sums it up as one row: starts survived, the following share of the surviving runs,
runs that followed the wall, and the **block coverage**: the share of the perimeter of the block a run
started beside that the run passed within :data:`~xfuzzy.control.following.CONTOUR_REACH` of (a wall
follower goes round its own block; the world's contour coverage would count the other blocks too,
which no wall follower reaches). Mean and worst world are given.

What it can show: how the controller drives in worlds it never saw, with corridors, pockets, oblique
and curved faces and other looks. What it cannot: the generator's worlds are one family; survival
here says nothing of a world outside its ranges.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import replace
from typing import Any, Final

import numpy as np

from sim2d import World
from sim2d.generate import random_world
from xfuzzy.control.evaluate import EvalConfig, evaluate
from xfuzzy.control.following import CONTOUR_REACH, FOLLOWING_TARGET, polygon_points
from xfuzzy.control.rollout import InputSource
from xfuzzy.fuzzy.tsk import TSK

#: The first seed of the evaluation worlds (training and data sets never draw generated worlds here).
EVALUATION_SEED: Final = 900_000
#: How many generated worlds an evaluation drives in.
EVALUATION_WORLDS: Final = 20
#: Start poses per generated world (the world's first ones).
STARTS: Final = 2
#: The first seed of the generated training worlds; a demo seed ``k`` draws from
#: ``TRAINING_SEED + TRAINING_STRIDE * k`` on (:func:`training_world_names` refuses a seed whose range
#: would reach the evaluation worlds).
TRAINING_SEED: Final = 100_000
#: The seeds between two demo seeds' generated training worlds (the most one run can draw).
TRAINING_STRIDE: Final = 100


def evaluation_worlds(n: int = EVALUATION_WORLDS, first: int = EVALUATION_SEED) -> list[World]:
    """The generated evaluation worlds: seeds ``first`` .. ``first + n - 1``.

    Args:
        n: how many worlds.
        first: the first seed.

    Returns:
        The worlds, in seed order.
    """
    if n < 1:
        raise ValueError(f"generated worlds: expected at least 1, got {n}")
    return [random_world(first + i) for i in range(n)]


def training_world_names(n: int, seed: int = 0) -> list[str]:
    """The names (``random_<seed>``, for :func:`sim2d.load_world`) of a run's ``n`` generated training worlds.

    Args:
        n: how many worlds, 0 to :data:`TRAINING_STRIDE`.
        seed: the run's seed (each seed draws its own worlds), 0 or more.

    Returns:
        The names, in seed order; none lies in the evaluation range.

    Raises:
        ValueError: ``n`` or ``seed`` out of range, or a range that would reach the evaluation worlds.
    """
    if not 0 <= n <= TRAINING_STRIDE:
        raise ValueError(f"generated training worlds: expected 0 to {TRAINING_STRIDE}, got {n}")
    if seed < 0:
        raise ValueError(f"seed: expected 0 or more, got {seed}")
    first = TRAINING_SEED + TRAINING_STRIDE * seed
    if first < EVALUATION_SEED + EVALUATION_WORLDS and first + n > EVALUATION_SEED:
        raise ValueError(
            f"seed {seed}: its generated training worlds ({first}..{first + n - 1}) would overlap the "
            f"evaluation worlds ({EVALUATION_SEED}..{EVALUATION_SEED + EVALUATION_WORLDS - 1})"
        )
    return [f"random_{first + k}" for k in range(n)]


def block_coverage(world: World, xy: np.ndarray, reach: float = CONTOUR_REACH) -> float:
    """The share of the perimeter of the block nearest to the run's first point that the run ``xy``
    (T, 2) passed within ``reach`` m of.

    Args:
        world: the world (its obstacles are the blocks).
        xy: the run's positions, the start first.
        reach: the distance at which a perimeter point counts as passed, m.

    Returns:
        The share in [0, 1]; 0 for a world without blocks or an empty run.
    """
    path = np.asarray(xy, dtype=np.float64).reshape(-1, 2)
    if not world.obstacles or len(path) == 0:
        return 0.0
    blocks = [polygon_points(np.asarray(ob.polygon)) for ob in world.obstacles]
    nearest = min(blocks, key=lambda pts: float(np.min(np.linalg.norm(pts - path[0], axis=1))))
    passed = np.zeros(len(nearest), dtype=bool)
    for i in range(0, len(path), 512):
        d2 = ((path[i : i + 512, None, :] - nearest[None, :, :]) ** 2).sum(-1)
        passed |= (d2 <= reach * reach).any(axis=0)
    return float(passed.mean())


def evaluate_generated(
    controller: TSK, source: InputSource, config: EvalConfig, worlds: Sequence[World] | None = None
) -> dict[str, Any]:
    """Drive ``controller`` in the generated evaluation worlds and sum it up (module doc).

    Args:
        controller: the rule base.
        source: its input source (lidar, or a hybrid's CNN).
        config: episode length and simulation (its starts are replaced by each world's first
            :data:`STARTS`, no held-out ones).
        worlds: the worlds (default :func:`evaluation_worlds`).

    Returns:
        ``worlds``, ``starts``, ``survived``, ``followed``, ``following_share`` (mean over the surviving
        runs, None if none survived), ``block_coverage`` (mean over every run), ``worst_world`` (the
        world with the fewest starts survived, then the least block coverage) and ``per_world`` rows.
    """
    cfg = replace(config, n_starts=STARTS, held_out=0)
    per_world: list[dict[str, Any]] = []
    for world in worlds if worlds is not None else evaluation_worlds():
        summary, res = evaluate(controller, world, source, cfg)
        assert res.poses is not None
        runs = summary["runs"]
        cover = [block_coverage(world, res.poses[: int(res.steps[0, k]) + 1, k, :2]) for k in range(len(runs))]
        per_world.append(
            {
                "world": world.name,
                "starts": len(runs),
                "survived": int(summary["survived"]),
                "followed": int(summary["followed"]),
                "following_shares": [float(r["following_share"]) for r in runs if r["survived"]],
                "block_coverage": float(np.mean(cover)),
            }
        )
    shares = [s for w in per_world for s in w["following_shares"]]
    worst = min(per_world, key=lambda w: (w["survived"] / w["starts"], w["block_coverage"]))
    return {
        "worlds": len(per_world),
        "starts": sum(w["starts"] for w in per_world),
        "survived": sum(w["survived"] for w in per_world),
        "followed": sum(w["followed"] for w in per_world),
        "following_target": FOLLOWING_TARGET,
        "following_share": float(np.mean(shares)) if shares else None,
        "block_coverage": float(np.mean([w["block_coverage"] for w in per_world])),
        "worst_world": {k: worst[k] for k in ("world", "starts", "survived", "block_coverage")},
        "per_world": per_world,
    }
