"""The map-aware teacher: its look-ahead against the simulator, its driving, its evaluation and CLI."""

from __future__ import annotations

import json
import subprocess
import sys
from dataclasses import replace

import numpy as np
import pytest

from sim2d import BatchSim, FailureConfig, SimConfig, load_world
from sim2d.distance_field import DistanceField
from sim2d.raycast import cast_beams
from sim2d.starts import wall_poses
from xfuzzy.control import teacher_kernels as kernels
from xfuzzy.control.evaluate import EvalConfig, evaluate
from xfuzzy.control.following import FOLLOWING_TARGET
from xfuzzy.control.rollout import LidarInput, RolloutConfig
from xfuzzy.control.teacher import Teacher, TeacherConfig, arc_poses, drive, evaluate_teacher
from xfuzzy.fuzzy.tsk import TSK


def test_the_compiled_lookup_is_the_fields_own() -> None:
    w = load_world("unseen_l")
    field = DistanceField(w)
    rng = np.random.default_rng(1)
    x0, y0, x1, y1 = w.bounds
    pts = np.c_[rng.uniform(x0 - 1, x1 + 1, 500), rng.uniform(y0 - 1, y1 + 1, 500)]
    compiled = [kernels.sample(field.values, field.x0, field.y0, field.inv_resolution, x, y) for x, y in pts]
    np.testing.assert_allclose(compiled, field(pts), rtol=0, atol=1e-12)


def test_a_marched_beam_reads_what_the_lidar_reads() -> None:
    """S1's beams marched through the field against the simulator's ray caster at the same poses."""
    w = load_world("train_cross")
    field = DistanceField(w)
    poses = wall_poses(w, 40, seed=3)
    angles = SimConfig().lidar.beam_angles[[0, 10, 19]]
    truth = cast_beams(poses, angles, w.segments, 3.0)
    for pose, row in zip(poses, truth, strict=True):
        for a, r in zip(angles, row, strict=True):
            got = kernels.march(
                field.values, field.x0, field.y0, field.inv_resolution, pose[0], pose[1],
                np.cos(pose[2] + a), np.sin(pose[2] + a), 3.0, 0.0,
            )  # fmt: skip
            if np.isfinite(r) and r < 2.9:
                assert abs(got - r) <= 0.03, (pose, a, got, r)
        # starting each march at the pose's clearance (no wall is nearer) reads the same S1
        clear = float(field(pose[None, :2])[0])
        s1 = kernels.side_range(
            field.values, field.x0, field.y0, field.inv_resolution, *pose, angles, 3.0, clear
        )  # fmt: skip
        if np.isfinite(row.min()) and row.min() < 2.9:
            assert abs(s1 - row.min()) <= 0.03, (pose, s1, row.min())


def test_the_arcs_are_the_simulators_free_motion() -> None:
    sim_cfg = replace(SimConfig(), failure=FailureConfig(lost_distance=1e9))  # an arc away from the wall runs on
    commands = np.array([-2.0, -0.5, 0.0, 0.7, 1.4])
    rel = arc_poses(commands, 20, sim_cfg)
    w = load_world("train")
    start = np.array([w.start_poses[0].x, w.start_poses[0].y, w.start_poses[0].theta])
    sim = BatchSim(w, np.tile(start, (len(commands), 1)), sim_cfg)
    for k in range(20):
        obs = sim.step(commands)
        c, s = np.cos(start[2]), np.sin(start[2])
        expect_x = start[0] + c * rel[:, k, 0] - s * rel[:, k, 1]
        expect_y = start[1] + s * rel[:, k, 0] + c * rel[:, k, 1]
        assert obs.alive.all()
        np.testing.assert_allclose(obs.poses[:, 0], expect_x, atol=1e-9)
        np.testing.assert_allclose(obs.poses[:, 1], expect_y, atol=1e-9)
        np.testing.assert_allclose(obs.poses[:, 2], start[2] + rel[:, k, 2], atol=1e-12)


@pytest.mark.parametrize("name", ["train_cross", "unseen_l"])
def test_the_teacher_takes_the_concave_corners(name: str) -> None:
    """The worlds where every trained controller of the swarm alone failed its corners."""
    w = load_world(name)
    run = drive(Teacher(w), wall_poses(w, 3, seed=11), RolloutConfig(max_steps=1200))
    res = run.result
    assert (res.steps[0] == 1200).all() and not res.collision.any() and not res.lost_wall.any()
    assert (res.following[0] >= FOLLOWING_TARGET).all()
    assert res.swing_rate.max() <= 0.05 and res.mean_abs_change.max() <= 0.1


