"""``xfuzzy surface`` and ``xfuzzy why``: a controller's steering over two inputs, and one decision in words.

Both load the bundle as every command does (:func:`xfuzzy.cli.common.loaded_controller`), check every
flag before they drive or write anything (a bad input name, a start or a step past the run's end is
one line, exit 2, nothing written), and write plain data beside a figure:

- ``surface``: ``surface.json`` (:meth:`xfuzzy.explain.surface.Surface.to_dict`) and ``surface.png``;
- ``why``: ``why.json`` (:func:`xfuzzy.explain.why.why_at`), ``why.png`` (each rule's part of the
  command), ``counterfactual.png`` (the decision beside the smallest pose change and wall move that
  flip it or change its rule, :mod:`xfuzzy.explain.counterfactual`) and, for a hybrid, ``frame.png``
  (what its camera saw at that step).
"""

from __future__ import annotations

import argparse
from typing import Any

from xfuzzy.cli.common import UsageError, add_precision_flag, count, integer, loaded_controller, prepare_out, world_arg
from xfuzzy.fsio import write_bytes_atomic, write_json_atomic

# --- xfuzzy surface -------------------------------------------------------------------------------


def add_surface(sub: Any) -> None:
    """Add ``xfuzzy surface`` (``sub``: the subparsers of :func:`xfuzzy.cli.build_parser`)."""
    from xfuzzy.explain.surface import GRID

    p = sub.add_parser(
        "surface",
        help="a controller's steering over a grid of two inputs, with the states it visited (surface.json, .png)",
        description="The steering of a controller's rules over a grid of two inputs, the others held at given "
        "values or at the median of the states it visited in a world; the visited states drawn on top, "
        "coloured by the rule that decided them.",
    )
    p.add_argument("bundle", help="a tsk or hybrid bundle (or a training folder with bundle/)")
    p.add_argument("--x", required=True, metavar="INPUT", help="the input on the horizontal axis (S1..S4)")
    p.add_argument("--y", required=True, metavar="INPUT", help="the input on the vertical axis")
    p.add_argument(
        "--fix",
        default="visited",
        help="the other inputs: NAME=VALUE pairs, comma-separated (S2=1.0,S4=3.0), or 'visited' (default): "
        "the median of the visited states; an input left out of the pairs takes that median too",
    )
    p.add_argument("--world", default=None, help="world of the visited states (default: the training world)")
    p.add_argument("--steps", type=count("--steps"), default=1000, help="steps per start of the visited run (0: none)")
    grid = integer("--grid", 2, "at least 2")
    p.add_argument("--grid", type=grid, default=GRID, help=f"grid points per axis (default {GRID})")
    p.add_argument(
        "--span",
        nargs=2,
        type=float,
        metavar=("LO", "HI"),
        default=None,
        help="both axes' range in metres (default: the controller's input universe, 0-3 m for a trained one)",
    )
    p.add_argument("--out", required=True, help="output folder")
    p.add_argument("--force", action="store_true", help="write into a non-empty folder xfuzzy did not create")
    add_precision_flag(p)
    p.set_defaults(func=cmd_surface)


