"""Seeded random worlds: an arena with blocks, corridors and pockets, a random look, start poses.

:func:`generate_world` (and :func:`random_world`, its world alone) draws, from one seed:

- an arena with outer walls and 1 to 3 blocks side by side (``blocks``; default 1 or 2, drawn from the
  seed): about 6.5 to 14 m by 8 to 9 m with one or two blocks (the shipped worlds: 8 to 10 m), up to
  18 m long with three;
- corridors between two parallel walls, drawn ``corridor[0]`` to ``corridor[1]`` wide (default 1.5 to
  3 m): between each block and every arena wall it faces, and between neighbouring blocks (those lean
  up to 20 degrees: oblique faces);
- each block's corners sharp, cut (oblique faces), rounded (curved walls) or notched (concave
  corners), and up to two pockets (dead-end bays as wide as a corridor) in opposite faces: see
  :mod:`sim2d.block_shapes`;
- a look (floor, walls, sky) from :class:`sim2d.appearance.AppearanceRanges`; walls 0.4 m high;
- start poses beside the blocks, from :func:`sim2d.starts.wall_poses` (``starts``, default 6).

Guarantees, checked on every draw after the coordinates are rounded to 0.1 mm: the world passes the
world-file validation; two walls that are not of the same block (the arena's included) are at least
``corridor[0]`` apart; every reported :class:`Corridor` and :class:`Pocket` is ``corridor[0]`` to
``corridor[1]`` wide (within :data:`TOLERANCE`); a block's walls are at least
:data:`sim2d.block_shapes.MIN_THICKNESS` thick; concave corners open at least 90 degrees. A draw
that fails is drawn again from ``numpy.random.default_rng([seed, k])``, k = 1, 2, ..., at most
:data:`ATTEMPTS` draws in all, the last without corner or face features. The same seed and options
give the same world, and :func:`write_world` the same file bytes.

>>> w = random_world(7)
>>> w.name, len(w.start_poses) >= 2, random_world(7).to_dict() == w.to_dict()
('random_7', True, True)
"""

from __future__ import annotations

import json
import math
import numbers
import os
import uuid
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from sim2d.appearance import AppearanceRanges
from sim2d.block_shapes import BlockShape, draw_block, draw_width
from sim2d.geometry import point_segment_distance, polygon_edges
from sim2d.starts import wall_poses
from sim2d.world import Obstacle, World

#: Default corridor widths (min, max), m.
CORRIDOR = (1.5, 3.0)
#: The narrowest and widest corridor a request may ask for, m (the robot is 0.44 m wide, and a wall
#: follower keeps about 0.6 m from its wall).
MIN_CORRIDOR, MAX_CORRIDOR = 1.5, 4.0
MAX_BLOCKS = 3
MAX_SEED = 2**63 - 1
WALL_HEIGHT = 0.4
#: Widths hold to within this, m: the vertices are rounded to 0.1 mm.
TOLERANCE = 2e-4
ATTEMPTS = 20

_DIGITS = 4
_MAX_SLANT = math.radians(20.0)
_MIN_SIDE = 1.3  # a block's shortest side before features, m
_MIN_HEIGHT = 2.2  # a block's least height, m
_BLOCK_WIDTH = {1: (2.6, 4.5), 2: (2.0, 3.4), 3: (1.6, 2.6)}

Point = tuple[float, float]


@dataclass(frozen=True)
class Corridor:
    """A straight stretch of passage between two parallel walls.

    Args:
        walls: the names of its two walls (an obstacle's name, or "arena").
        a: one end of the stretch's centre line, (x, y) m.
        b: the other end, (x, y) m.
        normal: unit vector across the corridor, from the first wall to the second.
        width: m, the narrower of its widths at ``a`` and ``b``.
    """

    walls: tuple[str, str]
    a: Point
    b: Point
    normal: Point
    width: float


