import math

import numpy as np
import pymunk
import pytest

from sim2d.batch import BatchSim
from sim2d.config import AuxSensorConfig, LidarConfig
from sim2d.geometry import point_segment_distance
from sim2d.physics import build_static_space
from sim2d.raycast import (
    BeamCaster,
    Walls,
    cast_beams,
    cast_rays,
    numba_available,
    resolve_backend,
    rotated_directions,
)
from sim2d.world import available_worlds, load_world

BACKENDS = ["numpy", pytest.param("numba", marks=pytest.mark.skipif(not numba_available(), reason="no numba"))]


def pymunk_ranges(space, origins, dirs, reach):
    """Distance to the first wall along each ray (R, 2) by pymunk's segment_query_first (inf: none)."""
    out = np.empty(len(dirs))
    for i, (p, d) in enumerate(zip(np.broadcast_to(origins, dirs.shape), dirs, strict=True)):
        end = (p[0] + reach * d[0], p[1] + reach * d[1])
        q = space.segment_query_first((p[0], p[1]), end, 0.0, pymunk.ShapeFilter())
        out[i] = np.inf if q is None else q.alpha * reach
    return out


def _world_from_segments(segments):
    """A pymunk space of bare segments (a soup: crossing, touching, any slope)."""
    space = pymunk.Space()
    for ax, ay, bx, by in segments:
        space.add(pymunk.Segment(space.static_body, (ax, ay), (bx, by), 0.0))
    return space


def _soup(rng, n=70, size=10.0):
    a = rng.uniform(0, size, (n, 2))
    length = rng.uniform(0.2, 3.0, n)[:, None]
    ang = rng.uniform(-np.pi, np.pi, n)
    b = a + length * np.column_stack([np.cos(ang), np.sin(ang)])
    vert, horiz = np.arange(n) % 5 == 0, np.arange(n) % 5 == 1  # axis-aligned ones
    b[vert, 0] = a[vert, 0]
    b[horiz, 1] = a[horiz, 1]
    a[vert][::2, 0] = a[vert][1::2, 0][: len(a[vert][::2])]  # some on one line
    a[2::7] = b[1::7][: len(a[2::7])]  # chains sharing an end point
    return np.column_stack([a, b])


@pytest.mark.parametrize("backend", BACKENDS)
@pytest.mark.parametrize("name", available_worlds())
def test_vectorised_rays_agree_with_pymunk(name, backend):
    world = load_world(name)
    space = build_static_space(world)
    rng = np.random.default_rng(7)
    x0, y0, x1, y1 = world.bounds
    pts = np.column_stack([rng.uniform(x0, x1, 6000), rng.uniform(y0, y1, 6000)])
    pts = pts[world.clearance(pts) > 0.05][:3000]
    ang = rng.uniform(-np.pi, np.pi, len(pts))
    reach = 50.0
    dist, seg = cast_rays(pts, ang, world.segments, max_range=reach, backend=backend)
    ref = pymunk_ranges(space, pts, np.column_stack([np.cos(ang), np.sin(ang)]), reach)
    assert len(pts) >= 2000
    assert np.all(np.isfinite(ref))  # closed worlds: every ray hits something
    assert np.max(np.abs(dist - ref)) < 1e-9
    # the segment reported is the one the ray hits
    a, b = world.segments[seg, :2], world.segments[seg, 2:]
    hit = pts + dist[:, None] * np.column_stack([np.cos(ang), np.sin(ang)])
    cross = (b[:, 0] - a[:, 0]) * (hit[:, 1] - a[:, 1]) - (b[:, 1] - a[:, 1]) * (hit[:, 0] - a[:, 0])
    assert np.max(np.abs(cross)) < 1e-8


@pytest.mark.parametrize("backend", BACKENDS)
def test_max_range_and_misses(backend):
    seg = np.array([[2.0, -1.0, 2.0, 1.0]])
    d, k = cast_rays(np.zeros((3, 2)), np.array([0.0, np.pi, 0.0]), seg, max_range=5.0, backend=backend)
    assert d[0] == pytest.approx(2.0) and k[0] == 0
    assert np.isinf(d[1]) and k[1] == -1
    d, k = cast_rays(np.zeros((1, 2)), np.array([0.0]), seg, max_range=1.5, backend=backend)
    assert np.isinf(d[0]) and k[0] == -1


