"""Compiled (numba) ray casting: the fast path of :mod:`sim2d.raycast`, tested against its numpy reference.

Per (ray, segment) pair the arithmetic is the reference's, operation for operation (no fused
multiply-adds: numba compiles without ``fastmath``), so both give the same distances. What is faster:

* :func:`cast_beams` reads B beams on each of N robots in one call. Per robot it keeps only the
  walls whose bounding box and then whose closest point lie within range (culling; in a world with
  a :class:`~sim2d.raycast.WallGrid` only the walls listed in the grid cells the range box
  overlaps are looked at), and when the beams are evenly spaced in angle and many walls are near
  (the lidar in a maze) each wall is tested only against the beams within
  its angular extent seen from the robot, widened by ``ANGLE_MARGIN`` and one beam each side
  (the cheap arctangent used to find that extent is within 2e-4 rad). A few uneven beams (the
  auxiliary sensor) in a world with a grid each walk the grid's cells instead, stopping at the
  first cell with a hit. The cost per robot grows with the walls near it that its beams cross,
  not with the number of walls in the world.
* :func:`cast_rays` is the plain loop over rays and segments (the camera's rays).

Kernels are compiled on first use and cached on disk next to this file where that is writable
(numba falls back to a user cache folder; with no usable cache they are compiled in memory).
"""

from __future__ import annotations

import math
import warnings
from collections.abc import Callable
from typing import Any

import numba
import numpy as np

from sim2d.raycast import END_TOL


def _jit(fn: Callable[..., Any]) -> Any:
    """``numba.njit(cache=True)``, or without the disk cache where no cache folder can be used."""
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("error", numba.NumbaWarning)
            return numba.njit(cache=True, nogil=True, error_model="numpy")(fn)
    except (RuntimeError, numba.NumbaWarning, OSError):
        return numba.njit(cache=False, nogil=True, error_model="numpy")(fn)


def _jit_inline(fn: Callable[..., Any]) -> Any:
    """:func:`_jit` for a helper inlined into its callers by numba (no call in the inner loops): a kernel
    split into readable parts runs as fast as the one it was."""
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("error", numba.NumbaWarning)
            return numba.njit(cache=True, nogil=True, error_model="numpy", inline="always")(fn)
    except (RuntimeError, numba.NumbaWarning, OSError):
        return numba.njit(cache=False, nogil=True, error_model="numpy", inline="always")(fn)


_PI = math.pi
#: Widening (rad) of a wall's angular extent before beams are pruned: 5x the arctangent's error.
ANGLE_MARGIN = 1e-3
#: Walls in range above which each wall is tested only against the beams within its angular extent.
SPAN_MIN_WALLS = 12
_TWO_PI = 2.0 * math.pi
_HALF_PI = 0.5 * math.pi


@_jit
def fast_atan2(y: float, x: float) -> float:
    """atan2(y, x) to within 2e-4 rad (a polynomial; only used to bound angular extents)."""
    ax = abs(x)
    ay = abs(y)
    mx = max(ax, ay)
    if mx == 0.0:
        return 0.0
    a = min(ax, ay) / mx
    s = a * a
    r = (((-0.0464964749 * s + 0.15931422) * s - 0.327622764) * s) * a + a
    if ay > ax:
        r = _HALF_PI - r
    if x < 0.0:
        r = _PI - r
    if y < 0.0:
        r = -r
    return r


@_jit
def _hit_beams(
    i0: int,
    i1: int,
    dxs: np.ndarray,
    dys: np.ndarray,
    best: np.ndarray,
    rx: float,
    ry: float,
    tn: float,
    ex: float,
    ey: float,
    par: float,
) -> None:
    """best[i] = min(best[i], t) over beams i0..i1-1 that hit the segment (a = o + (rx, ry), e)."""
    for i in range(i0, i1):
        dx = dxs[i]
        dy = dys[i]
        den = dx * ey - dy * ex
        inv = 1.0 / den
        t = tn * inv
        u = (rx * dy - ry * dx) * inv
        ok = (abs(den) > par) & (t > 0.0) & (u >= -END_TOL) & (u <= 1.0 + END_TOL) & (t < best[i])
        best[i] = t if ok else best[i]


