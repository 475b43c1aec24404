import math

import numpy as np
import pytest

from sim2d.batch import BatchSim, start_poses
from sim2d.camera import Camera, face_shades
from sim2d.config import CameraConfig, CameraError
from sim2d.follower import scripted_steer
from sim2d.world import World, load_world


def _open_world(height: float = 0.4) -> World:
    return World.from_dict(
        {
            "name": "open",
            "bounds": [0, 0, 20, 20],
            "wall_height": height,
            "floor": {"tile_size": 0.5, "colors": [[200, 0, 0], [0, 0, 200]]},
            "sky_color": [0, 255, 0],
            "start_poses": [{"x": 10, "y": 10, "heading_deg": 0}],
        }
    )


@pytest.mark.parametrize(("height", "zoom"), [(0.4, 1.0), (0.8, 1.0), (0.4, 2.0), (0.8, 1.5)])
def test_wall_band_height_follows_projection(height, zoom):
    world = _open_world(height)
    cfg = CameraConfig(yaw_deg=0.0, width=64, height=64, vertical_zoom=zoom)
    cam = Camera(world, cfg)
    dists = np.array([0.6, 1.0, 1.5, 2.5, 4.0, 7.0])
    poses = np.column_stack([20.0 - dists, np.full(6, 10.0), np.zeros(6)])
    img = cam.render(poses)
    col = img[:, :, 31].astype(int)  # centre column; floor is red/blue, sky green, walls grey
    white = (col[..., 0] == col[..., 1]) & (col[..., 1] == col[..., 2])
    bands = white.sum(axis=1)
    f, cy, h = 32.0 * zoom, cfg.height / 2, cfg.mount_height  # 64 px over 90 degrees: 32 px per unit tangent
    for d, band, col in zip(dists, bands, white, strict=True):
        z = d * math.cos(cam.col_angles[31])
        top, foot = max(cy - f * (height - h) / z, 0), min(cy + f * h / z, cfg.height)
        assert abs(band - (foot - top)) <= 1.0
        rows = np.flatnonzero(col)
        assert abs(rows[0] - math.floor(top)) <= 1 and abs(rows[-1] + 1 - math.ceil(foot)) <= 1
    assert np.all(np.diff(bands) <= 0) and bands[0] > 2 * bands[-1]


def test_sky_rows_are_constant_over_a_run():
    world = load_world("train")
    sim = BatchSim(world, start_poses(world, 4))
    cam = sim.camera
    obs = sim.last
    frames = []
    for t in range(600):
        obs = sim.step(scripted_steer(obs.lidar.sectors))
        if t % 10 == 0:
            frames.append(sim.render())
    imgs = np.concatenate(frames)
    # While alive, every wall the camera sees is at least the collision distance away (it lies inside
    # the lidar's front half-plane), i.e. at least 0.5 * cos(fov/2) deep.
    k = cam.always_sky_rows(0.5 * math.cos(cam.cfg.fov / 2))
    assert k >= 16
    assert np.all(imgs[:, :k] == np.array(world.sky_color, dtype=np.uint8))
    assert not np.all(imgs[:, k + 8 :] == np.array(world.sky_color, dtype=np.uint8))


@pytest.mark.parametrize("zoom", [1.0, 2.0])
def test_floor_tiles_match_an_independent_projection(zoom):
    world = load_world("unseen_hex")
    cfg = CameraConfig(vertical_zoom=zoom)
    cam = Camera(world, cfg)
    rng = np.random.default_rng(3)
    pts = rng.uniform([0.5, 0.5], [9.5, 6.5], (200, 2))
    pts = pts[world.clearance(pts) > 0.4][:40]
    poses = np.column_stack([pts, rng.uniform(-np.pi, np.pi, len(pts))])
    img = cam.render(poses)
    walls = cam.wall_columns(poses)
    f, cx, cy, h = cfg.focal_px, cfg.width / 2, cfg.height / 2, cfg.mount_height
    fy = f * zoom  # the rows' focal length
    checked = agree = 0
    colours = np.array(world.floor_colors, dtype=np.uint8)
    for n, (x, y, th) in enumerate(poses):
        aim = th + cfg.yaw
        fwd, left = np.array([math.cos(aim), math.sin(aim)]), np.array([-math.sin(aim), math.cos(aim)])
        for r in range(int(cy) + 1, cfg.height):
            for c in range(cfg.width):
                if r + 0.5 >= walls["top"][n, c] and r + 0.5 < walls["foot"][n, c]:
                    continue  # a wall pixel
                # camera-frame ray (forward 1, left u, down v) hits the floor at depth h / v
                u, v = (cx - (c + 0.5)) / f, ((r + 0.5) - cy) / fy
                g = np.array([x, y]) + (h / v) * (fwd + u * left)
                parity = (math.floor(g[0] / world.tile_size) + math.floor(g[1] / world.tile_size)) % 2
                checked += 1
                agree += bool(np.all(img[n, r, c] == colours[parity]))
    assert checked > 6000
    assert agree / checked > 0.999


