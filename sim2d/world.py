"""World files: a flat arena with white polygon obstacles, a checkered floor, a sky, start poses.

A world file is JSON, lengths in metres, angles in degrees::

    {
      "name": "train",
      "bounds": [xmin, ymin, xmax, ymax],     # the arena; outer walls along it if outer_walls
      "outer_walls": true,
      "wall_height": 0.5,                     # default height of every wall, m
      "obstacles": [{"name": "block", "polygon": [[x, y], ...], "height": 0.5}],
      "floor": {"tile_size": 0.5, "colors": [[150, 150, 150], [90, 90, 90]]},
      "wall_color": [255, 255, 255],
      "sky_color": [135, 190, 235],
      "start_poses": [{"x": 1.0, "y": 2.0, "heading_deg": 90.0}]
    }

Loading validates everything and raises :class:`WorldError` with the file and the field.
"""

from __future__ import annotations

import json
import math
import re
from dataclasses import dataclass
from functools import cached_property
from pathlib import Path
from typing import Any

import numpy as np

from sim2d.geometry import (
    point_segment_distance,
    points_in_polygon,
    polygon_edges,
    segments_intersect,
    self_intersection,
    signed_area,
)

WORLDS_DIR = Path(__file__).parent / "worlds"
#: Smallest distance between a start pose's centre and any wall (the robot radius plus a margin).
START_CLEARANCE = 0.3
_MAX_VERTICES = 10_000
_MAX_COORD = 1e4


class WorldError(ValueError):
    """A world file that cannot be used; the message names the file and the field."""


@dataclass(frozen=True)
class Obstacle:
    """A solid white block: a simple polygon (counter-clockwise after loading) of a given height."""

    name: str
    polygon: np.ndarray  # (V, 2), m
    height: float  # m


@dataclass(frozen=True)
class Pose:
    """A robot pose: position in metres, heading in radians (0 = +x, counter-clockwise positive)."""

    x: float
    y: float
    theta: float


