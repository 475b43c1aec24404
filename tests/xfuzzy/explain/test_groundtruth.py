"""Evidence masks from the renderer's geometry and the localisation metrics against them."""

from __future__ import annotations

import dataclasses
import json
import math
from pathlib import Path

import numpy as np
import pytest

from sim2d.camera import Camera
from sim2d.config import CameraConfig, LidarConfig
from sim2d.evidence import evidence_masks
from sim2d.sensors import read_lidar
from sim2d.world import World, load_world
from xfuzzy.explain.groundtruth import (
    MASKS,
    baseline_scores,
    frame_masks,
    load_masks,
    localisation,
    write_masks,
)
from xfuzzy.fsio import save_tensors_atomic

EDGES = LidarConfig().sector_edges


def free_poses(world: World, n: int, seed: int, clearance: float = 0.6) -> np.ndarray:
    """n poses (n, 3) with at least ``clearance`` m to every wall, random headings."""
    rng = np.random.default_rng(seed)
    x0, y0, x1, y1 = world.bounds
    pts = rng.uniform((x0, y0), (x1, y1), size=(50 * n, 2))
    pts = pts[world.clearance(pts) >= clearance][:n]
    return np.column_stack([pts, rng.uniform(-np.pi, np.pi, len(pts))])


@pytest.fixture(scope="module")
def scene() -> tuple[World, np.ndarray]:
    world = load_world("train")
    return world, free_poses(world, 40, seed=1)


def projected_hits(poses: np.ndarray, world: World, cam: CameraConfig) -> tuple[np.ndarray, ...]:
    """The lidar's left beams' hit points projected with the pinhole formulas: column u, foot row,
    range; NaN where out of range or outside the view (lens at the robot centre)."""
    lid = LidarConfig()
    ranges = read_lidar(poses, world.segments, lid).ranges[:, : EDGES[4]]
    f = cam.focal_px
    phi = lid.beam_angles[: EDGES[4]][None, :] - cam.yaw  # left of the aim
    ok = np.isfinite(ranges) & (np.abs(phi) < cam.fov / 2)
    depth = np.where(ok, ranges, np.nan) * np.cos(phi)
    u = np.where(ok, cam.width / 2 - f * np.tan(phi), np.nan)
    foot = cam.height / 2 + f * cam.mount_height / depth
    return u, foot, depth


def test_masks_project_back_onto_the_beams_hit_points(scene: tuple[World, np.ndarray]) -> None:
    world, poses = scene
    cam = CameraConfig()
    m = evidence_masks(world, poses, cam)
    u, foot, depth = projected_hits(poses, world, cam)
    columns = Camera(world, cam).wall_columns(poses)
    col_depth = columns["distance"] * Camera(world, cam).col_cos[None, :]
    checked = 0
    for i in range(len(poses)):
        for k in range(4):
            beams = np.arange(EDGES[k], EDGES[k + 1])
            seen = beams[np.isfinite(u[i, beams])]
            # Every visible in-range beam: its foot pixel (the last wall row of its column) is in both masks.
            for b in seen:
                c = math.floor(u[i, b])
                if abs(col_depth[i, c] - depth[i, b]) > 0.01 * depth[i, b]:
                    continue  # the column's centre ray shows another wall (hidden, or past a wall's end)
                rows = np.flatnonzero(m.face[i, k, :, c])
                assert len(rows), (i, k, b)
                if foot[i, b] < cam.height:  # the wall's lowest row ends within a row of the beam's foot
                    assert abs(rows.max() + 1 - foot[i, b]) <= 1.0, (i, k, b)
                row = min(math.floor(foot[i, b]), cam.height - 1)  # the pixel the foot line crosses
                assert m.foot[i, k, row, c], (i, k, b)
                checked += 1
            # Every mask column lies within a pixel of a projected hit, its wall's foot between the feet
            # of the nearest hits (to a row and a half).
            for c in np.flatnonzero(m.columns[i, k]):
                gap = np.abs(u[i, seen] - (c + 0.5))
                assert gap.min() <= 1.5, (i, k, c)
                near = seen[np.argsort(gap)[:3]]
                bottom = np.flatnonzero(m.face[i, k, :, c]).max() + 1
                if bottom < cam.height:
                    assert foot[i, near].min() - 1.5 <= bottom <= foot[i, near].max() + 1.5, (i, k, c)
    assert checked > 200


