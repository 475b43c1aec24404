import json

import numpy as np
import pytest

from sim2d import load_world
from xfuzzy.bundle import load_bundle
from xfuzzy.cli import main
from xfuzzy.control.evaluate import EvalConfig, evaluate
from xfuzzy.control.rollout import LidarInput, RolloutConfig
from xfuzzy.control.selection import rank_archive
from xfuzzy.control.train import FNNTrainConfig, train_fnn
from xfuzzy.optim import PSOConfig

SMALL = FNNTrainConfig(
    pso=PSOConfig(n_particles=16, n_generations=6),
    rollout=RolloutConfig(max_steps=400, n_starts=2, random_starts=2),
    verify_steps=600,
    verify_candidates=5,
)


def test_rank_archive_prefers_survival_then_quality():
    obj = np.array([[0.5, 0.9, 0.9], [1.0, 0.1, 0.1], [1.0, 0.3, 0.2]])
    assert rank_archive(obj).tolist() == [2, 1, 0]


def test_small_training_run_learns_to_follow_the_wall(tmp_path):
    world = load_world("train")
    summary = train_fnn(world, tmp_path / "fnn", config=SMALL, seed=3)
    assert not (tmp_path / "fnn" / "s_metric.png").exists()  # learning code draws no figures
    from reports.training import training_figures
    from xfuzzy.control.train import OBJECTIVE_NAMES

    training_figures(tmp_path / "fnn", OBJECTIVE_NAMES)
    tsk = load_bundle(tmp_path / "fnn" / "bundle")
    for name in ["archive.npz", "history.json", "s_metric.png", "pareto.png", "training.json"]:
        assert (tmp_path / "fnn" / name).exists()
    history = json.loads((tmp_path / "fnn" / "history.json").read_text())
    assert len(history["s_metric"]) == 7 and history["s_metric"][-1] >= history["s_metric"][0]
    metrics, _ = evaluate(tsk, world, LidarInput(), EvalConfig(max_steps=600))
    # the chosen controller is the one the verification found surviving every start
    assert summary["verification"][0]["survived_all"]
    assert metrics["survived"] == len(world.start_poses)
    assert metrics["mean"]["distance_along_wall"] > 5.0


def test_resume_after_a_kill_gives_the_same_controller(tmp_path):
    world = load_world("train")
    cfg = FNNTrainConfig(pso=PSOConfig(n_particles=8, n_generations=4), rollout=RolloutConfig(max_steps=150))
    full = train_fnn(world, tmp_path / "a", config=cfg, seed=5)

    def kill(info):
        if info.generation == 2:
            raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        train_fnn(world, tmp_path / "b", config=cfg, seed=5, progress=kill)
    resumed = train_fnn(world, tmp_path / "b", config=cfg, seed=5, resume=True)
    assert load_bundle(tmp_path / "a" / "bundle") == load_bundle(tmp_path / "b" / "bundle")
    assert full["final_s_metric"] == resumed["final_s_metric"]


def test_cli_errors_are_one_line_with_exit_code_2(tmp_path, capsys):
    assert main(["train-fnn", "--world", "nowhere", "--out", str(tmp_path / "x")]) == 2
    err = capsys.readouterr().err.strip()
    assert "\n" not in err and "nowhere" in err
    assert main(["evaluate", str(tmp_path), "--out", str(tmp_path / "y")]) == 2
    assert "not a bundle" in capsys.readouterr().err
    (tmp_path / "theirs").mkdir()
    (tmp_path / "theirs" / "notes.txt").write_text("keep me")
    assert main(["train-fnn", "--out", str(tmp_path / "theirs"), "--generations", "1", "--particles", "2"]) == 2
    assert (tmp_path / "theirs" / "notes.txt").read_text() == "keep me"
    assert main(["train-fnn", "--particles", "0", "--out", str(tmp_path / "z")]) == 2


