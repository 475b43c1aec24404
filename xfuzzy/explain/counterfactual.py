"""Counterfactuals the world can realise: the smallest change of the scene that changes a decision.

``smallest_flip`` (:mod:`xfuzzy.explain.chain`) changes one input in sector space, which no camera can
show. Here the change is made in the simulator and everything downstream runs on it: the lidar
reads the changed scene, or the camera renders it and the CNN reads the frame, and the rules decide.
Two searches per decision, each over a grid, smallest change first:

- **the pose** (:func:`pose_counterfactual`): shift the robot sideways (along its left normal,
  :data:`SHIFTS`, m) or turn it on the spot (:data:`TURNS_DEG`), one at a time;
- **the nearest wall** (:func:`wall_counterfactual`): move the wall segment nearest to the robot
  along its normal (the whole obstacle it belongs to, or that side of the arena), towards the robot
  (positive) or away (:data:`WALL_SHIFTS`, m).

A candidate counts when the robot fits there and the episode would go on (the failure rule of
``sim2d.sensors.check_failure`` does not fire); each search reports the smallest change that **flips
the sign of the steering** and, separately, the smallest that **changes the deciding rule** (the
strongest one). The result carries the changed pose (and the
changed world, as a world file's dict), the command and rule before and after, and the sentences
(:mod:`xfuzzy.explain.why`) for both. Re-running the controller there gives the same (the tests do it
in a fresh process).

What it can show: how far the decision is from changing, in metres and degrees a person can see.
What it cannot: the grid's step bounds the precision (a change smaller than one step reads as that
step), and one change at a time is searched, not combinations.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, replace
from typing import TYPE_CHECKING, Any

import numpy as np

from sim2d import Camera, World, WorldError
from sim2d.geometry import point_segment_distance
from sim2d.sensors import Sensors, check_failure
from sim2d.world import Pose
from xfuzzy.explain.why import decision

if TYPE_CHECKING:
    from sim2d import SimConfig
    from xfuzzy.fuzzy.tsk import TSK


@dataclass(frozen=True)
class Decider:
    """What the searches drive: the rules, the simulator settings, and a hybrid's CNN estimator.

    A :class:`xfuzzy.explain.load.LoadedController` has the same three attributes and serves as well.
    """

    controller: TSK
    sim: SimConfig
    estimator: Callable[[np.ndarray], Any] | None = None  # frames (N, H, W, 3) -> eq. 9 (N, 4); None: the lidar


#: Anything with ``controller``, ``sim`` and ``estimator`` (a :class:`Decider` or a ``LoadedController``).
Driven = Any


def _ladder(step: float, most: float) -> np.ndarray:
    """+-step, +-2 step, ... up to +-most, smallest first (+ before -)."""
    k = np.arange(1, round(most / step) + 1) * step
    return np.round(np.stack([k, -k], axis=1).reshape(-1), 10)


#: Sideways shifts of the pose, m (positive: to the robot's left).
SHIFTS = _ladder(0.02, 1.0)
#: Turns of the pose, degrees (positive: to the left).
TURNS_DEG = _ladder(1.0, 45.0)
#: Shifts of the nearest wall along its normal, m (positive: towards the robot).
WALL_SHIFTS = _ladder(0.02, 0.8)
#: Candidates decided per batch (the search stops at the first batch with a hit).
BATCH = 24


def inputs_at(loaded: Driven, world: World, poses: np.ndarray) -> np.ndarray:
    """The controller's inputs (N, n) at ``poses`` (N, 3) in ``world``: the lidar's S1..S4, or the CNN's
    eq. 9 reading of the frames the camera renders there, one frame a pass (a one-robot rollout's
    source, to the bit).

    Args:
        loaded: the controller.
        world: the world.
        poses: robot poses.

    Returns:
        The inputs before the rules' clamp.
    """
    p = np.atleast_2d(np.asarray(poses, dtype=np.float64))
    sim = loaded.sim
    if loaded.estimator is None:
        return np.asarray(Sensors(world.segments, sim.lidar, sim.aux).lidar(p).left, dtype=np.float64)
    frames = Camera(world, sim.camera).render(p)
    # one frame a pass, as a one-robot rollout reads it: a CNN's fp32 kernels round differently with the
    # batch's size, and the smallest change that flips a decision leaves the steering within 1e-6 of zero
    read = [np.asarray(loaded.estimator(frames[i : i + 1]), dtype=np.float64) for i in range(len(frames))]
    return np.concatenate(read) if read else np.empty((0, 4))


def _drivable(loaded: Driven, world: World, poses: np.ndarray) -> np.ndarray:
    """(N,) whether the robot fits at each pose and the episode would go on there."""
    sim = loaded.sim
    fits = world.clearance(poses[:, :2]) > sim.robot.radius
    sectors = Sensors(world.segments, sim.lidar, sim.aux).lidar(poses).sectors
    fail = check_failure(sectors, np.zeros(len(poses), dtype=bool), sim.failure)
    return np.asarray(fits & ~fail.collision & ~fail.lost_wall)


def _verdict(tsk: Any, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(steer (N,), deciding rule (N,), from 0) of the rules on inputs (N, n)."""
    steer, _, rule = tsk.decide(x)
    return np.asarray(steer, dtype=np.float64), np.asarray(rule, dtype=np.int64)


