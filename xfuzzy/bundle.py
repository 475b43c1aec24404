"""Saved model bundles: a folder with ``model.json`` + ``weights.safetensors`` (+ kind-specific files).

A bundle of kind ``"tsk"`` (one fuzzy controller) holds:

- ``model.json``: ``schema_version``, ``kind``, ``config`` (every field of the TSK: rule and input
  counts, names, ``membership`` = ``"gaussian"`` with its formula, the ``shoulders`` flag, the
  label scale), ``inputs``/``output`` (name, meaning, unit), ``labels`` (the Table II rule table as
  plain data), ``weights`` (the tensor manifest: file, names, dtypes, shapes) and ``files``;
- ``weights.safetensors``: ``centres`` (R, n), ``widths`` (R, n), ``consequents`` (R,) (first order,
  ``config.order`` 1: (R, n + 1), the constant then one slope per input), float64;
- ``rules.fll`` (FuzzyLite language, loadable by pyfuzzylite) and ``rules.fis`` (MATLAB).

The weights file is the source of truth; loading checks that ``rules.fll`` says the same.
Loading reads JSON and safetensors only: it never executes code from the bundle or unpickles.
Every validation failure raises :class:`BundleError` naming the file and the field.

Writing is atomic at the folder level: the files go to a temporary sibling folder which is then
renamed into place (an existing bundle is moved aside first, then deleted), so a failure never
leaves a half-written bundle. A non-empty folder that is not a bundle is only replaced with
``force=True``.

The built-in kinds ("tsk", "cnn" in :mod:`xfuzzy.vision.io`, "hybrid" in :mod:`xfuzzy.control.hybrid`)
are known here by name: each one's :class:`BundleKind` is imported the first time a bundle of that kind
is read or written, so loading works in a fresh interpreter whatever was imported before, and a tsk
bundle never imports torch. Other kinds plug in with :func:`register_kind`: a name, the model type, and
a ``write``/``read`` pair; the generic helpers :func:`load_tensors`, :func:`read_model_json` and the atomic
writers of :mod:`xfuzzy.fsio` (re-exported here) serve them too.

>>> import tempfile
>>> tsk = TSK(centres=[[0.6, 2.1]], widths=[[1.2, 0.5]], consequents=[-0.3])
>>> with tempfile.TemporaryDirectory() as tmp:
...     folder = save_bundle(tsk, Path(tmp) / "fnn")
...     sorted(p.name for p in folder.iterdir()), load_bundle(folder) == tsk
(['model.json', 'rules.fis', 'rules.fll', 'weights.safetensors'], True)
"""

from __future__ import annotations

import importlib
import json
import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Final

import numpy as np
import safetensors
import safetensors.numpy

import xfuzzy
from xfuzzy.fsio import FieldError, ForeignFolderError, atomic_folder, refuse_foreign_folder

# the atomic writers live in xfuzzy.fsio; kinds written elsewhere import them from here too
from xfuzzy.fsio import save_tensors_atomic as save_tensors_atomic
from xfuzzy.fsio import write_json_atomic as write_json_atomic
from xfuzzy.fsio import write_text_atomic as write_text_atomic
from xfuzzy.fuzzy.export import to_fis, to_fll
from xfuzzy.fuzzy.fll_read import from_fll
from xfuzzy.fuzzy.labels import LabelScale, default_scale, rule_table
from xfuzzy.fuzzy.tsk import TSK

#: The model.json layout this code writes and the versions it can read.
SCHEMA_VERSION: Final = 1
SUPPORTED_SCHEMA_VERSIONS: Final = (1,)
MODEL_JSON: Final = "model.json"
WEIGHTS: Final = "weights.safetensors"
RULES_FLL: Final = "rules.fll"
RULES_FIS: Final = "rules.fis"

#: Default meaning and unit of the TSK's named inputs and output.
MEANINGS: Final[Mapping[str, tuple[str, str]]] = {
    "S1": (
        "left lidar sector S1 (side-most): nearest return; out of range reads the sentinel, which the rules "
        "read as the top of config.input_range where there is one",
        "m",
    ),
    "S2": ("left lidar sector S2: nearest return; out of range as S1", "m"),
    "S3": ("left lidar sector S3: nearest return; out of range as S1", "m"),
    "S4": ("left lidar sector S4 (front-most of the left ones): nearest return; out of range as S1", "m"),
    "steer": ("steering command: yaw rate, positive turns left", "rad/s"),
}