def test_masks_match_the_cameras_own_pixels(scene: tuple[World, np.ndarray]) -> None:
    world, poses = scene
    cam = CameraConfig()
    m = evidence_masks(world, poses, cam)
    idx = Camera(world, cam).palette_indices(poses)  # (N, H, W): >= 3 is a wall
    wall = idx >= 3
    for k in range(4):
        face = m.face[:, k]
        assert not (face & ~wall).any()  # the face mask shows walls only
        in_cols = np.broadcast_to(m.columns[:, k, None, :], wall.shape)
        np.testing.assert_array_equal(face, wall & in_cols)  # ... and all of the wall in its columns
        # The foot band holds the wall/floor boundary of every evidence column whose foot is in the image.
        floor = (idx == 1) | (idx == 2)
        boundary = wall[:, :-1] & floor[:, 1:] & in_cols[:, 1:]  # row r wall, row r + 1 floor
        n, r, c = np.nonzero(boundary)
        assert m.foot[n, k, r, c].all() and m.foot[n, k, r + 1, c].all()
        assert not (m.foot[:, k] & ~in_cols).any()
        # The top band holds the wall/sky boundary (row r sky, row r + 1 wall) of the same columns.
        sky_above = (idx[:, :-1] == 0) & wall[:, 1:] & in_cols[:, 1:]
        n, r, c = np.nonzero(sky_above)
        assert len(n) and m.top[n, k, r, c].all() and m.top[n, k, r + 1, c].all()


def test_in_range_sectors_in_view_have_masks_and_the_others_none(scene: tuple[World, np.ndarray]) -> None:
    world, _ = scene
    poses = free_poses(world, 200, seed=2, clearance=0.55)
    m = evidence_masks(world, poses, CameraConfig())
    lidar = read_lidar(poses, world.segments, LidarConfig())
    np.testing.assert_array_equal(m.in_range, lidar.in_range[:, :4])
    assert (~m.in_range).any() and m.in_range.any()
    # The default camera (aim 45 degrees left, FOV 90) sees the whole left quadrant: every in-range
    # sector is in view, and has a mask unless its only hits graze a wall's end between two column
    # centres (no pixel centre shows them).
    assert m.in_view[m.in_range].all() and not m.in_view[~m.in_range].any()
    assert not m.has_mask[~m.in_range].any()
    assert not m.face[~m.in_range].any() and not m.foot[~m.in_range].any()
    missing = np.argwhere(m.in_range & ~m.has_mask)
    assert len(missing) <= 0.02 * m.in_range.sum()
    cam = Camera(world, CameraConfig())
    cols = cam.wall_columns(poses)
    for i, k in missing:
        for b in range(EDGES[k], EDGES[k + 1]):
            if np.isfinite(m.ranges[i, b]):
                c = int(np.floor(m.hit_columns[i, b]))
                depth = m.ranges[i, b] * np.cos(LidarConfig().beam_angles[b] - CameraConfig().yaw)
                assert abs(cols["distance"][i, c] * cam.col_cos[c] - depth) > 0.05 * depth


def test_a_sector_out_of_view_has_no_mask(scene: tuple[World, np.ndarray]) -> None:
    world, poses = scene
    ahead = dataclasses.replace(CameraConfig(), yaw_deg=0.0)  # sees 45 degrees either side of the heading
    m = evidence_masks(world, poses, ahead)
    assert m.in_range[:, 0].any()
    assert not m.in_view[:, 0].any() and not m.face[:, 0].any() and not m.foot[:, 0].any()  # S1: 70..90 deg
    assert m.has_mask[:, 2].any()  # S3 (20..40 deg) is in view


def _fake_dataset(folder: Path, world: World, poses: np.ndarray, version: int) -> None:
    folder.mkdir(parents=True)
    manifest: dict[str, object] = {"camera": {**dataclasses.asdict(CameraConfig()), "recorded": True}}
    arrays: dict[str, np.ndarray] = {"poses": poses}
    if version == 1:
        manifest["world"] = {"name": world.name}
    else:
        manifest["worlds"] = [{"name": "unseen_hex"}, {"name": world.name}]
        arrays["world_index"] = np.ones(len(poses), dtype=np.uint8)
    (folder / "manifest.json").write_text(json.dumps(manifest))
    save_tensors_atomic(folder / "data.safetensors", arrays)


