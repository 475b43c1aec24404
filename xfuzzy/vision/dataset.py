"""The CNN's data set: camera images with the lidar's S1..S4 and in-range labels, recorded while driving.

:func:`collect_dataset` drives batches of robots through one world or several (part ``i`` in world
``i mod W``) with a mix of policies that covers what the hybrid controller will see, one policy per
episode drawn with :class:`CollectSettings`' shares (``follow``, ``restart``, ``drift`` and, with
given controllers, ``controller``: see :mod:`xfuzzy.vision.driving`), each episode in the world
file's own look or, for a share of them, in a look drawn from documented ranges
(:mod:`sim2d.appearance`).

Robots are simulated with the lidar's "lost the wall" failure switched off (drifting runs go on);
collisions still end an episode (the failing frame is kept). One frame is kept every
``record_every`` control steps.

Files in the data set folder (written atomically; ``manifest.json`` last, it marks completion):

- ``data.safetensors``: ``images`` (N, H, W, 3) uint8 camera frames; ``distances`` (N, 4) float32
  S1..S4 in metres, the sentinel (10) where out of range; ``in_range`` (N, 4) bool; ``poses`` (N, 3)
  float64 x, y (m), heading (rad); ``episode`` (N,) int64; ``step`` (N,) int32 control step in the
  episode; ``mode`` (N,) uint8 index into ``MODES``; ``split`` (N,) uint8 index into ``SPLITS``;
  ``look`` (N, 15) float32, the look of the frame (``sim2d.appearance.LOOK_FIELDS``); ``world_index``
  (N,) uint8 index into the manifest's ``worlds``; ``driver`` (N,) int16 index into the manifest's
  ``drivers`` (-1: a scripted policy). Data sets of format 1 have none of the last three.
- ``manifest.json``: counts, label balance per sector and split, world, seed, camera, settings.
- ``samples.png``: a grid of frames with their distances.

Collection runs in parts (``robots`` episodes each) saved under ``parts/`` as they finish. A part is a
pure function of the seed, its index and the settings (``numpy.random.SeedSequence(seed,
spawn_key=(0, part))``), so a killed collection resumed with ``resume=True`` ends with exactly the
data an uninterrupted one gives. The split is by episode (neighbouring frames are nearly the same),
drawn from ``SeedSequence(seed, spawn_key=(1,))``.

>>> import tempfile
>>> with tempfile.TemporaryDirectory() as tmp:
...     manifest = collect_dataset("train", 60, tmp, seed=0, settings=CollectSettings(robots=4, episode_steps=40))
...     data = load_dataset(tmp)
>>> manifest["counts"]["frames"], data.images.shape, data.distances.dtype
(60, (60, 64, 64, 3), dtype('float32'))
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import shutil
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from tqdm import tqdm

from sim2d.appearance import LOOK_FIELDS, Look
from sim2d.config import CameraConfig, FailureConfig, SimConfig
from sim2d.world import World, load_world
from xfuzzy.bundle import BundleError, load_tensors, save_tensors_atomic, write_json_atomic
from xfuzzy.fsio import FieldError, camera_from_dict
from xfuzzy.progress import Progress, notify, shows_bar
from xfuzzy.vision.dataset_format import (
    ARRAYS,
    DATA,
    EXTRA_ARRAYS,
    FORMAT,
    FORMAT_VERSION,
    MANIFEST,
    MASKS,
    PARTS,
    READABLE_VERSIONS,
    SAMPLES,
    SPLITS,
    assign_splits,
    content_sha256,
    sample_grid,
    summary,
)
from xfuzzy.vision.driving import MODES, CollectSettings, Driver, as_worlds, collect_part

__all__ = [
    "ARRAYS",
    "EXTRA_ARRAYS",
    "MODES",
    "SPLITS",
    "CollectSettings",
    "Dataset",
    "DatasetError",
    "collect_dataset",
    "load_dataset",
]

PartCallback = Callable[[int, int], None]


class DatasetError(ValueError):
    """A data set folder that cannot be read; the message names the file and the field."""


@dataclass(frozen=True)
class Dataset:
    """A loaded data set: the arrays of ``data.safetensors`` (see the module docstring) and the manifest."""

    images: np.ndarray
    distances: np.ndarray
    in_range: np.ndarray
    poses: np.ndarray
    episode: np.ndarray
    step: np.ndarray
    mode: np.ndarray
    split: np.ndarray
    manifest: dict[str, Any]
    look: np.ndarray  # (N, 15) float32 (format 1: the world's own look)
    world_index: np.ndarray  # (N,) uint8 into manifest["worlds"] (format 1: 0)
    driver: np.ndarray  # (N,) int16 into manifest["drivers"], -1 scripted (format 1: -1)

    def __len__(self) -> int:
        return len(self.images)

    def indices(self, split: str) -> np.ndarray:
        """Frame indices (K,) of the split ``"train"``, ``"val"`` or ``"test"``."""
        if split not in SPLITS:
            raise ValueError(f"split: expected one of {SPLITS}, got {split!r}")
        return np.flatnonzero(self.split == SPLITS.index(split))

    @property
    def camera(self) -> CameraConfig:
        """The camera settings the images were rendered with."""
        return CameraConfig(**self.manifest["camera"])


# ----------------------------------------------------------------------------------------------
# The data set folder
# ----------------------------------------------------------------------------------------------


def _world_sha256(world: World) -> str:
    return hashlib.sha256(json.dumps(world.to_dict(), sort_keys=True).encode()).hexdigest()


def _identity(
    worlds: tuple[World, ...], seed: int, s: CollectSettings, camera: CameraConfig, drivers: tuple[Driver, ...]
) -> dict[str, Any]:
    """What the parts depend on; a resumed collection must match it exactly."""
    return {
        "world": worlds[0].name,
        "world_sha256": _world_sha256(worlds[0]),
        "worlds": [{"name": w.name, "sha256": _world_sha256(w)} for w in worlds],
        "drivers": [{"name": d.name, "identity": d.identity} for d in drivers],
        "seed": seed,
        "settings": s.to_dict(),
        "camera": dataclasses.asdict(camera),
        "format_version": FORMAT_VERSION,
    }


# long: the signature and the docstring give each of its 12 parameters a line (33 lines); the body is 30
def collect_dataset(
    world: World | str | Sequence[World | str],
    n: int,
    out_dir: Path | str,
    seed: int = 0,
    *,
    settings: CollectSettings | None = None,
    camera: CameraConfig | None = None,
    drivers: Sequence[Driver] = (),
    resume: bool = False,
    overwrite: bool = False,
    progress: Progress[int] = False,
    on_part: PartCallback | None = None,
    keep_parts: bool = False,
) -> dict[str, Any]:
    """Drive robots, record ``n`` camera frames with S1..S4 and in-range labels; return the manifest.

    Args:
        world: a :class:`sim2d.World` or a shipped world's name ("train", "unseen_l", ...), or several
            (part ``i`` is driven in world ``i mod W``).
        n: frames in the data set (at least 30: train, val and test each need whole episodes).
        out_dir: the data set folder (created; see the module docstring for its files).
        seed: the only source of randomness; the same seed gives the same data set.
        settings: how robots are driven (default :class:`CollectSettings`).
        camera: camera settings (default ``sim2d.CameraConfig()``: 64x64, 45 degrees left, FOV 90).
        drivers: controllers that drive the ``controller`` share of the episodes
            (:class:`xfuzzy.vision.driving.ControllerDriver`), in turn.
        resume: reuse the parts a killed collection left in ``out_dir/parts`` (same settings only).
        overwrite: replace an existing data set in ``out_dir`` (otherwise that is an error).
        progress: ``True``: a tqdm bar of frames recorded; a callable: given the frames so far after each part.
        on_part: called as ``on_part(part_index, frames_so_far)`` after each part is saved.
        keep_parts: keep ``out_dir/parts`` after the data set is written (default: delete them).
    """
    if isinstance(n, bool) or not isinstance(n, int | np.integer) or n < 30:
        raise ValueError(f"n: expected an integer number of frames >= 30, got {n!r}")
    if isinstance(seed, bool) or not isinstance(seed, int | np.integer) or seed < 0:
        raise ValueError(f"seed: expected a non-negative integer, got {seed!r}")
    if resume and overwrite:
        raise ValueError("resume and overwrite: choose one")
    s = settings or CollectSettings()
    drivers = tuple(drivers)
    s.validate(len(drivers))
    cam = camera or CameraConfig()
    worlds = as_worlds(world)
    out = Path(out_dir)
    if out.exists() and not out.is_dir():
        raise ValueError(f"out_dir: {out} exists and is not a folder")
    parts_dir = out / PARTS
    identity = _identity(worlds, int(seed), s, cam, drivers)
    finished = _prepare_folder(out, identity, n, resume=resume, overwrite=overwrite)
    if finished is not None:
        return finished

    chunks = _collect_parts(worlds, n, parts_dir, int(seed), s, cam, drivers, resume, progress, on_part)
    arrays = {k: np.concatenate([c[k] for c in chunks])[:n] for k in chunks[0]}
    arrays["split"] = assign_splits(arrays["episode"], s.split, int(seed))
    save_tensors_atomic(out / DATA, arrays)
    sample_grid(arrays, out / SAMPLES, int(seed))
    manifest = _manifest(worlds, identity, s, cam, arrays)
    write_json_atomic(out / MANIFEST, manifest)
    if not keep_parts:
        shutil.rmtree(parts_dir, ignore_errors=True)
    return manifest


def _prepare_folder(
    out: Path, identity: dict[str, Any], n: int, *, resume: bool, overwrite: bool
) -> dict[str, Any] | None:
    """Make ``out`` ready for the parts (the manifest of a finished identical data set: nothing to do)."""
    parts_dir = out / PARTS
    if out.is_dir() and any(out.iterdir()):
        ours = {MANIFEST, DATA, SAMPLES, PARTS, MASKS}
        if overwrite:
            if not {p.name for p in out.iterdir()} <= ours:
                raise ValueError(f"out_dir: {out} holds files that are not a data set's; refusing to overwrite")
            shutil.rmtree(parts_dir, ignore_errors=True)
            for name in (MANIFEST, DATA, SAMPLES, MASKS):
                (out / name).unlink(missing_ok=True)
        elif not resume:
            raise ValueError(f"out_dir: {out} is not empty; pass resume=True to continue or overwrite=True to replace")
        elif (out / MANIFEST).is_file() and not parts_dir.is_dir():
            old = json.loads((out / MANIFEST).read_text(encoding="utf-8"))
            if old.get("identity") == identity and old.get("counts", {}).get("frames") == n:
                return dict(old)  # already complete
            raise ValueError(f"out_dir: {out} holds a finished data set with other settings; use overwrite=True")
    parts_dir.mkdir(parents=True, exist_ok=True)
    id_path = parts_dir / "identity.json"
    if id_path.is_file():
        if json.loads(id_path.read_text(encoding="utf-8")) != identity:
            raise ValueError(f"resume: {parts_dir} was collected with other settings, seed or world")
    else:
        write_json_atomic(id_path, identity)
    return None


def _collect_parts(
    worlds: tuple[World, ...],
    n: int,
    parts_dir: Path,
    seed: int,
    s: CollectSettings,
    cam: CameraConfig,
    drivers: tuple[Driver, ...],
    resume: bool,
    progress: Progress[int],
    on_part: PartCallback | None,
) -> list[dict[str, np.ndarray]]:
    """Drive (or, resuming, reload) parts until ``n`` frames are recorded; part ``i`` in world ``i mod W``."""
    chunks: list[dict[str, np.ndarray]] = []
    have = 0
    bar = tqdm(total=n, desc="collect", unit="frame", disable=not shows_bar(progress))
    try:
        part = 0
        while have < n:
            path = parts_dir / f"part-{part:05d}.safetensors"
            chunk = load_tensors(path) if (resume and path.is_file()) else None
            if chunk is None:
                chunk = collect_part(worlds[part % len(worlds)], part, seed, s, cam, drivers)
                chunk["world_index"] = np.full(len(chunk["images"]), part % len(worlds), dtype=np.uint8)
                save_tensors_atomic(path, chunk)
            chunks.append(chunk)
            got = min(len(chunk["images"]), n - have)
            have += got
            bar.update(got)
            notify(progress, have)
            if on_part is not None:
                on_part(part, have)
            part += 1
            if part > 100 * (n // s.robots + 10):
                raise ValueError("collect: episodes end before recording anything; check the world and settings")
    finally:
        bar.close()
    return chunks


def _manifest(
    worlds: tuple[World, ...],
    identity: dict[str, Any],
    s: CollectSettings,
    cam: CameraConfig,
    arrays: Mapping[str, np.ndarray],
) -> dict[str, Any]:
    w = worlds[0]
    return {
        "format": FORMAT,
        "format_version": FORMAT_VERSION,
        "world": {"name": w.name, "source": w.source, "sha256": identity["world_sha256"]},
        "worlds": [{"name": x.name, "source": x.source, "sha256": _world_sha256(x)} for x in worlds],
        "drivers": identity["drivers"],
        "looks": {
            "fields": list(LOOK_FIELDS),
            "share_drawn": s.appearance,
            "ranges": s.ranges.to_dict(),
            "world_own": {x.name: Look.of(x, cam).to_array().tolist() for x in worlds},
        },
        "seed": identity["seed"],
        "n": len(arrays["images"]),
        "identity": identity,
        "camera": dataclasses.asdict(cam),
        "lidar": {
            "max_range": SimConfig().lidar.max_range,
            "sentinel": SimConfig().lidar.sentinel,
            "sectors": "S1..S4 = beams [0,20) [20,50) [50,70) [70,90), 90..0 degrees left; min over the beams",
        },
        "failure": {"collision_distance": FailureConfig().collision_distance, "lost_distance": None},
        "settings": s.to_dict(),
        "modes": list(MODES),
        "splits": list(SPLITS),
        "split": {"by": "episode", "shares": list(s.split), "seed": "SeedSequence(seed, spawn_key=(1,))"},
        "files": {"data": DATA, "samples": SAMPLES},
        "arrays": {
            k: {"dtype": dt, "shape": list(arrays[k].shape), "meaning": meaning}
            for k, (dt, meaning) in {**ARRAYS, **EXTRA_ARRAYS}.items()
        },
        **summary(arrays),
        "content_sha256": content_sha256(arrays),
    }


def load_dataset(folder: Path | str) -> Dataset:
    """Read a data set folder written by :func:`collect_dataset`, checking the arrays against the manifest.

    Args:
        folder: the data set folder (holding ``manifest.json`` and ``data.safetensors``).
    """
    folder = Path(folder)
    mpath = folder / MANIFEST
    manifest = _read_manifest(mpath)
    version = manifest["format_version"]
    try:
        arrays = load_tensors(folder / DATA)
    except BundleError as exc:
        raise DatasetError(str(exc)) from exc
    counts = manifest.get("counts")
    n = counts.get("frames") if isinstance(counts, dict) else None
    if not isinstance(n, int) or isinstance(n, bool) or n < 0:
        raise DatasetError(f"{mpath}: field 'counts.frames': expected a non-negative integer")
    expected = {**ARRAYS, **EXTRA_ARRAYS} if version >= 2 else ARRAYS
    for key, (dtype, _) in expected.items():
        if key not in arrays:
            raise DatasetError(f"{folder / DATA}: array '{key}' missing")
        a = arrays[key]
        if str(a.dtype) != dtype or len(a) != n:
            raise DatasetError(
                f"{folder / DATA}: array '{key}': expected {dtype} with {n} rows, got {a.dtype} {a.shape}"
            )
    if arrays["images"].ndim != 4 or arrays["images"].shape[3] != 3:
        raise DatasetError(f"{folder / DATA}: array 'images': expected (N, H, W, 3), got {arrays['images'].shape}")
    for key in ("distances", "in_range"):
        if arrays[key].shape[1:] != (4,):
            raise DatasetError(f"{folder / DATA}: array '{key}': expected (N, 4), got {arrays[key].shape}")
    if not isinstance(manifest.get("camera"), dict):
        raise DatasetError(f"{mpath}: field 'camera': expected the camera settings")
    try:
        camera_from_dict(manifest["camera"], mpath, "camera")
    except FieldError as exc:
        raise DatasetError(str(exc)) from None
    if version >= 2:
        _check_format2(folder, manifest, arrays, n)
        extra = {k: arrays[k] for k in EXTRA_ARRAYS}
    else:
        own = _v1_look(manifest)
        extra = {
            "look": np.tile(own, (n, 1)),
            "world_index": np.zeros(n, np.uint8),
            "driver": np.full(n, -1, np.int16),
        }
    return Dataset(**{k: arrays[k] for k in ARRAYS}, **extra, manifest=manifest)


def _read_manifest(mpath: Path) -> dict[str, Any]:
    """A data set's ``manifest.json``, its format and a readable version checked."""
    if not mpath.is_file():
        raise DatasetError(f"{mpath}: file missing (not a data set folder, or its collection did not finish)")
    try:
        manifest = json.loads(mpath.read_text(encoding="utf-8"))
    except (json.JSONDecodeError, UnicodeDecodeError) as exc:
        raise DatasetError(f"{mpath}: not valid JSON ({exc})") from exc
    if not isinstance(manifest, dict) or manifest.get("format") != FORMAT:
        raise DatasetError(f"{mpath}: field 'format': expected {FORMAT!r}")
    if manifest.get("format_version") not in READABLE_VERSIONS:
        raise DatasetError(f"{mpath}: field 'format_version': expected one of {list(READABLE_VERSIONS)}")
    return manifest