@dataclass(frozen=True)
class Pocket:
    """A dead-end bay cut into a block's face, its two sides parallel.

    Args:
        block: the obstacle's name.
        a: one end of its mouth (a lip), (x, y) m.
        b: the other end, (x, y) m.
        inward: unit vector from the mouth into the pocket.
        depth: m, the length of its straight sides (a round end adds half the width).
        width: m, the narrower of its widths at the mouth and at the end of the straight sides.
        round_end: whether it ends in a half circle (else flat).
    """

    block: str
    a: Point
    b: Point
    inward: Point
    depth: float
    width: float
    round_end: bool


@dataclass(frozen=True)
class GeneratedWorld:
    """A drawn world and where its corridors and pockets are.

    Args:
        world: the world (validated, start poses included).
        seed: the seed it was drawn from.
        corridors: its corridors.
        pockets: its pockets.
        attempt: which draw passed the checks (0: the first).
    """

    world: World
    seed: int
    corridors: tuple[Corridor, ...]
    pockets: tuple[Pocket, ...]
    attempt: int

    @property
    def description(self) -> str:
        """One sentence on what was drawn (the world file's ``description``)."""
        x0, y0, x1, y1 = self.world.bounds
        widths = [c.width for c in self.corridors]
        return (
            f"A random world drawn from seed {self.seed} by sim2d.generate: {len(self.world.obstacles)} "
            f"block(s) in a {x1 - x0:.1f} x {y1 - y0:.1f} m arena, {len(self.corridors)} corridors "
            f"{min(widths):.2f} to {max(widths):.2f} m wide, {len(self.pockets)} pocket(s), "
            f"{len(self.world.start_poses)} start poses."
        )


def random_world(
    seed: int, *, blocks: int | None = None, corridor: tuple[float, float] = CORRIDOR, starts: int = 6
) -> World:
    """A world drawn from ``seed`` (the module docstring says what and what it guarantees).

    Args:
        seed: an integer from 0 to :data:`MAX_SEED`.
        blocks: obstacle blocks, 1 to :data:`MAX_BLOCKS` (default None: 1 or 2, drawn from the seed).
        corridor: (min, max) corridor width, m, within [:data:`MIN_CORRIDOR`, :data:`MAX_CORRIDOR`].
        starts: start poses, 2 to 100.

    Returns:
        The world, named ``random_<seed>`` (with ``_b<blocks>`` and ``_c<min>-<max>`` for options
        that are not the defaults).

    Raises:
        ValueError: an impossible request (the message names the value).
    """
    return generate_world(seed, blocks=blocks, corridor=corridor, starts=starts).world


def generate_world(
    seed: int, *, blocks: int | None = None, corridor: tuple[float, float] = CORRIDOR, starts: int = 6
) -> GeneratedWorld:
    """A world drawn from ``seed``, with its corridors and pockets (arguments as :func:`random_world`).

    Args:
        seed: an integer from 0 to :data:`MAX_SEED`.
        blocks: obstacle blocks, 1 to :data:`MAX_BLOCKS` (default None: drawn from the seed).
        corridor: (min, max) corridor width, m.
        starts: start poses, 2 to 100.

    Returns:
        The world and where its corridors and pockets are.

    Raises:
        ValueError: an impossible request, or (never seen) no draw passing the checks.
    """
    lo, hi = _check_request(seed, blocks, corridor, starts)
    name = f"random_{seed}" + (f"_b{blocks}" if blocks is not None else "")
    name += f"_c{lo:g}-{hi:g}" if (lo, hi) != CORRIDOR else ""
    for attempt in range(ATTEMPTS):
        drawn = _draw(name, int(seed), attempt, blocks, lo, hi, int(starts))
        if drawn is not None:
            return drawn
    raise ValueError(f"seed {seed}: no draw of {ATTEMPTS} passed the checks")