# --- a ray that starts on a wall's line and runs along it (issue 13, defect 2) -------------------
@pytest.mark.parametrize("backend", BACKENDS)
def test_train_pose_on_the_block_line_reads_the_corner(backend):
    """x = 2.5 is the line of the block's left side; beam 0 (89.5 deg left of a 0.5 deg heading) runs up
    along it and meets the block's corner (2.5, 3.2), 0.8 m ahead. It used to read 0."""
    world = load_world("train")
    pose = np.array([[2.5, 2.4, math.radians(0.5)]])
    obs = BatchSim(world, pose, backend=backend).last
    assert obs.lidar.ranges[0, 0] == pytest.approx(0.8, abs=1e-9)
    assert obs.lidar.sectors[0, 0] == pytest.approx(0.8, abs=1e-9)
    assert obs.alive[0] and not obs.failure.collision[0]
    lid = LidarConfig()
    dirs = rotated_directions(pose[:, 2], lid.beam_angles)
    ref = pymunk_ranges(build_static_space(world), pose[0, :2], dirs, lid.max_range)
    finite = np.isfinite(ref)
    assert np.array_equal(finite, np.isfinite(obs.lidar.ranges[0]))
    assert np.max(np.abs(obs.lidar.ranges[0][finite] - ref[finite])) < 1e-9


def _on_line_poses(world, rng, n, axis_aligned):
    """Poses (n, 3) in free space exactly on the line of a wall segment, one lidar beam parallel to the
    wall; with the beam's index (n,) and its ideal direction (n, 2)."""
    seg = world.segments
    e = seg[:, 2:] - seg[:, :2]
    aligned = (e[:, 0] == 0) | (e[:, 1] == 0)
    pick = np.flatnonzero(aligned if axis_aligned else ~aligned)
    rel = LidarConfig().beam_angles
    poses, beams, ideal = [], [], []
    for _ in range(50 * n):
        if len(poses) == n or len(pick) == 0:
            break
        k = rng.choice(pick)
        p = seg[k, :2] + rng.uniform(-1.0, 2.0) * e[k]  # exact on the line when the wall is axis-aligned
        if world.clearance(p[None])[0] < 0.05:
            continue
        along = e[k] / np.linalg.norm(e[k]) * rng.choice([-1.0, 1.0])
        j = int(rng.integers(len(rel)))
        poses.append([p[0], p[1], math.atan2(along[1], along[0]) - rel[j]])
        beams.append(j)
        ideal.append(np.round(along, 15) if axis_aligned else along)
    if len(poses) < n:
        pytest.skip(
            f"{world.name}: no free space on the lines of its {'axis-aligned' if axis_aligned else 'slanted'} walls"
        )
    return np.array(poses), np.array(beams), np.array(ideal)


@pytest.mark.parametrize("backend", BACKENDS)
@pytest.mark.parametrize("name", available_worlds())
def test_beams_along_a_wall_line_agree_with_pymunk(name, backend):
    """Robots exactly on the line of an axis-aligned wall with a beam parallel to it (within rounding):
    every beam agrees with pymunk, the parallel one with pymunk's ray along the exact wall direction."""
    world = load_world(name)
    space = build_static_space(world)
    rng = np.random.default_rng(13)
    poses, beams, ideal = _on_line_poses(world, rng, 60, axis_aligned=True)
    rel = LidarConfig().beam_angles
    reach = 50.0
    ranges = cast_beams(poses, rel, world.segments, reach, backend=backend)
    for i, pose in enumerate(poses):
        dirs = rotated_directions(pose[None, 2], rel)
        dirs[beams[i]] = ideal[i]
        ref = pymunk_ranges(space, pose[:2], dirs, reach)
        assert np.all(np.isfinite(ref))
        assert np.max(np.abs(ranges[i] - ref)) < 1e-9, (i, pose, beams[i])
    # the parallel beams, rounded and exact, read the same
    along, _ = cast_rays(poses[:, :2], None, world.segments, reach, dirs=ideal, backend=backend)
    assert np.max(np.abs(along - ranges[np.arange(len(poses)), beams])) < 1e-9


@pytest.mark.parametrize("backend", BACKENDS)
@pytest.mark.parametrize("name", available_worlds())
def test_beams_along_any_wall_line_never_read_nearer_than_the_wall(name, backend):
    """On any wall's line, slanted ones included (not exactly representable there): no beam reads less
    than the distance to the nearest wall, so no false collision."""
    world = load_world(name)
    rng = np.random.default_rng(17)
    e = world.segments[:, 2:] - world.segments[:, :2]
    obstacle = np.arange(len(e)) < len(e) - 4  # the last four are the outer walls: no free space on their lines
    kinds = {bool(np.all(k != 0)) for k in e[obstacle]}  # True: slanted
    for slanted in sorted(kinds):
        poses, _, _ = _on_line_poses(world, rng, 200, axis_aligned=not slanted)
        lid = LidarConfig()
        obs = BatchSim(world, poses, backend=backend).last
        clearance = world.clearance(poses[:, :2])
        assert np.all(obs.lidar.ranges.min(axis=1) >= clearance - 1e-9)
        expect_collision = clearance < 0.5  # the nearest wall within the collision distance
        seen = obs.lidar.ranges.min(axis=1) < lid.max_range
        assert np.all(obs.failure.collision[seen] <= expect_collision[seen] | (clearance[seen] < 0.5))


# --- the compiled caster against the numpy reference ------------------------------------------
numba_only = pytest.mark.skipif(not numba_available(), reason="no numba")


