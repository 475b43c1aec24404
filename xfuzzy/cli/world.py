"""``xfuzzy world``: draw a seeded random world (:mod:`sim2d.generate`) and write it as a world file.

Its parser and its handler live here together, as every verb's do; :func:`xfuzzy.cli.build_parser`
registers the verb. Every flag is read as text and checked here, so that a bad value is one line on
stderr (exit code 2), as every other user error of the CLI, and nothing is written.
"""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

from sim2d.generate import CORRIDOR, MAX_BLOCKS, generate_world, write_world
from xfuzzy.cli.common import UsageError

#: The generator's argument each flag sets (its ValueError names the argument; the CLI names the flag).
_FLAGS = {"seed": "--random", "blocks": "--blocks", "corridor": "--corridor", "starts": "--starts"}


def add_world(sub: Any) -> None:
    """Add the ``world`` verb to the CLI.

    Args:
        sub: the subparsers action of :func:`xfuzzy.cli.build_parser`.
    """
    p = sub.add_parser(
        "world",
        help="draw a seeded random world (blocks, corridors, pockets, a random look) and write it as a world file",
        description="Draw a random world from a seed (sim2d.generate: an arena, blocks with oblique, curved and "
        "concave walls, corridors and pockets as wide as --corridor, a random look, start poses beside the "
        "walls) and write it as a world file that every --world flag takes.",
    )
    p.add_argument("--random", metavar="SEED", required=True, help="the seed, a non-negative integer")
    p.add_argument("--out", metavar="W.json", required=True, help="the world file to write (its folder must exist)")
    p.add_argument("--blocks", metavar="N", help=f"obstacle blocks, 1 to {MAX_BLOCKS} (default: 1 or 2, from the seed)")
    p.add_argument(
        "--corridor",
        nargs=2,
        metavar=("MIN", "MAX"),
        help=f"corridor and pocket widths in metres (default {CORRIDOR[0]:g} {CORRIDOR[1]:g})",
    )
    p.add_argument("--starts", metavar="N", default="6", help="start poses beside the walls (default 6)")
    p.add_argument("--force", action="store_true", help="replace an existing file")
    p.set_defaults(func=cmd_world)


def _integer(flag: str, text: str) -> int:
    try:
        return int(text)
    except ValueError:
        raise UsageError(f"{flag}: expected an integer, got {text!r}") from None


def _number(flag: str, text: str) -> float:
    try:
        return float(text)
    except ValueError:
        raise UsageError(f"{flag}: expected a number, got {text!r}") from None


def _out_file(text: str, force: bool) -> Path:
    """The file ``--out`` names, refused when it cannot or should not be written."""
    out = Path(text)
    if out.is_dir():
        raise UsageError(f"--out {out}: is a folder; give a file name such as {out / 'world.json'}")
    if out.suffix != ".json":
        raise UsageError(f"--out {out}: expected a file name ending in .json")
    if not out.parent.is_dir():
        raise UsageError(f"--out {out}: no such folder {out.parent}")
    if out.exists() and not force:
        raise UsageError(f"--out {out}: exists; pass --force to replace it")
    return out


def cmd_world(args: argparse.Namespace) -> int:
    """Draw the world ``--random SEED`` asks for, write it to ``--out`` and say so in one line.

    Args:
        args: the parsed command line.

    Returns:
        0.

    Raises:
        UsageError: a bad seed, option or output file (nothing is written).
    """
    seed = _integer("--random", args.random)
    blocks = None if args.blocks is None else _integer("--blocks", args.blocks)
    corridor = CORRIDOR
    if args.corridor is not None:
        lo, hi = (_number("--corridor", v) for v in args.corridor)
        corridor = (lo, hi)
    starts = _integer("--starts", args.starts)
    out = _out_file(args.out, args.force)
    try:
        drawn = generate_world(seed, blocks=blocks, corridor=corridor, starts=starts)
    except ValueError as e:
        name, _, why = str(e).partition(":")
        raise UsageError(f"{_FLAGS.get(name, name)}:{why}") from None
    try:
        write_world(drawn.world, out, drawn.description)
    except OSError as e:
        raise UsageError(f"--out {out}: cannot write: {e.strerror or e}") from None
    w = drawn.world
    x0, y0, x1, y1 = w.bounds
    widths = [c.width for c in drawn.corridors]
    print(
        f"wrote {out}: world {w.name!r}, {len(w.obstacles)} block(s) in a {x1 - x0:.1f} x {y1 - y0:.1f} m arena, "
        f"{len(drawn.corridors)} corridors {min(widths):.2f}-{max(widths):.2f} m wide, {len(drawn.pockets)} "
        f"pocket(s), {len(w.start_poses)} start poses"
    )
    return 0
