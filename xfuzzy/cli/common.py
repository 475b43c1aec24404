"""What every ``xfuzzy`` verb shares: the user error, argparse value types, the flag groups defined
once (seed/out/quiet/force, the camera, the Dask scheduler, the CNN's arithmetic), output-folder
guards, the Dask client and the lines a command prints about what it loaded.

A flag that sets a field of a config dataclass takes that field's default (:func:`config_default`),
so a default is typed once, in the config.
"""

from __future__ import annotations

import argparse
import dataclasses
import sys
from collections.abc import Callable
from pathlib import Path
from typing import Any

from sim2d import CameraConfig, World, load_world
from xfuzzy.bundle import load_bundle
from xfuzzy.explain.load import LoadedController, bundle_kind, load_controller

#: The file that marks an output folder as one xfuzzy created (written by :func:`prepare_out`).
MARKER = ".xfuzzy"


class UsageError(ValueError):
    """A user error: reported as one line, exit code 2."""


# --- argparse value types -------------------------------------------------------------------------


def integer(name: str, least: int, wanted: str) -> Callable[[str], int]:
    """An argparse type for an integer of at least ``least``.

    Args:
        name: the flag, named in the error.
        least: the smallest value accepted.
        wanted: what the error says was expected ("a positive integer").

    Returns:
        The parser of one value.
    """

    def parse(text: str) -> int:
        try:
            v = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{name}: expected an integer, got {text!r}") from None
        if v < least:
            raise argparse.ArgumentTypeError(f"{name}: expected {wanted}, got {v}")
        return v

    return parse


def positive(name: str) -> Callable[[str], int]:
    """An argparse type for an integer of 1 or more (``name``: the flag)."""
    return integer(name, 1, "a positive integer")


def count(name: str) -> Callable[[str], int]:
    """An argparse type for a count of 0 or more (``name``: the flag)."""
    return integer(name, 0, "0 or more")


def number_between(name: str, lo: float, hi: float) -> Callable[[str], float]:
    """An argparse type for a number from ``lo`` to ``hi``, both included (``name``: the flag)."""

    finite = number(name)

    def parse(text: str) -> float:
        v = finite(text)
        if not lo <= v <= hi:
            raise argparse.ArgumentTypeError(f"{name}: expected a number from {lo:g} to {hi:g}, got {text}")
        return v

    return parse