@dataclass(frozen=True, eq=False)
class World:
    """A validated world. Build it with :func:`load_world` or :meth:`from_dict`."""

    name: str
    bounds: tuple[float, float, float, float]
    outer_walls: bool
    wall_height: float
    obstacles: tuple[Obstacle, ...]
    tile_size: float
    floor_colors: tuple[tuple[int, int, int], tuple[int, int, int]]
    wall_color: tuple[int, int, int]
    sky_color: tuple[int, int, int]
    start_poses: tuple[Pose, ...]
    source: str = "<dict>"

    # --- geometry shared by the ray caster, the camera and the pymunk space -------------------
    @cached_property
    def segments(self) -> np.ndarray:
        """Every wall segment as (S, 4) rows (ax, ay, bx, by): obstacles first, then outer walls."""
        parts = [polygon_edges(o.polygon) for o in self.obstacles]
        if self.outer_walls:
            x0, y0, x1, y1 = self.bounds
            box = np.array([[x0, y0], [x1, y0], [x1, y1], [x0, y1]], dtype=float)
            parts.append(polygon_edges(box))
        if not parts:
            return np.zeros((0, 4))
        return np.ascontiguousarray(np.concatenate(parts, axis=0), dtype=float)

    @cached_property
    def segment_normals(self) -> np.ndarray:
        """Unit normal of every segment pointing into free space, (S, 2)."""
        d = self.segments[:, 2:] - self.segments[:, :2]
        d = d / np.linalg.norm(d, axis=1, keepdims=True)
        right = np.stack([d[:, 1], -d[:, 0]], axis=1)  # outward for a CCW obstacle polygon
        n_obstacle = sum(len(o.polygon) for o in self.obstacles)
        right[n_obstacle:] *= -1.0  # the arena box is CCW too, but its free space is inside
        return right

    @cached_property
    def segment_heights(self) -> np.ndarray:
        """Height of every segment's wall, (S,), m."""
        h = [np.full(len(o.polygon), o.height) for o in self.obstacles]
        if self.outer_walls:
            h.append(np.full(4, self.wall_height))
        return np.concatenate(h) if h else np.zeros(0)

    @property
    def max_wall_height(self) -> float:
        return float(self.segment_heights.max()) if len(self.segment_heights) else 0.0

    def clearance(self, points: np.ndarray) -> np.ndarray:
        """Distance from each point (P, 2) to the nearest wall, (P,); negative inside an obstacle."""
        pts = np.atleast_2d(np.asarray(points, dtype=float))
        d = point_segment_distance(pts, self.segments).min(axis=1) if len(self.segments) else np.full(len(pts), np.inf)
        inside = self.inside_obstacle(pts) | ~self.inside_bounds(pts)
        return np.where(inside, -d, d)

    def inside_obstacle(self, points: np.ndarray) -> np.ndarray:
        pts = np.atleast_2d(np.asarray(points, dtype=float))
        out = np.zeros(len(pts), dtype=bool)
        for o in self.obstacles:
            out |= points_in_polygon(pts, o.polygon)
        return out

    def inside_bounds(self, points: np.ndarray) -> np.ndarray:
        pts = np.atleast_2d(np.asarray(points, dtype=float))
        x0, y0, x1, y1 = self.bounds
        return np.asarray((pts[:, 0] > x0) & (pts[:, 0] < x1) & (pts[:, 1] > y0) & (pts[:, 1] < y1))

    @property
    def obstacle_centroid(self) -> np.ndarray:
        """Mean of all obstacle vertices (the point a wall follower circles), (2,)."""
        if not self.obstacles:
            x0, y0, x1, y1 = self.bounds
            return np.array([(x0 + x1) / 2, (y0 + y1) / 2])
        return np.concatenate([o.polygon for o in self.obstacles]).mean(axis=0)

    # --- construction ---------------------------------------------------------------------
    @classmethod
    def from_dict(cls, data: Any, source: str = "<dict>") -> World:
        """Validate a parsed world file and build the world."""
        return _parse_world(data, source)

    def to_dict(self) -> dict[str, Any]:
        """The world file form of this world (round-trips through :meth:`from_dict`)."""
        return {
            "name": self.name,
            "bounds": list(self.bounds),
            "outer_walls": self.outer_walls,
            "wall_height": self.wall_height,
            "obstacles": [{"name": o.name, "polygon": o.polygon.tolist(), "height": o.height} for o in self.obstacles],
            "floor": {"tile_size": self.tile_size, "colors": [list(c) for c in self.floor_colors]},
            "wall_color": list(self.wall_color),
            "sky_color": list(self.sky_color),
            "start_poses": [{"x": p.x, "y": p.y, "heading_deg": math.degrees(p.theta)} for p in self.start_poses],
        }


def available_worlds() -> list[str]:
    """Names of the worlds shipped with sim2d."""
    return sorted(p.stem for p in WORLDS_DIR.glob("*.json"))


#: A name that stands for a generated world: ``random_<seed>`` (:func:`sim2d.generate.random_world`).
GENERATED_NAME = re.compile(r"random_(\d{1,18})")


def load_world(name_or_path: str | Path) -> World:
    """Load a shipped world by name (``"train"``), a generated one by ``"random_<seed>"`` (the world
    :func:`sim2d.generate.random_world` draws from that seed, with its default options), or any world
    file by path.

    >>> w = load_world("train")
    >>> w.name, len(w.start_poses) > 0
    ('train', True)
    >>> load_world("random_7").name
    'random_7'
    """
    text = str(name_or_path)
    path = Path(text)
    generated = GENERATED_NAME.fullmatch(text)
    if generated and not path.exists():
        from sim2d.generate import random_world

        return random_world(int(generated.group(1)))
    if not (text.endswith(".json") or path.exists()):
        shipped = WORLDS_DIR / f"{text}.json"
        if not shipped.exists():
            shipped_names = ", ".join(available_worlds())
            raise WorldError(
                f"{text}: no such world file, not a shipped world (shipped: {shipped_names}) and not random_<seed>"
            )
        path = shipped
    if not path.is_file():
        raise WorldError(f"{path}: no such world file")
    try:
        raw = path.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as e:
        raise WorldError(f"{path}: cannot read: {e}") from None
    if len(raw) > 10_000_000:
        raise WorldError(f"{path}: file is larger than 10 MB, not a world file")
    try:
        data = json.loads(raw)
    except json.JSONDecodeError as e:
        raise WorldError(f"{path}: not valid JSON: {e.msg} at line {e.lineno}") from None
    return _parse_world(data, str(path))