class BundleError(FieldError):
    """A bundle that cannot be read or written; the message names the file and the field."""


def load_tensors(path: Path | str) -> dict[str, np.ndarray]:
    """Read every tensor of a safetensors file; errors become :class:`BundleError`."""
    path = Path(path)
    if not path.is_file():
        raise BundleError(path, None, "file missing")
    try:
        return {k: np.array(v) for k, v in safetensors.numpy.load(path.read_bytes()).items()}
    except (safetensors.SafetensorError, ValueError, OSError) as exc:
        raise BundleError(path, None, f"not a readable safetensors file ({exc})") from exc


def read_model_json(folder: Path | str) -> dict[str, Any]:
    """Read a bundle's model.json and check its header (schema_version, kind); return the dict."""
    path = Path(folder) / MODEL_JSON
    if not path.is_file():
        raise BundleError(path, None, "file missing (not a bundle folder)")
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
    except (json.JSONDecodeError, UnicodeDecodeError) as exc:
        raise BundleError(path, None, f"not valid JSON ({exc})") from exc
    if not isinstance(data, dict):
        raise BundleError(path, None, "expected a JSON object at the top level")
    _reject_non_finite(data, path, "")
    version = _get(data, "schema_version", int, path)
    if version not in SUPPORTED_SCHEMA_VERSIONS:
        raise BundleError(
            path, "schema_version", f"unknown version {version}; this code reads {SUPPORTED_SCHEMA_VERSIONS}"
        )
    kind = _get(data, "kind", str, path)
    if kind not in _KINDS and kind not in _BUILTIN_KINDS:
        raise BundleError(path, "kind", f"unknown kind {kind!r}; known kinds: {list(bundle_kinds())}")
    return data


def _reject_non_finite(value: Any, path: Path, where: str) -> None:
    """Raise on NaN or inf anywhere in parsed JSON (Python's json reads NaN/Infinity tokens)."""
    if isinstance(value, float) and not math.isfinite(value):
        raise BundleError(path, where or None, f"{value} is not allowed (numbers must be finite)")
    if isinstance(value, dict):
        for k, v in value.items():
            _reject_non_finite(v, path, f"{where}.{k}" if where else str(k))
    elif isinstance(value, list):
        for i, v in enumerate(value):
            _reject_non_finite(v, path, f"{where}[{i}]")


_TYPE_NAMES = {
    int: "an integer",
    str: "a string",
    bool: "a bool (true/false)",
    dict: "an object",
    list: "a list",
}


def _get(obj: Mapping[str, Any], key: str, kind: type, path: Path, prefix: str = "") -> Any:
    """Return obj[key] checked to be of JSON type ``kind``; BundleError naming ``prefix.key`` otherwise."""
    name = f"{prefix}.{key}" if prefix else key
    if key not in obj:
        raise BundleError(path, name, "missing")
    value = obj[key]
    ok = isinstance(value, kind) and not (kind is int and isinstance(value, bool))
    if not ok:
        raise BundleError(path, name, f"expected {_TYPE_NAMES.get(kind, kind.__name__)}, got {type(value).__name__}")
    return value


# ----------------------------------------------------------------------------------------------
# The registry of kinds
# ----------------------------------------------------------------------------------------------


def load_checked_tensors(
    folder: Path, data: Mapping[str, Any], expected: Mapping[str, list[int]], dtype: str
) -> dict[str, np.ndarray]:
    """Check model.json's weight manifest against ``expected`` shapes, then load weights.safetensors and
    check every tensor's name, dtype, shape and finiteness; errors name the file and the field."""
    path = folder / MODEL_JSON
    manifest = _get(_get(data, "weights", dict, path), "tensors", dict, path, "weights")
    if set(manifest) != set(expected):
        raise BundleError(path, "weights.tensors", f"expected the tensors {sorted(expected)}, got {sorted(manifest)}")
    for key, shape in expected.items():
        entry = _get(manifest, key, dict, path, "weights.tensors")
        if _get(entry, "shape", list, path, f"weights.tensors.{key}") != shape:
            raise BundleError(
                path, f"weights.tensors.{key}.shape", f"expected {shape} from config, got {entry['shape']}"
            )
        if _get(entry, "dtype", str, path, f"weights.tensors.{key}") != dtype:
            raise BundleError(path, f"weights.tensors.{key}.dtype", f"expected {dtype!r}, got {entry['dtype']!r}")
    weights_path = folder / WEIGHTS
    tensors = load_tensors(weights_path)
    if set(tensors) != set(expected):
        raise BundleError(weights_path, None, f"expected tensors {sorted(expected)}, got {sorted(tensors)}")
    for key, shape in expected.items():
        t = tensors[key]
        if t.dtype != np.dtype(dtype) or list(t.shape) != shape:
            raise BundleError(weights_path, key, f"expected {dtype} of shape {shape}, got {t.dtype} {list(t.shape)}")
        if not np.isfinite(t).all():
            raise BundleError(weights_path, key, "contains NaN or inf")
    return tensors