def write_world(world: World, path: str | Path, description: str | None = None) -> Path:
    """Write a world as a world file (indented JSON, like the shipped ones), atomically.

    The text goes to a temporary file in the same folder that is then renamed over ``path``: a reader
    sees the old file or the new one, never a part. ``load_world(path)`` gives the world back.

    Args:
        world: the world.
        path: the file to write; its folder must exist.
        description: the file's ``description`` (e.g. :attr:`GeneratedWorld.description`).

    Returns:
        ``path``.

    Raises:
        IsADirectoryError: ``path`` is a folder.
        OSError: the file cannot be written (a missing folder: FileNotFoundError); nothing is left.
    """
    path = Path(path)
    if path.is_dir():
        raise IsADirectoryError(f"{path}: is a folder")
    data = world.to_dict()
    if description is not None:
        data = {"name": data.pop("name"), "description": description, **data}
    text = json.dumps(data, indent=2, allow_nan=False) + "\n"
    tmp = path.with_name(f".{path.name}.tmp-{uuid.uuid4().hex}")
    try:
        with open(tmp, "x", encoding="utf-8") as f:
            f.write(text)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    finally:
        tmp.unlink(missing_ok=True)
    if hasattr(os, "O_DIRECTORY"):  # make the rename durable (POSIX)
        fd = os.open(path.parent, os.O_RDONLY | os.O_DIRECTORY)
        try:
            os.fsync(fd)
        finally:
            os.close(fd)
    return path


# --- the request ---------------------------------------------------------------------------------
def _is_int(value: Any) -> bool:
    return isinstance(value, numbers.Integral) and not isinstance(value, bool)


def _check_request(seed: Any, blocks: Any, corridor: Any, starts: Any) -> tuple[float, float]:
    """The corridor range of a valid request; a ValueError naming the bad value otherwise."""
    if not _is_int(seed) or not 0 <= seed <= MAX_SEED:
        raise ValueError(f"seed: expected a non-negative integer below 2**63, got {seed!r}")
    if blocks is not None and (not _is_int(blocks) or not 1 <= blocks <= MAX_BLOCKS):
        raise ValueError(f"blocks: expected an integer from 1 to {MAX_BLOCKS} (or None: drawn), got {blocks!r}")
    if not _is_int(starts) or not 2 <= starts <= 100:
        raise ValueError(f"starts: expected an integer from 2 to 100, got {starts!r}")
    numbers_ok = isinstance(corridor, tuple | list) and len(corridor) == 2
    numbers_ok = numbers_ok and all(isinstance(v, numbers.Real) and not isinstance(v, bool) for v in corridor)
    if not numbers_ok or not MIN_CORRIDOR <= corridor[0] <= corridor[1] <= MAX_CORRIDOR:
        raise ValueError(
            f"corridor: expected (min, max) with {MIN_CORRIDOR:g} <= min <= max <= {MAX_CORRIDOR:g} m, got {corridor!r}"
        )
    return float(corridor[0]), float(corridor[1])


# --- one draw ------------------------------------------------------------------------------------
def _layout(rng: np.random.Generator, n: int, lo: float, hi: float) -> tuple[float, float, list[np.ndarray]]:
    """The arena's width and height and each block's quadrilateral (4, 2), counter-clockwise from its
    bottom-left corner: horizontal bottom and top, the outer blocks' outer sides vertical, the sides
    facing each other across a corridor parallel."""
    widths = rng.uniform(*_BLOCK_WIDTH[n], size=n)  # at mid height
    height = _MIN_HEIGHT + 2 * hi + float(rng.uniform(0.0, 1.0))
    mid = height / 2
    ys = [(draw_width(rng, lo, hi), height - draw_width(rng, lo, hi)) for _ in range(n)]
    reach = [max(mid - y0, y1 - mid) for y0, y1 in ys]
    x = draw_width(rng, lo, hi)  # block i's left side at mid height
    lines = [(x, 0.0)]  # each block's left and right sides: (x at mid height, dx/dy)
    for j in range(n - 1):
        tmax = min(math.tan(_MAX_SLANT), *((widths[i] - _MIN_SIDE) / (2 * reach[i]) for i in (j, j + 1)))
        slope = float(rng.uniform(-tmax, tmax))  # dx/dy of the corridor's walls
        half = draw_width(rng, lo, hi) / 2 * math.hypot(1.0, slope)  # horizontal half width
        lines += [(x + widths[j], slope), (x + widths[j] + 2 * half, slope)]
        x += widths[j] + 2 * half
    lines.append((x + widths[-1], 0.0))
    arena_width = x + widths[-1] + draw_width(rng, lo, hi)
    quads = []
    for i, (y0, y1) in enumerate(ys):
        (xl, sl), (xr, sr) = lines[2 * i], lines[2 * i + 1]
        quad = [(xl + (y0 - mid) * sl, y0), (xr + (y0 - mid) * sr, y0), (xr + (y1 - mid) * sr, y1)]
        quads.append(np.array([*quad, (xl + (y1 - mid) * sl, y1)]))
    return arena_width, height, quads


