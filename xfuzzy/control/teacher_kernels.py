"""Compiled (numba) look-ahead of the map-aware teacher (``xfuzzy.control.teacher``).

Per robot, every candidate arc (a constant steering command held over the horizon) is driven on the
precomputed relative poses of that arc, and scored on the world's :class:`sim2d.distance_field.DistanceField`:
the clearance at every step (a collision below the margin), and the side sector S1 every few steps,
read by marching S1's beams through the field (sphere tracing: each step moves by the clearance, so
it never passes a wall). Where no single arc is free, pairs of arcs are searched (the first held for
``split`` steps, the second to the longer fallback horizon). The field's bilinear look-up is the
one of ``DistanceField.__call__``, operation for operation.
"""

from __future__ import annotations

import math
from typing import Any

import numba
import numpy as np

#: A march stops when the clearance ahead is below this (m): the beam has reached a wall.
HIT = 0.004
#: The most steps one beam's march takes (a beam that grazes a wall creeps along it).
MAX_MARCH = 48
#: What a point off the grid reads (``sim2d.distance_field.OUTSIDE``).
OUTSIDE = -1.0


def _jit(fn: Any) -> Any:
    try:
        return numba.njit(cache=True, nogil=True, error_model="numpy")(fn)
    except (RuntimeError, OSError):  # no usable cache folder
        return numba.njit(cache=False, nogil=True, error_model="numpy")(fn)


def _jit_inline(fn: Any) -> Any:
    """:func:`_jit` for the inner helpers, inlined into their callers (no call in the inner loops)."""
    try:
        return numba.njit(cache=True, nogil=True, error_model="numpy", inline="always")(fn)
    except (RuntimeError, OSError):
        return numba.njit(cache=False, nogil=True, error_model="numpy", inline="always")(fn)


@_jit_inline
def sample(f: np.ndarray, x0: float, y0: float, inv: float, x: float, y: float) -> float:
    """The field ``f`` (ny, nx) at (x, y), bilinear (``DistanceField.__call__``)."""
    gx = (x - x0) * inv
    gy = (y - y0) * inv
    ny, nx = f.shape
    if not (gx >= 0.0 and gy >= 0.0 and gx < nx - 1 and gy < ny - 1):
        return OUTSIDE
    i = int(gx)
    j = int(gy)
    fx = gx - i
    fy = gy - j
    return (
        f[j, i] * (1 - fx) * (1 - fy)
        + f[j, i + 1] * fx * (1 - fy)
        + f[j + 1, i] * (1 - fx) * fy
        + f[j + 1, i + 1] * fx * fy
    )


@_jit_inline
def march(
    f: np.ndarray, x0: float, y0: float, inv: float, x: float, y: float, c: float, s: float, reach: float, start: float
) -> float:
    """The range (m) of a beam from (x, y) along the unit vector (c, s); ``inf`` beyond ``reach``.

    ``start``: a distance the beam is known to travel freely (the clearance at (x, y), or 0)."""
    t = start
    for _ in range(MAX_MARCH):
        d = sample(f, x0, y0, inv, x + t * c, y + t * s)
        if d < HIT:
            return t + max(d, 0.0)
        t += d
        if t > reach:
            return math.inf
    return t


@_jit_inline
def side_range(
    f: np.ndarray,
    x0: float,
    y0: float,
    inv: float,
    x: float,
    y: float,
    th: float,
    beams: np.ndarray,
    reach: float,
    clear: float,
) -> float:
    """S1 at pose (x, y, th): the shortest range over the beams at angles ``beams`` (rad, left positive).

    ``clear``: the clearance at the pose. No beam is shorter, so every march starts there, and a beam
    that reads it (within a march's stop) is the shortest."""
    best = math.inf
    start = max(clear - HIT, 0.0)
    for b in range(len(beams)):
        a = th + beams[b]
        r = march(f, x0, y0, inv, x, y, math.cos(a), math.sin(a), reach, start)
        if r < best:
            best = r
            if best <= clear + HIT:
                break
    return best