@pytest.mark.parametrize("version", [1, 2])
def test_write_masks_stores_the_masks_of_the_stored_poses(
    tmp_path: Path, scene: tuple[World, np.ndarray], version: int
) -> None:
    world, poses = scene
    _fake_dataset(tmp_path / "ds", world, poses[:12], version)
    path = write_masks(tmp_path / "ds", chunk=5)
    assert path == tmp_path / "ds" / MASKS
    back = load_masks(tmp_path / "ds")
    direct = frame_masks([world], poses[:12], CameraConfig())
    for key in ("face", "foot", "top", "has_mask", "in_view"):
        np.testing.assert_array_equal(back[key], direct[key])


def test_write_masks_on_a_collected_two_world_data_set(tmp_path: Path) -> None:
    """Each frame's masks come from its own world (a real format 2 data set of train and train_cross)."""
    from sim2d import load_world
    from xfuzzy.vision import CollectSettings
    from xfuzzy.vision.dataset import collect_dataset, load_dataset

    camera = CameraConfig(width=32, height=32)
    settings = CollectSettings(robots=4, episode_steps=30, record_every=5)
    collect_dataset(["train", "train_cross"], 60, tmp_path / "ds", 0, settings=settings, camera=camera)
    write_masks(tmp_path / "ds")
    back, data = load_masks(tmp_path / "ds"), load_dataset(tmp_path / "ds")
    assert set(np.unique(data.world_index).tolist()) == {0, 1}
    for k, name in enumerate(("train", "train_cross")):
        mine = data.world_index == k
        direct = frame_masks([load_world(name)], data.poses[mine], camera)
        np.testing.assert_array_equal(back["face"][mine], direct["face"])


# ----------------------------------------------------------------------------------------------
# Metrics
# ----------------------------------------------------------------------------------------------


def test_localisation_by_hand_and_chance_levels() -> None:
    rng = np.random.default_rng(0)
    s = rng.random((50, 200)) < 0.1
    s[:, 0] = True
    uniform = localisation(np.ones(s.shape), s)
    share = s.mean(axis=1)
    for v in uniform.values():
        np.testing.assert_allclose(v, share)  # a constant map scores chance on all three
    perfect = localisation(s.astype(float) + 1e-3 * rng.random(s.shape), s)
    np.testing.assert_allclose(perfect["rank"], 1.0)
    np.testing.assert_allclose(perfect["pointing"], 1.0)
    assert (perfect["mass"] > 0.98).all()
    empty = localisation(np.ones((1, 4)), np.zeros((1, 4), bool))
    assert all(np.isnan(v).all() for v in empty.values())
    base = baseline_scores(s.reshape(50, 1, 10, 20), np.ones((50, 1), bool), np.zeros(10, bool), seed=7)
    assert abs(np.nanmean(base["random"]["S1"]["mass"]) - share.mean()) < 0.01


def test_localisation_agrees_with_quantus() -> None:
    quantus = pytest.importorskip("quantus")
    rng = np.random.default_rng(3)
    n, h, w = 12, 8, 8
    a = rng.random((n, 1, h, w))  # no ties
    s = (rng.random((n, 1, h, w)) < 0.2).astype(float)
    s[:, 0, 0, 0] = 1.0
    x = rng.random((n, 1, h, w))
    y = np.zeros(n, dtype=int)
    ours = localisation(a.reshape(n, -1), s.reshape(n, -1).astype(bool))
    kw = {"normalise": False, "abs": False, "disable_warnings": True}
    args = {"model": None, "x_batch": x, "y_batch": y, "a_batch": a, "s_batch": s, "channel_first": True}
    theirs = {
        "mass": quantus.RelevanceMassAccuracy(**kw)(**args),
        "rank": quantus.RelevanceRankAccuracy(**kw)(**args),
        "pointing": quantus.PointingGame(**kw)(**args),
    }
    for key, v in theirs.items():
        np.testing.assert_allclose(ours[key], np.asarray(v, dtype=float), rtol=1e-12, err_msg=key)
