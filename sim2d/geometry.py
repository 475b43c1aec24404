"""Plane geometry on numpy arrays: polygons, segments, point-segment distances.

Kept free of any world or robot concept so that world validation, the ray caster and the tests use
one definition.
"""

from __future__ import annotations

import numpy as np


def signed_area(poly: np.ndarray) -> float:
    """Shoelace area of a polygon given as (V, 2) vertices; positive when counter-clockwise.

    >>> signed_area(np.array([[0, 0], [1, 0], [1, 1], [0, 1]], dtype=float))
    1.0
    """
    x, y = poly[:, 0], poly[:, 1]
    return float(0.5 * np.sum(x * np.roll(y, -1) - np.roll(x, -1) * y))


def polygon_edges(poly: np.ndarray) -> np.ndarray:
    """Closed polygon (V, 2) -> its V edges as (V, 4) rows (ax, ay, bx, by)."""
    return np.concatenate([poly, np.roll(poly, -1, axis=0)], axis=1)


def _cross(ax: np.ndarray, ay: np.ndarray, bx: np.ndarray, by: np.ndarray) -> np.ndarray:
    return ax * by - ay * bx


def segments_intersect(s: np.ndarray, t: np.ndarray) -> bool:
    """Whether two closed segments (ax, ay, bx, by) share at least one point."""
    p, r = s[:2], s[2:] - s[:2]
    q, w = t[:2], t[2:] - t[:2]
    denom = float(_cross(r[0], r[1], w[0], w[1]))
    qp = q - p
    if abs(denom) < 1e-15:
        # Parallel: they meet only if collinear and overlapping.
        if abs(float(_cross(qp[0], qp[1], r[0], r[1]))) > 1e-12:
            return False
        rr = float(r @ r)
        if rr == 0.0:
            return bool(np.allclose(p, q))
        t0 = float(qp @ r) / rr
        t1 = t0 + float(w @ r) / rr
        lo, hi = min(t0, t1), max(t0, t1)
        return hi >= 0.0 and lo <= 1.0
    u = float(_cross(qp[0], qp[1], w[0], w[1])) / denom
    v = float(_cross(qp[0], qp[1], r[0], r[1])) / denom
    return -1e-12 <= u <= 1 + 1e-12 and -1e-12 <= v <= 1 + 1e-12


def self_intersection(poly: np.ndarray) -> tuple[int, int] | None:
    """The first pair of non-adjacent edges of a closed polygon that touch, or None if it is simple."""
    edges = polygon_edges(poly)
    n = len(edges)
    for i in range(n):
        for j in range(i + 1, n):
            if j == i + 1 or (i == 0 and j == n - 1):
                continue  # adjacent edges share a vertex by construction
            if segments_intersect(edges[i], edges[j]):
                return i, j
    return None


def point_segment_distance(points: np.ndarray, segments: np.ndarray) -> np.ndarray:
    """Euclidean distance from each point (P, 2) to each segment (S, 4): shape (P, S)."""
    a = segments[None, :, :2]
    ab = segments[None, :, 2:] - segments[None, :, :2]
    ap = points[:, None, :] - a
    denom = np.maximum(np.sum(ab * ab, axis=-1), 1e-300)
    t = np.clip(np.sum(ap * ab, axis=-1) / denom, 0.0, 1.0)
    closest = a + t[..., None] * ab
    return np.asarray(np.linalg.norm(points[:, None, :] - closest, axis=-1))


def points_in_polygon(points: np.ndarray, poly: np.ndarray) -> np.ndarray:
    """Even-odd rule: which of the points (P, 2) lie strictly inside the polygon (V, 2)."""
    x, y = points[:, 0:1], points[:, 1:2]
    ax, ay = poly[:, 0][None, :], poly[:, 1][None, :]
    bx, by = np.roll(poly[:, 0], -1)[None, :], np.roll(poly[:, 1], -1)[None, :]
    straddles = (ay > y) != (by > y)
    with np.errstate(divide="ignore", invalid="ignore"):
        x_cross = ax + (y - ay) * (bx - ax) / (by - ay)
    crossings = straddles & (x < x_cross)
    return np.asarray(np.sum(crossings, axis=1) % 2 == 1)