def test_vertical_zoom_changes_the_rows_only():
    # the columns' rays (what each column shows, how far) stay; only the rows' scale changes
    world = load_world("train_cross")
    poses = np.array([[1.0, 1.0, 0.3], [2.0, 1.5, 1.2], [1.5, 2.5, -2.0]])
    plain, zoomed = Camera(world, CameraConfig()), Camera(world, CameraConfig(vertical_zoom=2.0))
    a, b = plain.wall_columns(poses), zoomed.wall_columns(poses)
    np.testing.assert_array_equal(a["distance"], b["distance"])
    np.testing.assert_array_equal(a["segment"], b["segment"])
    hit = a["segment"] >= 0
    np.testing.assert_allclose((b["foot"] - 32)[hit], 2 * (a["foot"] - 32)[hit])
    np.testing.assert_allclose((32 - b["top"])[hit], 2 * (32 - a["top"])[hit])
    assert CameraConfig(vertical_zoom=2.0).vfov_deg == pytest.approx(2 * math.degrees(math.atan(0.5)))
    with pytest.raises(ValueError, match="vertical_zoom: expected a number from 1 to 4"):
        CameraConfig(vertical_zoom=0.0)


@pytest.mark.parametrize(("fov", "yaw"), [(90.0, 45.0), (100.0, 45.0), (96.0, 42.0)])
def test_the_frame_edges_lie_where_view_deg_says(fov, yaw):
    # the outermost columns' rays point half a column (at the frame's edge) inside view_deg's bearings
    cfg = CameraConfig(fov_deg=fov, yaw_deg=yaw)
    cam = Camera(load_world("train"), cfg)
    right, left = cfg.view_deg
    assert left - right == pytest.approx(fov) and (left + right) / 2 == pytest.approx(yaw)
    half_column = math.degrees(math.atan(cam.w / 2 / cam.f) - math.atan((cam.w / 2 - 0.5) / cam.f))
    assert yaw + math.degrees(cam.col_angles[0]) == pytest.approx(left - half_column)
    assert yaw + math.degrees(cam.col_angles[-1]) == pytest.approx(right + half_column)
    for bad in (0.0, 180.0, float("nan")):
        with pytest.raises(ValueError, match="fov_deg: expected"):
            CameraConfig(fov_deg=bad)


def test_faces_of_different_orientation_get_distinct_shades():
    world = load_world("train")
    shades = face_shades(world.segment_normals[:4], CameraConfig())
    assert len(np.unique(shades.round(6))) == 4
    assert shades.min() >= CameraConfig().ambient and shades.max() <= 1.0
    img = Camera(world).render(np.array([[1.5, 2.4, 0.3]]))
    wall_greys = {tuple(p) for p in img.reshape(-1, 3) if p[0] == p[1] == p[2] and p[0] > 60}
    assert len(wall_greys) >= 2  # a corner of the block shows as two shades


def test_supersampling_keeps_size_and_smooths():
    world = load_world("train")
    pose = np.array([[3.0, 2.4, 0.0]])
    plain = Camera(world, CameraConfig()).render(pose)
    smooth = Camera(world, CameraConfig(supersample=2)).render(pose)
    assert plain.shape == smooth.shape
    assert len(np.unique(smooth.reshape(-1, 3), axis=0)) > len(np.unique(plain.reshape(-1, 3), axis=0))