def _record(
    loaded: Driven, x0: np.ndarray, x1: np.ndarray, change: str, delta: float, pose: np.ndarray
) -> dict[str, Any]:
    """The counterfactual's numbers and both sentences."""
    before, after = decision(loaded.controller, x0), decision(loaded.controller, x1)
    return {
        "change": change,
        "delta": float(delta),
        "unit": "deg" if change == "turn" else "m",
        "pose": pose.tolist(),
        "inputs": x1.tolist(),
        "steer_before": before.command,
        "steer_after": after.command,
        "rule_before": before.strongest + 1,
        "rule_after": after.strongest + 1,
        "flips_sign": bool(np.sign(after.command) != np.sign(before.command)),
        "rule_changes": after.strongest != before.strongest,
        "sentence_before": before.sentence(),
        "sentence_after": after.sentence(),
    }


def _first_hits(steer: np.ndarray, rule: np.ndarray, steer0: float, rule0: int) -> dict[str, int]:
    """The index of the first candidate that flips the sign and of the first that changes the rule."""
    hits = {}
    flips = np.flatnonzero(np.sign(steer) != np.sign(steer0))
    if len(flips):
        hits["flip"] = int(flips[0])
    other = np.flatnonzero(rule != rule0)
    if len(other):
        hits["rule"] = int(other[0])
    return hits


def pose_counterfactual(loaded: Driven, world: World, pose: np.ndarray) -> dict[str, Any]:
    """The smallest sideways shift or turn of the robot that flips the steering's sign, and the smallest
    that changes the deciding rule (module doc).

    Args:
        loaded: the controller.
        world: the world.
        pose: (3,) the decision's pose.

    Returns:
        ``{"flip": ..., "rule": ...}``: each the counterfactual (``change`` "shift" (m) or "turn" (deg),
        ``delta``, ``pose``, ``inputs``, before/after command, rule and sentence), or None where no
        candidate on the grid does it.
    """
    p0 = np.asarray(pose, dtype=np.float64).reshape(3)
    x0 = inputs_at(loaded, world, p0[None])[0]
    steer0, rule0 = _verdict(loaded.controller, x0[None])
    left = np.array([-np.sin(p0[2]), np.cos(p0[2]), 0.0])
    shifted = p0[None] + SHIFTS[:, None] * left[None]
    turned = p0[None] + np.radians(TURNS_DEG)[:, None] * np.array([0.0, 0.0, 1.0])[None]
    size = np.concatenate([np.abs(SHIFTS) / 0.02, np.abs(TURNS_DEG)])  # one grid step each: interleaved
    kinds = np.array(["shift"] * len(SHIFTS) + ["turn"] * len(TURNS_DEG))
    deltas = np.concatenate([SHIFTS, TURNS_DEG])
    poses = np.concatenate([shifted, turned])
    order = np.argsort(size, kind="stable")
    poses, kinds, deltas = poses[order], kinds[order], deltas[order]
    ok = _drivable(loaded, world, poses)
    poses, kinds, deltas = poses[ok], kinds[ok], deltas[ok]
    found: dict[str, Any] = {"flip": None, "rule": None}
    for i in range(0, len(poses), BATCH):
        x = inputs_at(loaded, world, poses[i : i + BATCH])
        steer, rule = _verdict(loaded.controller, x)
        for what, j in _first_hits(steer, rule, float(steer0[0]), int(rule0[0])).items():
            if found[what] is None:
                found[what] = _record(loaded, x0, x[j], str(kinds[i + j]), float(deltas[i + j]), poses[i + j])
        if all(v is not None for v in found.values()):
            break
    return found


