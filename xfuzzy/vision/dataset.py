"""The CNN's data set: camera images with the lidar's S1..S4 and in-range labels, recorded while driving.

:func:`collect_dataset` drives batches of robots through a world with a mix of policies that covers
what the hybrid controller will see (one policy per episode, drawn with :class:`CollectSettings`'
shares):

- ``follow``: start 0.55-1.5 m from a wall with the wall on the left (heading +-20 degrees off the
  tangent) and run the scripted wall follower (``sim2d.follower.scripted_steer``, a target distance
  drawn per episode) with correlated steering noise;
- ``restart``: a random free pose anywhere in the arena at any heading, then a wander: a constant
  turn drawn per episode plus the noise, turning right only when a wall is close ahead (so far
  walls and out-of-range sectors are seen from every side);
- ``drift``: like ``follow``, then from a random step on it stops following and drifts away from the
  wall (a steady right turn or a straight line), so every sector is out of range in part of the data.

Robots are simulated with the lidar's "lost the wall" failure switched off (drifting runs go on);
collisions still end an episode (the failing frame is kept). One frame is kept every
``record_every`` control steps.

Files in the data set folder (written atomically; ``manifest.json`` last, it marks completion):

- ``data.safetensors``: ``images`` (N, H, W, 3) uint8 camera frames; ``distances`` (N, 4) float32
  S1..S4 in metres, the sentinel (10) where out of range; ``in_range`` (N, 4) bool; ``poses`` (N, 3)
  float64 x, y (m), heading (rad); ``episode`` (N,) int64; ``step`` (N,) int32 control step in the
  episode; ``mode`` (N,) uint8 index into ``MODES``; ``split`` (N,) uint8 index into ``SPLITS``.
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
import math
import shutil
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Final

import numpy as np
from tqdm import tqdm

from sim2d.batch import BatchSim
from sim2d.config import CameraConfig, FailureConfig, SimConfig
from sim2d.follower import scripted_steer
from sim2d.world import World, load_world
from xfuzzy.bundle import BundleError, load_tensors, save_tensors_atomic, write_json_atomic

FORMAT: Final = "xfuzzy-cnn-dataset"
FORMAT_VERSION: Final = 1
MANIFEST: Final = "manifest.json"
DATA: Final = "data.safetensors"
SAMPLES: Final = "samples.png"
PARTS: Final = "parts"
MODES: Final = ("follow", "restart", "drift")
SPLITS: Final = ("train", "val", "test")
SECTORS: Final = ("S1", "S2", "S3", "S4")
ARRAYS: Final[Mapping[str, tuple[str, str]]] = {
    "images": ("uint8", "camera frames (N, H, W, 3), RGB"),
    "distances": ("float32", "S1..S4 (N, 4), m; the sentinel where out of range"),
    "in_range": ("bool", "S1..S4 (N, 4): a wall within the lidar's max_range"),
    "poses": ("float64", "robot pose (N, 3): x, y (m), heading (rad)"),
    "episode": ("int64", "episode id (N,)"),
    "step": ("int32", "control step within the episode (N,)"),
    "mode": ("uint8", "driving policy (N,): index into manifest.modes"),
    "split": ("uint8", "(N,) index into manifest.splits"),
}

ProgressCallback = Callable[[int, int], None]


class DatasetError(ValueError):
    """A data set folder that cannot be read; the message names the file and the field."""


@dataclass(frozen=True)
class CollectSettings:
    """How the robots are driven while the data set is recorded (see the module docstring)."""

    robots: int = 64  # robots driven in lockstep; one part = this many episodes
    episode_steps: int = 240  # control steps per episode (12 s at 20 Hz)
    record_every: int = 4  # keep one frame every this many control steps (about 8 cm apart)
    follow: float = 0.4  # share of episodes of each policy (normalised to sum 1)
    restart: float = 0.3
    drift: float = 0.3
    steer_noise: float = 0.5  # rad/s, standard deviation of the correlated steering noise
    noise_correlation: float = 0.9  # AR(1) coefficient of the noise from one step to the next
    target_range: tuple[float, float] = (0.6, 1.3)  # m, wall distance the follower holds, per episode
    start_clearance: tuple[float, float] = (0.55, 1.5)  # m, wall distance of follow/drift starts
    free_clearance: float = 0.55  # m, least wall distance of a restart pose (collision is at 0.5)
    heading_noise_deg: float = 20.0  # spread of follow/drift start headings about the wall tangent
    split: tuple[float, float, float] = (0.8, 0.1, 0.1)  # train / val / test shares of the frames

    def validate(self) -> None:
        """Raise a one-line ValueError on a setting out of its range."""
        if self.robots < 1 or self.episode_steps < 1 or self.record_every < 1:
            raise ValueError("robots, episode_steps and record_every: expected positive integers")
        shares = (self.follow, self.restart, self.drift)
        if min(shares) < 0 or sum(shares) <= 0:
            raise ValueError(f"follow/restart/drift: expected non-negative shares with a positive sum, got {shares}")
        if len(self.split) != 3 or min(self.split) < 0 or not math.isclose(sum(self.split), 1.0):
            raise ValueError(f"split: expected three non-negative shares summing to 1, got {self.split}")
        if self.split[0] <= 0:
            raise ValueError("split: the train share must be positive")
        if not 0 <= self.noise_correlation < 1 or self.steer_noise < 0:
            raise ValueError("noise_correlation must be in [0, 1) and steer_noise non-negative")
        lo, hi = self.start_clearance
        if not 0.5 < lo < hi:
            raise ValueError(f"start_clearance: expected 0.5 < low < high (m), got {self.start_clearance}")
        if self.free_clearance <= 0.5:
            raise ValueError(
                f"free_clearance: expected more than the 0.5 m collision distance, got {self.free_clearance}"
            )
        if not 0 < self.target_range[0] <= self.target_range[1]:
            raise ValueError(f"target_range: expected 0 < low <= high (m), got {self.target_range}")

    def to_dict(self) -> dict[str, Any]:
        return {k: list(v) if isinstance(v, tuple) else v for k, v in dataclasses.asdict(self).items()}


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
# Driving
# ----------------------------------------------------------------------------------------------


def _nearest_wall_points(world: World, points: np.ndarray) -> np.ndarray:
    """The closest point (P, 2) on any wall segment to each of the points (P, 2)."""
    seg = world.segments  # (S, 4)
    a, d = seg[None, :, :2], seg[None, :, 2:] - seg[None, :, :2]  # (1, S, 2)
    t = np.clip(np.sum((points[:, None, :] - a) * d, axis=2) / np.sum(d * d, axis=2), 0.0, 1.0)  # (P, S)
    q = a + t[..., None] * d  # (P, S, 2)
    nearest = np.argmin(np.sum((points[:, None, :] - q) ** 2, axis=2), axis=1)
    return q[np.arange(len(points)), nearest]


def _sample_points(world: World, rng: np.random.Generator, n: int, lo: float, hi: float) -> np.ndarray:
    """``n`` points (n, 2) in free space whose wall clearance lies in [lo, hi] m (rejection sampling)."""
    x0, y0, x1, y1 = world.bounds
    out: list[np.ndarray] = []
    have = 0
    for _ in range(1000):
        cand = rng.uniform((x0, y0), (x1, y1), size=(4096, 2))
        c = world.clearance(cand)
        ok = cand[(c >= lo) & (c <= hi)]
        out.append(ok)
        have += len(ok)
        if have >= n:
            return np.concatenate(out)[:n]
    raise ValueError(f"world {world.name!r}: no free space with wall clearance in [{lo}, {hi}] m")


def _start_poses(world: World, modes: np.ndarray, rng: np.random.Generator, s: CollectSettings) -> np.ndarray:
    """Start poses (R, 3) for the episodes' policies ``modes`` (R,)."""
    r = len(modes)
    near = _sample_points(world, rng, r, *s.start_clearance)
    wall = _nearest_wall_points(world, near) - near  # (R, 2) towards the wall
    along = np.arctan2(wall[:, 1], wall[:, 0]) - np.pi / 2  # the wall on the left
    along += rng.normal(0.0, np.deg2rad(s.heading_noise_deg), r)
    free = _sample_points(world, rng, r, s.free_clearance, math.inf)
    free_heading = rng.uniform(-np.pi, np.pi, r)
    restart = modes == MODES.index("restart")
    xy = np.where(restart[:, None], free, near)
    heading = np.where(restart, free_heading, along)
    return np.column_stack([xy, np.angle(np.exp(1j * heading))])