# --- validation --------------------------------------------------------------------------------
def _short(value: Any) -> str:
    """A value for an error message, cut to a readable length."""
    text = repr(value)
    return text if len(text) <= 60 else text[:57] + "..."


def _fail(source: str, field: str, why: str) -> WorldError:
    return WorldError(f"{source}: field '{field}': {why}")


def _number(source: str, field: str, value: Any, *, positive: bool = False) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise _fail(source, field, f"expected a number, got {type(value).__name__}")
    v = float(value)
    if not math.isfinite(v) or abs(v) > _MAX_COORD:
        raise _fail(source, field, f"expected a finite number of magnitude at most {_MAX_COORD:g}, got {_short(value)}")
    if positive and v <= 0:
        raise _fail(source, field, f"expected a positive number, got {_short(value)}")
    return v


def _color(source: str, field: str, value: Any) -> tuple[int, int, int]:
    if not isinstance(value, list) or len(value) != 3:
        raise _fail(source, field, "expected [r, g, b] with integers 0..255")
    out = []
    for i, c in enumerate(value):
        if isinstance(c, bool) or not isinstance(c, int) or not 0 <= c <= 255:
            raise _fail(source, f"{field}[{i}]", f"expected an integer 0..255, got {_short(c)}")
        out.append(c)
    return (out[0], out[1], out[2])


def _get(source: str, data: dict[str, Any], key: str, prefix: str = "") -> Any:
    if key not in data:
        raise _fail(source, prefix + key, "missing")
    return data[key]


def _polygon(source: str, field: str, value: Any) -> np.ndarray:
    if not isinstance(value, list) or not 3 <= len(value) <= _MAX_VERTICES:
        raise _fail(source, field, f"expected a list of 3 to {_MAX_VERTICES} [x, y] vertices")
    pts = []
    for i, v in enumerate(value):
        if not isinstance(v, list) or len(v) != 2:
            raise _fail(source, f"{field}[{i}]", "expected [x, y]")
        pts.append((_number(source, f"{field}[{i}][0]", v[0]), _number(source, f"{field}[{i}][1]", v[1])))
    poly = np.array(pts, dtype=float)
    edge_len = np.linalg.norm(np.roll(poly, -1, axis=0) - poly, axis=1)
    if np.any(edge_len < 1e-6):
        raise _fail(source, field, f"degenerate polygon: vertex {int(np.argmin(edge_len))} repeats its neighbour")
    area = signed_area(poly)
    if abs(area) < 1e-6:
        raise _fail(source, field, "degenerate polygon: zero area")
    crossing = self_intersection(poly)
    if crossing is not None:
        raise _fail(source, field, f"self-intersecting polygon: edges {crossing[0]} and {crossing[1]} cross")
    return poly if area > 0 else poly[::-1].copy()


def _parse_obstacles(
    data: dict[str, Any], source: str, bounds: tuple[float, ...], wall_height: float
) -> list[Obstacle]:
    """The obstacles of a world file: polygons inside the bounds that neither overlap nor nest."""
    raw_obstacles = data.get("obstacles", [])
    if not isinstance(raw_obstacles, list) or len(raw_obstacles) > 1000:
        raise _fail(source, "obstacles", "expected a list of at most 1000 obstacles")
    obstacles: list[Obstacle] = []
    x0, y0, x1, y1 = bounds
    for k, o in enumerate(raw_obstacles):
        f = f"obstacles[{k}]"
        if not isinstance(o, dict):
            raise _fail(source, f, "expected an object with 'polygon'")
        poly = _polygon(source, f + ".polygon", _get(source, o, "polygon", f + "."))
        if np.any(poly[:, 0] <= x0) or np.any(poly[:, 0] >= x1) or np.any(poly[:, 1] <= y0) or np.any(poly[:, 1] >= y1):
            raise _fail(source, f + ".polygon", "a vertex lies outside the bounds")
        height = _number(source, f + ".height", o.get("height", wall_height), positive=True)
        oname = o.get("name", f"obstacle{k}")
        if not isinstance(oname, str) or len(oname) > 200:
            raise _fail(source, f + ".name", "expected a string of at most 200 characters")
        obstacles.append(Obstacle(oname, poly, height))
    for i in range(len(obstacles)):
        for j in range(i + 1, len(obstacles)):
            ei, ej = polygon_edges(obstacles[i].polygon), polygon_edges(obstacles[j].polygon)
            touching = any(segments_intersect(a, c) for a in ei for c in ej)
            nested = (
                points_in_polygon(obstacles[i].polygon[:1], obstacles[j].polygon)[0]
                or points_in_polygon(obstacles[j].polygon[:1], obstacles[i].polygon)[0]
            )
            if touching or nested:
                raise _fail(source, f"obstacles[{j}].polygon", f"overlaps obstacles[{i}]")
    return obstacles