@_jit
def _span(lo: float, hi: float, phi0: float, dphi: float, b: int) -> tuple[int, int]:
    """Beams i0..i1-1 (of b at angles phi0 + i * dphi) within one beam of the angle interval [lo, hi]."""
    f_lo = (lo - phi0) / dphi
    f_hi = (hi - phi0) / dphi
    i0 = math.floor(min(f_lo, f_hi)) - 1
    i1 = math.ceil(max(f_lo, f_hi)) + 2
    return max(i0, 0), min(i1, b)


@_jit
def _pair(w: np.ndarray, x: float, y: float, dx: float, dy: float) -> float:
    """Distance t along the ray (x, y) + t (dx, dy) to wall row ``w``, ``inf`` for a miss (the reference's
    arithmetic)."""
    ex = w[2]
    ey = w[3]
    den = dx * ey - dy * ex
    inv = 1.0 / den
    rx = w[0] - x
    ry = w[1] - y
    t = (rx * ey - ry * ex) * inv
    u = (rx * dy - ry * dx) * inv
    if (abs(den) > w[4]) & (t > 0.0) & (u >= -END_TOL) & (u <= 1.0 + END_TOL):
        return t
    return np.inf


@_jit
def _march(
    x: float,
    y: float,
    dx: float,
    dy: float,
    reach: float,
    walls: np.ndarray,
    grid: tuple[float, float, float, int, int, np.ndarray, np.ndarray],
) -> float:
    """First hit within ``reach`` of one ray, walking the grid's cells along it (Amanatides-Woo) and
    stopping in the first cell that holds a hit nearer than the cell's far side. ``grid`` is
    (gx0, gy0, inv_cell, nx, ny, starts, items), as :func:`cast_beams` takes them."""
    gx0, gy0, inv_cell, nx, ny, starts, items = grid
    fx = (x - gx0) * inv_cell
    fy = (y - gy0) * inv_cell
    ci = math.floor(fx)
    cj = math.floor(fy)
    best = np.inf
    if ci < 0 or cj < 0 or ci >= nx or cj >= ny:  # outside the grid: every wall
        for j in range(walls.shape[0]):
            best = min(best, _pair(walls[j], x, y, dx, dy))
        return best
    si = 1 if dx > 0.0 else -1
    sj = 1 if dy > 0.0 else -1
    # ray parameter t (metres) where it crosses the next vertical / horizontal cell boundary
    tx = ((ci + (si > 0)) - fx) / (dx * inv_cell) if dx != 0.0 else np.inf
    ty = ((cj + (sj > 0)) - fy) / (dy * inv_cell) if dy != 0.0 else np.inf
    ddx = 1.0 / (abs(dx) * inv_cell) if dx != 0.0 else np.inf
    ddy = 1.0 / (abs(dy) * inv_cell) if dy != 0.0 else np.inf
    while True:
        cell = cj * nx + ci
        for q in range(starts[cell], starts[cell + 1]):
            best = min(best, _pair(walls[items[q]], x, y, dx, dy))
        far = min(tx, ty)
        if best < far - 1e-9 or far > reach:
            return best
        if tx < ty:
            ci += si
            tx += ddx
        else:
            cj += sj
            ty += ddy
        if ci < 0 or cj < 0 or ci >= nx or cj >= ny:
            return best


@_jit
def _near(w: np.ndarray, x: float, y: float, reach: float, reach2: float) -> bool:
    """Whether wall row ``w`` of the table comes within ``reach`` of (x, y) (bounding box, then closest point)."""
    if w[6] > x + reach or w[7] < x - reach or w[8] > y + reach or w[9] < y - reach:
        return False
    px = x - w[0]
    py = y - w[1]
    tau = min(max((px * w[2] + py * w[3]) * w[5], 0.0), 1.0)
    qx = px - tau * w[2]
    qy = py - tau * w[3]
    return qx * qx + qy * qy <= reach2


