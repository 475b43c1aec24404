"""The ``xfuzzy`` command line.

Every command takes ``--seed`` and ``--out``, shows progress bars on long work (not when the output
is not a terminal, or with ``--quiet``), exits 0 on success and 2 on bad usage or input with a
one-line reason (no traceback for user errors). The same seed on the same machine gives the same
results.

One module per group of verbs holds each verb's parser beside its handler; the flag groups they share
(seed/out, the camera, the scheduler, the CNN's arithmetic) and the argument types are defined once,
in :mod:`xfuzzy.cli.common`:

- :mod:`~xfuzzy.cli.demo`: ``demo``;
- :mod:`~xfuzzy.cli.train`: ``collect``, ``train-cnn``, ``train-fnn``;
- :mod:`~xfuzzy.cli.evaluate`: ``evaluate``, ``simplify``, ``sweep``;
- :mod:`~xfuzzy.cli.explain`: ``explain``, ``export``, ``explore``;
- :mod:`~xfuzzy.cli.decisions`: ``surface``, ``why``;
- :mod:`~xfuzzy.cli.world`: ``world``.

The library never imports this package (``tests/test_structure.py`` checks it).
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence

from sim2d import WorldError
from xfuzzy.bundle import BundleError
from xfuzzy.cli import decisions, demo, evaluate, explain, train, world
from xfuzzy.cli.common import UsageError
from xfuzzy.vision.dataset import DatasetError

__all__ = ["UsageError", "build_parser", "main"]


def build_parser() -> argparse.ArgumentParser:
    """The parser of every verb, in the order ``xfuzzy --help`` lists them.

    Returns:
        The parser; each verb's namespace carries its handler as ``func``.
    """
    ap = argparse.ArgumentParser(prog="xfuzzy", description="Explainable hybrid CNN + fuzzy wall-following robot.")
    sub = ap.add_subparsers(dest="command", metavar="COMMAND")
    for add in (
        train.add_train_fnn,
        evaluate.add_sweep,
        evaluate.add_evaluate,
        demo.add_demo,
        train.add_collect,
        train.add_train_cnn,
        explain.add_explain,
        explain.add_export,
        evaluate.add_simplify,
        explain.add_explore,
        decisions.add_surface,
        decisions.add_why,
        world.add_world,
    ):
        add(sub)
    return ap


def main(argv: Sequence[str] | None = None) -> int:
    """Run one ``xfuzzy`` command.

    Args:
        argv: the arguments after ``xfuzzy`` (None: ``sys.argv[1:]``).

    Returns:
        The exit code: 0 on success, 2 on bad usage or input (one line on stderr), 130 on Ctrl-C.
    """
    parser = build_parser()
    try:
        args = parser.parse_args(argv)
    except SystemExit as e:  # argparse already printed the reason
        return int(e.code) if isinstance(e.code, int) else 2
    if not getattr(args, "command", None):
        parser.print_help()
        return 2
    try:
        return int(args.func(args))
    except (UsageError, WorldError, BundleError, DatasetError, FileNotFoundError) as e:
        print(f"xfuzzy {args.command}: error: {e}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"xfuzzy {args.command}: interrupted", file=sys.stderr)
        return 130
