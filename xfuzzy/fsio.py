"""Files and folders written so that a crash never leaves half of one, and the checks every writer shares.

- :func:`write_bytes_atomic` (and the JSON, text, safetensors and ``.npz`` forms on top of it): the
  data goes to a temporary sibling, which is fsynced, renamed over the target, and the folder is
  fsynced too so that the rename itself survives a power cut (docs/method.md, "Reliability").
- :func:`atomic_folder`: a whole folder (a bundle, a report) is written into a temporary sibling and
  swapped into place; a previous folder there is moved aside first and put back if the swap fails.
- :func:`refuse_foreign_folder`: the "this folder is not ours: refuse without --force" guard.
- :func:`camera_from_dict`: the one validator of camera settings read from a file.

>>> import tempfile
>>> with tempfile.TemporaryDirectory() as tmp:
...     write_json_atomic(Path(tmp) / "a.json", {"x": 1})
...     with atomic_folder(Path(tmp) / "out") as folder:
...         write_text_atomic(folder / "index.html", "<p>hi</p>")
...     sorted(p.name for p in Path(tmp).iterdir()), (Path(tmp) / "out" / "index.html").read_text()
(['a.json', 'out'], '<p>hi</p>')
"""

from __future__ import annotations

import dataclasses
import io
import json
import os
import shutil
import uuid
from collections.abc import Callable, Iterator, Mapping
from contextlib import contextmanager
from pathlib import Path
from typing import Any

import numpy as np
import safetensors.numpy

from sim2d.config import CameraConfig, CameraError


class FieldError(ValueError):
    """A file whose content is wrong; the message names the file and the field."""

    def __init__(self, file: Path | str, field: str | None, problem: str) -> None:
        self.file = str(file)
        self.field = field
        self.problem = problem
        where = f"{self.file}: field '{field}'" if field else self.file
        super().__init__(f"{where}: {problem}")


class ForeignFolderError(ValueError):
    """A folder that something else owns: writing into it needs ``force`` (``--force``)."""

    def __init__(self, label: str, problem: str) -> None:
        self.label = label
        self.problem = problem
        super().__init__(f"{label}: {problem}")


# ----------------------------------------------------------------------------------------------
# Atomic files
# ----------------------------------------------------------------------------------------------


