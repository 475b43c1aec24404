"""sim2d.generate: seeded random worlds, checked by the world validation and measured by the ray caster.

The generator reports where its corridors and pockets are; their widths are measured here with
:func:`sim2d.raycast.cast_rays` across them, and the clearance between different walls with rays
along every wall's normal and fans from every vertex, not read from the generator's own numbers.
"""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from sim2d.appearance import AppearanceRanges, Look
from sim2d.batch import BatchSim
from sim2d.config import CameraConfig
from sim2d.generate import CORRIDOR, GeneratedWorld, generate_world, random_world, write_world
from sim2d.raycast import cast_rays
from sim2d.starts import AHEAD_CLEARANCE
from sim2d.world import World, WorldError, load_world

SEEDS = range(200)
ROUND_TRIP = SEEDS[::10]  # 20 of them through a world file
#: Ray-measured widths may exceed the stated range by this much (the vertices are rounded to 0.1 mm).
TOL = 1e-3
#: wall_poses' default clearance (lo, hi): the distances from the wall its poses are drawn at.
START_CLEARANCE = (0.6, 1.1)


@pytest.fixture(scope="module")
def drawn() -> list[GeneratedWorld]:
    return [generate_world(seed) for seed in SEEDS]


def _owners(world: World) -> np.ndarray:
    """Per wall segment, the index of its obstacle (-1: the arena's outer walls)."""
    parts = [np.full(len(o.polygon), i) for i, o in enumerate(world.obstacles)]
    return np.concatenate([*parts, np.full(4, -1)])


