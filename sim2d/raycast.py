"""Vectorised ray casting against wall segments (numpy, float64): the reference caster.

The same geometry lives in the pymunk space (:mod:`sim2d.physics`); the tests check that both agree
to 1e-9 m. Rays go in chunks whose (segments x rays) temporaries stay in cache; segments run along
axis 0 so that the minimum over them is an elementwise reduction (numpy's reductions along a short
last axis are several times slower).

The intersection is computed in coordinates relative to the ray's origin: a ray that starts on a
wall's line and runs along it gives numerators of exactly 0 there, where differences of cross
products in absolute coordinates would leave rounding noise as large as the (near-zero) denominator.
A ray parallel to a segment (|cross(d, e)| <= ``PARALLEL_TOL`` * |e| for a unit direction d) never
hits it, and a hit needs t > 0, as in pymunk's ``segment_query_first`` (a segment whose line
contains the ray's start is never hit). A ray that grazes a segment's end point within
``END_TOL`` of the segment's length hits it, so a beam along one wall of a corner reads the corner
whichever way rounding tilts it. :mod:`sim2d.raycast_numba` computes exactly the same per pair.
"""

from __future__ import annotations

import functools
import math
import os
from typing import Any

import numpy as np

#: Bytes of one (segments x rays) float64 temporary. Kept under glibc's default 128 kB mmap threshold:
#: larger temporaries are mapped and page-faulted afresh on every call, which cost more than the math.
_CHUNK_BYTES = 96 * 1024
#: A ray is parallel to a segment when the sine of the angle between them is at most this.
PARALLEL_TOL = 1e-12
#: Slack on the position along the segment (0 at its start, 1 at its end) that still counts as a hit.
END_TOL = 1e-12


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
    h = np.ascontiguousarray(headings, dtype=float)
    a = np.ascontiguousarray(rel_angles, dtype=float)
    return _rotate(np.cos(h), np.sin(h), np.cos(a), np.sin(a))


def _rotate(ch: np.ndarray, sh: np.ndarray, ca: np.ndarray, sa: np.ndarray) -> np.ndarray:
    """:func:`rotated_directions` from the cosines and sines of the headings (N,) and beams (B,)."""
    c, s = ch[:, None], sh[:, None]
    return np.stack([c * ca[None, :] - s * sa[None, :], s * ca[None, :] + c * sa[None, :]], axis=-1).reshape(-1, 2)


def wall_table(segments: np.ndarray) -> np.ndarray:
    """Per-segment constants, (S, 10) rows: ax, ay, ex, ey (e = b - a), the parallel threshold
    ``PARALLEL_TOL * |e|``, 1 / |e|^2 (0 for a point), and the bounding box xmin, xmax, ymin, ymax."""
    seg = np.asarray(segments, dtype=float).reshape(-1, 4)
    e = seg[:, 2:] - seg[:, :2]
    l2 = np.einsum("ij,ij->i", e, e)
    out = np.empty((len(seg), 10))
    out[:, 0:2] = seg[:, :2]
    out[:, 2:4] = e
    out[:, 4] = PARALLEL_TOL * np.hypot(e[:, 0], e[:, 1])
    out[:, 5] = np.divide(1.0, l2, out=np.zeros_like(l2), where=l2 > 0)
    out[:, 6] = np.minimum(seg[:, 0], seg[:, 2])
    out[:, 7] = np.maximum(seg[:, 0], seg[:, 2])
    out[:, 8] = np.minimum(seg[:, 1], seg[:, 3])
    out[:, 9] = np.maximum(seg[:, 1], seg[:, 3])
    return out