@dataclass(frozen=True)
class BundleKind:
    """How one kind of model is saved and loaded.

    ``write(model, folder, **options)`` writes the kind's files into a (temporary) folder and returns
    the kind-specific fields of model.json; ``read(folder, model_json)`` validates and returns the
    model. The generic code adds ``schema_version`` and ``kind`` and writes model.json last.
    """

    name: str
    model_type: type
    write: Callable[..., dict[str, Any]]
    read: Callable[[Path, Mapping[str, Any]], Any]


#: The built-in kinds: name -> ("module:Class" of the model, "module:attribute" of its BundleKind).
#: Nothing is imported until a bundle of the kind is read or written (see :func:`_kind`).
_BUILTIN_KINDS: Final[Mapping[str, tuple[str, str]]] = {
    "tsk": ("xfuzzy.fuzzy.tsk:TSK", "xfuzzy.bundle:TSK_KIND"),
    "cnn": ("xfuzzy.vision.models:DistanceCNN", "xfuzzy.vision.io:CNN_KIND"),
    "hybrid": ("xfuzzy.control.hybrid:HybridController", "xfuzzy.control.hybrid:HYBRID_KIND"),
}

#: Kinds resolved so far, and those added with :func:`register_kind`.
_KINDS: dict[str, BundleKind] = {}


def register_kind(kind: BundleKind) -> None:
    """Make a (third-party) kind of bundle known to :func:`save_bundle` and :func:`load_bundle`."""
    if kind.name in _BUILTIN_KINDS:
        raise ValueError(f"bundle kind {kind.name!r} is built in ({_BUILTIN_KINDS[kind.name][1]})")
    if kind.name in _KINDS and _KINDS[kind.name] != kind:
        raise ValueError(f"bundle kind {kind.name!r} is already registered")
    _KINDS[kind.name] = kind


def bundle_kinds() -> tuple[str, ...]:
    """Return the names of the known kinds (built in and registered)."""
    return tuple(sorted({*_BUILTIN_KINDS, *_KINDS}))


def _kind(name: str) -> BundleKind:
    """The :class:`BundleKind` called ``name``, importing a built-in kind's module on first use."""
    if name in _KINDS:
        return _KINDS[name]
    module_name, _, attribute = _BUILTIN_KINDS[name][1].partition(":")
    kind = getattr(importlib.import_module(module_name), attribute)
    if not isinstance(kind, BundleKind) or kind.name != name:
        raise TypeError(f"{_BUILTIN_KINDS[name][1]} is not the BundleKind {name!r}")
    _KINDS[name] = kind
    return kind


def _kind_of(model: Any) -> BundleKind | None:
    """The kind that saves ``model``: a built-in one by its class's name (no import), else a registered one."""
    built_in = {model_type: name for name, (model_type, _) in _BUILTIN_KINDS.items()}
    for cls in type(model).__mro__:
        name = built_in.get(f"{cls.__module__}:{cls.__qualname__}")
        if name is not None:
            return _kind(name)
    return next((k for k in _KINDS.values() if isinstance(model, k.model_type)), None)


def is_bundle(folder: Path | str) -> bool:
    """Whether ``folder`` holds a model.json with a schema_version and a kind (not fully validated)."""
    path = Path(folder) / MODEL_JSON
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return False
    return isinstance(data, dict) and "schema_version" in data and "kind" in data


