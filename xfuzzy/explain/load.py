"""The one loader of a saved controller: what every command drives a bundle with.

A controller bundle is a ``tsk`` bundle (the lidar FNN) or a ``hybrid`` one (a CNN and the FNN it
feeds); a training folder that holds one in ``bundle/`` names it too. :func:`load_controller` turns
either into a :class:`LoadedController`: the rule base, the input source, the camera, the worlds it
was trained in and its label. A hybrid's CNN runs in the arithmetic its bundle records (``cnn/model.json``,
``inference.precision``; the model card names it) through :func:`xfuzzy.vision.inference.estimator_for`,
unless the caller overrides it (``xfuzzy evaluate --precision``), and the result says which arithmetic
runs and whether it is the bundle's own. ``xfuzzy evaluate``, ``explain``, ``explore``, ``simplify``,
``collect --controller`` and the tutorials load through it, so one bundle drives the same way, to the
bit, in each of them.

Nothing here imports torch until a hybrid is loaded, and a bad path gets one
:class:`xfuzzy.bundle.BundleError` line that names it.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

from xfuzzy.bundle import BundleError, load_bundle, read_model_json

if TYPE_CHECKING:
    from sim2d import CameraConfig, SimConfig
    from xfuzzy.control.hybrid import HybridController
    from xfuzzy.control.rollout import InputSource
    from xfuzzy.fuzzy.tsk import TSK

#: Suffixes of files that may be pickles (or torch.save zips): refused by name as well as by their bytes.
PICKLE_SUFFIXES = frozenset({".pt", ".pth", ".pkl", ".pickle", ".ckpt", ".bin", ".joblib"})
#: The bundle kinds that are controllers.
CONTROLLER_KINDS = ("tsk", "hybrid")


def refuse_pickle(path: str | Path) -> None:
    """Refuse a pickle (or a torch.save zip) handed where a bundle or data folder is expected.

    The file is never opened as anything but bytes.

    Args:
        path: what the user named.

    Raises:
        BundleError: ``path`` is a file that looks like a pickle (by its suffix or its first bytes).
    """
    p = Path(path)
    if not p.is_file():
        return
    with p.open("rb") as f:
        head = f.read(4)
    if p.suffix.lower() in PICKLE_SUFFIXES or head[:1] == b"\x80" or head == b"PK\x03\x04":
        raise BundleError(p, None, "pickle files are never loaded (they can run code); give a bundle folder")


def bundle_folder(path: str | Path) -> Path:
    """The bundle folder ``path`` names: the folder itself, or the ``bundle/`` of a training folder.

    Args:
        path: a bundle folder (with ``model.json``) or a training folder holding ``bundle/``.

    Returns:
        The folder that holds ``model.json``.

    Raises:
        BundleError: a pickle, or neither form.
    """
    refuse_pickle(path)
    p = Path(path)
    if (p / "model.json").exists():
        return p
    if (p / "bundle" / "model.json").exists():
        return p / "bundle"
    raise BundleError(p, None, "not a bundle (no model.json) and no bundle/ inside")


def bundle_kind(path: str | Path, kinds: Sequence[str], otherwise: str, flag: str = "") -> tuple[Path, str]:
    """The folder and kind of the bundle at ``path``, refused unless its kind is one of ``kinds``.

    Args:
        path: as :func:`bundle_folder` takes it.
        kinds: the kinds the caller uses.
        otherwise: what the error says a bundle of another kind is ("is not a controller").
        flag: the command-line flag that named it, for the error ("" for a positional argument).

    Returns:
        (folder, kind).
    """
    folder = bundle_folder(path)
    kind = str(read_model_json(folder)["kind"])
    if kind not in kinds:
        where = f"{flag} {folder}" if flag else str(folder)
        raise BundleError(where, None, f"a '{kind}' bundle {otherwise} (give a {' or '.join(kinds)} bundle)")
    return folder, kind


def controller_tsk(folder: str | Path, kind: str) -> TSK:
    """The rule base of a controller bundle: the bundle itself ("tsk") or a hybrid's ``fnn/`` part.

    Args:
        folder: the bundle folder.
        kind: its kind, "tsk" or "hybrid".

    Returns:
        The TSK.
    """
    if kind == "hybrid":
        return load_bundle(folder, kind="hybrid").fnn
    return load_bundle(folder, kind="tsk")


@dataclass(frozen=True)
class LoadedController:
    """A controller bundle as every command drives it (:func:`load_controller` makes one)."""

    folder: Path  # the bundle folder (model.json)
    kind: str  # "tsk" (lidar inputs) or "hybrid" (camera -> CNN -> inputs)
    controller: TSK  # the rule base that steers (a hybrid's fnn/)
    source: InputSource  # where its inputs S1..S4 come from
    camera: CameraConfig | None  # the camera a hybrid sees through; None for a lidar controller
    trained_worlds: tuple[str, ...]  # by the bundle's metadata ("train" when it names none)
    label: str  # "lidar FNN" or "hybrid FNN (cnn-<kind>)", as files and reports call it
    hybrid: HybridController | None = None  # the whole hybrid (its CNN), None for a lidar controller
    precision: str | None = None  # the arithmetic the CNN runs in ("fp32" or "bf16"); None without a CNN
    recorded_precision: str | None = None  # the one its model.json records
    precision_overridden: bool = False  # the caller asked for another arithmetic than the recorded one
    precision_note: str | None = None  # what to tell the user where the CNN does not run in its own arithmetic
    metadata: Mapping[str, Any] = field(default_factory=dict)  # the bundle's model.json metadata

    @property
    def trained_world(self) -> str:
        """The (first) world it was trained in: the default world of ``explain`` and ``explore``."""
        return self.trained_worlds[0]

    @property
    def estimator(self) -> Any:
        """A hybrid's CNN estimator (images (N, H, W, 3) uint8 -> eq. 9 distances (N, 4)); None for lidar."""
        return getattr(self.source, "estimator", None) if self.hybrid is not None else None

    @property
    def sim(self) -> SimConfig:
        """The simulator settings it drives in: a hybrid's own camera, the default one otherwise."""
        from sim2d import CameraConfig, SimConfig

        return SimConfig(camera=self.camera or CameraConfig())

    def fresh_source(self) -> InputSource:
        """A new input source of the same arithmetic (a hybrid's: its own frame buffer, the same estimator)."""
        from xfuzzy.control.rollout import LidarInput

        return LidarInput() if self.hybrid is None else self.hybrid.source(self.estimator)