@_jit
def cast_beams(
    ox: np.ndarray,
    oy: np.ndarray,
    ch: np.ndarray,
    sh: np.ndarray,
    ca: np.ndarray,
    sa: np.ndarray,
    uniform: bool,
    phi0: float,
    dphi: float,
    max_range: float,
    walls: np.ndarray,
    gx0: float,
    gy0: float,
    inv_cell: float,
    nx: int,
    ny: int,
    starts: np.ndarray,
    items: np.ndarray,
    out: np.ndarray,
) -> None:
    """Ranges ``out`` (N, B) of B beams on N robots (``inf`` beyond ``max_range``).

    Robot k stands at (ox[k], oy[k]) with heading cosine/sine ch[k], sh[k]; beam i points at
    relative angle phi_i with cosine/sine ca[i], sa[i] (when ``uniform``, phi_i = phi0 + i * dphi up
    to rounding). ``walls`` is the (S, 10) table of :func:`sim2d.raycast.wall_table`; ``gx0`` ..
    ``items`` its :class:`sim2d.raycast.WallGrid` (``nx == 0``: none, every wall is checked).
    """
    n = ox.shape[0]
    b = ca.shape[0]
    s = walls.shape[0]
    dxs = np.empty(b)
    dys = np.empty(b)
    best = np.empty(b)
    cand = np.empty(s, dtype=np.int64)
    stamp = np.full(s, -1, dtype=np.int64)  # robot that last gathered each wall (grid cells share walls)
    reach = max_range * (1.0 + 1e-9) + 1e-9  # walls farther than this cannot be hit within range
    grid = (gx0, gy0, inv_cell, nx, ny, starts, items)
    for k in range(n):
        x = ox[k]
        y = oy[k]
        c = ch[k]
        sn = sh[k]
        for i in range(b):
            dxs[i] = c * ca[i] - sn * sa[i]
            dys[i] = sn * ca[i] + c * sa[i]
            best[i] = np.inf
        if nx > 0 and not uniform and not math.isinf(reach):  # few beams in a big world: walk the grid
            for i in range(b):
                t = _march(x, y, dxs[i], dys[i], reach, walls, grid)
                out[k, i] = t if t <= max_range else np.inf
            continue
        m = _gather(x, y, reach, walls, grid, k, stamp, cand)
        # Few walls in range: every beam against each is cheapest. Many: each only against its beams.
        spans = uniform and m > SPAN_MIN_WALLS
        _hit_walls(walls, cand, m, x, y, c, sn, dxs, dys, best, spans, phi0, dphi)
        for i in range(b):
            out[k, i] = best[i] if best[i] <= max_range else np.inf


@_jit_inline
def _gather(
    x: float,
    y: float,
    reach: float,
    walls: np.ndarray,
    grid: tuple[float, float, float, int, int, np.ndarray, np.ndarray],
    k: int,
    stamp: np.ndarray,
    cand: np.ndarray,
) -> int:
    """Put the walls within ``reach`` of robot ``k`` at (x, y) into ``cand[:m]``; return m. With a grid
    only the walls of the cells the range box overlaps are looked at (``stamp`` skips a wall already seen)."""
    reach2 = reach * reach
    m = 0
    if grid[3] == 0:  # no grid (nx == 0)
        for j in range(walls.shape[0]):
            if _near(walls[j], x, y, reach, reach2):
                cand[m] = j
                m += 1
    elif math.isinf(reach):  # every wall is in range
        for j in range(walls.shape[0]):
            cand[m] = j
            m += 1
    else:
        gx0, gy0, inv_cell, nx, ny, starts, items = grid
        ci0 = max(math.floor((x - reach - gx0) * inv_cell), 0)
        ci1 = min(math.floor((x + reach - gx0) * inv_cell), nx - 1)
        cj0 = max(math.floor((y - reach - gy0) * inv_cell), 0)
        cj1 = min(math.floor((y + reach - gy0) * inv_cell), ny - 1)
        for cj in range(cj0, cj1 + 1):
            for ci in range(ci0, ci1 + 1):
                cell = cj * nx + ci
                for q in range(starts[cell], starts[cell + 1]):
                    j = items[q]
                    if stamp[j] != k:
                        stamp[j] = k
                        if _near(walls[j], x, y, reach, reach2):
                            cand[m] = j
                            m += 1
    return m


