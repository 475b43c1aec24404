"""Validation of the explorer's request parameters: every value is untrusted text from the browser.

A request names only known parameters, each once, each at most :data:`MAX_VALUE_LENGTH` characters;
numbers are plain decimals (no ``nan``, ``inf``, ``1_000`` or hex, which Python's ``float`` would
take) and finite; a pose lies strictly inside the arena and outside every obstacle. Anything else
raises :class:`BadRequest` with one line that names the parameter and what was wrong (the server
answers it as HTTP 400 with that line as JSON).
"""

from __future__ import annotations

import math
import re
from collections.abc import Collection
from urllib.parse import parse_qsl

import numpy as np

from sim2d import World
from sim2d.geometry import points_in_polygon

#: Longest value a parameter may have, characters.
MAX_VALUE_LENGTH = 32
#: Most parameters in one request.
MAX_FIELDS = 8
#: Largest |heading| accepted, rad (the page keeps it in (-pi, pi]).
MAX_HEADING = 100.0
_NUMBER = re.compile(r"[+-]?(\d+(\.\d*)?|\.\d+)([eE][+-]?\d{1,3})?", re.ASCII)  # ASCII digits only
_INTEGER = re.compile(r"\d{1,9}", re.ASCII)


class BadRequest(ValueError):
    """An invalid request: one line that says which parameter and why (HTTP 400)."""


def parse_query(query: str, allowed: Collection[str], required: Collection[str] = ()) -> dict[str, str]:
    """The parameters of a query string, checked against ``allowed`` and ``required``.

    >>> parse_query("x=1&y=2", {"x", "y"}, {"x"})
    {'x': '1', 'y': '2'}
    >>> parse_query("x=1&x=2", {"x"})
    Traceback (most recent call last):
    ...
    xfuzzy.explore.params.BadRequest: x: given more than once
    """
    try:
        pairs = parse_qsl(query, keep_blank_values=True, max_num_fields=MAX_FIELDS)
    except ValueError:
        raise BadRequest(f"too many parameters (at most {MAX_FIELDS})") from None
    out: dict[str, str] = {}
    for key, value in pairs:
        if key not in allowed:
            expected = ", ".join(sorted(allowed)) or "none"
            raise BadRequest(f"unknown parameter {_show(key)} (expected: {expected})")
        if key in out:
            raise BadRequest(f"{key}: given more than once")
        if len(value) > MAX_VALUE_LENGTH:
            raise BadRequest(f"{key}: longer than {MAX_VALUE_LENGTH} characters")
        out[key] = value
    missing = sorted(set(required) - set(out))
    if missing:
        raise BadRequest(f"missing parameter {missing[0]}")
    return out


def _show(text: str) -> str:
    """A short, printable form of untrusted text for an error line."""
    return ascii(text[:MAX_VALUE_LENGTH])


def number(params: dict[str, str], name: str) -> float:
    """A finite decimal number.

    >>> number({"x": "1.5e-1"}, "x")
    0.15
    >>> number({"x": "nan"}, "x")
    Traceback (most recent call last):
    ...
    xfuzzy.explore.params.BadRequest: x: expected a finite decimal number, got 'nan'
    """
    text = params[name]
    if not _NUMBER.fullmatch(text):
        raise BadRequest(f"{name}: expected a finite decimal number, got {_show(text)}")
    value = float(text)
    if not math.isfinite(value):
        raise BadRequest(f"{name}: expected a finite number, got {_show(text)}")
    return value


def integer(params: dict[str, str], name: str, lo: int, hi: int, default: int | None = None) -> int:
    """A whole number in [lo, hi] (``default`` when the parameter is absent and a default is given).

    >>> integer({"steps": "20"}, "steps", 1, 2000)
    20
    """
    if name not in params and default is not None:
        return default
    text = params[name]
    if not _INTEGER.fullmatch(text):
        raise BadRequest(f"{name}: expected a whole number in [{lo}, {hi}], got {_show(text)}")
    value = int(text)
    if not lo <= value <= hi:
        raise BadRequest(f"{name}: expected a whole number in [{lo}, {hi}], got {value}")
    return value


def pose(params: dict[str, str], world: World) -> np.ndarray:
    """The pose (x, y, theta) of a request: strictly inside the arena, outside every obstacle.

    >>> from sim2d import load_world
    >>> pose({"x": "1", "y": "1", "theta": "0.5"}, load_world("train")).tolist()
    [1.0, 1.0, 0.5]
    >>> pose({"x": "4", "y": "4", "theta": "0"}, load_world("train"))
    Traceback (most recent call last):
    ...
    xfuzzy.explore.params.BadRequest: pose: (4, 4) is inside the obstacle 'block'
    """
    x, y, theta = (number(params, k) for k in ("x", "y", "theta"))
    if abs(theta) > MAX_HEADING:
        raise BadRequest(f"theta: expected a heading in [-{MAX_HEADING:g}, {MAX_HEADING:g}] rad, got {theta:g}")
    x0, y0, x1, y1 = world.bounds
    if not (x0 < x < x1 and y0 < y < y1):
        raise BadRequest(f"pose: ({x:g}, {y:g}) is outside the arena [{x0:g}, {x1:g}] x [{y0:g}, {y1:g}]")
    point = np.array([[x, y]])
    for obstacle in world.obstacles:
        if bool(points_in_polygon(point, obstacle.polygon)[0]):
            raise BadRequest(f"pose: ({x:g}, {y:g}) is inside the obstacle {_show(obstacle.name)}")
    return np.array([x, y, theta])
