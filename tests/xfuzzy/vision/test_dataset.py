"""Data set collection: determinism, resume after a kill, split by episode, labels, validation."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

import sim2d
from sim2d.config import CameraConfig
from xfuzzy.vision.dataset import ARRAYS, CollectSettings, DatasetError, collect_dataset, load_dataset

SMALL = CollectSettings(robots=8, episode_steps=60, record_every=3)
CAMERA = CameraConfig(width=32, height=32)


def collect(folder: Path, seed: int = 0, n: int = 300, **kw) -> dict:
    return collect_dataset("train", n, folder, seed, settings=SMALL, camera=CAMERA, **kw)


@pytest.fixture(scope="module")
def small(tmp_path_factory: pytest.TempPathFactory) -> Path:
    folder = tmp_path_factory.mktemp("ds") / "a"
    collect(folder)
    return folder


def test_same_seed_gives_the_same_data_set(small: Path, tmp_path: Path) -> None:
    again = collect(tmp_path / "b")
    a, b = load_dataset(small), load_dataset(tmp_path / "b")
    for key in ARRAYS:
        np.testing.assert_array_equal(getattr(a, key), getattr(b, key), err_msg=key)
    assert a.manifest["content_sha256"] == again["content_sha256"]
    other = collect(tmp_path / "c", seed=1)
    assert other["content_sha256"] != again["content_sha256"]


def test_resume_after_a_kill_gives_the_same_result(small: Path, tmp_path: Path) -> None:
    class Killed(Exception):
        pass

    def kill(part: int, frames: int) -> None:
        if part == 1:
            raise Killed

    folder = tmp_path / "killed"
    with pytest.raises(Killed):
        collect(folder, on_part=kill)
    assert not (folder / "manifest.json").exists()
    assert sorted(p.name for p in (folder / "parts").glob("part-*")) == [
        "part-00000.safetensors",
        "part-00001.safetensors",
    ]
    with pytest.raises(ValueError, match="resume=True"):
        collect(folder)
    seen: list[int] = []
    manifest = collect(folder, resume=True, on_part=lambda p, f: seen.append(p))
    assert manifest["content_sha256"] == load_dataset(small).manifest["content_sha256"]
    assert seen[:2] == [0, 1] and not (folder / "parts").exists()
    # a finished data set resumed again is returned as it is
    assert collect(folder, resume=True)["content_sha256"] == manifest["content_sha256"]
    with pytest.raises(ValueError, match="other settings"):
        collect(folder, seed=5, resume=True)


def test_frames_labels_and_poses_agree_with_the_simulator(small: Path) -> None:
    data = load_dataset(small)
    assert data.images.shape == (300, 32, 32, 3) and data.images.dtype == np.uint8
    # in range <=> a distance within the lidar's range; otherwise the sentinel
    assert np.array_equal(data.in_range, data.distances < 10.0)
    assert (data.distances[data.in_range] <= 3.0).all() and (data.distances[~data.in_range] == 10.0).all()
    # re-render and re-read a few frames from their poses
    world = sim2d.load_world("train")
    pick = np.array([0, 77, 150, 299])
    sim = sim2d.BatchSim(world, data.poses[pick], sim2d.SimConfig(camera=CAMERA))
    np.testing.assert_array_equal(sim.render(), data.images[pick])
    np.testing.assert_allclose(sim.last.lidar.left, data.distances[pick], rtol=1e-6)
    assert (world.clearance(data.poses[:, :2]) > 0.2).all()


def test_split_is_by_episode_and_the_manifest_counts(small: Path) -> None:
    data = load_dataset(small)
    m = data.manifest
    sets = [set(data.episode[data.indices(s)].tolist()) for s in ("train", "val", "test")]
    assert all(sets) and not (sets[0] & sets[1] or sets[0] & sets[2] or sets[1] & sets[2])
    assert m["counts"]["frames"] == 300 and sum(v["frames"] for v in m["counts"]["by_split"].values()) == 300
    assert m["counts"]["episodes"] == len(np.unique(data.episode))
    for j, s in enumerate(("S1", "S2", "S3", "S4")):
        assert m["label_balance"]["all"][s] == pytest.approx(data.in_range[:, j].mean(), abs=1e-4)
    assert m["world"]["name"] == "train" and m["seed"] == 0 and m["camera"]["width"] == 32
    assert (small / "samples.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert set(m["counts"]["by_mode"]) == {"follow", "restart", "drift"}
    # episodes are contiguous and steps increase within one
    starts = np.flatnonzero(np.diff(data.episode)) + 1
    assert len(starts) + 1 == len(np.unique(data.episode))
    for ep in np.split(data.step, starts):
        assert (np.diff(ep) > 0).all()


def test_every_sector_is_out_of_range_somewhere(small: Path) -> None:
    data = load_dataset(small)
    assert (~data.in_range).any(axis=0).all() and data.in_range.any(axis=0).all()


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"n": 5}, "n: expected"),
        ({"n": 2.5}, "n: expected"),
        ({"seed": -1}, "seed"),
        ({"settings": CollectSettings(split=(0.5, 0.1, 0.1))}, "split"),
        ({"settings": CollectSettings(robots=0)}, "robots"),
        ({"settings": CollectSettings(follow=-1)}, "shares"),
        ({"settings": CollectSettings(start_clearance=(0.3, 1.0))}, "start_clearance"),
        ({"resume": True, "overwrite": True}, "choose one"),
    ],
)
def test_bad_arguments_raise_one_line_value_errors(tmp_path: Path, kwargs: dict, match: str) -> None:
    args = {"world": "train", "n": 100, "out_dir": tmp_path / "x", "seed": 0, **kwargs}
    with pytest.raises(ValueError, match=match) as info:
        collect_dataset(**args)
    assert "\n" not in str(info.value)


def test_overwrite_refuses_foreign_files(tmp_path: Path) -> None:
    (tmp_path / "mine.txt").write_text("keep")
    with pytest.raises(ValueError, match="not empty"):
        collect(tmp_path)
    with pytest.raises(ValueError, match="refusing"):
        collect(tmp_path, overwrite=True)
    assert (tmp_path / "mine.txt").read_text() == "keep"


def test_loading_checks_the_files(small: Path, tmp_path: Path) -> None:
    with pytest.raises(DatasetError, match=r"manifest\.json"):
        load_dataset(tmp_path)
    bad = tmp_path / "bad"
    bad.mkdir()
    manifest = json.loads((small / "manifest.json").read_text())
    manifest["counts"]["frames"] = 301
    (bad / "manifest.json").write_text(json.dumps(manifest))
    (bad / "data.safetensors").write_bytes((small / "data.safetensors").read_bytes())
    with pytest.raises(DatasetError, match="301 rows"):
        load_dataset(bad)