def _pt(v: np.ndarray) -> Point:
    return (float(v[0]), float(v[1]))


def _line_distance(p: np.ndarray, a: np.ndarray, b: np.ndarray) -> float:
    """Distance from point ``p`` to the line through ``a`` and ``b``."""
    d = b - a
    return abs(float(d[0] * (p[1] - a[1]) - d[1] * (p[0] - a[0]))) / float(np.hypot(d[0], d[1]))


def _arena_corridors(world: World, shapes: list[BlockShape]) -> list[Corridor]:
    """The corridors between each block and the arena walls it faces, at each side's longest straight stretch."""
    x0, y0, x1, y1 = world.bounds
    out = []
    for i, (obstacle, shape) in enumerate(zip(world.obstacles, shapes, strict=True)):
        poly = obstacle.polygon
        sides = {0: (0.0, -1.0), 2: (0.0, 1.0)} | ({3: (-1.0, 0.0)} if i == 0 else {})
        sides |= {1: (1.0, 0.0)} if i == len(shapes) - 1 else {}
        for k, outward in sides.items():
            j = max(shape.straight[k], key=lambda j: float(np.linalg.norm(poly[(j + 1) % len(poly)] - poly[j])))
            p, q, nrm = poly[j], poly[(j + 1) % len(poly)], np.array(outward)
            wall = np.array([x0, y0] if sum(outward) < 0 else [x1, y1])
            wp, wq = float((wall - p) @ nrm), float((wall - q) @ nrm)
            out.append(
                Corridor((obstacle.name, "arena"), _pt(p + wp / 2 * nrm), _pt(q + wq / 2 * nrm), outward, min(wp, wq))
            )
    return out


def _between(world: World, shapes: list[BlockShape], i: int) -> Corridor:
    """The corridor between blocks i and i + 1, where straight stretches of both face each other longest."""
    pi, pj = world.obstacles[i].polygon, world.obstacles[i + 1].polygon
    pairs = []
    for e in shapes[i].straight[1]:  # block i's right side, upwards
        p, q = pi[e], pi[(e + 1) % len(pi)]
        d = (q - p) / np.linalg.norm(q - p)
        for f in shapes[i + 1].straight[3]:  # block i + 1's left side, downwards
            top, bottom = pj[f], pj[(f + 1) % len(pj)]
            s0, s1 = max(p @ d, bottom @ d), min(q @ d, top @ d)
            pairs.append((float(s1 - s0), float(s0), float(s1), p, q, bottom, top, d))
    _, s0, s1, p, q, bottom, top, d = max(pairs, key=lambda t: t[0])

    def at(s: float, a: np.ndarray, b: np.ndarray) -> np.ndarray:
        return np.asarray(a + (s - a @ d) / ((b - a) @ d) * (b - a))

    mids = [(at(s, p, q) + at(s, bottom, top)) / 2 for s in (s0, s1)]
    widths = [_line_distance(at(s, p, q), bottom, top) for s in (s0, s1)]
    widths += [_line_distance(at(s, bottom, top), p, q) for s in (s0, s1)]
    names = (world.obstacles[i].name, world.obstacles[i + 1].name)
    return Corridor(
        names, _pt(mids[0]), _pt(mids[1]), (float(d[1]), -float(d[0])), min(widths) if s1 - s0 >= 0.2 else 0.0
    )


