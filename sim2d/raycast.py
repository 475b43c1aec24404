"""Vectorised ray casting against wall segments (numpy, float64).

The same geometry lives in the pymunk space (:mod:`sim2d.physics`); the tests check that both agree
to 1e-9 m. Rays go in chunks whose (segments x rays) temporaries stay in cache; segments run along
axis 0 so that the minimum over them is an elementwise reduction (numpy's reductions along a short
last axis are several times slower), and the cross products are small matrix products.
"""

from __future__ import annotations

import numpy as np

#: Bytes of one (segments x rays) float64 temporary. Kept under glibc's default 128 kB mmap threshold:
#: larger temporaries are mapped and page-faulted afresh on every call, which cost more than the math.
_CHUNK_BYTES = 96 * 1024


def chunk_rays(n_segments: int) -> int:
    """Rays per chunk for a world of ``n_segments`` walls."""
    return max(64, _CHUNK_BYTES // (8 * max(n_segments, 1)))


def directions(angles: np.ndarray) -> np.ndarray:
    """Unit vectors (R, 2) for angles (R,) in radians."""
    return np.column_stack([np.cos(angles), np.sin(angles)])


def rotated_directions(headings: np.ndarray, rel_angles: np.ndarray) -> np.ndarray:
    """Unit vectors (N * B, 2) of B beams at ``rel_angles`` (B,) on N robots with ``headings`` (N,).

    Uses the angle-addition formulas, so only N + B sines and cosines are evaluated.
    """
    ch, sh = np.cos(headings)[:, None], np.sin(headings)[:, None]
    ca, sa = np.cos(rel_angles)[None, :], np.sin(rel_angles)[None, :]
    return np.stack([ch * ca - sh * sa, sh * ca + ch * sa], axis=-1).reshape(-1, 2)


class _Walls:
    """Per-segment constants of the ray-segment intersection."""

    def __init__(self, segments: np.ndarray) -> None:
        ax, ay = segments[:, 0], segments[:, 1]
        ex, ey = segments[:, 2] - ax, segments[:, 3] - ay
        # Rows are segments: normal_e @ v = cross(v, e), normal_a @ v = cross(a, v).
        self.normal_e = np.stack([ey, -ex], axis=1)  # (S, 2)
        self.normal_a = np.stack([-ay, ax], axis=1)  # (S, 2)
        self.cross_ae = (ax * ey - ay * ex)[:, None]  # (S, 1)


def _chunk(walls: _Walls, o: np.ndarray, d: np.ndarray, want_segment: bool) -> tuple[np.ndarray, np.ndarray]:
    """First hits of rays with origins and directions (2, C): distances (C,), segments (C,) or empty."""
    inv = 1.0 / (walls.normal_e @ d)  # 1 / cross(d, e), (S, C)
    t = walls.cross_ae - walls.normal_e @ o  # cross(a - o, e)
    t *= inv  # distance along the ray
    u = walls.normal_a @ d - (o[0] * d[1] - o[1] * d[0])  # cross(a - o, d)
    u *= inv  # position along the segment, hit if in [0, 1]
    u -= 0.5
    np.abs(u, out=u)
    miss = (u > 0.5) | (t < 0.0)
    if want_segment:
        miss |= np.isnan(t)  # 0/0 of a ray along a segment's line; argmin must not pick it
        np.copyto(t, np.inf, where=miss)
        k = t.argmin(axis=0)
        return t[k, np.arange(t.shape[1])], k
    np.copyto(t, np.inf, where=miss)
    return np.fmin.reduce(t, axis=0), np.empty(0, dtype=np.intp)  # fmin skips NaN


def cast_rays(
    origins: np.ndarray,
    angles: np.ndarray | None,
    segments: np.ndarray,
    max_range: float = np.inf,
    *,
    dirs: np.ndarray | None = None,
    with_segment: bool = True,
) -> tuple[np.ndarray, np.ndarray]:
    """Distance along each ray to the first wall segment it hits.

    Args:
        origins: ray starts, (R, 2) in metres (or (2,) shared by all rays).
        angles: ray directions, (R,) in radians in the world frame (or None with ``dirs``).
        segments: walls as (S, 4) rows (ax, ay, bx, by).
        max_range: rays that hit nothing nearer read ``inf``.
        dirs: unit direction vectors (R, 2), instead of ``angles``.
        with_segment: also report which segment each ray hits.

    Returns:
        ``(distance, segment)``: (R,) metres (``inf`` for no hit) and (R,) index of the segment hit
        (-1 for no hit, and everywhere when ``with_segment`` is False).

    >>> seg = np.array([[1.0, -1.0, 1.0, 1.0]])
    >>> d, k = cast_rays(np.zeros((1, 2)), np.zeros(1), seg)
    >>> float(d[0]), int(k[0])
    (1.0, 0)
    """
    d_all = directions(np.asarray(angles, dtype=float)) if dirs is None else np.asarray(dirs, dtype=float)
    n = len(d_all)
    o_all = np.broadcast_to(np.asarray(origins, dtype=float), (n, 2))
    dist = np.full(n, np.inf)
    seg_hit = np.full(n, -1, dtype=np.intp)
    if len(segments) == 0 or n == 0:
        return dist, seg_hit
    walls = _Walls(np.asarray(segments, dtype=float))
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        step = chunk_rays(len(segments))
        for s in range(0, n, step):
            o = np.ascontiguousarray(o_all[s : s + step].T)
            d = np.ascontiguousarray(d_all[s : s + step].T)
            dd, kk = _chunk(walls, o, d, with_segment)
            hit = dd <= max_range  # False for inf and NaN
            dist[s : s + step] = np.where(hit, dd, np.inf)
            if with_segment:
                seg_hit[s : s + step] = np.where(hit, kk, -1)
    return dist, seg_hit