@_jit_inline
def drive_arc(
    f: np.ndarray,
    grid: np.ndarray,
    x: float,
    y: float,
    th: float,
    rel: np.ndarray,
    steps: int,
    offset: int,
    beams: np.ndarray,
    settings: np.ndarray,
    out: np.ndarray,
    limit: float,
) -> None:
    """Drive ``steps`` steps of an arc's relative poses ``rel`` (H, 3) from pose (x, y, th).

    ``grid`` is (x0, y0, 1 / resolution); ``settings`` is :func:`plan`'s.
    ``offset`` is the number of steps already driven (S1 is read when the step's number is a
    multiple of ``every``). ``out`` accumulates (sum of squared S1 errors, S1 readings, the step the
    robot collided at or -1, whether S1 passed ``lost``, the final x, y, heading, whether it stopped
    early). The drive stops early once the squared errors, spread over every reading the whole
    horizon would take, reach ``limit``: the arc's cost can only be higher (branch and bound).
    """
    x0, y0, inv = grid[0], grid[1], grid[2]
    target, margin, lost, reach, every = settings[0], settings[1], settings[2], settings[3], int(settings[4])
    bound = settings[13]
    inv_total = 1.0 / max(int(settings[5]) // every, 1)  # the readings of a whole horizon
    c, s = math.cos(th), math.sin(th)
    safe = 0  # steps still known to be clear: the field changes by at most ``bound`` a step
    for k in range(steps):
        px = x + c * rel[k, 0] - s * rel[k, 1]
        py = y + s * rel[k, 0] + c * rel[k, 1]
        pth = th + rel[k, 2]
        out[4], out[5], out[6] = px, py, pth
        read = (offset + k + 1) % every == 0
        d = -1.0
        if safe > 0 and not read:
            safe -= 1
        else:
            d = sample(f, x0, y0, inv, px, py)
            if d < margin:
                out[2] = offset + k
                return
            safe = int((d - margin) / bound)
        if read:
            s1 = side_range(f, x0, y0, inv, px, py, pth, beams, reach, d)
            e = min(s1, reach) - target
            out[0] += e * e
            out[1] += 1.0
            if s1 > lost:
                out[3] = 1.0
            if out[0] * inv_total >= limit:
                out[7] = 1.0
                return


@_jit_inline
def trapped(
    f: np.ndarray,
    grid: np.ndarray,
    x: float,
    y: float,
    th: float,
    escapes: np.ndarray,
    steps: int,
    margin: float,
    bound: float,
) -> bool:
    """Whether every escape arc ``escapes`` (E, H, 3), driven ``steps`` steps from (x, y, th), comes
    within ``margin`` of a wall: a pose the robot could not turn away from."""
    c, s = math.cos(th), math.sin(th)
    for e in range(escapes.shape[0]):
        hit = False
        safe = 0
        for k in range(steps):
            if safe > 0:
                safe -= 1
                continue
            px = x + c * escapes[e, k, 0] - s * escapes[e, k, 1]
            py = y + s * escapes[e, k, 0] + c * escapes[e, k, 1]
            d = sample(f, grid[0], grid[1], grid[2], px, py)
            if d < margin:
                hit = True
                break
            safe = int((d - margin) / bound)
        if not hit:
            return False
    return True


# long: the docstring gives each of its 13 array parameters a line (a compiled kernel takes arrays, not a config)
@_jit
def plan(
    f: np.ndarray,
    grid: np.ndarray,
    poses: np.ndarray,
    steer: np.ndarray,
    order: np.ndarray,
    rel: np.ndarray,
    escapes: np.ndarray,
    beams: np.ndarray,
    settings: np.ndarray,
    costs: np.ndarray,
    two_stage: np.ndarray,
    labels: np.ndarray,
    doomed: np.ndarray,
    pruned: np.ndarray,
) -> None:
    """Pick each robot's arc (module doc).

    Args:
        poses: (N, 3) the robots' poses.
        steer: (U,) the candidate commands, ascending and evenly spaced (rad/s).
        order: (U,) the order the arcs are tried in.
        rel: (U, H2, 3) each command's relative poses after 1..H2 steps (H2 the fallback horizon).
        settings: (target, clearance, lost, reach, every, horizon, split, horizon2, effort, collide
            cost, lost cost, escape steps, trap cost, the most the field can change in one step).
        escapes: (E, H, 3) the relative poses of the escape arcs (an arc's end is trapped when all collide).
        costs: (U,) scratch, the single arcs' costs.
        two_stage: (U,) scratch, the best pair cost of each first arc.
        labels: (N,) out, the chosen command.
        doomed: (N,) out, 1 where every arc (and every pair) collides.
        pruned: (U,) scratch, the arcs whose drive stopped early (their cost is only a lower bound).
    """
    collide_cost, lost_cost = settings[9], settings[10]
    n_arcs = len(steer)
    acc = np.zeros(8)
    acc2 = np.zeros(8)
    for r in range(poses.shape[0]):
        x, y, th = poses[r, 0], poses[r, 1], poses[r, 2]
        free = False
        best_cost = math.inf
        for q in range(n_arcs):  # ``order``: from the straight arc outwards, so a good bound comes early
            u = order[q]
            costs[u] = _arc_cost(f, grid, x, y, th, rel[u], escapes, beams, settings, acc, steer[u], best_cost)
            pruned[u] = acc[7] > 0
            if acc[2] < 0 and acc[3] == 0.0 and acc[7] == 0.0:
                free = True
            if costs[u] < best_cost:
                best_cost = costs[u]
        if free:
            best = int(np.argmin(costs))
            for u in (best - 1, best + 1):  # the parabola needs its neighbours' whole costs
                if 0 <= u < n_arcs and pruned[u]:
                    costs[u] = _arc_cost(f, grid, x, y, th, rel[u], escapes, beams, settings, acc, steer[u], math.inf)
            labels[r] = _refine(costs, steer, best, collide_cost, lost_cost)
            doomed[r] = 0
            continue
        # No single arc is free: a turn, then another (a pocket's dead end, a tight concave corner).
        _pairs(f, grid, x, y, th, steer, rel, escapes, beams, settings, acc, acc2, two_stage)
        best2 = int(np.argmin(two_stage))
        if two_stage[best2] < collide_cost:
            labels[r] = steer[best2]
            doomed[r] = 0
        else:
            best = int(np.argmin(costs))
            labels[r] = steer[best]
            doomed[r] = 1


@_jit_inline
def _pairs(
    f: np.ndarray,
    grid: np.ndarray,
    x: float,
    y: float,
    th: float,
    steer: np.ndarray,
    rel: np.ndarray,
    escapes: np.ndarray,
    beams: np.ndarray,
    settings: np.ndarray,
    acc: np.ndarray,
    acc2: np.ndarray,
    two_stage: np.ndarray,
) -> None:
    """``two_stage[u]``: the best cost of arc u held ``split`` steps, then any arc to ``horizon2``."""
    split, horizon2, effort = int(settings[6]), int(settings[7]), settings[8]
    collide_cost, lost_cost, escape, trap_cost = settings[9], settings[10], int(settings[11]), settings[12]
    for u in range(len(steer)):
        acc[:] = 0.0
        acc[2] = -1.0
        drive_arc(f, grid, x, y, th, rel[u], split, 0, beams, settings, acc, math.inf)
        two_stage[u] = math.inf
        if acc[2] >= 0:
            two_stage[u] = collide_cost * (3.0 - acc[2] / horizon2)
            continue
        for v in range(len(steer)):
            acc2[:] = acc[:]
            drive_arc(f, grid, acc[4], acc[5], acc[6], rel[v], horizon2 - split, split, beams, settings, acc2, math.inf)
            c = acc2[0] / max(acc2[1], 1.0) + effort * 0.5 * (steer[u] * steer[u] + steer[v] * steer[v])
            if acc2[2] >= 0:
                c += collide_cost * (2.0 - acc2[2] / horizon2)
            if acc2[3] > 0:
                c += lost_cost
            if acc2[2] < 0 and escape > 0:
                if trapped(f, grid, acc2[4], acc2[5], acc2[6], escapes, escape, settings[1], settings[13]):
                    c += trap_cost
            two_stage[u] = min(two_stage[u], c)


@_jit_inline
def _arc_cost(
    f: np.ndarray,
    grid: np.ndarray,
    x: float,
    y: float,
    th: float,
    rel: np.ndarray,
    escapes: np.ndarray,
    beams: np.ndarray,
    settings: np.ndarray,
    acc: np.ndarray,
    u: float,
    limit: float,
) -> float:
    """One arc's cost (module doc); a lower bound where the drive stopped at ``limit`` (``acc[7]``)."""
    horizon, effort = int(settings[5]), settings[8]
    collide_cost, lost_cost, escape, trap_cost = settings[9], settings[10], int(settings[11]), settings[12]
    acc[:] = 0.0
    acc[2] = -1.0
    extra = effort * u * u
    drive_arc(f, grid, x, y, th, rel, horizon, 0, beams, settings, acc, limit - extra)
    cost = acc[0] / max(acc[1], 1.0) + extra
    if acc[7] > 0:
        return acc[0] / max(horizon // int(settings[4]), 1) + extra
    if acc[2] >= 0:
        cost += collide_cost * (2.0 - acc[2] / horizon)
    if acc[3] > 0:
        cost += lost_cost
    if acc[2] < 0 and escape > 0 and cost < limit:
        if trapped(f, grid, acc[4], acc[5], acc[6], escapes, escape, settings[1], settings[13]):
            cost += trap_cost
    return cost


@_jit
def _refine(costs: np.ndarray, steer: np.ndarray, best: int, collide_cost: float, lost_cost: float) -> float:
    """The command at the minimum of the parabola through the best arc's cost and its neighbours'
    (a continuous label from a discrete search), where all three are free; else the best arc's."""
    if best == 0 or best == len(costs) - 1:
        return steer[best]
    lo, mid, hi = costs[best - 1], costs[best], costs[best + 1]
    if max(lo, hi) >= min(collide_cost, lost_cost):
        return steer[best]
    curv = lo - 2.0 * mid + hi
    if curv <= 0.0:
        return steer[best]
    h = steer[best + 1] - steer[best]
    shift = 0.5 * (lo - hi) / curv  # in [-0.5, 0.5] since mid is the smallest
    return steer[best] + shift * h