def _collect_part(
    world: World, part: int, seed: int, s: CollectSettings, camera: CameraConfig
) -> dict[str, np.ndarray]:
    """Drive one part (``s.robots`` episodes) and return its frames; a pure function of its arguments."""
    rng = np.random.default_rng(np.random.SeedSequence(seed, spawn_key=(0, part)))
    r = s.robots
    shares = np.array([s.follow, s.restart, s.drift], dtype=float)
    modes = rng.choice(len(MODES), size=r, p=shares / shares.sum()).astype(np.uint8)
    poses = _start_poses(world, modes, rng, s)
    targets = rng.uniform(*s.target_range, r)  # (R,) m
    drift_start = rng.integers(0, max(s.episode_steps // 2, 1), r)  # (R,) step
    drift_bias = np.where(rng.random(r) < 0.5, rng.uniform(-0.6, -0.15, r), rng.uniform(-0.05, 0.05, r))
    noise_scale = np.where(modes == MODES.index("restart"), 1.5, 1.0) * s.steer_noise
    drifting = modes == MODES.index("drift")
    wandering = modes == MODES.index("restart")
    wander_bias = rng.uniform(-0.8, 0.8, r)  # (R,) rad/s

    cfg = SimConfig(camera=camera, failure=FailureConfig(lost_distance=math.inf))
    sim = BatchSim(world, poses, cfg)
    obs = sim.last
    frames: dict[str, list[np.ndarray]] = {k: [] for k in ("images", "distances", "in_range", "poses", "step", "robot")}

    def record(mask: np.ndarray, t: int) -> None:
        if not mask.any():
            return
        frames["images"].append(np.ascontiguousarray(sim.camera.render(obs.poses[mask])))
        frames["distances"].append(obs.lidar.left[mask].astype(np.float32))
        frames["in_range"].append(obs.lidar.in_range[mask, :4].copy())
        frames["poses"].append(obs.poses[mask].copy())
        frames["step"].append(np.full(int(mask.sum()), t, dtype=np.int32))
        frames["robot"].append(np.flatnonzero(mask))

    record(obs.alive, 0)
    noise = np.zeros(r)
    rho = s.noise_correlation
    for t in range(1, s.episode_steps):
        before = obs.alive
        if not before.any():
            break
        noise = rho * noise + math.sqrt(1 - rho * rho) * noise_scale * rng.standard_normal(r)
        follow = scripted_steer(obs.lidar.sectors, target=targets)  # type: ignore[arg-type]  # (R,) elementwise
        ahead = np.minimum.reduce([obs.lidar.sectors[:, 2] * 0.6, obs.lidar.sectors[:, 3], obs.lidar.sectors[:, 4]])
        wander = np.where(ahead < 1.1, -2.0, wander_bias)  # the follower's own "wall ahead" test
        steer = np.where(drifting & (t >= drift_start), drift_bias, np.where(wandering, wander, follow)) + noise
        obs = sim.step(steer)
        if t % s.record_every == 0:
            record(before, t)  # a robot that failed on this step is kept once, then it is frozen

    robot = np.concatenate(frames.pop("robot"))
    out = {k: np.concatenate(v) for k, v in frames.items()}
    order = np.lexsort((out["step"], robot))  # episode-major order
    out = {k: v[order] for k, v in out.items()}
    robot = robot[order]
    out["episode"] = (part * r + robot).astype(np.int64)
    out["mode"] = modes[robot]
    return out


# ----------------------------------------------------------------------------------------------
# The data set folder
# ----------------------------------------------------------------------------------------------


def _world_sha256(world: World) -> str:
    return hashlib.sha256(json.dumps(world.to_dict(), sort_keys=True).encode()).hexdigest()


def _content_sha256(arrays: Mapping[str, np.ndarray]) -> str:
    h = hashlib.sha256()
    for key in ARRAYS:
        h.update(key.encode())
        h.update(np.ascontiguousarray(arrays[key]).tobytes())
    return h.hexdigest()


def _assign_splits(episode: np.ndarray, shares: tuple[float, float, float], seed: int) -> np.ndarray:
    """Split (N,) uint8 of frames by episode: test first, then val, the rest train, in a seeded order."""
    ids, counts = np.unique(episode, return_counts=True)
    rng = np.random.default_rng(np.random.SeedSequence(seed, spawn_key=(1,)))
    order = rng.permutation(len(ids))
    n = len(episode)
    label = np.zeros(len(ids), dtype=np.uint8)
    k = 0
    for split, share in ((2, shares[2]), (1, shares[1])):
        goal, got = share * n, 0
        while share > 0 and got < goal and k < len(ids) - 1:
            label[order[k]] = split
            got += counts[order[k]]
            k += 1
    for split in (1, 2):
        if shares[split] > 0 and not (label == split).any():
            raise ValueError(f"n: too few episodes ({len(ids)}) to fill train, val and test; collect more frames")
    return label[np.searchsorted(ids, episode)]


def _balance(in_range: np.ndarray) -> dict[str, float]:
    frac = in_range.mean(axis=0) if len(in_range) else np.zeros(4)
    return {name: round(float(v), 4) for name, v in zip(SECTORS, frac, strict=True)}


def _summary(arrays: Mapping[str, np.ndarray]) -> dict[str, Any]:
    split, mode = arrays["split"], arrays["mode"]
    by_split = {}
    for i, name in enumerate(SPLITS):
        m = split == i
        by_split[name] = {"frames": int(m.sum()), "episodes": len(np.unique(arrays["episode"][m]))}
    dist = arrays["distances"]
    inr = arrays["in_range"]
    stats = {}
    for j, name in enumerate(SECTORS):
        d = dist[inr[:, j], j]
        stats[name] = {
            "mean": round(float(d.mean()), 4) if len(d) else None,
            "min": round(float(d.min()), 4) if len(d) else None,
            "max": round(float(d.max()), 4) if len(d) else None,
        }
    return {
        "counts": {
            "frames": len(split),
            "episodes": len(np.unique(arrays["episode"])),
            "by_split": by_split,
            "by_mode": {name: int((mode == i).sum()) for i, name in enumerate(MODES)},
        },
        "label_balance": {
            "meaning": "fraction of frames whose sector is in range",
            "all": _balance(inr),
            **{name: _balance(inr[split == i]) for i, name in enumerate(SPLITS)},
            "by_mode": {name: _balance(inr[mode == i]) for i, name in enumerate(MODES)},
        },
        "in_range_distances": stats,
    }


def _sample_grid(arrays: Mapping[str, np.ndarray], path: Path, seed: int, count: int = 32) -> None:
    from sim2d.plots import frame_grid  # matplotlib only when a picture is drawn

    rng = np.random.default_rng(np.random.SeedSequence(seed, spawn_key=(2,)))
    pick = np.sort(rng.choice(len(arrays["images"]), size=min(count, len(arrays["images"])), replace=False))
    captions = []
    for i in pick:
        vals = ["out" if not arrays["in_range"][i, j] else f"{arrays['distances'][i, j]:.2f}" for j in range(4)]
        captions.append(f"{MODES[arrays['mode'][i]]}\nS1-4: {' '.join(vals)}")
    frame_grid(
        arrays["images"][pick], path, captions, columns=8, title="data set samples (S1..S4, m; out = out of range)"
    )


def _identity(world: World, seed: int, s: CollectSettings, camera: CameraConfig) -> dict[str, Any]:
    """What the parts depend on; a resumed collection must match it exactly."""
    return {
        "world": world.name,
        "world_sha256": _world_sha256(world),
        "seed": seed,
        "settings": s.to_dict(),
        "camera": dataclasses.asdict(camera),
        "format_version": FORMAT_VERSION,
    }


def collect_dataset(
    world: World | str,
    n: int,
    out_dir: Path | str,
    seed: int = 0,
    *,
    settings: CollectSettings | None = None,
    camera: CameraConfig | None = None,
    resume: bool = False,
    overwrite: bool = False,
    progress: bool = False,
    on_part: ProgressCallback | None = None,
    keep_parts: bool = False,
) -> dict[str, Any]:
    """Drive robots, record ``n`` camera frames with S1..S4 and in-range labels; return the manifest.

    Arguments:
        world: a :class:`sim2d.World` or a shipped world's name ("train", "unseen_l", ...).
        n: frames in the data set (at least 30: train, val and test each need whole episodes).
        out_dir: the data set folder (created; see the module docstring for its files).
        seed: the only source of randomness; the same seed gives the same data set.
        settings: how robots are driven (default :class:`CollectSettings`).
        camera: camera settings (default ``sim2d.CameraConfig()``: 64x64, 45 degrees left, FOV 90).
        resume: reuse the parts a killed collection left in ``out_dir/parts`` (same settings only).
        overwrite: replace an existing data set in ``out_dir`` (otherwise that is an error).
        progress: show a tqdm bar of frames recorded.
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
    s.validate()
    cam = camera or CameraConfig()
    w = world if isinstance(world, World) else load_world(world)
    if len(w.segments) == 0:
        raise ValueError(f"world {w.name!r}: has no walls to follow")
    out = Path(out_dir)
    if out.exists() and not out.is_dir():
        raise ValueError(f"out_dir: {out} exists and is not a folder")
    parts_dir = out / PARTS
    identity = _identity(w, int(seed), s, cam)
    if out.is_dir() and any(out.iterdir()):
        ours = {MANIFEST, DATA, SAMPLES, PARTS}
        if overwrite:
            if not {p.name for p in out.iterdir()} <= ours:
                raise ValueError(f"out_dir: {out} holds files that are not a data set's; refusing to overwrite")
            shutil.rmtree(parts_dir, ignore_errors=True)
            for name in (MANIFEST, DATA, SAMPLES):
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

    chunks: list[dict[str, np.ndarray]] = []
    have = 0
    bar = tqdm(total=n, desc="collect", unit="frame", disable=not progress)
    try:
        part = 0
        while have < n:
            path = parts_dir / f"part-{part:05d}.safetensors"
            chunk = load_tensors(path) if (resume and path.is_file()) else None
            if chunk is None:
                chunk = _collect_part(w, part, int(seed), s, cam)
                save_tensors_atomic(path, chunk)
            chunks.append(chunk)
            got = min(len(chunk["images"]), n - have)
            have += got
            bar.update(got)
            if on_part is not None:
                on_part(part, have)
            part += 1
            if part > 100 * (n // s.robots + 10):
                raise ValueError("collect: episodes end before recording anything; check the world and settings")
    finally:
        bar.close()

    arrays = {k: np.concatenate([c[k] for c in chunks])[:n] for k in chunks[0]}
    arrays["split"] = _assign_splits(arrays["episode"], s.split, int(seed))
    save_tensors_atomic(out / DATA, arrays)
    _sample_grid(arrays, out / SAMPLES, int(seed))
    manifest = {
        "format": FORMAT,
        "format_version": FORMAT_VERSION,
        "world": {"name": w.name, "source": w.source, "sha256": identity["world_sha256"]},
        "seed": int(seed),
        "n": n,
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
            k: {"dtype": dt, "shape": list(arrays[k].shape), "meaning": meaning} for k, (dt, meaning) in ARRAYS.items()
        },
        **_summary(arrays),
        "content_sha256": _content_sha256(arrays),
    }
    write_json_atomic(out / MANIFEST, manifest)
    if not keep_parts:
        shutil.rmtree(parts_dir, ignore_errors=True)
    return manifest


def load_dataset(folder: Path | str) -> Dataset:
    """Read a data set folder written by :func:`collect_dataset`, checking the arrays against the manifest.

    Arguments:
        folder: the data set folder (holding ``manifest.json`` and ``data.safetensors``).
    """
    folder = Path(folder)
    mpath = folder / MANIFEST
    if not mpath.is_file():
        raise DatasetError(f"{mpath}: file missing (not a data set folder, or its collection did not finish)")
    try:
        manifest = json.loads(mpath.read_text(encoding="utf-8"))
    except (json.JSONDecodeError, UnicodeDecodeError) as exc:
        raise DatasetError(f"{mpath}: not valid JSON ({exc})") from exc
    if not isinstance(manifest, dict) or manifest.get("format") != FORMAT:
        raise DatasetError(f"{mpath}: field 'format': expected {FORMAT!r}")
    if manifest.get("format_version") != FORMAT_VERSION:
        raise DatasetError(f"{mpath}: field 'format_version': expected {FORMAT_VERSION}")
    try:
        arrays = load_tensors(folder / DATA)
    except BundleError as exc:
        raise DatasetError(str(exc)) from exc
    n = manifest.get("counts", {}).get("frames")
    for key, (dtype, _) in ARRAYS.items():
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
    if "camera" not in manifest:
        raise DatasetError(f"{mpath}: field 'camera': missing")
    return Dataset(**{k: arrays[k] for k in ARRAYS}, manifest=manifest)