class WallGrid:
    """A uniform grid over the walls: cell c (row-major, ``nx`` per row) lists, in ``items[starts[c] :
    starts[c + 1]]``, the walls whose bounding box overlaps it. The compiled caster gathers a robot's
    walls in range from the cells its range box overlaps, so gathering costs what is near, not what
    is in the world. Worlds of at most ``MIN_WALLS`` walls get no grid (``nx == 0``)."""

    MIN_WALLS = 48

    def __init__(self, table: np.ndarray) -> None:
        self.x0 = self.y0 = self.inv_cell = 0.0
        self.nx = self.ny = 0
        self.starts = np.zeros(1, dtype=np.int64)
        self.items = np.zeros(0, dtype=np.int64)
        s = len(table)
        if s <= self.MIN_WALLS:
            return
        self.x0, self.y0 = float(table[:, 6].min()), float(table[:, 8].min())
        w, h = float(table[:, 7].max()) - self.x0, float(table[:, 9].max()) - self.y0
        cell = max(w, h, 1e-9) / math.ceil(math.sqrt(s))  # about one wall per cell in a square world
        self.inv_cell = 1.0 / cell
        self.nx = int(w * self.inv_cell) + 1
        self.ny = int(h * self.inv_cell) + 1
        # Boxes widened by 1e-9 m: a wall within rounding of a cell boundary is listed on both sides
        # (a ray walking the cells may cross a boundary or corner a rounding error off).
        i0, i1 = self.cell_range(table[:, 6] - 1e-9, table[:, 7] + 1e-9, self.nx, self.x0)
        j0, j1 = self.cell_range(table[:, 8] - 1e-9, table[:, 9] + 1e-9, self.ny, self.y0)
        cells = [
            (j * self.nx + i, k) for k in range(s) for j in range(j0[k], j1[k] + 1) for i in range(i0[k], i1[k] + 1)
        ]
        pairs = np.array(sorted(cells), dtype=np.int64).reshape(-1, 2)
        self.items = np.ascontiguousarray(pairs[:, 1])
        counts = np.bincount(pairs[:, 0], minlength=self.nx * self.ny)
        self.starts = np.concatenate([[0], np.cumsum(counts)]).astype(np.int64)

    def cell_range(self, lo: np.ndarray, hi: np.ndarray, n: int, origin: float) -> tuple[np.ndarray, np.ndarray]:
        """First and last cells (clipped to 0..n-1) of intervals [lo, hi] along one axis: the mapping
        floor((p - origin) * inv_cell) that the kernel uses too (monotone, so overlapping intervals
        share a cell)."""
        a = np.clip(np.floor((lo - origin) * self.inv_cell), 0, n - 1).astype(np.int64)
        b = np.clip(np.floor((hi - origin) * self.inv_cell), 0, n - 1).astype(np.int64)
        return a, b


class Walls:
    """A world's wall segments prepared once for casting (pass it wherever ``segments`` go).

    >>> w = Walls(np.array([[1.0, -1.0, 1.0, 1.0]]))
    >>> len(w), w.segments.shape
    (1, (1, 4))
    """

    def __init__(self, segments: np.ndarray) -> None:
        self.segments = np.array(segments, dtype=float).reshape(-1, 4)
        self.segments.flags.writeable = False
        self.table = wall_table(self.segments)
        self.table.flags.writeable = False
        tab = self.table
        # (S, 1) columns for the numpy reference
        self.ax, self.ay, self.ex, self.ey = tab[:, 0:1], tab[:, 1:2], tab[:, 2:3], tab[:, 3:4]
        self.parallel = tab[:, 4:5]
        self.grid = WallGrid(tab)

    def __len__(self) -> int:
        return len(self.segments)


def as_walls(segments: np.ndarray | Walls) -> Walls:
    """``segments`` (S, 4) as :class:`Walls` (returned as is if it already is)."""
    return segments if isinstance(segments, Walls) else Walls(segments)


#: The casters: "numpy" is the reference, "numba" the compiled fast path (same distances).
BACKENDS = ("numpy", "numba")


@functools.cache
def numba_available() -> bool:
    """Whether the compiled caster can be used (numba imports)."""
    try:
        import sim2d.raycast_numba  # noqa: F401
    except ImportError:
        return False
    return True


def default_backend() -> str:
    """The caster used when none is named: ``$SIM2D_RAYCAST`` if set, else numba where available."""
    name = os.environ.get("SIM2D_RAYCAST", "").strip().lower()
    if name:
        return resolve_backend(name)
    return "numba" if numba_available() else "numpy"


def resolve_backend(backend: str | None) -> str:
    """The backend's name checked (``None``: :func:`default_backend`)."""
    if backend is None:
        return default_backend()
    if backend not in BACKENDS:
        raise ValueError(f"backend: expected one of {list(BACKENDS)}, got {backend!r}")
    if backend == "numba" and not numba_available():
        raise ValueError("backend 'numba': numba is not installed")
    return backend