def _pocket_reports(world: World, shapes: list[BlockShape]) -> list[Pocket]:
    """The pockets, their widths measured between their rounded side walls."""
    out = []
    for obstacle, shape in zip(world.obstacles, shapes, strict=True):
        poly = obstacle.polygon
        for ia, ib, inward, depth, round_end in shape.pockets:
            side_a, side_b = (poly[ia], poly[ia + 1]), (poly[ib - 1], poly[ib])
            widths = [_line_distance(p, *side_b) for p in side_a] + [_line_distance(p, *side_a) for p in side_b]
            out.append(Pocket(obstacle.name, _pt(poly[ia]), _pt(poly[ib]), _pt(inward), depth, min(widths), round_end))
    return out


def _apart(world: World, lo: float) -> bool:
    """Whether walls of different blocks, and each block and the arena, are at least ``lo`` apart."""
    x0, y0, x1, y1 = world.bounds
    polys = [o.polygon for o in world.obstacles]
    for i, p in enumerate(polys):
        if min((p[:, 0] - x0).min(), (x1 - p[:, 0]).min(), (p[:, 1] - y0).min(), (y1 - p[:, 1]).min()) < lo - TOLERANCE:
            return False
        for q in polys[i + 1 :]:
            gap = min(
                point_segment_distance(p, polygon_edges(q)).min(), point_segment_distance(q, polygon_edges(p)).min()
            )
            if gap < lo - TOLERANCE:
                return False
    return True


def _stable_degrees(theta: float) -> float:
    """A heading in degrees (3 decimals) that the world file's degrees -> radians -> degrees keeps as is."""
    h = round(math.degrees(theta), 3)
    for _ in range(8):
        back = math.degrees(math.radians(h))
        if back == h:
            break
        h = back
    return h


def _draw(
    name: str, seed: int, attempt: int, blocks: int | None, lo: float, hi: float, starts: int
) -> GeneratedWorld | None:
    """Draw ``attempt`` of a world; None if it fails a check (the caller draws again)."""
    rng = np.random.default_rng([seed, attempt] if attempt else seed)
    plain = attempt == ATTEMPTS - 1
    n = blocks if blocks is not None else int(rng.integers(1, 3))
    width, height, quads = _layout(rng, n, lo, hi)
    shapes = [s for s in (draw_block(rng, quad, lo, hi, plain=plain) for quad in quads) if s is not None]
    if len(shapes) < n:
        return None
    look = AppearanceRanges().sample(rng)
    obstacles = tuple(
        Obstacle(f"block{i}", np.round(np.array(s.points), _DIGITS), WALL_HEIGHT) for i, s in enumerate(shapes)
    )
    bounds = (0.0, 0.0, round(width, _DIGITS), round(height, _DIGITS))
    source = f"<sim2d.generate seed={seed}>"
    floor, walls, sky = look.floor_colors, look.wall_color, look.sky_color
    geometry = World(name, bounds, True, WALL_HEIGHT, obstacles, look.tile_size, floor, walls, sky, (), source)
    corridors = _arena_corridors(geometry, shapes) + [_between(geometry, shapes, i) for i in range(n - 1)]
    pockets = _pocket_reports(geometry, shapes)
    widths = [c.width for c in corridors] + [p.width for p in pockets]
    if not (lo - TOLERANCE <= min(widths) and max(widths) <= hi + TOLERANCE and _apart(geometry, lo)):
        return None
    try:
        poses = wall_poses(geometry, starts, seed=int(rng.integers(2**31)))
        data = geometry.to_dict()
        data["start_poses"] = [
            {"x": round(float(x), _DIGITS), "y": round(float(y), _DIGITS), "heading_deg": _stable_degrees(float(t))}
            for x, y, t in poses
        ]
        world = World.from_dict(data, source)
    except ValueError:  # too few start poses, or a world the validation refuses (WorldError)
        return None
    return GeneratedWorld(world, seed, tuple(corridors), tuple(pockets), attempt)
