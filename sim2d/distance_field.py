"""A sampled signed distance field of a world's walls: how far each point of the arena is from a wall.

:class:`DistanceField` samples :meth:`sim2d.World.clearance` (the exact distance to the nearest wall
segment, negative inside an obstacle or outside the arena) on a square grid over the arena and
interpolates it bilinearly between the grid's nodes. At a node the value is the exact clearance;
between nodes it is within about half a cell of it (the clearance is 1-Lipschitz, so bilinear
interpolation can be off by at most ``resolution / sqrt(2)``, and is much closer away from the
medial lines where two walls are equally near). A point outside the grid reads ``OUTSIDE``
(negative: no robot can be there).

What it is for: a look-ahead planner that needs the clearance of many candidate poses at once
(``xfuzzy.control.teacher``), which one table look-up gives where the exact clearance costs a pass
over every wall. The values are an array ``values[j, i]`` at ``(x0 + i * resolution, y0 + j *
resolution)``, so compiled code reads the same table.

>>> from sim2d.world import load_world
>>> w = load_world("train")
>>> field = DistanceField(w, resolution=0.05)
>>> pts = np.array([[1.0, 1.0], [3.3, 2.1]])
>>> bool(np.all(np.abs(field(pts) - w.clearance(pts)) <= 0.05))
True
"""

from __future__ import annotations

import math

import numpy as np

from sim2d.world import World

#: What a point outside the grid reads (m): below any clearance a robot may have.
OUTSIDE = -1.0
#: Grid nodes per call of the exact clearance while the table is built (keeps the (points x walls)
#: temporaries of ``World.clearance`` to a few MB).
_CHUNK = 8192


class DistanceField:
    """The signed clearance of ``world`` sampled every ``resolution`` m (module doc).

    Args:
        world: the world.
        resolution: m, the grid's cell side (default 0.02).
        margin: m, how far the grid reaches beyond the arena's bounds (default 0.1).

    Attributes:
        values: (ny, nx) float64, the clearance at the nodes.
        x0, y0: m, the position of node (0, 0).
    """

    def __init__(self, world: World, resolution: float = 0.02, margin: float = 0.1) -> None:
        if not (isinstance(resolution, (int, float)) and math.isfinite(resolution) and resolution > 0):
            raise ValueError(f"resolution: expected a positive number of metres, got {resolution!r}")
        if not (isinstance(margin, (int, float)) and math.isfinite(margin) and margin >= 0):
            raise ValueError(f"margin: expected a non-negative number of metres, got {margin!r}")
        if len(world.segments) == 0:
            raise ValueError(f"world {world.name!r}: a distance field needs at least one wall")
        self.resolution = float(resolution)
        x_min, y_min, x_max, y_max = world.bounds
        self.x0, self.y0 = float(x_min) - margin, float(y_min) - margin
        self.nx = math.ceil((x_max + margin - self.x0) / resolution) + 1
        self.ny = math.ceil((y_max + margin - self.y0) / resolution) + 1
        gx = self.x0 + np.arange(self.nx) * resolution
        gy = self.y0 + np.arange(self.ny) * resolution
        nodes = np.stack(np.meshgrid(gx, gy), axis=-1).reshape(-1, 2)  # row-major: j * nx + i
        flat = np.empty(len(nodes))
        for s in range(0, len(nodes), _CHUNK):
            flat[s : s + _CHUNK] = world.clearance(nodes[s : s + _CHUNK])
        self.values = np.ascontiguousarray(flat.reshape(self.ny, self.nx))
        self.values.setflags(write=False)

    @property
    def inv_resolution(self) -> float:
        """1 / resolution (what a look-up multiplies by)."""
        return 1.0 / self.resolution

    def __call__(self, points: np.ndarray) -> np.ndarray:
        """The interpolated clearance (P,) at ``points`` (P, 2); :data:`OUTSIDE` off the grid."""
        pts = np.atleast_2d(np.asarray(points, dtype=float))
        gx = (pts[:, 0] - self.x0) * self.inv_resolution
        gy = (pts[:, 1] - self.y0) * self.inv_resolution
        inside = (gx >= 0) & (gy >= 0) & (gx < self.nx - 1) & (gy < self.ny - 1)
        i = np.where(inside, gx, 0).astype(np.int64)
        j = np.where(inside, gy, 0).astype(np.int64)
        fx, fy = np.where(inside, gx - i, 0.0), np.where(inside, gy - j, 0.0)
        v = self.values
        out = (
            v[j, i] * (1 - fx) * (1 - fy)
            + v[j, i + 1] * fx * (1 - fy)
            + v[j + 1, i] * (1 - fx) * fy
            + v[j + 1, i + 1] * fx * fy
        )
        return np.where(inside, out, OUTSIDE)
