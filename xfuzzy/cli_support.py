"""What the ``xfuzzy`` commands share: the user error, output-folder guards, argument types, and
loading bundles named on the command line (with the one-line errors the CLI promises)."""

from __future__ import annotations

import argparse
import dataclasses
import sys
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

from sim2d import World, load_world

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

    tsk, source, label, camera = load_controller(path)
    h = hashlib.sha256()
    folder = bundle_folder(path)
    for f in sorted(p for p in folder.rglob("*") if p.is_file()):
        h.update(str(f.relative_to(folder)).encode())
        h.update(f.read_bytes())
    return ControllerDriver(tsk, source, f"{label} ({folder})", identity=h.hexdigest(), camera=camera)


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


def bundle_folder(path: str | Path) -> Path:
    """A bundle folder, or a training folder that holds one in ``bundle/``."""
    refuse_pickle(path)
    p = Path(path)
    if (p / "model.json").exists():
        return p
    if (p / "bundle" / "model.json").exists():
        return p / "bundle"
    raise UsageError(f"{p}: not a bundle (no model.json) and no bundle/ inside")


def bundle_kind(path: str | Path, kinds: Sequence[str], otherwise: str, flag: str = "") -> tuple[Path, str]:
    """(folder, kind) of the bundle at ``path``; a UsageError unless its kind is one of ``kinds``."""
    from xfuzzy.bundle import read_model_json

    folder = bundle_folder(path)
    kind = str(read_model_json(folder)["kind"])
    if kind not in kinds:
        where = f"{flag} {folder}" if flag else str(folder)
        raise UsageError(f"{where}: a '{kind}' bundle {otherwise} (give a {' or '.join(kinds)} bundle)")
    return folder, kind


def controller_tsk(folder: Path, kind: str) -> Any:
    """The TSK of a controller bundle of kind "tsk" or "hybrid" (its fnn/ part)."""
    from xfuzzy.bundle import load_bundle

    if kind == "hybrid":
        return load_bundle(folder, kind="hybrid").fnn
    return load_bundle(folder, kind="tsk")


def load_controller(path: str | Path, precision: str | None = None) -> tuple[Any, Any, str, Any]:
    """(controller, input source, label, camera) of a saved controller bundle; a hybrid's CNN runs in
    its bundle's own arithmetic unless ``precision`` overrides it (the note is printed)."""
    from sim2d import CameraConfig
    from xfuzzy.bundle import load_bundle, read_model_json
    from xfuzzy.control.rollout import LidarInput

    folder, kind = bundle_kind(path, ("tsk", "hybrid"), "is not a controller")
    if kind == "tsk":
        tsk = load_bundle(folder, kind="tsk")
        metadata = read_model_json(folder).get("metadata")
        inputs = metadata.get("inputs", "lidar") if isinstance(metadata, dict) else "lidar"
        if inputs != "lidar":
            raise UsageError(f"{folder}: a TSK trained on '{inputs}' inputs needs its hybrid bundle")
        return tsk, LidarInput(), "lidar FNN", CameraConfig()
    from xfuzzy.vision.inference import bundle_precision, estimator_for

    hybrid = load_bundle(folder, kind="hybrid")
    note = bundle_precision(hybrid.cnn, precision)[1]
    if note:
        print(f"note: {note}")
    source = hybrid.source(estimator_for(hybrid.cnn, precision))
    return hybrid.fnn, source, f"hybrid FNN ({source.name})", hybrid.camera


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


PICKLE_SUFFIXES = {".pt", ".pth", ".pkl", ".pickle", ".ckpt", ".bin", ".joblib"}


def refuse_pickle(path: str | Path) -> None:
    """Refuse a pickle (or torch.save zip) handed where a bundle or data folder is expected; it is never opened
    as anything but bytes."""
    p = Path(path)
    if not p.is_file():
        return
    with p.open("rb") as f:
        head = f.read(4)
    if p.suffix.lower() in PICKLE_SUFFIXES or head[:1] == b"\x80" or head == b"PK\x03\x04":
        raise UsageError(f"{p}: pickle files are never loaded (they can run code); give a bundle folder")