def _parse_poses(data: dict[str, Any], source: str) -> list[Pose]:
    """The start poses of a world file (their clearance is checked once the world is built)."""
    raw_poses = _get(source, data, "start_poses")
    if not isinstance(raw_poses, list) or not 1 <= len(raw_poses) <= 10_000:
        raise _fail(source, "start_poses", "expected a list of 1 to 10000 poses")
    poses = []
    for k, p in enumerate(raw_poses):
        f = f"start_poses[{k}]"
        if not isinstance(p, dict):
            raise _fail(source, f, "expected {'x': ..., 'y': ..., 'heading_deg': ...}")
        poses.append(
            Pose(
                _number(source, f + ".x", _get(source, p, "x", f + ".")),
                _number(source, f + ".y", _get(source, p, "y", f + ".")),
                math.radians(_number(source, f + ".heading_deg", _get(source, p, "heading_deg", f + "."))),
            )
        )
    return poses


def _parse_world(data: Any, source: str) -> World:
    if not isinstance(data, dict):
        raise WorldError(f"{source}: expected a JSON object at the top level")
    name = _get(source, data, "name")
    if not isinstance(name, str) or not name or len(name) > 200:
        raise _fail(source, "name", "expected a non-empty string of at most 200 characters")
    b = _get(source, data, "bounds")
    if not isinstance(b, list) or len(b) != 4:
        raise _fail(source, "bounds", "expected [xmin, ymin, xmax, ymax]")
    bounds = tuple(_number(source, f"bounds[{i}]", v) for i, v in enumerate(b))
    if not (bounds[2] - bounds[0] >= 1.0 and bounds[3] - bounds[1] >= 1.0):
        raise _fail(source, "bounds", "expected xmax - xmin >= 1 and ymax - ymin >= 1 (metres)")
    outer = data.get("outer_walls", True)
    if not isinstance(outer, bool):
        raise _fail(source, "outer_walls", "expected true or false")
    wall_height = _number(source, "wall_height", _get(source, data, "wall_height"), positive=True)

    obstacles = _parse_obstacles(data, source, bounds, wall_height)

    floor = _get(source, data, "floor")
    if not isinstance(floor, dict):
        raise _fail(source, "floor", "expected an object with 'tile_size' and 'colors'")
    tile = _number(source, "floor.tile_size", _get(source, floor, "tile_size", "floor."), positive=True)
    cols = _get(source, floor, "colors", "floor.")
    if not isinstance(cols, list) or len(cols) != 2:
        raise _fail(source, "floor.colors", "expected two [r, g, b] colours")
    floor_colors = (_color(source, "floor.colors[0]", cols[0]), _color(source, "floor.colors[1]", cols[1]))
    wall_color = _color(source, "wall_color", data.get("wall_color", [255, 255, 255]))
    sky_color = _color(source, "sky_color", _get(source, data, "sky_color"))

    poses = _parse_poses(data, source)
    world = World(
        name=name,
        bounds=(bounds[0], bounds[1], bounds[2], bounds[3]),
        outer_walls=outer,
        wall_height=wall_height,
        obstacles=tuple(obstacles),
        tile_size=tile,
        floor_colors=floor_colors,
        wall_color=wall_color,
        sky_color=sky_color,
        start_poses=tuple(poses),
        source=source,
    )
    xy = np.array([[p.x, p.y] for p in poses])
    clearance = world.clearance(xy)
    for k in range(len(poses)):
        if clearance[k] < START_CLEARANCE:
            where = (
                "inside a wall or outside the bounds"
                if clearance[k] < 0
                else (f"{clearance[k]:.3f} m from a wall (needs {START_CLEARANCE} m)")
            )
            raise _fail(source, f"start_poses[{k}]", f"pose ({poses[k].x}, {poses[k].y}) is {where}")
    return world