def test_cli_new_flags(tmp_path, capsys):
    from xfuzzy.bundle import save_bundle
    from xfuzzy.fuzzy.tsk import TSK

    assert main(["train-fnn", "--random-starts", "-1", "--out", str(tmp_path / "x")]) == 2
    assert "--random-starts: expected 0 or more" in capsys.readouterr().err
    rng = np.random.default_rng(0)
    tsk = TSK(rng.uniform(0, 3, (10, 4)), rng.uniform(0.3, 1.5, (10, 4)), rng.uniform(-3, 3, 10), input_range=(0, 3))
    save_bundle(tsk, tmp_path / "fnn")
    rc = main(["evaluate", str(tmp_path / "fnn"), "--steps", "30", "--held-out", "2", "--out", str(tmp_path / "e")])
    assert rc == 0
    out = capsys.readouterr().out
    assert "held out" in out and "interpretability: coverage" in out
    metrics = json.loads((tmp_path / "e" / "metrics.json").read_text())
    assert metrics["held_out_starts"] == 2 and metrics["starts"] == len(load_world("train").start_poses) + 2
    assert metrics["input_range"] == [0.0, 3.0] and "interpretability" in metrics


def test_several_training_worlds_average_their_starts_and_are_recorded(tmp_path):
    from xfuzzy.control.rollout import WallFollowProblem

    worlds = [load_world("train"), load_world("train_cross")]
    cfg = RolloutConfig(max_steps=60, n_starts=2, random_starts=1)
    rng = np.random.default_rng(0)
    lower, upper = FNNTrainConfig().particle_bounds.arrays()
    particles = rng.uniform(lower, upper, size=(3, len(lower)))
    both = WallFollowProblem(worlds, config=cfg, input_range=(0.0, 3.0))(particles)
    each = [WallFollowProblem(w, config=cfg, input_range=(0.0, 3.0))(particles) for w in worlds]
    np.testing.assert_allclose(both, (each[0] + each[1]) / 2, rtol=1e-12)  # equal starts per world
    with pytest.raises(ValueError, match="distinct"):
        WallFollowProblem([worlds[0], worlds[0]])

    small = FNNTrainConfig(
        pso=PSOConfig(n_particles=6, n_generations=1),
        rollout=RolloutConfig(max_steps=50, n_starts=1),
        verify_steps=50,
        verify_candidates=2,
    )
    summary = train_fnn(worlds, tmp_path / "fnn", config=small, seed=0)
    meta = json.loads((tmp_path / "fnn" / "bundle" / "model.json").read_text())["metadata"]
    assert meta["trained_in_worlds"] == ["train", "train_cross"] and summary["worlds"] == meta["trained_in_worlds"]
    # the verification drove every file start of both worlds (4 + 4)
    assert all(len(c["steps"]) == 8 for c in summary["verification"])


def test_cli_train_fnn_in_several_worlds(tmp_path, capsys):
    out = tmp_path / "two"
    args = ["train-fnn", "--world", "train", "--world", "train_cross", "--particles", "3", "--generations", "1"]
    small = ["--steps", "20", "--verify-steps", "20", "--quiet", "--out", str(out)]
    assert main([*args, *small]) == 0
    assert "FNN in 'train+train_cross'" in capsys.readouterr().out
    meta = json.loads((out / "bundle" / "model.json").read_text())["metadata"]
    assert [w["name"] if isinstance(w, dict) else w for w in meta["trained_in_worlds"]] == ["train", "train_cross"]
    assert main([*args, "--workers", "2", "--steps", "20", "--out", str(tmp_path / "dask")]) == 2
    err = capsys.readouterr().err.strip()
    assert "\n" not in err and "--world" in err and "one world" in err
    assert not (tmp_path / "dask" / "bundle").exists()


def _tiny(**kw):
    from xfuzzy.control.objectives import InterpretabilityPressure

    return FNNTrainConfig(
        pso=PSOConfig(n_particles=4, n_generations=1),
        rollout=RolloutConfig(max_steps=40, pressure=InterpretabilityPressure(**kw.pop("pressure", {}))),
        verify_candidates=2,
        **kw,
    )