def save_bundle(model: Any, folder: Path | str, *, force: bool = False, **options: Any) -> Path:
    """Save a model as a bundle folder, atomically; return the folder.

    Args:
        model: a model of a registered kind (a single :class:`TSK` for kind "tsk").
        folder: the bundle folder; an existing bundle there is replaced.
        force: replace ``folder`` even if it is a non-empty folder that is not a bundle.
        options: passed to the kind's writer (for "tsk": ``meanings``, ``label_scale``,
            ``input_range``, ``metadata``).
    """
    given = Path(folder)
    folder = given.resolve()
    kind = _kind_of(model)
    if kind is None:
        raise TypeError(f"no bundle kind saves a {type(model).__name__}; known kinds: {bundle_kinds()}")
    try:
        refuse_foreign_folder(
            folder,
            ours=is_bundle,
            force=force,
            not_ours="is a non-empty folder that is not a bundle; pass force=True to replace it",
        )
    except ForeignFolderError as exc:
        raise BundleError(folder, None, exc.problem) from None
    with atomic_folder(folder) as tmp:
        fields = kind.write(model, tmp, **options)
        write_json_atomic(tmp / MODEL_JSON, {"schema_version": SCHEMA_VERSION, "kind": kind.name, **fields})
        kind.read(tmp, read_model_json(tmp))  # never publish a bundle that does not load back
    return given


def load_bundle(folder: Path | str, *, kind: str | None = None) -> Any:
    """Load and validate a bundle; ``kind`` (optional) is the kind the caller expects."""
    folder = Path(folder)
    data = read_model_json(folder)
    if kind is not None and data["kind"] != kind:
        raise BundleError(folder / MODEL_JSON, "kind", f"expected {kind!r}, got {data['kind']!r}")
    return _kind(data["kind"]).read(folder, data)


# ----------------------------------------------------------------------------------------------
# Kind "tsk"
# ----------------------------------------------------------------------------------------------

MEMBERSHIP: Final = "gaussian"
MEMBERSHIP_FORMULA: Final = "mu = exp(-((d - m) / s)^2)"
_TSK_TENSORS: Final = ("centres", "widths", "consequents")


def _variable(name: str, meanings: Mapping[str, tuple[str, str]]) -> dict[str, str]:
    meaning, unit = meanings.get(name, ("", ""))
    return {"name": name, "meaning": meaning, "unit": unit}


def _write_tsk(
    tsk: TSK,
    folder: Path,
    *,
    meanings: Mapping[str, tuple[str, str]] | None = None,
    label_scale: LabelScale | None = None,
    input_range: tuple[float, float] | None = None,
    metadata: Mapping[str, Any] | None = None,
) -> dict[str, Any]:
    """Write weights.safetensors, rules.fll and rules.fis; return model.json's fields for a TSK."""
    if tsk.is_swarm:
        raise ValueError("a bundle holds one controller; use tsk.controller(p) for a swarm member")
    all_meanings = {**MEANINGS, **(meanings or {})}
    scale = label_scale if label_scale is not None else default_scale(tsk)
    tensors = {"centres": tsk.centres, "widths": tsk.widths, "consequents": tsk.consequents}
    save_tensors_atomic(folder / WEIGHTS, tensors, {"kind": "tsk", "schema_version": str(SCHEMA_VERSION)})
    if tsk.input_range is not None:
        input_range = None  # the controller's own universe is what the files carry (lock-range)
    write_text_atomic(folder / RULES_FLL, to_fll(tsk, input_range=input_range))
    write_text_atomic(folder / RULES_FIS, to_fis(tsk, input_range=input_range))
    return {
        "created_by": f"xfuzzy {xfuzzy.__version__}",
        "config": {
            "n_rules": tsk.n_rules,
            "n_inputs": tsk.n_inputs,
            "input_names": list(tsk.input_names),
            "output_name": tsk.output_name,
            "membership": MEMBERSHIP,
            "membership_formula": MEMBERSHIP_FORMULA,
            "shoulders": tsk.shoulders,
            # 0: each rule's command a constant (the paper's); 1: a_i0 + sum_j a_ij S_j (consequents (R, n + 1))
            "order": tsk.order,
            # the universe every input is clamped into before the rules read it (null: unclamped)
            "input_range": None if tsk.input_range is None else list(tsk.input_range),
            "label_scale": scale.to_dict(),
        },
        "inputs": [_variable(name, all_meanings) for name in tsk.input_names],
        "output": _variable(tsk.output_name, all_meanings),
        "labels": rule_table(tsk, scale).to_dict(),
        "weights": {
            "file": WEIGHTS,
            "tensors": {k: {"dtype": "float64", "shape": list(v.shape)} for k, v in tensors.items()},
        },
        "files": {"weights": WEIGHTS, "rules_fll": RULES_FLL, "rules_fis": RULES_FIS},
        "metadata": dict(metadata or {}),
    }