def test_a_supersampled_pixel_is_the_rounded_mean_of_its_block():
    # the reference: render at ss times the size (supersample 1, the focal length scaled with it: the
    # same rays) and average each ss x ss block of bytes by hand
    world = load_world("train")
    poses = np.array([[3.0, 2.4, 0.0], [1.2, 1.0, 2.0]])
    for ss in (2, 3):
        small = Camera(world, CameraConfig(supersample=ss), backend="numpy").render(poses).astype(int)
        big = Camera(world, CameraConfig(width=64 * ss, height=64 * ss), backend="numpy").render(poses).astype(int)
        block = big.reshape(2, 64, ss, 64, ss, 3).sum(axis=(2, 4))
        np.testing.assert_array_equal(small, (block + ss * ss // 2) // (ss * ss))


@pytest.mark.parametrize(
    ("name", "ss", "zoom"),
    [("train", 1, 1.0), ("unseen_hex", 1, 1.0), ("train", 2, 1.0), ("unseen_hex", 3, 1.0), ("train_cross", 2, 2.0)],
)
def test_compiled_render_is_bit_identical_to_numpy(name, ss, zoom):
    pytest.importorskip("numba")
    world = load_world(name)
    rng = np.random.default_rng(3)
    lo, hi = world.segments[:, :2].min(0) - 1.0, world.segments[:, :2].max(0) + 1.0
    n = 200  # some robots outside the walls and against them, headings well past +-pi
    poses = np.c_[rng.uniform(lo[0], hi[0], n), rng.uniform(lo[1], hi[1], n), rng.uniform(-20, 20, n)]
    cfg = CameraConfig(supersample=ss, vertical_zoom=zoom)
    ref = Camera(world, cfg, backend="numpy").render(poses)
    cam = Camera(world, cfg, backend="numba")
    np.testing.assert_array_equal(cam.render(poses), ref)
    buf = np.full((n, *ref.shape[1:]), 7, dtype=np.uint8)
    assert cam.render(poses, out=buf) is buf
    np.testing.assert_array_equal(buf, ref)
    numpy_buf = np.zeros_like(buf)
    assert Camera(world, cfg, backend="numpy").render(poses, out=numpy_buf) is numpy_buf
    np.testing.assert_array_equal(numpy_buf, ref)
    with pytest.raises(ValueError, match="out"):
        cam.render(poses, out=buf[:, :, :, :2])
    with pytest.raises(ValueError, match="out"):
        cam.render(poses[:3], out=buf)


@pytest.mark.parametrize(("size", "zoom"), [(32, 1.0), (64, 1.0), (96, 1.0), (64, 2.0)])
def test_depth_interval_is_where_the_rendered_wall_rows_stay_the_same(size, zoom):
    # the reference is the renderer itself: a wall straight ahead moved to just inside the interval
    # draws the centre column's wall rows exactly as at the depth itself, just outside it does not
    world = _open_world(0.4)
    cam = Camera(world, CameraConfig(yaw_deg=0.0, width=size, height=size, vertical_zoom=zoom))
    c = size // 2 - 1

    def rows(depth: float) -> np.ndarray:
        img = cam.render(np.array([[20.0 - depth, 10.0, 0.0]]))[0, :, c].astype(int)
        return (img[:, 0] == img[:, 1]) & (img[:, 1] == img[:, 2])  # grey walls; red/blue floor, green sky

    seg = cam.wall_columns(np.array([[17.0, 10.0, 0.0]]))["segment"][0, c]
    for depth in [0.7, 1.3, 2.2, 3.0, 4.5, 6.0]:
        z = depth  # the wall is straight ahead, so the pose's distance to it is the perpendicular depth
        lo, hi = (float(v[0]) for v in cam.depth_interval(np.array([z]), np.array([seg])))
        assert lo < z < hi
        same = rows(z)
        assert np.array_equal(rows(lo * 1.0005), same) and np.array_equal(rows(hi * 0.9995), same)
        assert not np.array_equal(rows(lo * 0.995), same)
        if np.isfinite(hi) and hi < 15:
            assert not np.array_equal(rows(hi * 1.005), same)
    lo, hi = cam.depth_interval(np.array([2.0]), np.array([-1]))
    assert lo[0] == 0.0 and hi[0] == np.inf  # no wall: any depth


@pytest.mark.parametrize(
    ("field", "value", "problem"),
    [
        ("width", 0, "expected 1 to 4096 pixels"),
        ("height", 5000, "expected 1 to 4096 pixels"),
        ("width", 64.0, "expected a whole number"),
        ("supersample", True, "expected a whole number"),
        ("supersample", 5, "expected an integer from 1 to 4"),
        ("vertical_zoom", 0.5, "expected a number from 1 to 4"),
        ("vertical_zoom", float("inf"), "expected a number from 1 to 4"),
        ("fov_deg", 151.0, "expected above 0 and at most 150 degrees"),
        ("yaw_deg", float("nan"), "expected a finite number"),
        ("yaw_deg", "left", "expected a finite number"),
        ("mount_height", 0.0, "expected a height above the floor"),
        ("ambient", 1.5, "expected a shade from 0 to 1"),
    ],
)
def test_every_camera_setting_is_checked_once_with_its_field_named(field, value, problem):
    with pytest.raises(CameraError, match=f"^{field}: {problem}") as info:
        CameraConfig(**{field: value})
    assert info.value.field == field and info.value.problem.startswith(problem)
    # numpy's integers and floats are whole numbers and numbers (a manifest read through numpy)
    assert CameraConfig(width=np.int64(32), height=np.int64(32), fov_deg=np.float32(100.0)).width == 32
