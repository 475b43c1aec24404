"""A software perspective camera: one ray per image column, walls with height falloff, a checkered floor.

The camera is level (no pitch), so every image column is a vertical plane through the camera and a
single horizontal ray per column finds the first wall it shows. For a wall at perpendicular depth
``z`` the column shows it between rows ``cy - f (H - h) / z`` (top edge, wall height H, camera
height h) and ``cy + f h / z`` (foot), with ``f`` the rows' focal length in pixels (that of the
columns unless ``CameraConfig.vertical_zoom`` differs from 1) and ``cy`` the horizon row. Below the
foot the floor is drawn by inverse projection (row -> ground distance ``f h / (row - cy)``), so the
square tiles show perspective; above the top edge is the constant sky.
Each wall face is shaded by its orientation to a fixed light (ambient plus a wrapped Lambert term),
so faces of different orientation, and hence corners and edges, differ in grey.
"""

from __future__ import annotations

import math

import numpy as np

from sim2d.config import CameraConfig
from sim2d.raycast import as_walls, cast_rays, resolve_backend
from sim2d.world import World


def face_shades(normals: np.ndarray, cfg: CameraConfig) -> np.ndarray:
    """Brightness in [ambient, 1] of wall faces with unit normals (S, 2), for the configured light.

    A face looking straight at the light is 1, one looking straight away is ``ambient``; the wrapped
    term ``(1 + cos) / 2`` keeps every orientation distinct (plain Lambert would make all faces turned
    away from the light the same grey).
    """
    light = math.radians(cfg.light_azimuth_deg)
    cos = normals[:, 0] * math.cos(light) + normals[:, 1] * math.sin(light)
    return np.asarray(cfg.ambient + (1.0 - cfg.ambient) * 0.5 * (1.0 + cos))