def _read_tsk(folder: Path, data: Mapping[str, Any]) -> TSK:
    """Validate a "tsk" bundle and return its controller."""
    path = folder / MODEL_JSON
    config = _get(data, "config", dict, path)
    n_rules = _get(config, "n_rules", int, path, "config")
    n_inputs = _get(config, "n_inputs", int, path, "config")
    for key, value in (("n_rules", n_rules), ("n_inputs", n_inputs)):
        if value < 1:
            raise BundleError(path, f"config.{key}", f"must be at least 1, got {value}")
    names = _get(config, "input_names", list, path, "config")
    if len(names) != n_inputs or not all(isinstance(n, str) for n in names):
        raise BundleError(path, "config.input_names", f"expected {n_inputs} strings (config.n_inputs), got {names!r}")
    output_name = _get(config, "output_name", str, path, "config")
    membership = _get(config, "membership", str, path, "config")
    if membership != MEMBERSHIP:
        raise BundleError(path, "config.membership", f"expected {MEMBERSHIP!r}, got {membership!r}")
    shoulders = _get(config, "shoulders", bool, path, "config")
    universe = _input_range(config.get("input_range"), path)
    scale = _get(config, "label_scale", dict, path, "config")
    for key in ("short_from", "medium_from", "high_from"):
        if not isinstance(scale.get(key), (int, float)) or isinstance(scale.get(key), bool):
            raise BundleError(path, f"config.label_scale.{key}", "expected a number")
    _get(data, "inputs", list, path)
    _get(data, "output", dict, path)
    labels = _get(data, "labels", dict, path)
    if len(_get(labels, "rows", list, path, "labels")) != n_rules:
        raise BundleError(path, "labels.rows", f"expected {n_rules} rows (config.n_rules)")

    order = config.get("order", 0)  # bundles before first-order rules carry no order: the paper's
    if order not in (0, 1) or isinstance(order, bool):
        raise BundleError(path, "config.order", f"expected 0 (constant consequents) or 1 (first order), got {order!r}")
    consequents = [n_rules] if order == 0 else [n_rules, n_inputs + 1]
    expected = {"centres": [n_rules, n_inputs], "widths": [n_rules, n_inputs], "consequents": consequents}
    tensors = load_checked_tensors(folder, data, expected, "float64")
    weights_path = folder / WEIGHTS
    if not (tensors["widths"] > 0).all():
        raise BundleError(weights_path, "widths", "widths must be strictly positive")
    try:
        tsk = TSK(
            tensors["centres"],
            tensors["widths"],
            tensors["consequents"],
            tuple(names),
            output_name,
            shoulders,
            universe,
        )
    except ValueError as exc:
        raise BundleError(path, "config", str(exc)) from exc

    _check_rules_text(folder, tsk)
    return tsk


def _input_range(universe: Any, path: Path) -> tuple[float, float] | None:
    """``config.input_range`` of a "tsk" bundle checked: ``None``, or ``(lo, hi)`` with lo < hi."""
    if universe is None:
        return None
    ok = (
        isinstance(universe, list)
        and len(universe) == 2
        and all(isinstance(v, int | float) and not isinstance(v, bool) for v in universe)
        and universe[0] < universe[1]
    )
    if not ok:
        raise BundleError(path, "config.input_range", f"expected null or [lo, hi] with lo < hi, got {universe!r:.60}")
    return (float(universe[0]), float(universe[1]))


def _check_rules_text(folder: Path, tsk: TSK) -> None:
    """The bundle's ``rules.fll`` must read back as the controller of its weights."""
    fll_path = folder / RULES_FLL
    if not fll_path.is_file():
        raise BundleError(fll_path, None, "file missing")
    try:
        from_text = from_fll(fll_path.read_text(encoding="utf-8"))
    except ValueError as exc:
        raise BundleError(fll_path, None, str(exc)) from exc
    if from_text != tsk:
        raise BundleError(fll_path, None, f"does not describe the controller in {WEIGHTS} (edited by hand?)")


#: The "tsk" kind (the registry above names it "xfuzzy.bundle:TSK_KIND").
TSK_KIND: Final = BundleKind("tsk", TSK, _write_tsk, _read_tsk)
