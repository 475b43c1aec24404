"""Control surfaces: the steering over a grid of two inputs, the others held, beside the states visited.

MATLAB's ``gensurf`` draws a rule base's output over two inputs; here the surface is tied to the
situations the controller met: the visited states of a run are drawn on top, coloured by the rule
that decided them, and the held inputs can be the median of those states (``fix="visited"``), so
that the slice shown is the one the robot drives through.

:func:`control_surface` evaluates the rule base itself on the grid (the same arithmetic as
driving), :func:`important_pairs` picks the input pairs worth drawing (the inputs the steering is
most sensitive to on the visited states, by the mean ``|d steer / d S|``), and :func:`visited_states`
drives a loaded controller to get the states (``xfuzzy surface``). Everything is plain data;
:func:`reports.figures.surface_figure` draws it.

``surface.json`` (``xfuzzy surface``): ``x_name``, ``y_name``, ``x`` and ``y`` (the grid, m),
``fixed`` (the held inputs, m) and ``fixed_from``, ``steer`` (``steer[i][j]``: the command at
``x[i]``, ``y[j]``, rad/s, + turns left), ``visited`` (per state: its two inputs by name and ``rule``,
the rule that decided it, from 1), and ``bundle``, ``label``, ``world``.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from itertools import combinations
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from xfuzzy.explain.jsonable import jsonable
from xfuzzy.fuzzy.tsk import TSK, input_universe

if TYPE_CHECKING:
    from sim2d import World
    from xfuzzy.explain.load import LoadedController

FloatArray = NDArray[np.float64]

#: Grid points per axis of a surface.
GRID = 41
#: Visited states drawn on a surface at most (every k-th one beyond it).
MAX_POINTS = 2000


@dataclass(frozen=True, eq=False)
class Surface:
    """The steering of one rule base over a grid of two inputs.

    Attributes:
        x_name, y_name: the two inputs on the axes.
        x, y: (nx,), (ny,) grid values, m.
        fixed: the held inputs and their values, m.
        steer: (nx, ny) the command at ``(x[i], y[j])`` with the others held, rad/s.
        points: (m, 2) visited states' values of the two inputs (empty: none given).
        point_rules: (m,) the rule (numbered from 1) that decided each visited state.
        fixed_from: where the held values come from: "visited" (the visited states' medians), "given",
            or given in part (the text says where the rest come from).
    """

    x_name: str
    y_name: str
    x: FloatArray
    y: FloatArray
    fixed: dict[str, float]
    steer: FloatArray
    points: FloatArray
    point_rules: NDArray[np.int64]
    fixed_from: str = "given"

    def grid_inputs(self, names: tuple[str, ...]) -> FloatArray:
        """(nx, ny, n) the input vectors of every grid point, in the order of ``names``."""
        out = np.empty((len(self.x), len(self.y), len(names)))
        for j, name in enumerate(names):
            if name == self.x_name:
                out[..., j] = self.x[:, None]
            elif name == self.y_name:
                out[..., j] = self.y[None, :]
            else:
                out[..., j] = self.fixed[name]
        return out

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready data (``surface.json``): ``steer[i][j]`` is the command at ``x[i]``, ``y[j]``."""
        return jsonable(
            {
                "x_name": self.x_name,
                "y_name": self.y_name,
                "x": self.x,
                "y": self.y,
                "fixed": self.fixed,
                "fixed_from": self.fixed_from,
                "steer": self.steer,
                "visited": [
                    {self.x_name: float(p[0]), self.y_name: float(p[1]), "rule": int(r)}
                    for p, r in zip(self.points, self.point_rules, strict=True)
                ],
            }
        )


def _check_name(tsk: TSK, name: str, flag: str) -> int:
    if name not in tsk.input_names:
        raise ValueError(f"{flag} {name}: not an input of this controller (its inputs: {', '.join(tsk.input_names)})")
    return tsk.input_names.index(name)


def parse_fix(text: str, tsk: TSK) -> dict[str, float] | str:
    """``--fix``: ``"visited"``, or ``NAME=VALUE`` pairs separated by commas (``"S2=1.0,S4=3.0"``).

    Args:
        text: what the flag says.
        tsk: the controller (its input names).

    Returns:
        ``"visited"`` or the values by input name.

    Raises:
        ValueError: a pair that does not read, an unknown input, or a value that is not a finite number.
    """
    if text.strip() == "visited":
        return "visited"
    fixed: dict[str, float] = {}
    for part in filter(None, (p.strip() for p in text.split(","))):
        name, eq, value = part.partition("=")
        if not eq:
            raise ValueError(f"--fix {text}: expected NAME=VALUE pairs or 'visited', got {part!r}")
        _check_name(tsk, name.strip(), "--fix")
        try:
            v = float(value)
        except ValueError:
            raise ValueError(f"--fix {part}: expected a number of metres, got {value.strip()!r}") from None
        if not np.isfinite(v):
            raise ValueError(f"--fix {part}: expected a finite number of metres")
        fixed[name.strip()] = v
    return fixed


def control_surface(
    tsk: TSK,
    x: str,
    y: str,
    fixed: Mapping[str, float] | str = "visited",
    *,
    visited: ArrayLike | None = None,
    n: int = GRID,
    max_points: int = MAX_POINTS,
    span: tuple[float, float] | None = None,
) -> Surface:
    """The steering of ``tsk`` over a grid of inputs ``x`` and ``y`` spanning its input universe.

    Args:
        tsk: one controller.
        x: the input on the horizontal axis (a name of ``tsk.input_names``).
        y: the input on the vertical axis.
        fixed: the other inputs' values (m; an input left out takes the visited median, or the middle of
            the universe without visited states), or ``"visited"``: all at the visited states' medians.
        visited: (m, n) visited states as the rules read them, drawn on the surface (and the medians).
        n: grid points per axis (at least 2).
        max_points: the most visited states kept on the surface (evenly spaced).
        span: (lo, hi) of both axes, m (default: the controller's input universe, ``input_range`` or
            0-10 m for a controller without one).

    Returns:
        The :class:`Surface`.

    Raises:
        ValueError: an unknown input, ``x == y``, a fixed value for ``x`` or ``y``, or ``n`` below 2.
    """
    ix, iy, states, (lo, hi) = _checked(tsk, x, y, visited, n, span)
    middle = np.full(tsk.n_inputs, (lo + hi) / 2) if not len(states) else np.median(states, axis=0)
    given = {} if isinstance(fixed, str) else dict(fixed)
    for name in given:
        if name in (x, y):
            raise ValueError(f"--fix {name}: it is on an axis (--x/--y), so it cannot be held")
        _check_name(tsk, name, "--fix")
    held = {name: float(given.get(name, middle[j])) for j, name in enumerate(tsk.input_names) if name not in (x, y)}
    grid_x, grid_y = np.linspace(lo, hi, n), np.linspace(lo, hi, n)
    surface = Surface(x, y, grid_x, grid_y, held, np.zeros((n, n)), np.zeros((0, 2)), np.zeros(0, np.int64))
    steer = np.asarray(tsk.output(surface.grid_inputs(tsk.input_names)), dtype=np.float64)
    keep = states[:: max(1, -(-len(states) // max_points))] if len(states) else states
    rules = np.argmax(np.asarray(tsk.log_firing_strengths(keep)), axis=-1) + 1 if len(keep) else np.zeros(0, np.int64)
    points = keep[:, [ix, iy]] if len(keep) else np.zeros((0, 2))
    where = _fixed_from(fixed, given, held, len(states) > 0)
    return Surface(x, y, grid_x, grid_y, held, steer, points, np.asarray(rules, dtype=np.int64), where)


def _checked(
    tsk: TSK, x: str, y: str, visited: ArrayLike | None, n: int, span: tuple[float, float] | None
) -> tuple[int, int, FloatArray, tuple[float, float]]:
    """:func:`control_surface`'s arguments checked: the axes' indices, the visited states as the rules read
    them, and the grid's span."""
    if tsk.is_swarm:
        raise ValueError("control_surface: expected one controller, got a swarm")
    ix, iy = _check_name(tsk, x, "--x"), _check_name(tsk, y, "--y")
    if ix == iy:
        raise ValueError(f"--x {x} --y {y}: expected two different inputs")
    if n < 2:
        raise ValueError(f"grid: expected at least 2 points per axis, got {n}")
    states = np.zeros((0, tsk.n_inputs)) if visited is None else np.atleast_2d(np.asarray(visited, dtype=np.float64))
    if states.shape[-1] != tsk.n_inputs:
        raise ValueError(f"visited: expected (m, {tsk.n_inputs}) states, got shape {states.shape}")
    lo, hi = input_universe(tsk) if span is None else (float(span[0]), float(span[1]))
    if not (np.isfinite(lo) and np.isfinite(hi) and lo < hi):
        raise ValueError(f"--span {lo:g} {hi:g}: expected finite LO < HI")
    return ix, iy, tsk.clamp_inputs(states), (lo, hi)


def _fixed_from(fixed: Mapping[str, float] | str, given: dict[str, float], held: dict[str, float], seen: bool) -> str:
    """Where the held values come from, in words."""
    if fixed == "visited":
        return "visited"
    if len(given) == len(held):
        return "given"
    return "given, the rest at the visited medians" if seen else "given, the rest at the middle of the universe"


def important_pairs(tsk: TSK, visited: ArrayLike, k: int = 2) -> list[tuple[str, str]]:
    """The ``k`` input pairs worth a surface: pairs of the inputs with the largest mean ``|d steer / d S|``
    on the visited states, the most sensitive pairs first.

    Args:
        tsk: one controller.
        visited: (m, n) visited states as the rules read them (none: the universe's middle).
        k: how many pairs.

    Returns:
        Pairs of input names; a pair's score is the sum of its two inputs' mean sensitivities.
    """
    states = np.atleast_2d(np.asarray(visited, dtype=np.float64))
    if states.size == 0:
        lo, hi = input_universe(tsk)
        states = np.full((1, tsk.n_inputs), (lo + hi) / 2)
    sens = np.abs(np.asarray(tsk.input_gradient(states))).mean(axis=0)
    pairs = sorted(combinations(range(tsk.n_inputs), 2), key=lambda p: (-(sens[p[0]] + sens[p[1]]), p))
    return [(tsk.input_names[a], tsk.input_names[b]) for a, b in pairs[:k]]


def visited_states(loaded: LoadedController, world: World, steps: int) -> FloatArray:
    """The inputs (as the rules read them) of every step the controller drove in ``world`` from the world
    file's start poses, up to ``steps`` steps each.

    Args:
        loaded: the controller.
        world: the world.
        steps: episode length.

    Returns:
        (m, n) states, every start's steps in turn.
    """
    from xfuzzy.control.evaluate import EvalConfig, evaluate
    from xfuzzy.control.rollout import RolloutConfig

    cfg = EvalConfig(max_steps=steps, rollout=RolloutConfig(sim=loaded.sim))
    _, res = evaluate(loaded.controller, world, loaded.fresh_source(), cfg)
    assert res.inputs is not None
    parts = [res.inputs[: int(res.steps[0, k]), k] for k in range(res.steps.shape[1])]
    return np.concatenate(parts) if parts else np.zeros((0, loaded.controller.n_inputs))