@numba_only
def test_numba_equals_numpy_on_a_segment_soup():
    """Many walls (so the compiled caster uses its grid: culls by distance and prunes beams by angle, or
    walks each beam through the cells), crossing, touching, on shared lines, robots inside and outside
    the grid; lidar, auxiliary, evenly spaced beam sets around the back (+-pi) and uneven ones: the same
    ranges bit for bit, and pymunk's to 1e-9 m."""
    assert Walls(_soup(np.random.default_rng(3))).grid.nx > 0
    rng = np.random.default_rng(3)
    segs = _soup(rng)
    walls = Walls(segs)
    space = _world_from_segments(segs)
    poses = np.column_stack([rng.uniform(-1, 11, (300, 2)), rng.uniform(-20, 20, 300)])
    # some robots on the lines of axis-aligned walls, some exactly at end points
    e = segs[:, 2:] - segs[:, :2]
    vert = np.flatnonzero(e[:, 0] == 0)
    poses[:40, 0] = segs[vert[np.arange(40) % len(vert)], 0]
    poses[40:60, :2] = segs[np.arange(20), 2:]
    # pymunk reads ~0 from a start exactly on a segment (its own rounding puts it just off), where this
    # caster never hits a segment its ray starts on: no robot stands inside a wall, so compare elsewhere
    off_walls = np.flatnonzero(point_segment_distance(poses[:, :2], segs).min(axis=1) > 1e-6)
    assert len(off_walls) > 250
    sets = [
        (LidarConfig().beam_angles, 3.0),
        (AuxSensorConfig().angles, 5.0),
        (np.linspace(np.pi, -np.pi, 90, endpoint=False), 4.0),
        (np.linspace(-np.pi, np.pi, 360), 2.0),
        (np.linspace(2.0, 3.1, 40), np.inf),
        (np.sort(rng.uniform(-4, 4, 60)), 4.0),  # uneven: each beam walks the grid
    ]
    for rel, reach in sets:
        fast = cast_beams(poses, rel, walls, reach, backend="numba")
        ref = cast_beams(poses, rel, walls, reach, backend="numpy")
        np.testing.assert_array_equal(fast, ref)
        for k in off_walls[::6]:
            pm = pymunk_ranges(space, poses[k, :2], rotated_directions(poses[k : k + 1, 2], rel), min(reach, 50.0))
            pm[pm > reach] = np.inf
            finite = np.isfinite(pm)
            assert np.array_equal(finite, np.isfinite(fast[k])), (k, rel[:2])
            assert np.max(np.abs(fast[k][finite] - pm[finite]), initial=0.0) < 1e-9


@numba_only
@pytest.mark.parametrize("name", available_worlds())
def test_numba_rays_equal_numpy(name):
    world = load_world(name)
    rng = np.random.default_rng(5)
    pts = np.column_stack([rng.uniform(-1, 11, 4000), rng.uniform(-1, 9, 4000)])
    ang = rng.uniform(-4, 4, 4000)
    for reach in (np.inf, 2.0):
        d1, k1 = cast_rays(pts, ang, world.segments, reach, backend="numba")
        d2, k2 = cast_rays(pts, ang, world.segments, reach, backend="numpy")
        np.testing.assert_array_equal(d1, d2)
        np.testing.assert_array_equal(k1, k2)
    d1, k1 = cast_rays(pts, ang, world.segments, with_segment=False, backend="numba")
    assert np.all(k1 == -1)


@numba_only
def test_fast_atan2_is_within_its_bound():
    from sim2d.raycast_numba import fast_atan2

    rng = np.random.default_rng(0)
    pts = np.concatenate([rng.normal(size=(50000, 2)), [[0.0, 1.0], [-1.0, 0.0], [-1.0, -0.0], [1e-300, -1.0]]])
    err = [abs(math.remainder(fast_atan2(y, x) - math.atan2(y, x), 2 * math.pi)) for x, y in pts]  # -pi == pi
    assert max(err) < 2.5e-4  # the kernel widens angular extents by 1e-3 rad


def test_backend_names(monkeypatch):
    assert resolve_backend("numpy") == "numpy"
    with pytest.raises(ValueError, match="backend"):
        resolve_backend("cuda")
    monkeypatch.setenv("SIM2D_RAYCAST", "numpy")
    assert resolve_backend(None) == "numpy"


@pytest.mark.parametrize("backend", BACKENDS)
def test_no_walls_no_beams_no_robots(backend):
    seg = np.array([[1.0, -1.0, 1.0, 1.0]])
    assert np.all(np.isinf(BeamCaster(np.zeros(3), np.zeros((0, 4)), 1.0, backend)(np.zeros((2, 3)))))
    assert BeamCaster(np.zeros(0), seg, 1.0, backend)(np.zeros((2, 3))).shape == (2, 0)
    assert BeamCaster(np.zeros(3), seg, 1.0, backend)(np.zeros((0, 3))).shape == (0, 3)