def _moved_wall(world: World, segment: int, delta: float, pose: np.ndarray) -> World | None:
    """``world`` with the wall of ``segment`` moved ``delta`` m along its free-space normal (towards the
    robot for a positive ``delta``), starting at ``pose``, checked as a world file is; None where the
    move makes no valid world (an obstacle through the arena's wall, say)."""
    normal = world.segment_normals[segment]
    offsets = np.cumsum([0, *(len(o.polygon) for o in world.obstacles)])
    if segment < offsets[-1]:
        k = int(np.searchsorted(offsets, segment, side="right") - 1)
        ob = world.obstacles[k]
        block = replace(ob, polygon=ob.polygon + delta * normal[None, :])
        moved = replace(world, obstacles=(*world.obstacles[:k], block, *world.obstacles[k + 1 :]))
    else:
        side = int(segment - offsets[-1])  # the arena's box: bottom, right, top, left (x0, y0 -> x1, y0 -> ...)
        x0, y0, x1, y1 = world.bounds
        bounds = {0: (x0, y0 + delta, x1, y1), 1: (x0, y0, x1 - delta, y1), 2: (x0, y0, x1, y1 - delta)}.get(
            side, (x0 + delta, y0, x1, y1)
        )
        moved = replace(world, bounds=bounds)
    name = f"{world.name}, wall moved {delta:+.2f} m"
    moved = replace(moved, name=name, start_poses=(Pose(float(pose[0]), float(pose[1]), float(pose[2])),))
    try:
        return World.from_dict(moved.to_dict())
    except WorldError:
        return None


def wall_counterfactual(loaded: Driven, world: World, pose: np.ndarray) -> dict[str, Any]:
    """The smallest move of the wall nearest to the robot, along its normal, that flips the steering's
    sign, and the smallest that changes the deciding rule (module doc).

    Args:
        loaded: the controller.
        world: the world.
        pose: (3,) the decision's pose.

    Returns:
        ``{"flip": ..., "rule": ...}``: each the counterfactual (``change`` "wall", ``delta`` in m, positive
        towards the robot, ``segment``, ``world`` (the changed world as a world file's dict, starting at
        the pose), ``pose``, ``inputs``, before/after command, rule and sentence), or None where no move
        on the grid does it.
    """
    p0 = np.asarray(pose, dtype=np.float64).reshape(3)
    x0 = inputs_at(loaded, world, p0[None])[0]
    steer0, rule0 = _verdict(loaded.controller, x0[None])
    segment = int(np.argmin(point_segment_distance(p0[None, :2], world.segments)[0]))
    found: dict[str, Any] = {"flip": None, "rule": None}
    for delta in WALL_SHIFTS:
        moved = _moved_wall(world, segment, float(delta), p0)
        if moved is None or not _drivable(loaded, moved, p0[None])[0]:
            continue
        x = inputs_at(loaded, moved, p0[None])
        steer, rule = _verdict(loaded.controller, x)
        for what in _first_hits(steer, rule, float(steer0[0]), int(rule0[0])):
            if found[what] is None:
                record = _record(loaded, x0, x[0], "wall", float(delta), p0)
                found[what] = record | {"segment": segment, "world": moved.to_dict()}
        if all(v is not None for v in found.values()):
            break
    return found