class Camera:
    """Renders the view of N robots in one world as RGB uint8 images.

    Args:
        world: the world to draw.
        cfg: image size, field of view, aim (yaw left of the heading), mounting height.
        backend: "numpy" (the reference) or "numba" (the compiled pixel pass of
            :mod:`sim2d.camera_numba` and the compiled column caster), default
            :func:`sim2d.raycast.default_backend`. Both give the same images, bit for bit.

    >>> from sim2d.world import load_world
    >>> cam = Camera(load_world("train"), CameraConfig(width=32, height=24))
    >>> cam.render(np.array([[1.0, 1.0, 0.0]])).shape
    (1, 24, 32, 3)
    """

    def __init__(self, world: World, cfg: CameraConfig | None = None, *, backend: str | None = None) -> None:
        self.world = world
        self.cfg = cfg = cfg or CameraConfig()
        self.backend = resolve_backend(backend)
        ss = cfg.supersample
        self.w, self.h = cfg.width * ss, cfg.height * ss
        self.f = cfg.focal_px * ss  # columns
        self.fy = cfg.focal_px_y * ss  # rows (= f unless cfg.vertical_zoom != 1)
        self.cy = self.h / 2  # horizon (level camera)
        cols = np.arange(self.w) + 0.5
        self.col_angles = np.arctan((self.w / 2 - cols) / self.f)  # (W,) positive = left of the aim
        self.col_cos = np.cos(self.col_angles)
        rows = np.arange(self.h) + 0.5
        self.row_centres = rows
        self.n_upper = int(np.sum(rows < self.cy))
        below = rows[self.n_upper :] - self.cy
        # Ground distance along the optical axis seen by each floor row, (H_floor,)
        self.floor_depth = (self.fy * cfg.mount_height / below).astype(np.float64)
        self._floor_reach_tiles = (self.floor_depth[:, None] / self.col_cos[None, :] / world.tile_size).astype(
            np.float32
        )
        self.segments = world.segments
        self._walls = as_walls(world.segments)  # the caster's wall table, built once
        shade = face_shades(world.segment_normals, cfg)
        self.wall_colors = (shade[:, None] * np.asarray(world.wall_color, dtype=float)[None, :]).astype(np.float32)
        self.wall_top_height = world.segment_heights - cfg.mount_height  # (S,) m above the lens
        self.floor_colors = np.asarray(world.floor_colors, dtype=np.float32)
        self.sky = np.asarray(world.sky_color, dtype=np.float32)
        rgb = np.clip(np.rint(self.palette), 0, 255).astype(np.uint8)
        self._palette_rgb = rgb
        self._palette_rgba = np.concatenate([rgb, np.zeros((len(rgb), 1), np.uint8)], axis=1).view(np.uint32)[:, 0]

    def camera_poses(self, poses: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Lens positions (N, 2) and aim directions (N,) for robot poses (N, 3)."""
        poses = np.atleast_2d(np.asarray(poses, dtype=float))
        th = poses[:, 2]
        xy = poses[:, :2] + self.cfg.forward_offset * np.stack([np.cos(th), np.sin(th)], axis=1)
        return xy, th + self.cfg.yaw

    def wall_columns(self, poses: np.ndarray) -> dict[str, np.ndarray]:
        """Per column: distance to the wall, its segment, and the wall's top and foot rows, each (N, W)."""
        xy, aim = self.camera_poses(poses)
        n = len(xy)
        angles = (aim[:, None] + self.col_angles[None, :]).reshape(-1)
        dist, seg = cast_rays(np.repeat(xy, self.w, axis=0), angles, self._walls, backend=self.backend)
        dist, seg = dist.reshape(n, self.w), seg.reshape(n, self.w)
        depth = dist * self.col_cos[None, :]  # perpendicular depth, avoids the fisheye bend
        hit = seg >= 0
        with np.errstate(divide="ignore", invalid="ignore"):
            top = np.where(hit, self.cy - self.fy * self.wall_top_height[seg] / depth, self.cy)
            foot = np.where(hit, self.cy + self.fy * self.cfg.mount_height / depth, self.cy)
        return {"distance": dist, "segment": seg, "top": top, "foot": foot, "aim": aim, "xy": xy}

    def depth_interval(self, depth: np.ndarray, segment: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The perpendicular depths ``(lo, hi)`` at which a wall of ``segment`` covers the same whole
        rows of a column as at ``depth`` (arrays of one shape; a segment < 0 is no wall: 0, inf).

        A wall covers the rows whose centres lie between its top ``cy - f * above / depth`` and its
        foot ``cy + f * mount / depth``, so every depth in ``[lo, hi)`` draws the same wall pixels in
        that column: what a column of the frame cannot tell apart. The rows are this camera's
        rendered ones (at supersample s, the s-times finer rows it averages down).

        >>> from sim2d.world import load_world
        >>> cam = Camera(load_world("train"))  # 64 x 64, f = 32 px, lens 0.3 m up, walls 0.4 m
        >>> lo, hi = cam.depth_interval(np.array([3.0]), np.array([0]))
        >>> round(float(lo[0]), 3), round(float(hi[0]), 3)
        (2.743, 3.84)
        """
        depth = np.asarray(depth, dtype=float)
        seg = np.asarray(segment)
        wall = seg >= 0
        above = np.where(wall, self.wall_top_height[np.maximum(seg, 0)], 0.0)
        f, mount, half = self.fy, self.cfg.mount_height, self.h // 2
        with np.errstate(divide="ignore", invalid="ignore"):
            below_rows = np.clip(np.ceil(f * mount / depth - 0.5), 0, half)  # row centres above the foot
            above_rows = np.clip(np.floor(f * above / depth + 0.5), 0, half)  # row centres below the top
            foot_lo = np.where(below_rows >= half, 0.0, f * mount / (below_rows + 0.5))
            foot_hi = np.where(below_rows <= 0, np.inf, f * mount / (below_rows - 0.5))
            top_lo = np.where(above_rows >= half, 0.0, f * above / (above_rows + 0.5))
            top_hi = np.where(above_rows <= 0, np.inf, f * above / (above_rows - 0.5))
        lo, hi = np.maximum(foot_lo, top_lo), np.minimum(foot_hi, top_hi)
        return np.where(wall, lo, 0.0), np.where(wall, hi, np.inf)

    def palette_indices(self, poses: np.ndarray) -> np.ndarray:
        """What each pixel shows, (N, H, W) at the supersampled size: 0 sky, 1-2 floor tiles,
        3 + s wall segment s. Colours come from :attr:`palette`."""
        cols = self.wall_columns(poses)
        n = len(cols["xy"])
        dtype = np.uint8 if len(self.segments) < 250 else np.uint16
        idx = np.empty((n, self.h, self.w), dtype=dtype)
        idx[:, : self.n_upper] = 0
        # Floor by inverse projection: ground point of each floor pixel along its column ray, (N, Hf, W)
        ray = cols["aim"][:, None] + self.col_angles[None, :]  # (N, W)
        inv_tile = 1.0 / self.world.tile_size
        # float32 is plenty for tile parity (1e-6 m at 10 m) and halves the cost of this, the biggest pass.
        reach = self._floor_reach_tiles  # (Hf, W) in tiles
        ox = (cols["xy"][:, 0] * inv_tile).astype(np.float32)[:, None, None]
        oy = (cols["xy"][:, 1] * inv_tile).astype(np.float32)[:, None, None]
        gx = reach * np.cos(ray).astype(np.float32)[:, None, :]
        gx += ox
        gy = reach * np.sin(ray).astype(np.float32)[:, None, :]
        gy += oy
        np.floor(gx, out=gx)
        np.floor(gy, out=gy)
        gx += gy
        parity = gx.astype(np.int32) & 1
        idx[:, self.n_upper :] = parity + 1
        rows = self.row_centres[None, :, None]
        wall = (rows >= cols["top"][:, None, :]) & (rows < cols["foot"][:, None, :])  # (N, H, W)
        code = (np.maximum(cols["segment"], 0) + 3).astype(dtype)  # (N, W)
        np.copyto(idx, np.broadcast_to(code[:, None, :], idx.shape), where=wall)
        return idx

    @property
    def palette(self) -> np.ndarray:
        """Colours (3 + S, 3) float32 of sky, the two floor tiles and every (shaded) wall segment."""
        return np.concatenate([self.sky[None], self.floor_colors, self.wall_colors]).astype(np.float32)

    def render(self, poses: np.ndarray, out: np.ndarray | None = None) -> np.ndarray:
        """RGB images (N, height, width, 3) uint8 of robots at poses (N, 3) (x, y m; heading rad).

        ``out``: a C-contiguous uint8 array (N, height, width, 3) to draw into (returned), so a loop
        that renders every step allocates no image; the numba backend draws straight into it.
        """
        ss = self.cfg.supersample
        if out is not None:
            n = len(np.atleast_2d(poses))
            shape = (n, self.cfg.height, self.cfg.width, 3)
            if out.dtype != np.uint8 or out.shape != shape or not out.flags.c_contiguous:
                raise ValueError(f"out: expected a C-contiguous uint8 array {shape}, got {out.dtype} {out.shape}")
        if self.backend == "numba":
            return self._render_compiled(poses, out)
        if out is not None:
            out[...] = self.render(poses)
            return out
        idx = self.palette_indices(poses)
        if ss == 1:
            # One 4-byte word per pixel (RGB + pad) gathers much faster than (N, H, W) rows of 3 bytes.
            return np.take(self._palette_rgba, idx).view(np.uint8).reshape(*idx.shape, 4)[..., :3]
        # The integer mean of each ss x ss block's (rounded) palette colours, rounded half up: exact
        # integer arithmetic, so the compiled path gives the same bytes whatever its summation order.
        rgb = self._palette_rgb.astype(np.int32)[idx]
        sums = rgb.reshape(len(idx), self.cfg.height, ss, self.cfg.width, ss, 3).sum(axis=(2, 4))
        return ((sums + (ss * ss) // 2) // (ss * ss)).astype(np.uint8)

    def _render_compiled(self, poses: np.ndarray, out: np.ndarray | None) -> np.ndarray:
        from sim2d.camera_numba import render_frames

        xy, aim = self.camera_poses(poses)
        if out is None:
            out = np.empty((len(xy), self.cfg.height, self.cfg.width, 3), dtype=np.uint8)
        ray = aim[:, None] + self.col_angles[None, :]  # (N, W): the column rays of wall_columns
        render_frames(
            np.ascontiguousarray(xy),
            np.cos(ray),  # numpy's, as the caster's directions
            np.sin(ray),
            self._walls.table,
            self.col_cos,
            self.wall_top_height,
            float(self.fy),
            float(self.cy),
            float(self.cfg.mount_height),
            1.0 / self.world.tile_size,
            self._floor_reach_tiles,
            self.row_centres,
            self.n_upper,
            self._palette_rgb,
            out,
            self.cfg.supersample,
        )
        return out

    def always_sky_rows(self, min_depth: float) -> int:
        """How many top rows of the output image show only sky while every wall is at least
        ``min_depth`` metres away (perpendicular to the image plane) from the lens."""
        top = self.cy - self.fy * max(self.world.max_wall_height - self.cfg.mount_height, 0.0) / min_depth
        return max(math.floor(top / self.cfg.supersample), 0)