def test_no_verified_candidate_trains_on_to_the_cap_and_says_so(tmp_path):
    # four random rule bases after one generation of 40-step episodes: none survives 600 steps from
    # every start, so training goes on, one generation at a time, up to its cap of 3
    cfg = _tiny(verify_steps=600, validation_starts=1, max_generations=3, extend_by=1)
    summary = train_fnn(load_world("train"), tmp_path / "fnn", config=cfg, seed=0)
    g = summary["generations"]
    assert g["planned"] == 1 and g["cap"] == 3 and g["used"] == 3
    assert [v["generation"] for v in g["verifications"]] == [1, 2, 3]
    assert g["status"] != "verified" and g["cap_hit_unverified"]
    history = json.loads((tmp_path / "fnn" / "history.json").read_text())
    assert len(history["s_metric"]) == 4  # generations 0..3
    # every check ran the verification starts: the file's, training's and the validation start
    world = load_world("train")
    assert all(len(c["steps"]) == len(world.start_poses) + 1 for c in summary["verification"])
    meta = json.loads((tmp_path / "fnn" / "bundle" / "model.json").read_text())["metadata"]
    assert meta["generations"]["cap_hit_unverified"]
    # each check names the targets its episodes missed, and meets them exactly when it names none
    from xfuzzy.control.selection import unverified_warning

    pressure = cfg.rollout.pressure
    for c in summary["verification"]:
        assert len(c["following"]) == len(c["steps"])
        by_hand = {
            "coverage": sum(v < pressure.coverage_target for v in c["coverage"]),
            "swings": sum(v > pressure.swing_target for v in c["swing_rate"]),
            "change": sum(v > pressure.change_target for v in c["mean_abs_change"]),
            "following": sum(v < pressure.following_target for v in c["following"]),
        }
        assert {k: v for k, v in c["missed"].items() if k != "owning"} == {k: v for k, v in by_hand.items() if v}
        assert c["meets_interpretability"] == (not c["missed"])
    kept = next(c for c in summary["verification"] if c["archive_index"] == summary["chosen"]["archive_index"])
    warning = unverified_warning(summary, "lidar FNN")
    assert warning is not None
    for name, count in kept["missed"].items():
        assert f"{name} on {count} of {len(kept['steps'])} episodes" in warning


def test_a_verified_candidate_stops_training_at_the_planned_generations(tmp_path):
    # without pressure and with 5-step verification episodes, every candidate passes at once
    cfg = _tiny(verify_steps=5, max_generations=5, extend_by=2, pressure={"enabled": False})
    summary = train_fnn(load_world("train"), tmp_path / "fnn", config=cfg, seed=0)
    g = summary["generations"]
    assert g["used"] == 1 and g["status"] == "verified" and not g["cap_hit_unverified"]
    assert [v["generation"] for v in g["verifications"]] == [1]


def test_resume_inside_an_extension_ends_where_an_uninterrupted_run_does(tmp_path):
    cfg = _tiny(verify_steps=600, max_generations=4, extend_by=2)
    world = load_world("train")
    full = train_fnn(world, tmp_path / "a", config=cfg, seed=2)

    def kill(info):
        if info.generation == 2:
            raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        train_fnn(world, tmp_path / "b", config=cfg, seed=2, progress=kill)
    resumed = train_fnn(world, tmp_path / "b", config=cfg, seed=2, resume=True)
    assert load_bundle(tmp_path / "a" / "bundle") == load_bundle(tmp_path / "b" / "bundle")
    assert full["generations"]["used"] == resumed["generations"]["used"]
    assert full["final_s_metric"] == resumed["final_s_metric"]


def test_train_config_refuses_a_cap_below_the_planned_generations():
    with pytest.raises(ValueError, match="max_generations"):
        FNNTrainConfig(pso=PSOConfig(n_particles=4, n_generations=5), max_generations=3)
