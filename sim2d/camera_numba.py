"""Compiled (numba) rendering of :class:`sim2d.camera.Camera`: the same images as its numpy path, bit for bit,
supersampled or not.

The lens poses and the column rays' sines and cosines stay in numpy (N x W values, and numpy's own
sine and cosine, so the directions are the reference's). :func:`render_frames` does the rest in one
pass per robot, where the numpy path makes several full-image passes and temporaries: it casts each
column ray against every wall (the caster's arithmetic, :func:`sim2d.raycast_numba._pair`), finds
the wall's top and foot rows, the floor tile parity by inverse projection and the wall band of each
column, and writes the palette colours straight into an RGB uint8 image buffer.

Every operation is the numpy path's, in the same order and precision (numba compiles without
``fastmath``, so nothing is fused): float64 depth, top and foot rows compared with the same float64
row centres; float32 floor arithmetic (``reach * cos`` rounded, then ``+ origin`` rounded, the two
floors added in float32). So each pixel gets the same palette entry.
"""

from __future__ import annotations

import numpy as np

from sim2d.raycast_numba import _jit, _jit_inline, _nearest_wall


# long: the signature and the docstring give each of its 16 parameters a line (40 lines); the body is 35
@_jit
def render_frames(
    xy: np.ndarray,
    cos_ray: np.ndarray,
    sin_ray: np.ndarray,
    walls: np.ndarray,
    col_cos: np.ndarray,
    wall_top: np.ndarray,
    f: float,
    cy: float,
    mount: float,
    inv_tile: float,
    reach: np.ndarray,
    rows: np.ndarray,
    n_upper: int,
    palette: np.ndarray,
    out: np.ndarray,
    ss: int = 1,
) -> None:
    """Cast, project and draw: RGB images ``out`` (N, H, W, 3) uint8.

    With ``ss`` > 1 every array but ``out`` is at the supersampled size (ss H, ss W), and each output
    pixel is the integer mean of its ss x ss palette colours, rounded half up (the numpy path's).

    Args:
        xy: (N, 2) lens positions, m.
        cos_ray: (N, W) float64 cosine of each column ray's direction.
        sin_ray: (N, W) float64 sine of each column ray's direction.
        walls: the caster's wall table (:attr:`sim2d.raycast.Walls.table`).
        col_cos: (W,) cosine of each column's angle to the optical axis.
        wall_top: (S,) height of each wall's top above the lens, m.
        f: focal length, px.
        cy: horizon row, px.
        mount: lens height above the floor, m.
        inv_tile: 1 / floor tile size, 1/m.
        reach: (H - n_upper, W) float32 ground distance of each floor pixel along its column ray, in tiles.
        rows: (H,) float64 row centres.
        n_upper: rows above the horizon (sky unless a wall covers them).
        palette: (P, 3) uint8 colours: 0 sky, 1-2 floor tiles, 3 + s wall segment s.
    """
    n, h, w = out.shape[0], rows.shape[0], cos_ray.shape[1]
    acc = np.zeros((out.shape[2], 3), dtype=np.int64)
    top = np.empty(w)
    foot = np.empty(w)
    code = np.empty(w, dtype=np.int64)
    cos32 = np.empty(w, dtype=np.float32)
    sin32 = np.empty(w, dtype=np.float32)
    row = np.empty(w, dtype=np.int64)
    for k in range(n):
        x = xy[k, 0]
        y0 = xy[k, 1]
        for c in range(w):
            dx = cos_ray[k, c]
            dy = sin_ray[k, c]
            top[c], foot[c], code[c] = _column(walls, x, y0, dx, dy, col_cos[c], wall_top, f, cy, mount)
            cos32[c] = np.float32(dx)
            sin32[c] = np.float32(dy)
        ok = np.float32(x * inv_tile)
        ak = np.float32(y0 * inv_tile)
        for r in range(h):
            y = rows[r]
            fr = r - n_upper
            if fr < 0:
                for c in range(w):
                    row[c] = code[c] if y >= top[c] and y < foot[c] else 0
            else:
                for c in range(w):
                    gx = reach[fr, c] * cos32[c]
                    gx = gx + ok
                    gy = reach[fr, c] * sin32[c]
                    gy = gy + ak
                    s = np.floor(gx) + np.floor(gy)
                    floor = (np.int64(np.int32(s)) & 1) + 1
                    row[c] = code[c] if y >= top[c] and y < foot[c] else floor
            _emit_row(out, k, r, row, palette, acc, ss)


@_jit_inline
def _column(
    walls: np.ndarray,
    x: float,
    y: float,
    dx: float,
    dy: float,
    col_cos: float,
    wall_top: np.ndarray,
    f: float,
    cy: float,
    mount: float,
) -> tuple[float, float, int]:
    """The wall a column ray meets: its top and foot rows and palette code (no wall: an empty band, code 3)."""
    best, kbest = _nearest_wall(walls, x, y, dx, dy)
    if kbest >= 0 and best < np.inf:
        depth = best * col_cos
        return cy - f * wall_top[kbest] / depth, cy + f * mount / depth, kbest + 3
    return cy, cy, 3


@_jit_inline
def _emit_row(
    out: np.ndarray, k: int, r: int, codes: np.ndarray, palette: np.ndarray, acc: np.ndarray, ss: int
) -> None:
    """Draw row ``r`` of image ``k`` from its palette codes: straight into the image at supersample 1,
    otherwise into the sums of its output row, written out after the last row of its block."""
    if ss == 1:
        _put_row(out[k, r], codes, palette)
        return
    _add_row(acc, codes, palette, ss)
    if r % ss == ss - 1:
        _put_mean(out[k, r // ss], acc, (ss * ss) // 2, ss * ss)


@_jit_inline
def _put_row(pixels: np.ndarray, codes: np.ndarray, palette: np.ndarray) -> None:
    """One image row (W, 3) uint8 from its palette codes (W,)."""
    for c in range(codes.shape[0]):
        p = codes[c]
        pixels[c, 0] = palette[p, 0]
        pixels[c, 1] = palette[p, 1]
        pixels[c, 2] = palette[p, 2]


@_jit_inline
def _add_row(acc: np.ndarray, codes: np.ndarray, palette: np.ndarray, ss: int) -> None:
    """Add one supersampled row's colours (ss W codes) into the output row's sums (W, 3)."""
    for c in range(codes.shape[0]):
        p = codes[c]
        o = c // ss
        acc[o, 0] += palette[p, 0]
        acc[o, 1] += palette[p, 1]
        acc[o, 2] += palette[p, 2]


@_jit_inline
def _put_mean(pixels: np.ndarray, acc: np.ndarray, half: int, count: int) -> None:
    """One output row (W, 3) uint8: the sums' means rounded half up; the sums are reset."""
    for o in range(acc.shape[0]):
        for ch in range(3):
            pixels[o, ch] = (acc[o, ch] + half) // count
            acc[o, ch] = 0
