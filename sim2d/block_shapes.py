"""The outline of one random block: a quadrilateral with its corners cut, rounded or notched and pockets
in its faces (the part of :mod:`sim2d.generate` that draws one block).

A corner is sharp, cut (an oblique face), rounded (a curved wall of chords of at most 15 degrees) or
notched (a parallelogram cut from it, only where the corner opens at least 90 degrees, so that the
concave corner it leaves does too); each takes at most 30 % of either side. A pocket is a bay with
parallel sides cut into the middle of a side, flat or with a half-circle end, at least 0.3 m of
straight side from the corner features, at most 38 % of the block deep; a block has at most two, on
opposite sides. A block whose features come closer than :data:`MIN_THICKNESS` to each other or to
its other sides is refused (None), and the caller draws again.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from sim2d.geometry import point_segment_distance, polygon_edges

#: The thinnest wall of a block between two of its features (cuts, notches, pockets), m.
MIN_THICKNESS = 0.25
#: Drawn widths keep this far inside their range, m: rounding the vertices to 0.1 mm never leaves it.
MARGIN = 1e-3
#: A round-ended pocket is this much wider than the minimum, m: its chords cut into the half circle.
ROUND_WIDER = 0.05
_SPACER = 0.3  # straight side between a corner feature and a pocket, m
_ARC_STEP = math.radians(15.0)
_CORNERS = ("sharp", "cut", "round", "notch")
_CORNER_P = (0.3, 0.25, 0.3, 0.15)

Corner = tuple[str, float, float, float]  # kind, length cut from the incoming side, from the outgoing side, radius


def _unit(v: np.ndarray) -> np.ndarray:
    return np.asarray(v / np.linalg.norm(v))


def _left(v: np.ndarray) -> np.ndarray:
    return np.array([-v[1], v[0]])


def draw_width(rng: np.random.Generator, lo: float, hi: float) -> float:
    """A width drawn uniformly from [lo, hi], kept :data:`MARGIN` inside it.

    Args:
        rng: the draw's generator.
        lo: m, the narrowest.
        hi: m, the widest.

    Returns:
        The width, m (the middle of a range narrower than twice the margin).
    """
    return float(rng.uniform(lo + MARGIN, hi - MARGIN)) if hi - lo > 2 * MARGIN else (lo + hi) / 2


def _corners(rng: np.random.Generator, quad: np.ndarray, plain: bool) -> list[Corner]:
    """Per corner: (kind, length cut from the incoming side, from the outgoing side, radius)."""
    out: list[Corner] = []
    for k in range(4):
        u, v = _unit(quad[k] - quad[k - 1]), _unit(quad[(k + 1) % 4] - quad[k])
        theta = math.acos(float(np.clip(-u @ v, -1.0, 1.0)))  # interior angle
        room_in = 0.3 * float(np.linalg.norm(quad[k] - quad[k - 1]))
        room_out = 0.3 * float(np.linalg.norm(quad[(k + 1) % 4] - quad[k]))
        kind = "sharp" if plain else _CORNERS[int(rng.choice(4, p=_CORNER_P))]
        if kind == "cut":
            out.append((kind, min(rng.uniform(0.25, 0.8), room_in), min(rng.uniform(0.25, 0.8), room_out), 0.0))
        elif kind == "round":
            t = min(float(rng.uniform(0.3, 1.0)) / math.tan(theta / 2), room_in, room_out)
            out.append((kind, t, t, t * math.tan(theta / 2)))
        elif kind == "notch" and theta >= math.pi / 2 - 1e-9:  # its concave corner opens theta
            out.append((kind, min(rng.uniform(0.5, 1.2), room_in), min(rng.uniform(0.5, 1.2), room_out), 0.0))
        else:
            out.append(("sharp", 0.0, 0.0, 0.0))
    return out


def _pockets(
    rng: np.random.Generator, quad: np.ndarray, corners: list[Corner], lo: float, hi: float
) -> dict[int, tuple[float, float, float, bool]]:
    """Per side with a pocket: (its start along the side, width, straight depth, round end)."""
    count = int(rng.choice(3, p=(0.35, 0.45, 0.2)))
    first = int(rng.integers(4))
    out: dict[int, tuple[float, float, float, bool]] = {}
    for k in [first, (first + 2) % 4][:count]:
        a, b = quad[k], quad[(k + 1) % 4]
        start, end = corners[k][2] + _SPACER, float(np.linalg.norm(b - a)) - corners[(k + 1) % 4][1] - _SPACER
        round_end = bool(rng.random() < 0.5) and lo + ROUND_WIDER + 2 * MARGIN <= hi
        w_lo, w_hi = lo + (ROUND_WIDER if round_end else 0.0), min(hi, end - start)
        if w_hi < w_lo:
            continue
        w = draw_width(rng, w_lo, w_hi)
        normal = _left(_unit(b - a))
        extent = min(float((quad[(k + j) % 4] - a) @ normal) for j in (2, 3))
        room = 0.38 * extent - (w / 2 if round_end else 0.0)
        depth = min(float(rng.uniform(0.25, 0.8) if round_end else rng.uniform(0.5, 1.4)), room)
        if depth >= 0.25:
            out[k] = (float(rng.uniform(start, end - w)), w, depth, round_end)
    return out


def _arc(centre: np.ndarray, r: float, start: float, sweep: float) -> list[np.ndarray]:
    """Points on a circle from angle ``start`` over ``sweep`` (radians, negative: clockwise), ends included."""
    m = max(2, math.ceil(abs(sweep) / _ARC_STEP - 1e-9))
    return [
        centre + r * np.array([math.cos(start + sweep * j / m), math.sin(start + sweep * j / m)]) for j in range(m + 1)
    ]


@dataclass
class BlockShape:
    """A block's outline and where its straight stretches and pockets are in it.

    Args:
        points: the outline's vertices, counter-clockwise.
        straight: per side of the quadrilateral (0 bottom, 1 right, 2 top, 3 left), the vertices that
            start a straight stretch of it (an edge of the outline on the quadrilateral's side).
        pockets: per pocket, (its first lip's vertex, its second lip's vertex, the unit vector into
            it, the length of its straight sides, whether it has a round end).
        hulls: convex hulls of the features cut from the quadrilateral.
        deep: per pocket corner farthest in, (the side it is cut into, the point).
    """

    points: list[np.ndarray]
    straight: list[list[int]]
    pockets: list[tuple[int, int, np.ndarray, float, bool]]
    hulls: list[np.ndarray]
    deep: list[tuple[int, np.ndarray]]


def _outline(quad: np.ndarray, corners: list[Corner], pockets: dict) -> BlockShape:
    """Walk the quadrilateral counter-clockwise, cutting each corner's and side's feature."""
    shape = BlockShape([], [[] for _ in range(4)], [], [], [])
    pts = shape.points
    for k in range(4):
        corner = quad[k]
        u, v = _unit(corner - quad[k - 1]), _unit(quad[(k + 1) % 4] - corner)
        kind, cut_in, cut_out, r = corners[k]
        if kind == "sharp":
            pts.append(corner)
        elif kind == "cut":
            pts += [corner - cut_in * u, corner + cut_out * v]
        elif kind == "round":
            centre = corner - cut_in * u + r * _left(u)
            start = math.atan2(*(corner - cut_in * u - centre)[::-1])
            pts += _arc(centre, r, start, math.pi - math.acos(float(np.clip(-u @ v, -1.0, 1.0))))
        else:  # a notch: a parallelogram cut from the corner
            pts += [corner - cut_in * u, corner - cut_in * u + cut_out * v, corner + cut_out * v]
        if kind != "sharp":
            inner = [corner - cut_in * u + cut_out * v] if kind == "notch" else []
            shape.hulls.append(np.array([corner, corner - cut_in * u, *inner, corner + cut_out * v]))
        shape.straight[k].append(len(pts) - 1)
        if k in pockets:
            s, w, depth, round_end = pockets[k]
            n = _left(v)
            lip_a, lip_b = corner + s * v, corner + (s + w) * v
            first = len(pts)
            pts += [lip_a, lip_a + depth * n]
            if round_end:
                pts += _arc((lip_a + lip_b) / 2 + depth * n, w / 2, math.atan2(-v[1], -v[0]), -math.pi)[1:]
            else:
                pts.append(lip_b + depth * n)
            pts.append(lip_b)
            shape.pockets.append((first, len(pts) - 1, n, depth, round_end))
            far = depth + (w / 2 if round_end else 0.0)
            shape.hulls.append(np.array([lip_a, lip_a + far * n, lip_b + far * n, lip_b]))
            shape.deep += [(k, lip_a + far * n), (k, lip_b + far * n)]
            shape.straight[k].append(len(pts) - 1)
    return shape


def _hull_gap(p: np.ndarray, q: np.ndarray) -> float:
    """Distance between two convex polygons (V, 2); 0 where they overlap (no separating edge normal)."""
    for poly in (p, q):
        e = np.roll(poly, -1, axis=0) - poly
        normals = np.stack([e[:, 1], -e[:, 0]], axis=1)
        pp, qq = p @ normals.T, q @ normals.T
        if np.any((pp.min(axis=0) > qq.max(axis=0)) | (qq.min(axis=0) > pp.max(axis=0))):
            break
    else:
        return 0.0
    return float(
        min(point_segment_distance(p, polygon_edges(q)).min(), point_segment_distance(q, polygon_edges(p)).min())
    )


def _thick_enough(quad: np.ndarray, shape: BlockShape) -> bool:
    """Whether the features leave the block's walls at least ``MIN_THICKNESS`` thick."""
    for side, p in shape.deep:
        for j in set(range(4)) - {side}:
            a, b = quad[j], quad[(j + 1) % 4]
            if float((p - a) @ _left(_unit(b - a))) < MIN_THICKNESS:
                return False
    h = shape.hulls
    return all(_hull_gap(h[i], h[j]) >= MIN_THICKNESS for i in range(len(h)) for j in range(i + 1, len(h)))


def draw_block(
    rng: np.random.Generator, quad: np.ndarray, lo: float, hi: float, *, plain: bool = False
) -> BlockShape | None:
    """Draw one block's features on its quadrilateral.

    Args:
        rng: the draw's generator.
        quad: (4, 2) the block before its features, counter-clockwise from its bottom-left corner.
        lo: m, the narrowest pocket.
        hi: m, the widest pocket.
        plain: no features at all (the quadrilateral as it is).

    Returns:
        The block's outline, or None where its features leave a wall thinner than :data:`MIN_THICKNESS`.
    """
    corners = _corners(rng, quad, plain)
    shape = _outline(quad, corners, {} if plain else _pockets(rng, quad, corners, lo, hi))
    return shape if _thick_enough(quad, shape) else None