def _kernels() -> Any:
    import sim2d.raycast_numba as kernels

    return kernels


def _chunk(walls: Walls, o: np.ndarray, d: np.ndarray, want_segment: bool) -> tuple[np.ndarray, np.ndarray]:
    """First hits of rays with origins and directions (2, C): distances (C,), segments (C,) or empty.

    Per (segment, ray) pair, with r = a - o: den = cross(d, e), t = cross(r, e) / den is the distance
    along the ray and u = cross(r, d) / den the position along the segment.
    """
    dx, dy = d[0:1], d[1:2]
    den = dx * walls.ey - dy * walls.ex  # (S, C)
    inv = 1.0 / den
    rx = walls.ax - o[0:1]
    ry = walls.ay - o[1:2]
    t = rx * walls.ey - ry * walls.ex
    t *= inv
    u = rx * dy - ry * dx
    u *= inv
    hit = np.abs(den) > walls.parallel
    hit &= t > 0.0  # False for NaN
    hit &= u >= -END_TOL
    hit &= u <= 1.0 + END_TOL
    np.copyto(t, np.inf, where=~hit)
    if want_segment:
        k = t.argmin(axis=0)
        return t[k, np.arange(t.shape[1])], k
    return np.minimum.reduce(t, axis=0), np.empty(0, dtype=np.intp)