def test_labels_are_deterministic_continuous_and_doomed_where_every_arc_collides() -> None:
    w = load_world("train")
    teacher = Teacher(w)
    poses = wall_poses(w, 30, seed=5)
    a, da = teacher.label(poses)
    b, db = teacher.label(poses)
    assert np.array_equal(a, b) and np.array_equal(da, db) and not da.any()
    grid = teacher.config.commands
    assert np.any(np.min(np.abs(a[:, None] - grid[None]), axis=1) > 1e-6)  # refined between arcs
    # nose to a wall 0.56 m away at the arena's edge: no arc (nor any pair) stays 0.55 m clear
    _, y0, x1, y1 = w.bounds
    stuck = np.array([[x1 - 0.56, (y0 + y1) / 2 + 0.3, 0.0]])
    steer, doomed = teacher.label(stuck)
    assert doomed.tolist() == [True] and np.isfinite(steer).all()


def test_bad_settings_and_worlds_are_refused() -> None:
    with pytest.raises(ValueError, match=r"TeacherConfig\.clearance"):
        TeacherConfig(clearance=0.9)
    with pytest.raises(ValueError, match=r"TeacherConfig\.every"):
        TeacherConfig(every=0)
    with pytest.raises(ValueError, match="s1_beams"):
        Teacher(load_world("train"), TeacherConfig(s1_beams=(25,)))


def test_the_teachers_evaluation_has_a_controllers_fields() -> None:
    w = load_world("train")
    cfg = EvalConfig(max_steps=300, held_out=1)
    summary, _ = evaluate_teacher(Teacher(w), cfg)
    tsk = TSK([[0.8] * 4], [[1.0] * 4], [0.0], input_range=(0.0, 3.0))
    theirs, _ = evaluate(tsk, w, LidarInput(), cfg)
    assert set(summary) - {"teacher"} == set(theirs)
    assert set(summary["runs"][0]) == set(theirs["runs"][0])
    assert summary["interpretability"] is None and summary["runs"][0]["coverage_0.5"] is None
    assert summary["survived"] == summary["starts"] == len(w.start_poses) + 1
    assert summary["teacher"]["doomed_share"] == 0.0


def _xfuzzy(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, "-m", "xfuzzy.cli", *args], capture_output=True, text=True, timeout=300)


def test_xfuzzy_evaluate_teacher_in_a_fresh_process(tmp_path) -> None:
    out = tmp_path / "teacher"
    r = _xfuzzy("evaluate", "--teacher", "--world", "unseen_l", "--steps", "400", "--held-out", "1", "--out", str(out))
    assert r.returncode == 0, r.stderr
    metrics = json.loads((out / "metrics.json").read_text())
    assert metrics["inputs"] == "teacher (the map)" and metrics["survived"] == metrics["starts"]
    assert (out / "trajectory.json").exists() and (out / "trajectory.png").exists()


def test_xfuzzy_evaluate_teacher_refuses_a_world_without_walls(tmp_path) -> None:
    bare = load_world("train").to_dict()
    bare.update(name="bare", obstacles=[], outer_walls=False)
    path = tmp_path / "bare.json"
    path.write_text(json.dumps(bare))
    out = tmp_path / "out"
    r = _xfuzzy("evaluate", "--teacher", "--world", str(path), "--out", str(out))
    assert r.returncode == 2 and not out.exists()
    assert "no walls" in r.stderr or "wall" in r.stderr
    assert len(r.stderr.strip().splitlines()) == 1 and "Traceback" not in r.stderr
    both = _xfuzzy("evaluate", "some/bundle", "--teacher", "--out", str(out))
    assert both.returncode == 2 and "--teacher" in both.stderr and not out.exists()


def test_the_teacher_reads_its_world_with_the_simulators_settings() -> None:
    """A teacher planning for another robot (a slower base speed) plans other arcs."""
    slow = replace(SimConfig().robot, base_wheel_speed=3.0)
    sim = replace(SimConfig(), robot=slow)
    a = arc_poses(np.array([0.0]), 10, SimConfig())
    b = arc_poses(np.array([0.0]), 10, sim)
    assert b[0, -1, 0] < a[0, -1, 0]