def counterfactuals(loaded: Driven, world: World, pose: np.ndarray) -> dict[str, Any]:
    """Both searches for one decision: ``{"pose": {"flip", "rule"}, "wall": {"flip", "rule"}}`` (each None
    where none was found on the grid).

    Args:
        loaded: the controller.
        world: the world.
        pose: (3,) the decision's pose.

    Returns:
        The four counterfactuals.
    """
    return {"pose": pose_counterfactual(loaded, world, pose), "wall": wall_counterfactual(loaded, world, pose)}


def _turn_words(steer: float) -> str:
    return f"{'left' if steer > 0 else 'right'} {abs(steer):.{3 if abs(steer) < 0.1 else 2}f} rad/s"


def counterfactual_panels(
    loaded: Driven, world: World, pose: np.ndarray, found: dict[str, Any]
) -> list[dict[str, Any]]:
    """The panels of :func:`reports.figures.counterfactual_figure` for one decision: the decision itself,
    then every counterfactual found (pose and wall; sign flip and rule change), each with its world, pose,
    caption and, for a hybrid, the camera frame there.

    Args:
        loaded: the controller.
        world: the world of the decision.
        pose: (3,) its pose.
        found: :func:`counterfactuals`'s result.

    Returns:
        The panels, the decision first.
    """
    p0 = np.asarray(pose, dtype=np.float64).reshape(3)
    steer0, rule0 = _verdict(loaded.controller, inputs_at(loaded, world, p0[None]))
    panels: list[dict[str, Any]] = [
        {"world": world, "pose": p0, "caption": f"as it was: {_turn_words(float(steer0[0]))}, rule {int(rule0[0]) + 1}"}
    ]
    for where in ("pose", "wall"):
        for what in ("flip", "rule"):
            cf = found.get(where, {}).get(what)
            if cf is None:
                continue
            w = World.from_dict(cf["world"]) if where == "wall" else world
            unit = "\N{DEGREE SIGN}" if cf["unit"] == "deg" else " m"
            change = f"{cf['change']} {cf['delta']:+g}{unit}"
            caption = f"{change}: {_turn_words(cf['steer_after'])}, rule {cf['rule_after']}"
            panels.append({"world": w, "pose": np.asarray(cf["pose"]), "caption": caption, "original": p0})
    if loaded.estimator is not None:
        for panel in panels:
            panel["frame"] = Camera(panel["world"], loaded.sim.camera).render(panel["pose"][None])[0]
    return panels


def counterfactual_lines(found: dict[str, Any]) -> list[str]:
    """The counterfactuals in words, one line each (what ``xfuzzy why`` prints and the report lists).

    Args:
        found: :func:`counterfactuals`'s result.

    Returns:
        One line per search and criterion, found or not.
    """
    lines = []
    names = {"shift": "shifting the robot sideways by", "turn": "turning the robot by"}
    names["wall"] = "moving the nearest wall by"
    for where in ("pose", "wall"):
        for what, goal in (("flip", "flips the turn"), ("rule", "changes the deciding rule")):
            cf = found.get(where, {}).get(what)
            if cf is None:
                thing = "pose change" if where == "pose" else "move of the nearest wall"
                lines.append(f"no {thing} within the search range {goal}")
                continue
            unit = " degrees" if cf["unit"] == "deg" else " m"
            side = " (towards the robot)" if cf["change"] == "wall" and cf["delta"] > 0 else ""
            side = " (away from the robot)" if cf["change"] == "wall" and cf["delta"] < 0 else side
            if cf["change"] in ("shift", "turn"):
                side = " (to its left)" if cf["delta"] > 0 else " (to its right)"
            lines.append(
                f"{names[cf['change']]} {cf['delta']:+g}{unit}{side} {goal}: {_turn_words(cf['steer_before'])} "
                f"(rule {cf['rule_before']}) becomes {_turn_words(cf['steer_after'])} (rule {cf['rule_after']})"
            )
    return lines