def share(name: str) -> Callable[[str], float]:
    """An argparse type for a share in [0, 1] (``name``: the flag)."""

    def parse(text: str) -> float:
        try:
            v = float(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{name}: expected a number in [0, 1], got {text!r}") from None
        if not 0.0 <= v <= 1.0:
            raise argparse.ArgumentTypeError(f"{name}: expected a number in [0, 1], got {v}")
        return v

    return parse


def number(name: str) -> Callable[[str], float]:
    """An argparse type for a finite number (``name``: the flag); its limits are checked where it is used."""

    def parse(text: str) -> float:
        try:
            v = float(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{name}: expected a number, got {text!r}") from None
        if v != v or v in (float("inf"), float("-inf")):
            raise argparse.ArgumentTypeError(f"{name}: expected a finite number, got {text!r}")
        return v

    return parse


def config_default(config: type, name: str, help: str = "") -> dict[str, Any]:
    """``default=`` and ``help=`` of a flag that sets field ``name`` of the dataclass ``config``: the
    default is the field's (typed once, in the config), and the help ends with it.

    Args:
        config: a dataclass with a default for ``name``.
        name: the field.
        help: the flag's help, before "(default ...)".

    Returns:
        The keyword arguments of ``add_argument``.

    >>> from xfuzzy.optim import PSOConfig
    >>> config_default(PSOConfig, "n_particles", "swarm size")
    {'default': 50, 'help': 'swarm size (default 50)'}
    """
    found = {f.name: f for f in dataclasses.fields(config)}
    if name not in found:
        raise KeyError(f"{config.__name__} has no field {name!r}")
    f = found[name]
    if f.default is not dataclasses.MISSING:
        value = f.default
    elif f.default_factory is not dataclasses.MISSING:
        value = f.default_factory()
    else:
        raise KeyError(f"{config.__name__}.{name} has no default")
    return {"default": value, "help": f"{help} (default {value})" if help else f"default {value}"}


# --- flag groups, each defined once ---------------------------------------------------------------


def add_run_flags(p: argparse.ArgumentParser, out: str | None) -> None:
    """``--seed``, ``--out``, ``--quiet`` and ``--force``: the flags of every verb that writes a folder.

    Args:
        p: the verb's parser.
        out: the default output folder; ``None``: ``--out`` is required.
    """
    p.add_argument("--seed", type=int, default=0, help="random seed (default 0)")
    p.add_argument("--out", default=out, required=out is None, help="output folder")
    p.add_argument("--quiet", action="store_true", help="no progress bars")
    p.add_argument("--force", action="store_true", help="write into a non-empty folder xfuzzy did not create")


def add_cluster_flags(p: argparse.ArgumentParser) -> None:
    """``--scheduler`` or ``--workers``: where the work runs (:func:`dask_client` reads them)."""
    g = p.add_mutually_exclusive_group()
    g.add_argument("--scheduler", help="run on a Dask cluster: the scheduler's address (tcp://host:8786)")
    g.add_argument("--workers", type=positive("--workers"), help="run on a local Dask cluster of N processes")


def add_precision_flag(p: argparse.ArgumentParser) -> None:
    """``--precision``: run a hybrid's CNN in another arithmetic than its bundle's own."""
    p.add_argument(
        "--precision",
        choices=("fp32", "bf16"),
        default=None,
        help="run a hybrid's CNN in this arithmetic instead of its bundle's own (model.json inference.precision)",
    )


#: The camera flags: (flag, the ``CameraConfig`` field it sets (``--camera-size``: width and height),
#: metavar, value type, help before the default, help after it). Each flag's dest is ``camera_<field>``;
#: the limits are the camera's own (:class:`sim2d.CameraConfig`) and a CNN's
#: (:func:`xfuzzy.vision.config.check_cnn_camera`), checked once there and named here by flag.
CAMERA_FLAGS: tuple[tuple[str, str, str, Callable[[str], Callable[[str], Any]], str, str], ...] = (
    ("--camera-size", "width", "PIXELS", positive, "side of the square camera frame in pixels, a multiple of 16",
     "; 96 costs the CNNs 2.25x the arithmetic of 64"),
    ("--camera-supersample", "supersample", "N", positive,
     "render each pixel from N x N rays and average them for anti-aliased wall edges, 1 (none) to 4", ""),
    ("--camera-vertical-zoom", "vertical_zoom", "Z", number,
     "the rows' focal length over the columns', 1 (square pixels) to 4: rows that resolve depth Z times "
     "finer at the horizon, over 1/Z of the vertical view", ""),
    ("--camera-fov", "fov_deg", "DEG", number, "horizontal field of view in degrees, at most 150",
     "; 90 ends exactly at S4's edge straight ahead, 100 leaves the frame 5 degrees past it on each side"),
    ("--camera-yaw", "yaw_deg", "DEG", number, "aim of the camera in degrees left of the heading",
     "; the frame must see 0 to 90 degrees left, where S1..S4 lie"),
)  # fmt: skip


def add_camera_flags(p: argparse.ArgumentParser, *, preset: bool) -> None:
    """The camera flags (:data:`CAMERA_FLAGS`); left out, a flag is ``None`` (the preset's or
    ``CameraConfig()``'s value stays: :func:`camera_from_args`).

    Args:
        p: the verb's parser.
        preset: ``True`` (``xfuzzy demo``): the help names the preset's value as the default;
            ``False`` (``xfuzzy collect``): ``CameraConfig()``'s.
    """
    camera = CameraConfig()
    for flag, field, metavar, kind, before, after in CAMERA_FLAGS:
        value = getattr(camera, field)
        default = f"default: the preset's, {value:g}" if preset else f"default {value:g}"
        p.add_argument(
            flag, dest=f"camera_{field}", metavar=metavar, type=kind(flag), help=f"{before} ({default}){after}"
        )


def camera_from_args(args: argparse.Namespace, base: CameraConfig | None = None) -> CameraConfig:
    """The camera the flags of :func:`add_camera_flags` ask for: ``base`` (``CameraConfig()`` if
    ``None``) with the fields given replaced, checked by the camera and as a CNN's camera.

    Raises:
        UsageError: one line naming the flag and what it expected.
    """
    from sim2d.config import CameraError
    from xfuzzy.vision.config import check_cnn_camera

    changes = {f: getattr(args, f"camera_{f}") for _, f, *_ in CAMERA_FLAGS if getattr(args, f"camera_{f}") is not None}
    if "width" in changes:
        changes["height"] = changes["width"]
    flags = {field: flag for flag, field, *_ in CAMERA_FLAGS} | {"height": "--camera-size"}
    try:
        camera = dataclasses.replace(base or CameraConfig(), **changes)
        check_cnn_camera(camera)
    except CameraError as e:
        raise UsageError(f"{flags.get(e.field, e.field)}: {e.problem}") from None
    return camera


# --- output folders, worlds, the cluster ----------------------------------------------------------


def guard_out(out: Path, force: bool, ours: Callable[[Path], bool]) -> None:
    """Refuse a non-empty output folder that is not one of ours (by ``ours``) unless ``force``.

    Raises:
        UsageError: ``out`` is a file, or a foreign non-empty folder without ``force``.
    """
    if out.exists() and not out.is_dir():
        raise UsageError(f"--out {out}: exists and is not a folder")
    if out.exists() and any(out.iterdir()) and not ours(out) and not force:
        raise UsageError(f"--out {out}: a non-empty folder that xfuzzy did not create; pass --force to use it")


def prepare_out(path: str | Path, force: bool) -> Path:
    """Create an output folder, refusing a non-empty folder that is not one of ours without ``force``.

    Args:
        path: the folder ``--out`` names.
        force: ``--force``.

    Returns:
        The folder, marked as ours.
    """
    out = Path(path)
    guard_out(out, force, ours=lambda p: (p / MARKER).exists())
    out.mkdir(parents=True, exist_ok=True)
    (out / MARKER).write_text("created by xfuzzy\n")
    return out


def world_arg(name: str) -> World:
    """The world a ``--world`` flag names (a shipped name or a world file)."""
    return load_world(name)


def dask_client(args: argparse.Namespace) -> Any:
    """The Dask client of ``--scheduler``/``--workers`` (None: run here).

    Raises:
        UsageError: Dask is missing, or the scheduler cannot be reached.
    """
    from xfuzzy.control.distributed import connect

    try:
        return connect(getattr(args, "scheduler", None), getattr(args, "workers", None))
    except (ValueError, OSError) as e:
        raise UsageError(f"--scheduler/--workers: {e}") from None


# --- what a command prints about its work ---------------------------------------------------------


def bars(args: argparse.Namespace) -> bool:
    """The ``progress=`` of a command's long call (:mod:`xfuzzy.progress`): bars on a terminal, unless ``--quiet``."""
    return not args.quiet and sys.stderr.isatty()


def loaded_controller(path: str | Path, precision: str | None = None) -> LoadedController:
    """The controller bundle at ``path`` (:func:`xfuzzy.explain.load.load_controller`); where its CNN does
    not run in the bundle's own arithmetic (``--precision``, or no native bf16) the note is printed.

    Args:
        path: a controller bundle or a training folder with ``bundle/``.
        precision: ``--precision`` (None: the bundle's own).

    Returns:
        The loaded controller.
    """
    loaded = load_controller(path, precision=precision)
    if loaded.precision_note:
        print(f"note: {loaded.precision_note}")
    return loaded


def load_cnn(path: str | Path, flag: str = "--cnn") -> Any:
    """The CNN bundle a flag names, refused in one line when it is another kind.

    Args:
        path: the folder the flag names.
        flag: the flag, named in the error.

    Returns:
        The :class:`xfuzzy.vision.models.DistanceCNN`.
    """
    folder, _ = bundle_kind(path, ("cnn",), "is not a CNN", flag)
    return load_bundle(folder, kind="cnn")
