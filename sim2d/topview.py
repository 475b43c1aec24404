"""A top view of a world as an RGB array (for ``render_mode="rgb_array"``), drawn with numpy only."""

from __future__ import annotations

import numpy as np

from sim2d.geometry import points_in_polygon
from sim2d.world import World

_OBSTACLE = np.array([245, 245, 245], dtype=np.uint8)
_WALL = np.array([40, 40, 40], dtype=np.uint8)
_ROBOT = np.array([200, 40, 40], dtype=np.uint8)
_HEADING = np.array([20, 20, 20], dtype=np.uint8)


class TopView:
    """Rasterises a world once, then draws robots on a copy.

    Args:
        world: the world.
        px_per_m: resolution of the image.
    """

    def __init__(self, world: World, px_per_m: float = 40.0) -> None:
        self.world = world
        self.scale = px_per_m
        x0, y0, x1, y1 = world.bounds
        self.width = round((x1 - x0) * px_per_m)
        self.height = round((y1 - y0) * px_per_m)
        xs = x0 + (np.arange(self.width) + 0.5) / px_per_m
        ys = y1 - (np.arange(self.height) + 0.5) / px_per_m  # row 0 is the top (largest y)
        gx, gy = np.meshgrid(xs, ys)
        pts = np.stack([gx.ravel(), gy.ravel()], axis=1)
        parity = ((np.floor(gx / world.tile_size) + np.floor(gy / world.tile_size)).astype(int) & 1).ravel()
        floor = np.asarray(world.floor_colors, dtype=np.uint8)[parity]
        img = floor.reshape(self.height, self.width, 3).copy()
        inside = np.zeros(len(pts), dtype=bool)
        for o in world.obstacles:
            inside |= points_in_polygon(pts, o.polygon)
        img.reshape(-1, 3)[inside] = _OBSTACLE
        self._xy = pts.reshape(self.height, self.width, 2)
        if world.outer_walls:
            img[:2], img[-2:], img[:, :2], img[:, -2:] = _WALL, _WALL, _WALL, _WALL
        self.background = img

    def draw(self, poses: np.ndarray, radius: float) -> np.ndarray:
        """The world with robots at poses (N, 3) drawn as discs with a heading tick, (H, W, 3) uint8."""
        img = self.background.copy()
        for x, y, th in np.atleast_2d(poses):
            d2 = (self._xy[..., 0] - x) ** 2 + (self._xy[..., 1] - y) ** 2
            img[d2 <= radius**2] = _ROBOT
            for s in np.linspace(0, radius, 8):
                px, py = x + s * np.cos(th), y + s * np.sin(th)
                c = int((px - self.world.bounds[0]) * self.scale)
                r = int((self.world.bounds[3] - py) * self.scale)
                if 0 <= r < self.height and 0 <= c < self.width:
                    img[max(r - 1, 0) : r + 2, max(c - 1, 0) : c + 2] = _HEADING
        return img