def fsync_directory(folder: Path | str) -> None:
    """Make the renames inside ``folder`` durable (POSIX; a no-op where folders cannot be opened)."""
    if not hasattr(os, "O_DIRECTORY"):
        return
    fd = os.open(folder, os.O_RDONLY | os.O_DIRECTORY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


def write_bytes_atomic(path: Path | str, data: bytes) -> None:
    """Write ``data`` to a temporary sibling, fsync it, rename it over ``path``, fsync the folder."""
    path = Path(path)
    tmp = path.with_name(f".{path.name}.tmp-{uuid.uuid4().hex}")
    try:
        with open(tmp, "wb") as f:
            f.write(data)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    finally:
        tmp.unlink(missing_ok=True)
    fsync_directory(path.parent)


def write_json_atomic(path: Path | str, data: Any) -> None:
    """Write JSON (indented, UTF-8, no NaN or inf allowed) atomically."""
    text = json.dumps(data, indent=2, allow_nan=False, ensure_ascii=False) + "\n"
    write_bytes_atomic(path, text.encode("utf-8"))


def write_text_atomic(path: Path | str, text: str) -> None:
    """Write UTF-8 text atomically."""
    write_bytes_atomic(path, text.encode("utf-8"))


def save_tensors_atomic(
    path: Path | str, tensors: Mapping[str, np.ndarray], metadata: Mapping[str, str] | None = None
) -> None:
    """Write numpy arrays as a safetensors file atomically (data only: no pickle)."""
    arrays = {k: np.ascontiguousarray(v) for k, v in tensors.items()}
    data = safetensors.numpy.save(arrays, dict(metadata) if metadata else None)
    write_bytes_atomic(path, _sorted_metadata(data))


def _sorted_metadata(data: bytes) -> bytes:
    """The same safetensors file with its ``__metadata__`` keys sorted: safetensors writes them in hash
    order, which differs from run to run, so the same tensors would not give the same bytes."""
    n = int.from_bytes(data[:8], "little")
    header = json.loads(data[8 : 8 + n])
    if "__metadata__" not in header:
        return data
    header["__metadata__"] = dict(sorted(header["__metadata__"].items()))
    text = json.dumps(header, separators=(",", ":"), ensure_ascii=False).encode("utf-8")
    if len(text) > n:  # never: the same content in another order has the same length
        return data
    return data[:8] + text + b" " * (n - len(text)) + data[8 + n :]


def write_npz_atomic(path: Path | str, arrays: Mapping[str, np.ndarray]) -> None:
    """Write arrays as an uncompressed ``.npz`` atomically, creating the folder if needed."""
    target = Path(path)
    target.parent.mkdir(parents=True, exist_ok=True)
    buffer = io.BytesIO()
    np.savez(buffer, **arrays)  # type: ignore[arg-type]
    write_bytes_atomic(target, buffer.getvalue())


# ----------------------------------------------------------------------------------------------
# Atomic folders and the folder guard
# ----------------------------------------------------------------------------------------------


def swap_folder(new: Path, target: Path) -> None:
    """Rename the folder ``new`` to ``target``; a folder already there is moved aside, then deleted
    (and put back if the rename fails)."""
    old = target.with_name(f".{target.name}.old-{uuid.uuid4().hex}")
    if target.exists():
        os.replace(target, old)
    try:
        os.replace(new, target)
    except OSError:
        if old.exists():
            os.replace(old, target)  # put the previous folder back
        raise
    fsync_directory(target.parent)
    shutil.rmtree(old, ignore_errors=True)


@contextmanager
def atomic_folder(target: Path | str) -> Iterator[Path]:
    """Yield an empty temporary sibling of ``target``; on a normal exit it replaces ``target`` as a whole.

    On an exception the temporary folder is deleted and ``target`` is left as it was.
    """
    target = Path(target)
    target.parent.mkdir(parents=True, exist_ok=True)
    tmp = target.with_name(f".{target.name}.tmp-{uuid.uuid4().hex}")
    tmp.mkdir()
    try:
        yield tmp
        swap_folder(tmp, target)
    finally:
        shutil.rmtree(tmp, ignore_errors=True)


def refuse_foreign_folder(
    folder: Path | str,
    *,
    ours: Callable[[Path], bool],
    force: bool,
    not_ours: str,
    label: str | None = None,
) -> None:
    """Raise :class:`ForeignFolderError` unless ``folder`` may be written: it is missing, an empty folder,
    one of ours (``ours(folder)``), or ``force`` is set. A path that is not a folder is always refused.

    Args:
        folder: the folder about to be written.
        ours: whether a non-empty folder is one this writer made (a marker file, a model.json ...).
        force: the user's ``--force`` / ``force=True``.
        not_ours: the problem shown for a foreign folder, e.g. "a non-empty folder that is not a
            report; pass --force to replace it".
        label: how the message names the folder (default the path).

    >>> refuse_foreign_folder("/nonexistent-xfuzzy", ours=lambda p: False, force=False, not_ours="-")
    """
    path = Path(folder)
    where = str(path) if label is None else label
    if path.exists() and not path.is_dir():
        raise ForeignFolderError(where, "exists and is not a folder")
    if path.exists() and any(path.iterdir()) and not ours(path) and not force:
        raise ForeignFolderError(where, not_ours)


# ----------------------------------------------------------------------------------------------
# Camera settings read from a file
# ----------------------------------------------------------------------------------------------


#: Camera fields a file may leave out (added after files were first written), with the value they had then.
OPTIONAL_CAMERA_FIELDS = {"vertical_zoom": 1.0}


def camera_from_dict(
    values: Mapping[str, Any],
    file: Path | str,
    prefix: str,
    *,
    error: type[FieldError] = FieldError,
    extra: frozenset[str] = frozenset({"recorded"}),
) -> CameraConfig:
    """Validate camera settings read from ``file`` (at the field ``prefix``) and return them.

    Every field of :class:`sim2d.CameraConfig` but those of :data:`OPTIONAL_CAMERA_FIELDS` must be
    there and keys other than the fields and ``extra`` are refused; then CameraConfig's own checks
    run (the one place a camera's limits live: numbers, sizes, supersample, zoom, field of view).
    Errors are ``error(file, field, problem)``.

    >>> camera_from_dict(dataclasses.asdict(CameraConfig()), "model.json", "input.camera") == CameraConfig()
    True
    >>> camera_from_dict({**dataclasses.asdict(CameraConfig()), "fov_deg": "wide"}, "model.json", "c")
    Traceback (most recent call last):
    ...
    xfuzzy.fsio.FieldError: model.json: field 'c.fov_deg': expected a finite number, got 'wide'
    """
    names = [f.name for f in dataclasses.fields(CameraConfig)]
    values = {**OPTIONAL_CAMERA_FIELDS, **values}  # files written before these fields existed
    unknown = set(values) - set(names) - set(extra)
    if unknown:
        raise error(file, prefix, f"unknown fields {sorted(unknown)}")
    missing = [n for n in names if n not in values]
    if missing:
        raise error(file, prefix, f"expected the fields {sorted(names)}; missing {missing}")
    try:  # the camera checks its own settings (sim2d.config.CameraError names the field)
        return CameraConfig(**{n: values[n] for n in names})
    except CameraError as exc:
        raise error(file, f"{prefix}.{exc.field}", exc.problem) from None