def _check_format2(folder: Path, manifest: Mapping[str, Any], arrays: Mapping[str, np.ndarray], n: int) -> None:
    """The arrays and lists format 2 adds: each frame's look, and world and driver indices into the manifest."""
    if arrays["look"].shape[1:] != (len(LOOK_FIELDS),):
        shape = arrays["look"].shape
        raise DatasetError(f"{folder / DATA}: array 'look': expected (N, {len(LOOK_FIELDS)}), got {shape}")
    worlds, drivers = manifest.get("worlds"), manifest.get("drivers")
    if not isinstance(worlds, list) or not worlds:
        raise DatasetError(f"{folder / MANIFEST}: field 'worlds': expected a non-empty list")
    if not isinstance(drivers, list):
        raise DatasetError(f"{folder / MANIFEST}: field 'drivers': expected a list")
    if n and (int(arrays["world_index"].max()) >= len(worlds) or int(arrays["driver"].max()) >= len(drivers)):
        raise DatasetError(f"{folder / DATA}: arrays 'world_index'/'driver': index past the manifest's lists")


def _v1_look(manifest: dict[str, Any]) -> np.ndarray:
    """The look of every frame of a format 1 data set: its world's own (the world file by name, if shipped)."""
    try:
        cam = CameraConfig(**manifest["camera"])
        return Look.of(load_world(manifest["world"]["name"]), cam).to_array()
    except (KeyError, TypeError, ValueError):  # a world that is not shipped (WorldError): the look is unknown
        return np.full(len(LOOK_FIELDS), np.nan, dtype=np.float32)
