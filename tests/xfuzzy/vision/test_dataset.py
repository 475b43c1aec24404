"""Data set collection: determinism, resume after a kill, split by episode, labels, validation."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

import sim2d
from sim2d.appearance import AppearanceRanges, Look
from sim2d.camera import Camera
from sim2d.config import CameraConfig
from xfuzzy.vision import CollectSettings
from xfuzzy.vision.dataset import DatasetError, collect_dataset, load_dataset
from xfuzzy.vision.dataset_format import ARRAYS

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
    assert set(m["counts"]["by_mode"]) == {"follow", "restart", "drift", "controller"}
    assert m["counts"]["by_mode"]["controller"] == 0 and (data.driver == -1).all()
    # without appearance randomisation every frame shows the world file's own look
    own = Look.of(sim2d.load_world("train"), CAMERA).to_array()
    assert (data.look == own).all() and (data.world_index == 0).all()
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


def _look(row: np.ndarray) -> Look:
    v = row.tolist()
    rgb = [tuple(int(c) for c in v[i : i + 3]) for i in (0, 3, 7, 10)]
    return Look((rgb[0], rgb[1]), v[6], rgb[2], rgb[3], v[13], v[14])


def test_appearance_randomisation_renders_each_episode_in_its_recorded_look(tmp_path: Path) -> None:
    settings = CollectSettings(robots=6, episode_steps=30, record_every=5, appearance=0.7)
    collect_dataset("train", 60, tmp_path / "a", 0, settings=settings, camera=CAMERA)
    data = load_dataset(tmp_path / "a")
    world = sim2d.load_world("train")
    own = Look.of(world, CAMERA).to_array()
    drawn = ~(data.look == own).all(axis=1)
    assert 0 < drawn.mean() < 1  # some episodes in the world's own look, the others not
    for ep in np.unique(data.episode):  # one look per episode
        assert len(np.unique(data.look[data.episode == ep], axis=0)) == 1
    ranges = AppearanceRanges()
    for i in np.flatnonzero(drawn)[:: max(1, drawn.sum() // 6)]:
        look = _look(data.look[i])
        assert ranges.outside(look) == []
        # an independent re-render from the stored pose and look gives the stored frame
        w2, cam2 = look.apply(world, CAMERA)
        np.testing.assert_array_equal(Camera(w2, cam2).render(data.poses[i : i + 1])[0], data.images[i])
    # labels do not depend on the look: the same seed without looks gives the same lidar and poses
    plain = CollectSettings(robots=6, episode_steps=30, record_every=5)
    collect_dataset("train", 60, tmp_path / "b", 0, settings=plain, camera=CAMERA)
    other = load_dataset(tmp_path / "b")
    np.testing.assert_array_equal(other.distances, data.distances)
    np.testing.assert_array_equal(other.poses, data.poses)
    assert not np.array_equal(other.images, data.images)


def test_the_recoloured_unseen_world_lies_outside_the_ranges() -> None:
    r = AppearanceRanges()
    for name in ("train", "train_cross", "unseen_hex", "unseen_l"):
        assert r.outside(Look.of(sim2d.load_world(name), CameraConfig())) == [], name
    assert {"floor_saturation", "wall_saturation", "sky_hue_deg"} <= set(
        r.outside(Look.of(sim2d.load_world("unseen_hex_green"), CameraConfig()))
    )
    with pytest.raises(ValueError, match=r"appearance\.floor_value"):
        AppearanceRanges(floor_value=(0.9, 0.2))


def test_several_worlds_and_a_controller_driver(tmp_path: Path) -> None:
    from xfuzzy.vision.driving import ControllerDriver

    class Lidar:
        name = "lidar"

        def __call__(self, sim, obs, running):
            return obs.lidar.left

    class Follow:  # a stand-in rule base: steer towards 0.8 m on S1 (anything with output())
        def output(self, x):
            return np.clip(1.5 * (np.minimum(x[:, 0], 3.0) - 0.8), -1.0, 1.0)

        def to_particles(self):
            return np.array([1.5, 0.8])

    settings = CollectSettings(robots=4, episode_steps=40, record_every=4, controller=0.5)
    drivers = [ControllerDriver(Follow(), Lidar(), "follow-s1")]
    with pytest.raises(ValueError, match="controller"):
        collect_dataset("train", 60, tmp_path / "x", 0, settings=settings, camera=CAMERA)
    args = dict(settings=settings, camera=CAMERA, drivers=drivers)
    m = collect_dataset(["train", "train_cross"], 80, tmp_path / "a", 1, **args)
    data = load_dataset(tmp_path / "a")
    assert [w["name"] for w in m["worlds"]] == ["train", "train_cross"] and m["drivers"][0]["name"] == "follow-s1"
    assert set(np.unique(data.world_index).tolist()) == {0, 1}
    for k, name in enumerate(("train", "train_cross")):  # every pose lies in the free space of its own world
        mine = data.world_index == k
        assert (sim2d.load_world(name).clearance(data.poses[mine, :2]) > 0.2).all()
    driven = data.mode == list(m["modes"]).index("controller")
    assert driven.any() and (data.driver[driven] == 0).all() and (data.driver[~driven] == -1).all()
    again = collect_dataset(["train", "train_cross"], 80, tmp_path / "b", 1, **args)
    assert again["content_sha256"] == m["content_sha256"]


def test_a_format_1_data_set_still_loads(small: Path, tmp_path: Path) -> None:
    import shutil

    from xfuzzy.bundle import load_tensors, save_tensors_atomic

    old = tmp_path / "v1"
    shutil.copytree(small, old)
    arrays = {k: v for k, v in load_tensors(old / "data.safetensors").items() if k in ARRAYS}
    save_tensors_atomic(old / "data.safetensors", arrays)
    m = json.loads((old / "manifest.json").read_text())
    m["format_version"] = 1
    (old / "manifest.json").write_text(json.dumps(m))
    data = load_dataset(old)
    assert (data.driver == -1).all() and (data.world_index == 0).all()
    assert (data.look == Look.of(sim2d.load_world("train"), CAMERA).to_array()).all()