@_jit_inline
def _hit_walls(
    walls: np.ndarray,
    cand: np.ndarray,
    m: int,
    x: float,
    y: float,
    c: float,
    sn: float,
    dxs: np.ndarray,
    dys: np.ndarray,
    best: np.ndarray,
    spans: bool,
    phi0: float,
    dphi: float,
) -> None:
    """Lower ``best`` by the walls ``cand[:m]`` for the beams (``dxs``, ``dys``) of a robot at (x, y) with
    heading cosine/sine (c, sn): every beam, or with ``spans`` only those within each wall's angular extent."""
    b = dxs.shape[0]
    for q in range(m):
        w = walls[cand[q]]
        ex = w[2]
        ey = w[3]
        rx = w[0] - x
        ry = w[1] - y
        tn = rx * ey - ry * ex
        if not spans:
            _hit_beams(0, b, dxs, dys, best, rx, ry, tn, ex, ey, w[4])
            continue
        # angular extent of the segment seen from the robot, relative to the heading
        a0 = fast_atan2(-sn * rx + c * ry, c * rx + sn * ry)
        bx = rx + ex
        by = ry + ey
        a1 = fast_atan2(-sn * bx + c * by, c * bx + sn * by)
        diff = a1 - a0
        if diff > _PI:
            diff -= _TWO_PI
        elif diff < -_PI:
            diff += _TWO_PI
        if abs(diff) > _PI - 1e-3:  # the robot (nearly) on the segment's line between its ends
            _hit_beams(0, b, dxs, dys, best, rx, ry, tn, ex, ey, w[4])
            continue
        lo = a0 + min(diff, 0.0) - ANGLE_MARGIN  # in (-2 pi, pi]
        hi = lo + abs(diff) + 2 * ANGLE_MARGIN  # in (-2 pi, 2 pi)
        i0, i1 = _span(lo, hi, phi0, dphi, b)
        if i0 < i1:
            _hit_beams(i0, i1, dxs, dys, best, rx, ry, tn, ex, ey, w[4])
        if lo < -_PI + 0.1:  # the extent also covers angles just below pi (or wraps past -pi)
            i0, i1 = _span(lo + _TWO_PI, hi + _TWO_PI, phi0, dphi, b)
            if i0 < i1:
                _hit_beams(i0, i1, dxs, dys, best, rx, ry, tn, ex, ey, w[4])
        if hi > _PI - 0.1:
            i0, i1 = _span(lo - _TWO_PI, hi - _TWO_PI, phi0, dphi, b)
            if i0 < i1:
                _hit_beams(i0, i1, dxs, dys, best, rx, ry, tn, ex, ey, w[4])


@_jit_inline
def _nearest_wall(walls: np.ndarray, x: float, y: float, dx: float, dy: float) -> tuple[float, int]:
    """(t, index) of the nearest wall row the ray (x, y) + t (dx, dy) hits: the lowest index among equally
    near ones, (inf, -1) for no hit."""
    best = np.inf
    kbest = -1
    for j in range(walls.shape[0]):
        t = _pair(walls[j], x, y, dx, dy)  # inf for a miss
        if t < best:
            best = t
            kbest = j
    return best, kbest


@_jit
def cast_rays(
    ox: np.ndarray,
    oy: np.ndarray,
    dxs: np.ndarray,
    dys: np.ndarray,
    max_range: float,
    walls: np.ndarray,
    dist: np.ndarray,
    seg: np.ndarray,
) -> None:
    """First hit of each ray (origin ox, oy; direction dxs, dys) against every wall of ``walls``.

    Writes ``dist`` (R,) (``inf`` beyond ``max_range``) and ``seg`` (R,) (the lowest index among
    equally near segments, -1 for no hit), as the reference does.
    """
    r = ox.shape[0]
    for i in range(r):
        x = ox[i]
        y = oy[i]
        dx = dxs[i]
        dy = dys[i]
        best, kbest = _nearest_wall(walls, x, y, dx, dy)
        if best <= max_range:
            dist[i] = best
            seg[i] = kbest
        else:
            dist[i] = np.inf
            seg[i] = -1