def load_controller(path: str | Path, *, precision: str | None = None) -> LoadedController:
    """Load a controller bundle (``tsk`` or ``hybrid``) the way every command drives it.

    Args:
        path: a bundle folder, or a training folder holding ``bundle/``.
        precision: the CNN's arithmetic, "fp32" or "bf16", in place of the one its bundle records
            (default None: the bundle's own). Ignored for a lidar controller.

    Returns:
        The :class:`LoadedController`; ``precision_note`` says when the CNN does not run in its
        bundle's own arithmetic (an override, or a bf16 bundle on a CPU without native bf16).

    Raises:
        BundleError: not a bundle, not a controller, a lidar TSK that was trained on CNN inputs, or a
            file of the bundle that does not read.
        ValueError: ``precision`` is neither "fp32" nor "bf16".
    """
    from xfuzzy.control.simplify import trained_worlds

    if precision not in (None, "fp32", "bf16"):
        raise ValueError(f"precision: expected 'fp32' or 'bf16', got {precision!r}")
    folder, kind = bundle_kind(path, CONTROLLER_KINDS, "is not a controller")
    found = read_model_json(folder).get("metadata")
    metadata: dict[str, Any] = found if isinstance(found, dict) else {}
    worlds = tuple(trained_worlds(metadata))
    if kind == "tsk":
        return _lidar_controller(folder, metadata, worlds)
    from xfuzzy.vision.inference import bundle_precision, estimator_for

    hybrid: HybridController = load_bundle(folder, kind="hybrid")
    used, note = bundle_precision(hybrid.cnn, precision)
    recorded = str(getattr(hybrid.cnn, "inference", "fp32"))
    source = hybrid.source(estimator_for(hybrid.cnn, precision))
    return LoadedController(
        folder=folder,
        kind=kind,
        controller=hybrid.fnn,
        source=source,
        camera=hybrid.camera,
        trained_worlds=worlds,
        label=f"hybrid FNN ({source.name})",
        hybrid=hybrid,
        precision=used,
        recorded_precision=recorded,
        precision_overridden=precision is not None and precision != recorded,
        precision_note=note,
        metadata=metadata,
    )


def _lidar_controller(folder: Path, metadata: dict[str, Any], worlds: tuple[str, ...]) -> LoadedController:
    """A ``tsk`` bundle that reads the lidar (one whose metadata says it read a CNN is refused)."""
    from xfuzzy.control.rollout import LidarInput

    inputs = metadata.get("inputs", "lidar")
    if inputs != "lidar":
        raise BundleError(folder, None, f"a TSK trained on '{inputs}' inputs needs its hybrid bundle")
    tsk = load_bundle(folder, kind="tsk")
    return LoadedController(folder, "tsk", tsk, LidarInput(), None, worlds, "lidar FNN", metadata=metadata)