def cmd_surface(args: argparse.Namespace) -> int:
    """Write the control surface ``xfuzzy surface`` asks for.

    Args:
        args: the parsed command line.

    Returns:
        The exit code, 0.
    """
    import numpy as np

    from reports.figures import surface_figure
    from xfuzzy.explain.surface import control_surface, parse_fix, visited_states

    loaded = loaded_controller(args.bundle, args.precision)
    tsk = loaded.controller
    try:
        fixed = parse_fix(args.fix, tsk)
        span = None if args.span is None else (args.span[0], args.span[1])
        control_surface(tsk, args.x, args.y, fixed, n=args.grid, span=span)  # every flag checked before driving
    except ValueError as e:
        raise UsageError(str(e)) from None
    world = world_arg(args.world or loaded.trained_world)
    visited = visited_states(loaded, world, args.steps) if args.steps else np.zeros((0, tsk.n_inputs))
    surface = control_surface(tsk, args.x, args.y, fixed, visited=visited, n=args.grid, span=span)
    out = prepare_out(args.out, args.force)
    data = surface.to_dict() | {"bundle": str(loaded.folder), "label": loaded.label, "world": world.name}
    write_json_atomic(out / "surface.json", data)
    title = f"{loaded.label}: steering over {args.x} and {args.y} in '{world.name}'"
    surface_figure(data, out / "surface.png", title=title + _held_text(surface.fixed))
    print(f"{len(visited)} visited states in '{world.name}'; held: {_held_text(surface.fixed).strip() or 'none'}")
    print(f"wrote {out / 'surface.json'}, {out / 'surface.png'}")
    return 0


def _held_text(fixed: dict[str, float]) -> str:
    return ("\n" + ", ".join(f"{k} = {v:.2f} m" for k, v in fixed.items())) if fixed else ""


# --- xfuzzy why -----------------------------------------------------------------------------------


def add_why(sub: Any) -> None:
    """Add ``xfuzzy why`` (``sub``: the subparsers of :func:`xfuzzy.cli.build_parser`)."""
    p = sub.add_parser(
        "why",
        help="one decision of a controller in words, with each rule's exact part of the command (why.json, .png)",
        description="Drive a controller from one of a world's start poses to a control step and explain the "
        "decision taken there: the inputs, every rule's raw and normalised firing, its part of the command "
        "(normalised firing x consequent: the parts sum to the command) and a sentence made from them.",
    )
    p.add_argument("bundle", help="a tsk or hybrid bundle (or a training folder with bundle/)")
    p.add_argument("--world", default=None, help="world name or file (default: the training world)")
    p.add_argument("--start", type=count("--start"), default=0, help="the world file's start pose, from 0 (default 0)")
    p.add_argument("--step", type=count("--step"), required=True, help="the control step, from 0")
    p.add_argument("--out", required=True, help="output folder")
    p.add_argument("--force", action="store_true", help="write into a non-empty folder xfuzzy did not create")
    add_precision_flag(p)
    p.set_defaults(func=cmd_why)


def cmd_why(args: argparse.Namespace) -> int:
    """Explain the decision ``xfuzzy why`` names.

    Args:
        args: the parsed command line.

    Returns:
        The exit code, 0.
    """
    import numpy as np

    from reports.figures import counterfactual_figure, frame_png, why_figure
    from sim2d import Camera
    from xfuzzy.explain.counterfactual import counterfactual_lines, counterfactual_panels
    from xfuzzy.explain.why import why_at

    loaded = loaded_controller(args.bundle, args.precision)
    world = world_arg(args.world or loaded.trained_world)
    try:
        data = why_at(loaded, world, args.start, args.step)
    except ValueError as e:
        raise UsageError(str(e)) from None
    out = prepare_out(args.out, args.force)
    write_json_atomic(out / "why.json", data)
    d = data["decision"]
    title = f"{loaded.label} in '{world.name}', start {args.start}, step {args.step}"
    why_figure(d["rules"], d["command"], out / "why.png", title=title)
    written = [out / "why.json", out / "why.png"]
    if loaded.camera is not None:
        frame = Camera(world, loaded.camera).render(np.array([data["pose"]]))[0]
        write_bytes_atomic(out / "frame.png", frame_png(frame))
        written.append(out / "frame.png")
    found = data["counterfactuals"]
    panels = counterfactual_panels(loaded, world, np.asarray(data["pose"]), found)
    counterfactual_figure(panels, out / "counterfactual.png", title=title)
    written.append(out / "counterfactual.png")
    print(d["sentence"])
    for line in counterfactual_lines(found):
        print(line)
    print("wrote " + ", ".join(map(str, written)))
    return 0
