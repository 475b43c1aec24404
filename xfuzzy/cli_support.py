"""What the ``xfuzzy`` commands share: the user error, output-folder guards, argument types, and
the bundles named on the command line (loaded by :mod:`xfuzzy.explain.load`, whose errors are one line)."""

from __future__ import annotations

import argparse
import dataclasses
import sys
from collections.abc import Callable
from pathlib import Path
from typing import Any

from sim2d import World, load_world
from xfuzzy.explain.load import LoadedController, bundle_kind, controller_tsk, load_controller

MARKER = ".xfuzzy"


SELECTION_RULE = "see training.json (selection_rule, verification)"


class UsageError(ValueError):
    """A user error: reported as one line, exit code 2."""


def prepare_out(path: str | Path, force: bool) -> Path:
    """Create an output folder, refusing a non-empty folder that is not one of ours without ``force``."""
    out = Path(path)
    guard_out(out, force, ours=lambda p: (p / MARKER).exists())
    out.mkdir(parents=True, exist_ok=True)
    (out / MARKER).write_text("created by xfuzzy\n")
    return out


def guard_out(out: Path, force: bool, ours: Callable[[Path], bool]) -> None:
    """Refuse a non-empty output folder that is not one of ours (by ``ours``) unless ``force``."""
    if out.exists() and not out.is_dir():
        raise UsageError(f"--out {out}: exists and is not a folder")
    if out.exists() and any(out.iterdir()) and not ours(out) and not force:
        raise UsageError(f"--out {out}: a non-empty folder that xfuzzy did not create; pass --force to use it")


def config_default(config: type, name: str, help: str = "") -> dict[str, Any]:
    """``default=`` and ``help=`` of a flag that sets field ``name`` of the dataclass ``config``: the
    default is the field's (typed once, in the config), and the help ends with it.

    >>> from xfuzzy.optim.config import PSOConfig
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


def world_arg(name: str) -> World:
    return load_world(name)


def integer(name: str, least: int, wanted: str) -> Callable[[str], int]:
    """An argparse type for an integer of at least ``least`` (``wanted`` says so in the error)."""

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
    return integer(name, 1, "a positive integer")


def supersample(name: str) -> Callable[[str], int]:
    """An argparse type for a camera supersample: 1 (none) to 4 rays per pixel side."""
    from xfuzzy.presets import MAX_SUPERSAMPLE

    parse_int = integer(name, 1, "a positive integer")

    def parse(text: str) -> int:
        v = parse_int(text)
        if v > MAX_SUPERSAMPLE:
            raise argparse.ArgumentTypeError(f"{name}: expected at most {MAX_SUPERSAMPLE}, got {v}")
        return v

    return parse


def number_between(name: str, lo: float, hi: float) -> Callable[[str], float]:
    """An argparse type for a number from ``lo`` to ``hi``, both included."""

    def parse(text: str) -> float:
        try:
            v = float(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{name}: expected a number, got {text!r}") from None
        if not lo <= v <= hi:  # also refuses nan
            raise argparse.ArgumentTypeError(f"{name}: expected a number from {lo:g} to {hi:g}, got {text}")
        return v

    return parse


def vertical_zoom(name: str) -> Callable[[str], float]:
    """An argparse type for a camera's vertical zoom: a number from 1 (square pixels) to the presets' maximum."""
    from xfuzzy.presets import MAX_VERTICAL_ZOOM

    return number_between(name, 1.0, MAX_VERTICAL_ZOOM)


def camera_fov(name: str) -> Callable[[str], float]:
    """An argparse type for a camera's horizontal field of view: degrees, up to the presets' maximum."""
    from xfuzzy.presets import MAX_FOV_DEG

    return number_between(name, 1.0, MAX_FOV_DEG)


def camera_yaw(name: str) -> Callable[[str], float]:
    """An argparse type for a camera's aim: degrees left of the heading, -90 (right) to 90 (left)."""
    return number_between(name, -90.0, 90.0)