def cast_rays(
    origins: np.ndarray,
    angles: np.ndarray | None,
    segments: np.ndarray | Walls,
    max_range: float = np.inf,
    *,
    dirs: np.ndarray | None = None,
    with_segment: bool = True,
    backend: str | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """Distance along each ray to the first wall segment it hits.

    Args:
        origins: ray starts, (R, 2) in metres (or (2,) shared by all rays).
        angles: ray directions, (R,) in radians in the world frame (or None with ``dirs``).
        segments: walls as (S, 4) rows (ax, ay, bx, by), or :class:`Walls`.
        max_range: rays that hit nothing nearer read ``inf``.
        dirs: unit direction vectors (R, 2), instead of ``angles``.
        with_segment: also report which segment each ray hits.
        backend: "numpy" (the reference), "numba", or None for :func:`default_backend`.

    Returns:
        ``(distance, segment)``: (R,) metres (``inf`` for no hit) and (R,) index of the segment hit
        (the lowest among equally near ones; -1 for no hit, and everywhere when ``with_segment`` is
        False).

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
    walls = as_walls(segments)
    if resolve_backend(backend) == "numba":
        o_c, d_c = np.ascontiguousarray(o_all.T), np.ascontiguousarray(d_all.T)
        _kernels().cast_rays(o_c[0], o_c[1], d_c[0], d_c[1], float(max_range), walls.table, dist, seg_hit)
        if not with_segment:
            seg_hit[:] = -1
        return dist, seg_hit
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        step = chunk_rays(len(walls))
        for s in range(0, n, step):
            o = np.ascontiguousarray(o_all[s : s + step].T)
            d = np.ascontiguousarray(d_all[s : s + step].T)
            dd, kk = _chunk(walls, o, d, with_segment)
            hit = (dd <= max_range) & (dd < np.inf)  # a miss is inf, also when max_range is
            dist[s : s + step] = np.where(hit, dd, np.inf)
            if with_segment:
                seg_hit[s : s + step] = np.where(hit, kk, -1)
    return dist, seg_hit


def _uniform_spacing(rel_angles: np.ndarray) -> float:
    """The common step of evenly spaced angles (at least 8, step under 0.1 rad, all within [-pi, pi]),
    else 0. The compiled caster prunes beams by angle only for such sets."""
    if len(rel_angles) < 8 or np.any(np.abs(rel_angles) > np.pi):
        return 0.0
    step = np.diff(rel_angles)
    d = float(step.mean())
    if 1e-9 < abs(d) < 0.1 and np.all(np.abs(step - d) < 1e-9):
        return d
    return 0.0


class BeamCaster:
    """B beams at fixed angles relative to each robot's heading, prepared once for a set of walls.

    Calling it with N poses (N, 3) gives ranges (N, B), ``inf`` beyond ``max_range``. Beam i of robot
    k points along ``rotated_directions`` (the same unit vectors for both backends, so both give the
    same ranges).

    >>> seg = np.array([[1.0, -1.0, 1.0, 1.0]])
    >>> BeamCaster(np.array([0.0, np.pi]), seg, 5.0)(np.zeros((1, 3))).tolist()
    [[1.0, inf]]
    """

    def __init__(
        self, rel_angles: np.ndarray, segments: np.ndarray | Walls, max_range: float, backend: str | None = None
    ) -> None:
        self.rel = np.array(rel_angles, dtype=float).reshape(-1)
        self.walls = as_walls(segments)
        self.max_range = float(max_range)
        self.backend = resolve_backend(backend)
        # One sine and cosine per beam, computed once for both backends.
        self.ca, self.sa = np.cos(self.rel), np.sin(self.rel)
        self.dphi = _uniform_spacing(self.rel)
        self.phi0 = float(self.rel[0]) if len(self.rel) else 0.0
        self.group = max(1, chunk_rays(len(self.walls)) // max(len(self.rel), 1))

    def __call__(self, poses: np.ndarray) -> np.ndarray:
        poses = np.asarray(poses, dtype=float).reshape(-1, 3)
        b = len(self.rel)
        out = np.empty((len(poses), b))
        heading = np.ascontiguousarray(poses[:, 2])
        ch, sh = np.cos(heading), np.sin(heading)
        if self.backend == "numba":
            x, y = np.ascontiguousarray(poses[:, 0]), np.ascontiguousarray(poses[:, 1])
            uniform = self.dphi != 0.0
            grid = self.walls.grid
            _kernels().cast_beams(
                x,
                y,
                ch,
                sh,
                self.ca,
                self.sa,
                uniform,
                self.phi0,
                self.dphi,
                self.max_range,
                self.walls.table,
                grid.x0,
                grid.y0,
                grid.inv_cell,
                grid.nx,
                grid.ny,
                grid.starts,
                grid.items,
                out,
            )
            return out
        # Robots go in groups small enough that no temporary outgrows the ray caster's chunk, so no
        # (N * B)-sized array is allocated (fresh large allocations are page-faulted on every step).
        if len(self.walls) == 0:
            out.fill(np.inf)
            return out
        g = self.group
        with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
            for s in range(0, len(poses), g):
                c, sn = ch[s : s + g, None], sh[s : s + g, None]
                dx = c * self.ca[None, :] - sn * self.sa[None, :]  # as _rotate
                dy = sn * self.ca[None, :] + c * self.sa[None, :]
                out[s : s + g] = self._beam_chunk(poses[s : s + g, :2], dx, dy)
        return out

    def _beam_chunk(self, xy: np.ndarray, dx: np.ndarray, dy: np.ndarray) -> np.ndarray:
        """:func:`_chunk` for n robots at ``xy`` (n, 2) with beam directions (n, B): the same
        operations per pair, but the numerator of t, shared by a robot's beams, once per robot."""
        w = self.walls
        ax, ay, ex, ey = (v[:, :, None] for v in (w.ax, w.ay, w.ex, w.ey))  # (S, 1, 1)
        rx = ax - xy[None, :, 0:1]  # (S, n, 1)
        ry = ay - xy[None, :, 1:2]
        tn = rx * ey - ry * ex
        den = dx * ey - dy * ex  # (S, n, B)
        inv = 1.0 / den
        t = tn * inv
        u = rx * dy - ry * dx
        u *= inv
        hit = np.abs(den) > w.parallel[:, :, None]
        hit &= t > 0.0
        hit &= u >= -END_TOL
        hit &= u <= 1.0 + END_TOL
        np.copyto(t, np.inf, where=~hit)
        d = np.minimum.reduce(t, axis=0)
        return np.where(d <= self.max_range, d, np.inf)


def cast_beams(
    poses: np.ndarray,
    rel_angles: np.ndarray,
    segments: np.ndarray | Walls,
    max_range: float,
    *,
    backend: str | None = None,
) -> np.ndarray:
    """Ranges (N, B) of B beams at ``rel_angles`` (B,) on N robots at ``poses`` (N, 3): a one-off
    :class:`BeamCaster`."""
    return BeamCaster(rel_angles, segments, max_range, backend)(poses)