def _cast(world: World, origins: np.ndarray, dirs: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    return cast_rays(np.asarray(origins, dtype=float), None, world.segments, dirs=np.asarray(dirs, dtype=float))


def _across(world: World, points: np.ndarray, normal: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Width through each point along ``normal`` (both ways to the first wall), and the two walls hit."""
    n = len(points)
    dirs = np.vstack([np.tile(normal, (n, 1)), np.tile(-normal, (n, 1))])
    d, k = _cast(world, np.concatenate([points, points]), dirs)
    return d[:n] + d[n:], k[:n], k[n:]


def _check_corridors(g: GeneratedWorld, lo: float, hi: float) -> None:
    w = g.world
    owners, seg = _owners(w), w.segments
    assert len(g.corridors) == 3 * len(w.obstacles) + 1, g.seed  # 4 to the arena per block, 1 between neighbours
    fractions = np.array([0.05, 0.25, 0.5, 0.75, 0.95])[:, None]
    for c in g.corridors:
        a, b, normal = np.array(c.a), np.array(c.b), np.array(c.normal)
        width, k_fwd, k_back = _across(w, a + fractions * (b - a), normal)
        assert np.all((width >= lo - TOL) & (width <= hi + TOL)), (g.seed, c, width)
        assert np.allclose(width, c.width, atol=TOL), (g.seed, c, width)
        assert np.all(owners[k_fwd] != owners[k_back]), (g.seed, c)  # two different walls
        for k in (k_fwd, k_back):  # both run along the corridor: parallel walls
            along = seg[k, 2:] - seg[k, :2]
            assert np.all(np.abs(along @ normal) <= 1e-3 * np.linalg.norm(along, axis=1)), (g.seed, c)


def _check_pockets(g: GeneratedWorld, lo: float, hi: float) -> None:
    w = g.world
    owners = _owners(w)
    names = [o.name for o in w.obstacles]
    for p in g.pockets:
        a, b, inward = np.array(p.a), np.array(p.b), np.array(p.inward)
        mouth, across = (a + b) / 2, (b - a) / np.linalg.norm(b - a)
        points = mouth + np.array([[0.05], [0.5], [0.95]]) * p.depth * inward
        width, k1, k2 = _across(w, points, across)
        assert np.all((width >= lo - TOL) & (width <= hi + TOL)), (g.seed, p, width)
        assert set(owners[k1]) == set(owners[k2]) == {names.index(p.block)}, (g.seed, p)
        d, k = _cast(w, np.array([mouth, mouth]), np.array([inward, -inward]))
        assert d[0] >= p.depth - TOL and owners[k[0]] == names.index(p.block), (g.seed, p)  # its end
        assert d[1] >= lo - TOL, (g.seed, p)  # it opens onto a passage at least a corridor wide


def _check_apart(g: GeneratedWorld, lo: float) -> None:
    """Rays along every wall's normal, and fans from every vertex, reach no other wall nearer than ``lo``."""
    w = g.world
    owners, seg = _owners(w), w.segments
    t = np.array([0.02, 0.25, 0.5, 0.75, 0.98])
    origins = (seg[:, None, :2] + t[None, :, None] * (seg[:, None, 2:] - seg[:, None, :2])).reshape(-1, 2)
    normals = np.repeat(w.segment_normals, len(t), axis=0)
    d, _ = _cast(w, origins + 1e-6 * normals, normals)  # off the wall's line by rounding, the wall itself is hit
    assert d.min() >= lo - TOL, (g.seed, d.min())  # across a corridor, a pocket, or to the far wall
    angles = np.deg2rad(np.arange(0.0, 360.0, 2.0))
    fan = np.column_stack([np.cos(angles), np.sin(angles)])
    d, k = _cast(w, np.repeat(seg[:, :2], len(fan), axis=0), np.tile(fan, (len(seg), 1)))
    other = owners[k] != np.repeat(owners, len(fan))  # a first hit on the vertex's own block is inside it
    assert d[other].min() >= lo - TOL, (g.seed, d[other].min())


def test_every_world_loads_and_a_world_file_gives_it_back(drawn: list[GeneratedWorld], tmp_path: Path) -> None:
    for g in drawn:
        w = g.world
        again = World.from_dict(json.loads(json.dumps(w.to_dict())))  # the world-file validation
        assert again.to_dict() == w.to_dict()
        assert w.name == f"random_{g.seed}" and w.outer_walls and 1 <= len(w.obstacles) <= 2
        x0, y0, x1, y1 = w.bounds
        assert 6.0 <= x1 - x0 <= 16.0 and 8.0 <= y1 - y0 <= 9.5, w.bounds  # the shipped worlds: 8 to 10 m
        assert AppearanceRanges().outside(Look.of(w, CameraConfig())) == [], g.seed
    for seed in ROUND_TRIP:
        g = drawn[seed]
        path = write_world(g.world, tmp_path / f"w{seed}.json", g.description)
        loaded = load_world(path)
        assert loaded.to_dict() == g.world.to_dict()
        assert np.array_equal(loaded.segments, g.world.segments)
        assert json.loads(path.read_text())["description"] == g.description
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted(f"w{s}.json" for s in ROUND_TRIP)  # no temp files


def test_start_poses_lie_beside_a_wall(drawn: list[GeneratedWorld]) -> None:
    """At least 2 poses, each as wall_poses draws them: clear of every wall by its smallest clearance,
    a block's wall on the left within its largest, alive, and no wall close ahead."""
    rel = np.deg2rad(np.arange(0.0, 181.0))  # the left half, from straight ahead to straight behind
    for g in drawn:
        w = g.world
        poses = np.array([[p.x, p.y, p.theta] for p in w.start_poses])
        assert len(poses) >= 2
        assert w.clearance(poses[:, :2]).min() >= START_CLEARANCE[0] * 0.999 - TOL, g.seed
        heading = poses[:, 2:3] + rel[None, :]
        dirs = np.column_stack([np.cos(heading.ravel()), np.sin(heading.ravel())])
        d, k = _cast(w, np.repeat(poses[:, :2], len(rel), axis=0), dirs)
        d = np.where(_owners(w)[k] >= 0, d, np.inf).reshape(len(poses), -1)  # obstacles only
        assert d.min(axis=1).max() <= START_CLEARANCE[1] + TOL, g.seed
        first = BatchSim(w, poses).last
        assert first.alive.all(), g.seed
        assert first.lidar.sectors[:, 3:5].min() >= AHEAD_CLEARANCE - 0.01, g.seed


def test_corridors_and_pockets_are_as_wide_as_asked_by_the_ray_caster(drawn: list[GeneratedWorld]) -> None:
    lo, hi = CORRIDOR
    for g in drawn:
        _check_corridors(g, lo, hi)
        _check_pockets(g, lo, hi)
    pockets = [p for g in drawn for p in g.pockets]
    assert len(pockets) > 50 and 0 < sum(p.round_end for p in pockets) < len(pockets)


def test_different_walls_are_a_corridor_apart_by_the_ray_caster(drawn: list[GeneratedWorld]) -> None:
    for g in drawn:
        _check_apart(g, CORRIDOR[0])


def test_the_blocks_have_oblique_curved_and_concave_walls(drawn: list[GeneratedWorld]) -> None:
    blocks = [o.polygon for g in drawn for o in g.world.obstacles]
    counts = {"concave": 0, "oblique": 0, "curved": 0}
    for p in blocks:
        e_in, e_out = p - np.roll(p, 1, axis=0), np.roll(p, -1, axis=0) - p
        cross = e_in[:, 0] * e_out[:, 1] - e_in[:, 1] * e_out[:, 0]
        turn = np.degrees(np.arctan2(cross, np.sum(e_in * e_out, axis=1)))
        direction = np.degrees(np.arctan2(e_out[:, 1], e_out[:, 0])) % 90.0
        counts["concave"] += bool(np.any(turn < -1.0))  # a reflex vertex (counter-clockwise outline)
        counts["oblique"] += bool(np.any(np.minimum(direction, 90.0 - direction) > 5.0))
        counts["curved"] += bool(np.sum((turn > 1.0) & (turn < 20.0)) >= 3)  # chords of an arc
    assert all(n >= len(blocks) // 5 for n in counts.values()), counts


@pytest.mark.parametrize(("blocks", "corridor"), [(3, CORRIDOR), (1, (1.5, 1.5)), (2, (3.5, 4.0)), (None, (2.0, 2.2))])
def test_the_options_hold_by_the_ray_caster(blocks: int | None, corridor: tuple[float, float]) -> None:
    for seed in range(10):
        g = generate_world(seed, blocks=blocks, corridor=corridor)
        if blocks is not None:
            assert len(g.world.obstacles) == blocks
        _check_corridors(g, *corridor)
        _check_pockets(g, *corridor)
        _check_apart(g, corridor[0])


def test_a_seed_gives_one_file_and_seeds_differ(drawn: list[GeneratedWorld], tmp_path: Path) -> None:
    first = write_world(random_world(3), tmp_path / "a.json", generate_world(3).description)
    second = write_world(random_world(3), tmp_path / "b.json", generate_world(3).description)
    assert first.read_bytes() == second.read_bytes()
    a, b = generate_world(3), generate_world(3)
    assert (a.world.to_dict(), a.corridors, a.pockets) == (b.world.to_dict(), b.corridors, b.pockets)
    geometry = {tuple(np.concatenate([o.polygon.ravel() for o in g.world.obstacles]).round(3)) for g in drawn}
    assert len(geometry) == len(drawn)
    looks = {(g.world.floor_colors, g.world.sky_color) for g in drawn}
    assert len(looks) == len(drawn)


@pytest.mark.parametrize(
    ("kwargs", "named"),
    [
        ({"seed": -1}, "seed: expected a non-negative integer below 2**63, got -1"),
        ({"seed": 1.5}, "got 1.5"),
        ({"seed": "7"}, "got '7'"),
        ({"seed": True}, "got True"),
        ({"seed": 2**63}, f"got {2**63}"),
        (
            {"seed": 0, "corridor": (3.0, 2.0)},
            "corridor: expected (min, max) with 1.5 <= min <= max <= 4 m, got (3.0, 2.0)",
        ),
        ({"seed": 0, "corridor": (1.0, 2.0)}, "got (1.0, 2.0)"),
        ({"seed": 0, "corridor": (2.0, float("nan"))}, "got (2.0, nan)"),
        ({"seed": 0, "corridor": "23"}, "got '23'"),
        ({"seed": 0, "blocks": 0}, "blocks: expected an integer from 1 to 3 (or None: drawn), got 0"),
        ({"seed": 0, "blocks": 4}, "got 4"),
        ({"seed": 0, "starts": 1}, "starts: expected an integer from 2 to 100, got 1"),
    ],
)
def test_an_impossible_request_is_refused_in_one_line(kwargs: dict, named: str) -> None:
    with pytest.raises(ValueError) as e:
        random_world(**kwargs)
    assert named in str(e.value) and "\n" not in str(e.value)


def test_write_world_refuses_a_folder_and_a_missing_folder(tmp_path: Path) -> None:
    world = random_world(1)
    with pytest.raises(IsADirectoryError):
        write_world(world, tmp_path)
    with pytest.raises(FileNotFoundError):
        write_world(world, tmp_path / "missing" / "w.json")
    assert list(tmp_path.iterdir()) == []  # no temporary file left behind


# --- the CLI verb, in a fresh interpreter (as tests/test_cli_fresh.py runs every verb) ----------------
def _xfuzzy(*args: str | Path, cwd: Path) -> subprocess.CompletedProcess[str]:
    cmd = [sys.executable, "-m", "xfuzzy.cli", *map(str, args)]
    return subprocess.run(cmd, cwd=cwd, capture_output=True, text=True, timeout=120, check=False)


def test_cli_world_writes_the_seeds_world(tmp_path: Path) -> None:
    out = tmp_path / "w.json"
    res = _xfuzzy("world", "--random", "11", "--blocks", "2", "--out", out, cwd=tmp_path)
    assert res.returncode == 0, res.stderr
    lines = res.stdout.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith(f"wrote {out}: world 'random_11_b2', 2 block(s)"), lines
    assert load_world(out).to_dict() == random_world(11, blocks=2).to_dict()
    again = _xfuzzy("world", "--random", "11", "--blocks", "2", "--out", out, cwd=tmp_path)
    assert again.returncode == 2 and "exists; pass --force" in again.stderr


@pytest.mark.parametrize(
    ("argv", "said"),
    [
        (["--random", "-3"], "--random: expected a non-negative integer below 2**63, got -3"),
        (["--random", "seven"], "--random: expected an integer, got 'seven'"),
        (["--random", "2.5"], "--random: expected an integer, got '2.5'"),
        (["--random", "1", "--blocks", "9"], "--blocks: expected an integer from 1 to 3"),
        (["--random", "1", "--corridor", "3", "2"], "--corridor: expected (min, max) with 1.5 <= min <= max"),
        (["--random", "1", "--out", "missing/w.json"], "--out missing/w.json: no such folder missing"),
        (["--random", "1", "--out", "."], "--out .: is a folder"),
    ],
)
def test_cli_world_refuses_bad_input_in_one_line(tmp_path: Path, argv: list[str], said: str) -> None:
    if "--out" not in argv:
        argv = [*argv, "--out", "w.json"]
    res = _xfuzzy("world", *argv, cwd=tmp_path)
    lines = res.stderr.strip().splitlines()
    assert res.returncode == 2 and len(lines) == 1, res.stderr
    assert lines[0].startswith("xfuzzy world: error: ") and said in lines[0], lines[0]
    assert list(tmp_path.iterdir()) == []  # nothing written


def test_load_world_draws_a_generated_world_by_its_name() -> None:
    assert load_world("random_12").to_dict() == random_world(12).to_dict()
    with pytest.raises(WorldError, match="random_<seed>"):
        load_world("random_twelve")