def camera_size(name: str) -> Callable[[str], int]:
    """An argparse type for a square camera frame's side: a multiple of 16 pixels (the CNN's input)."""
    parse_int = integer(name, 16, "a multiple of 16, at least 16")

    def parse(text: str) -> int:
        v = parse_int(text)
        if v % 16:
            raise argparse.ArgumentTypeError(
                f"{name}: expected a multiple of 16 (the CNN halves the frame four times), got {v}"
            )
        return v

    return parse


def count(name: str) -> Callable[[str], int]:
    """An argparse type for a count of 0 or more."""
    return integer(name, 0, "0 or more")


def driver(path: str) -> Any:
    """A controller bundle as a driver of data collection (``xfuzzy collect --controller``)."""
    import hashlib

    from xfuzzy.vision.driving import ControllerDriver

    loaded = loaded_controller(path)
    h = hashlib.sha256()
    folder = loaded.folder
    for f in sorted(p for p in folder.rglob("*") if p.is_file()):
        h.update(str(f.relative_to(folder)).encode())
        h.update(f.read_bytes())
    label = f"{loaded.label} ({folder})"
    return ControllerDriver(loaded.controller, loaded.source, label, identity=h.hexdigest(), camera=loaded.camera)


def share(name: str) -> Callable[[str], float]:
    """An argparse type for a share in [0, 1]."""

    def parse(text: str) -> float:
        try:
            v = float(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{name}: expected a number in [0, 1], got {text!r}") from None
        if not 0.0 <= v <= 1.0:
            raise argparse.ArgumentTypeError(f"{name}: expected a number in [0, 1], got {v}")
        return v

    return parse


def bars(args: argparse.Namespace) -> bool:
    """The ``progress=`` of a command's long call (:mod:`xfuzzy.progress`): bars on a terminal, unless ``--quiet``."""
    return not args.quiet and sys.stderr.isatty()


def dask_client(args: argparse.Namespace) -> Any:
    from xfuzzy.control.distributed import connect

    try:
        return connect(getattr(args, "scheduler", None), getattr(args, "workers", None))
    except (ValueError, OSError) as e:
        raise UsageError(f"--scheduler/--workers: {e}") from None


def loaded_controller(path: str | Path, precision: str | None = None) -> LoadedController:
    """The controller bundle at ``path`` (:func:`xfuzzy.explain.load.load_controller`); where its CNN does
    not run in the bundle's own arithmetic (``--precision``, or no native bf16) the note is printed."""
    loaded = load_controller(path, precision=precision)
    if loaded.precision_note:
        print(f"note: {loaded.precision_note}")
    return loaded


def load_init(path: str | Path) -> Any:
    """The TSK of a controller bundle (lidar or hybrid), to start training from."""
    return controller_tsk(*bundle_kind(path, ("tsk", "hybrid"), "is not a controller to start from", "--init"))


def estimator(net: Any) -> Any:
    """The CNN's estimator in its bundle's own arithmetic (every command drives a bundle the same way)."""
    from xfuzzy.vision.inference import estimator_for

    return estimator_for(net)


def load_cnn(path: str | Path, flag: str = "--cnn") -> Any:
    from xfuzzy.bundle import load_bundle

    folder, _ = bundle_kind(path, ("cnn",), "is not a CNN", flag)
    return load_bundle(folder, kind="cnn")


def input_source(args: argparse.Namespace) -> tuple[Any, Any, Any]:
    """(input source, packaging of the trained TSK, camera the images come from) for --inputs."""
    from sim2d import CameraConfig
    from xfuzzy.control.rollout import LidarInput

    if args.inputs == "lidar":
        if args.cnn:
            raise UsageError("--cnn is only used with --inputs cnn")
        return LidarInput(), None, CameraConfig()
    if not args.cnn:
        raise UsageError("--inputs cnn needs --cnn CNN_BUNDLE (from xfuzzy train-cnn)")
    from xfuzzy.control.hybrid import HybridController

    cnn = load_cnn(args.cnn)
    camera = cnn.camera or CameraConfig()
    probe = HybridController(cnn=cnn, fnn=None, camera=camera)  # type: ignore[arg-type]
    source = probe.source(estimator(cnn))

    def package(tsk: Any) -> Any:
        return HybridController(cnn=cnn, fnn=tsk, camera=camera, selection=SELECTION_RULE)

    return source, package, camera
