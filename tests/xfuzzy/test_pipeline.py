"""The quick demo end to end (about 2 minutes on 2 cores), then `xfuzzy explain` on its saved bundles."""

import json
import re

import numpy as np
import pytest

from xfuzzy.bundle import load_bundle
from xfuzzy.cli import main
from xfuzzy.pipeline import PRESETS, run_demo


@pytest.fixture(scope="module")
def demo(tmp_path_factory):
    out = tmp_path_factory.mktemp("demo") / "run"
    summary = run_demo(out, PRESETS["quick"], seed=0, log=lambda m: None)
    return out, summary


def test_demo_writes_every_stage_and_the_report(demo):
    out, summary = demo
    folders = ["dataset", "dataset_aggregated", "cnn_multitask", "cnn_regression", "cnn_multitask_before_aggregation"]
    for folder in [*folders, "baseline", "hybrid_multitask", "hybrid_regression"]:
        assert (out / folder).is_dir(), folder
    assert load_bundle(out / "hybrid_multitask" / "bundle", kind="hybrid").cnn.cfg.multitask
    assert not load_bundle(out / "hybrid_regression" / "bundle", kind="hybrid").cnn.cfg.multitask
    table = json.loads((out / "eval" / "table.json").read_text())
    assert {(m["label"], m["world"]) for m in table} == {
        (c + simplified, w)
        for c in ["lidar FNN", "hybrid FNN (multitask)", "hybrid FNN (regression)"]
        for simplified in ("", ", simplified")
        for w in ["train", "train_cross", "unseen_l", "unseen_hex", "unseen_hex_green"]
    }
    assert all(m["trained_in"] == ["train", "train_cross"] for m in table)
    assert all(m["inputs"].startswith("cnn") for m in table if m["label"].startswith("hybrid"))
    table = [m for m in table if not m["label"].endswith(", simplified")]  # the full controllers' own rows
    assert all("input_mae_vs_lidar" in m for m in table if m["label"].startswith("hybrid"))
    for m in table:  # the CNN measured on the frames its own controller produced
        if m["label"].startswith("hybrid"):
            p = m["on_policy"]
            assert p["steps"] == sum(r["steps"] for r in m["runs"])
            assert all(0.0 <= a <= 1.0 for a in p["agreement"]) and len(m["offline"]["agreement"]) == 4
            # the disagreements split into those at a sector edge and those off the edges
            for j in range(4):
                missed = (1 - p["agreement"][j]) * p["steps"]
                at_edge = missed * (p["edge_disagreements"][j] or 0.0)
                off = p["agreement_off_edge"][j]
                off_missed = 0.0 if off is None else (1 - off) * (1 - p["edge_share"][j]) * p["steps"]
                assert abs(missed - at_edge - off_missed) < 1e-6 * p["steps"], j
            # before and after data aggregation, both CNNs on the same replayed frames (every 4th step)
            replay = m["on_policy_replay"]
            assert replay["recorded"]["steps"] == replay["before_aggregation"]["steps"] > 0
            assert replay["recorded"]["steps"] == sum(-(-r["steps"] // 4) for r in m["runs"])
        else:
            assert "on_policy" not in m
    assert "On-policy" in (out / "report" / "index.html").read_text()
    curves = json.loads((out / "generalisation" / "s_metric.json").read_text())
    quick = PRESETS["quick"]
    assert len(curves) == 2 * quick.fig5_seeds
    assert all(len(v) == quick.unseen.generations + 1 for v in curves.values())
    finals = json.loads((out / "generalisation" / "final_s_metric.json").read_text())
    assert {k: len(v) for k, v in finals.items()} == {"lidar FNN": 2, "hybrid FNN (multitask)": 2}
    # data aggregation: the baseline drove a share of the episodes; the CNN was fine-tuned from the first
    agg = json.loads((out / "dataset_aggregated" / "manifest.json").read_text())
    assert agg["counts"]["by_mode"]["controller"] > 0 and agg["drivers"][0]["name"].startswith("lidar FNN")
    tuned = json.loads((out / "cnn_multitask" / "metrics.json").read_text())["settings"]
    assert tuned["initialised_from"] is not None
    base_manifest = json.loads((out / "dataset" / "manifest.json").read_text())
    assert [w["name"] for w in base_manifest["worlds"]] == ["train", "train_cross"]
    html = (out / "report" / "index.html").read_text()
    for section in ["summary", "world", "cnn", "saliency", "faithfulness", "rules", "firing", "evaluation", "timeline"]:
        assert f'id="{section}"' in html, section
    for src in re.findall(r'src="(assets/[^"]+)"', html):
        assert (out / "report" / src).exists(), src
    assert summary["report"].endswith("index.html")
    from xfuzzy.modelcard import bundles_in, verify_model_card

    bundles = bundles_in(out)  # every bundle of the run carries a card that agrees with its metrics files
    assert len(bundles) >= 5 + 2 * quick.fig5_seeds and len(summary["model_cards"]) == len(bundles)
    for b in bundles:
        assert (b / "README.md").is_file() and verify_model_card(b) == [], b
    assert set(summary["timings_s"]) >= {"collect", "train-cnn multitask", "evaluate", "explain"}
    generated = json.loads((out / "eval" / "generated.json").read_text())
    assert generated == summary["generated"] and set(generated) == {
        r["label"] for r in table if "simplified" not in r["label"]
    }
    assert 'id="generated"' in html and "never saw: survived" in html  # the report shows them
    for row in generated.values():  # the preset's generated worlds, the first starts of each
        assert row["worlds"] == quick.generated_worlds == len(row["per_world"]) and row["starts"] == 2 * row["worlds"]


def test_the_rules_fire_on_what_the_quick_baseline_visits(demo):
    """A regression to the nearest-prototype regime (no rule fires on the visited inputs) fails here."""
    out, _ = demo
    table = json.loads((out / "eval" / "table.json").read_text())
    base = next(m for m in table if m["label"] == "lidar FNN" and m["world"] == "train")
    assert base["interpretability"]["coverage"]["0.1"] >= 0.6  # the default demo reaches >= 0.95
    assert base["input_range"] == [0.0, 3.0] and base["held_out_starts"] == PRESETS["quick"].held_out_starts
    # trajectory.json holds the inputs exactly as the rules read them: the coverage recomputes from it
    tsk = load_bundle(out / "baseline" / "bundle", kind="tsk")
    traj = json.loads((out / "eval" / "lidar_FNN" / "train" / "trajectory.json").read_text())
    from xfuzzy.fuzzy.interpretability import coverage

    x = np.concatenate([np.asarray(r["inputs"]).reshape(-1, 4) for r in traj["runs"]])
    assert x.max() <= 3.0 and coverage(tsk, x, 0.1) == base["interpretability"]["coverage"]["0.1"]


def test_every_controller_is_simplified_and_checked_in_the_closed_loop(demo):
    out, _ = demo
    table = json.loads((out / "eval" / "table.json").read_text())
    for stage, label in [("baseline", "lidar FNN"), ("hybrid_multitask", "hybrid FNN (multitask)")]:
        simplified = load_bundle(out / stage / "simplified")
        full = load_bundle(out / stage / "bundle")
        assert type(simplified) is type(full)
        fnn = out / stage / "simplified" / ("fnn" if stage != "baseline" else "")
        record = json.loads((fnn / "model.json").read_text())["metadata"]["simplification"]
        rows = {m["world"]: m for m in table if m["label"] == f"{label}, simplified"}
        full_rows = {m["world"]: m for m in table if m["label"] == label}
        assert set(rows) == set(full_rows) == set(record["closed_loop"])
        for w, m in rows.items():  # the same starts, and the record holds what the table says
            assert [r["start"] for r in m["runs"]] == [r["start"] for r in full_rows[w]["runs"]]
            assert record["closed_loop"][w]["after"]["survived"] == m["survived"]
            assert record["closed_loop"][w]["before"]["survived"] == full_rows[w]["survived"]
        assert record["drives_as_well"] == all(rows[w]["survived"] >= full_rows[w]["survived"] for w in rows)
    html = (out / "report" / "index.html").read_text()
    assert "Who decides" in html and 'id="simplified"' in html and "rule base (Fuzzy rules)" in html


def test_the_quick_controllers_rules_each_own_decisions(demo):
    """A regression to one catch-all rule fails here: pooled over the evaluation steps in the training worlds,
    more than one rule decides, and the strongest rule fires at 0.5 or more on a share of the steps."""
    out, _ = demo
    from xfuzzy.pipeline import seeds_summary

    rules = seeds_summary([out])["rules"]
    # the lidar baseline's (16 x 16 generations); the quick hybrid (8 particles x 3 generations) decided with one
    # rule on some machines (its CNN's fp32 kernels differ between CPUs): the default's figures are the seeds table's
    label = "lidar FNN"
    assert rules[label]["rules_owning"]["min"] >= 2, (label, rules[label])
    assert rules[label]["strongest_fires_0.5"]["min"] >= 0.05, (label, rules[label])
    assert rules["hybrid FNN (multitask)"]["strongest_fires_0.5"]["min"] >= 0.05


def test_xfuzzy_evaluate_in_a_fresh_process_drives_the_demos_hybrid_bit_for_bit(demo, tmp_path):
    """The bundle's CNN arithmetic is the bundle's (model.json inference.precision), whichever command runs it:
    the trajectory, the rules' inputs and the steering of every start equal the demo's own evaluation."""
    import subprocess
    import sys

    out, _ = demo
    quick = PRESETS["quick"]
    cmd = [sys.executable, "-m", "xfuzzy.cli", "evaluate", str(out / "hybrid_multitask" / "bundle"), "--world", "train"]
    cmd += ["--steps", str(quick.eval_steps), "--held-out", str(quick.held_out_starts), "--out", str(tmp_path / "e")]
    res = subprocess.run(cmd, capture_output=True, text=True, timeout=600, check=False)
    assert res.returncode == 0, res.stderr
    mine = json.loads((tmp_path / "e" / "trajectory.json").read_text())["runs"]
    demos = json.loads((out / "eval" / "hybrid_FNN_multitask" / "train" / "trajectory.json").read_text())["runs"]
    assert len(mine) == len(demos) > 1
    for a, b in zip(mine, demos, strict=True):
        assert a["inputs"] == b["inputs"] and a["steer"] == b["steer"] and a["poses"] == b["poses"]
    cnn_model = json.loads((out / "hybrid_multitask" / "bundle" / "cnn" / "model.json").read_text())
    assert cnn_model["inference"]["precision"] == quick.cnn_precision == "fp32"  # the demo's on every machine


def test_the_readmes_python_example_runs_on_the_demos_hybrid(demo, tmp_path):
    """The README's example, as printed there, on the quick demo's hybrid bundle in a fresh process."""
    import subprocess
    import sys
    from pathlib import Path

    out, _ = demo
    readme = (Path(__file__).resolve().parents[2] / "README.md").read_text()
    (code,) = re.findall(r"```python\n(.*?)```", readme, flags=re.S)
    assert "runs/demo/hybrid_multitask/bundle" in code
    script = tmp_path / "example.py"
    script.write_text(code.replace("runs/demo/", f"{out.as_posix()}/"))
    done = subprocess.run([sys.executable, str(script)], capture_output=True, text=True, timeout=600)
    assert done.returncode == 0, done.stderr
    survived, followed, starts = map(int, done.stdout.split())
    from sim2d import load_world

    assert 0 <= followed <= survived <= starts == len(load_world("unseen_l").start_poses) + 4  # file + held out


def test_the_reports_counterfactuals_hold_in_a_fresh_process(demo, tmp_path):
    """Every counterfactual the demo's report shows: re-run from its pose in its world, in a fresh process,
    with the bundle the report explains, the decision changes as claimed."""
    from sim2d import World
    from xfuzzy.explain.counterfactual import counterfactuals
    from xfuzzy.explain.load import load_controller
    from xfuzzy.explain.run import load_target

    from .explain.test_counterfactual import _check, _claims, _rerun

    out, _ = demo
    records = json.loads((out / "report" / "assets" / "counterfactuals.json").read_text())
    assert len(records) == 3
    claims = [c for r in records for c in _claims(World.from_dict(r["world"]), r["found"])]
    _check(claims, _rerun(load_target(out).loaded.folder, claims, tmp_path))  # every one the report shows
    # a quick hybrid may steer one way whatever the scene (none found); the baseline at the same poses may not
    baseline = out / "baseline" / "bundle"
    loaded = load_controller(baseline)
    more = [
        c
        for r in records
        for c in _claims(World.from_dict(r["world"]), counterfactuals(loaded, World.from_dict(r["world"]), r["pose"]))
    ]
    assert claims or more, "no counterfactual found for either controller: the check would be vacuous"
    _check(more, _rerun(baseline, more, tmp_path))
    html = (out / "report" / "index.html").read_text()
    assert html.count('<figure data-step="') == 3 and 'id="counterfactuals"' in html
    # the hybrid's steering band and flag per step, and the flag's measured quality in words
    steps = json.loads(re.search(r'id="timeline-data">(.*?)</script>', html, flags=re.S).group(1))
    assert all(s["band"][0] <= s["steer"] + 1e-4 and s["steer"] - 1e-4 <= s["band"][1] for s in steps)
    assert 'id="tl-uncertainty">The perturbation ensemble' in html
    assert 'id="sanity-verdict">' in html and "randomising the CNN" in html


def test_the_hybrids_are_trained_from_scratch_and_differ_from_the_baseline(demo):
    out, _ = demo
    base = load_bundle(out / "baseline" / "bundle", kind="tsk")
    for kind in ("multitask", "regression"):
        hybrid = load_bundle(out / f"hybrid_{kind}" / "bundle", kind="hybrid")
        assert hybrid.fnn != base and not np.array_equal(hybrid.fnn.centres, base.centres)
        meta = json.loads((out / f"hybrid_{kind}" / "bundle" / "model.json").read_text())["metadata"]
        assert meta["initialised_from"] is None
    table = json.loads((out / "eval" / "table.json").read_text())
    assert not any(m["identical_rules_to"] for m in table if not m["label"].endswith(", simplified"))
    html = (out / "report" / "index.html").read_text()
    assert "raw firing" in html and 'id="interpretability"' in html


def test_explain_a_saved_hybrid_bundle_from_the_cli(demo, tmp_path, capsys):
    out, _ = demo
    rc = main(
        [
            "explain",
            str(out / "hybrid_multitask"),
            "--out",
            str(tmp_path / "r"),
            "--images",
            "2",
            "--timeline-steps",
            "5",
            "--world",
            "unseen_hex",
        ]
    )
    assert rc == 0, capsys.readouterr().err
    html = (tmp_path / "r" / "index.html").read_text()
    assert "unseen_hex" in html and 'id="saliency"' in html and "tl-overlay" in html


def test_explain_refuses_pickles_and_strangers(demo, tmp_path, capsys):
    evil = tmp_path / "model.pt"
    evil.write_bytes(b"\x80\x04N.")
    assert main(["explain", str(evil), "--out", str(tmp_path / "r")]) == 2
    assert "pickle" in capsys.readouterr().err
    assert main(["explain", str(tmp_path), "--out", str(tmp_path / "r2")]) == 2


def test_the_full_preset_is_the_default_with_the_baselines_budget_for_the_hybrid() -> None:
    from dataclasses import asdict

    from xfuzzy.cli import build_parser

    full, default = PRESETS["full"], PRESETS["default"]
    assert full.hybrid == full.baseline == default.baseline
    assert full.cnn_epochs > default.cnn_epochs and full.aggregate_epochs > default.aggregate_epochs
    changed = {k for k, v in asdict(full).items() if asdict(default)[k] != v}
    assert changed == {"name", "images", "hybrid", "cnn_epochs", "aggregate_epochs", "kinds"}  # the README's words
    assert default.kinds == ("multitask",) and full.kinds == ("multitask", "regression")
    assert default.hybrid_from_baseline and full.hybrid_from_baseline and not PRESETS["paper"].hybrid_from_baseline
    assert build_parser().parse_args(["demo", "--full"]).preset == "full"


def test_demo_flags_resize_the_data_sets(monkeypatch, tmp_path, capsys) -> None:
    """--images, --aggregate-images, --camera-fov, --camera-yaw and --cnn-precision replace the preset's
    data set sizes, camera aim and CNN arithmetic (and nothing else); 0 scripted frames, a negative
    aggregation, a frame that misses part of S1..S4 or an unknown precision is refused in one line before
    the run folder exists."""
    from dataclasses import asdict, replace

    import xfuzzy.pipeline as pipeline

    seen = []

    def fake(out, preset, **kwargs):
        seen.append(preset)
        return {"evaluation": [], "timings_s": {}, "total_s": 0.0, "report": str(out)}

    monkeypatch.setattr(pipeline, "run_demo", fake)
    argv = ["--images", "36000", "--aggregate-images", "0", "--camera-fov", "100", "--camera-yaw", "44"]
    argv += ["--cnn-precision", "auto", "--hybrid-init", "scratch"]
    assert main(["demo", *argv, "--out", str(tmp_path / "a")]) == 0
    (preset,) = seen
    changed = {k for k, v in asdict(preset).items() if asdict(PRESETS["default"])[k] != v}
    assert changed == {
        "images",
        "aggregate_images",
        "camera",
        "cnn_precision",
        "hybrid_from_baseline",
    }
    assert PRESETS["default"].hybrid_from_baseline and not preset.hybrid_from_baseline
    assert (preset.images, preset.aggregate_images, preset.cnn_precision) == (36000, 0, "auto")
    assert PRESETS["default"].cnn_precision == "fp32"  # the demo's own arithmetic on every machine
    assert preset.camera.view_deg == (-6.0, 94.0)
    assert preset.camera == replace(PRESETS["default"].camera, fov_deg=100.0, yaw_deg=44.0)
    for flag, value, said in [
        ("--images", "0", "--images: expected a positive integer, got 0"),
        ("--aggregate-images", "-1", "--aggregate-images: expected 0 or more, got -1"),
        ("--camera-fov", "80", "the frame sees 5 to 85 degrees left of the heading"),
        ("--camera-yaw", "50", "the frame sees 5 to 95 degrees left of the heading"),
        ("--camera-fov", "151", "--camera-fov: expected above 0 and at most 150 degrees, got 151.0"),
        ("--camera-fov", "wide", "--camera-fov: expected a number, got 'wide'"),
        ("--camera-size", "40", "--camera-size: expected a multiple of 16 pixels"),
        ("--camera-supersample", "5", "--camera-supersample: expected an integer from 1 to 4, got 5"),
        ("--cnn-precision", "fp16", "argument --cnn-precision: invalid choice: 'fp16'"),
    ]:
        assert main(["demo", flag, value, "--out", str(tmp_path / "bad")]) == 2
        assert said in capsys.readouterr().err.strip().splitlines()[-1]
        assert not (tmp_path / "bad").exists()
    assert len(seen) == 1


def test_the_presets_camera_reaches_every_stage(monkeypatch, tmp_path) -> None:
    """A whole (tiny) demo at 32 x 32 pixels, trained on two generated worlds: both collections record with
    the preset's camera, and the hybrids' training, evaluation and Fig. 5 runs render their CNN's frames (a
    64-pixel frame given to a 32-pixel CNN is an error); a size the CNN cannot take is refused when the
    preset is made; the generated worlds reach every stage (below)."""
    from dataclasses import replace

    import xfuzzy.vision.dataset as dataset
    from sim2d import CameraConfig
    from xfuzzy.pipeline import FNNStage

    real, cameras = dataset.collect_dataset, []

    def spy(*args, camera=None, **kwargs):
        cameras.append(camera)
        return real(*args, camera=camera, **kwargs)

    monkeypatch.setattr(dataset, "collect_dataset", spy)
    stage = FNNStage(4, 1, 20, 1, 20)
    tiny = replace(
        PRESETS["quick"],
        camera=CameraConfig(width=32, height=32, supersample=2, vertical_zoom=1.5, fov_deg=100.0),
        images=300,
        cnn_epochs=1,
        baseline=stage,
        hybrid=stage,
        unseen=FNNStage(2, 1, 10, 1, 10),
        eval_steps=20,
        held_out_starts=1,
        explain_images=1,
        timeline_steps=3,
        aggregate_images=300,
        fig5_seeds=1,
        train_worlds=("generated:2",),
    )
    summary = run_demo(tmp_path / "run", tiny, seed=3, log=lambda m: None)
    small = CameraConfig(width=32, height=32, supersample=2, vertical_zoom=1.5, fov_deg=100.0)
    assert cameras == [small] * 2
    # trained on the seed's two generated worlds (apart from the evaluation's): the data sets and both FNNs
    # come from them, the evaluation covers them and every shipped world, the report is explained in 'train'
    from xfuzzy.control.generated import EVALUATION_SEED

    names = ["random_100300", "random_100301"]
    assert summary["train_worlds"] == names and all(int(n.split("_")[1]) < EVALUATION_SEED for n in names)
    manifest = json.loads((tmp_path / "run" / "dataset" / "manifest.json").read_text())
    assert [w["name"] for w in manifest["worlds"]] == names
    meta = json.loads((tmp_path / "run" / "baseline" / "bundle" / "model.json").read_text())["metadata"]
    assert meta["trained_in_worlds"] == names
    evaluated = json.loads((tmp_path / "run" / "eval" / "table.json").read_text())
    worlds = {m["world"] for m in evaluated if m["label"] == "lidar FNN"}
    assert worlds == {*names, "train", "train_cross", "unseen_l", "unseen_hex", "unseen_hex_green"}
    assert all(m["trained_in"] == names for m in evaluated)
    assert "world: train</" in (tmp_path / "run" / "report" / "index.html").read_text()  # the subtitle
    assert load_bundle(tmp_path / "run" / "hybrid_multitask" / "bundle", kind="hybrid").camera == small
    table = json.loads((tmp_path / "run" / "eval" / "table.json").read_text())
    assert all(m["on_policy"]["steps"] > 0 for m in table if m["label"].startswith("hybrid"))
    # the camera's own limits are sim2d's (tests/sim2d/test_camera.py); the preset adds a CNN's
    for camera, said in [
        (CameraConfig(width=48, height=32), "camera.height: expected a square frame"),
        (CameraConfig(width=40, height=40), "camera.width: expected a multiple of 16"),
        (CameraConfig(yaw_deg=60.0), "camera.fov_deg: the frame sees 15 to 105 degrees"),
    ]:
        with pytest.raises(ValueError, match=said):
            replace(PRESETS["quick"], camera=camera)
    with pytest.raises(ValueError, match=r"camera: expected a sim2d\.CameraConfig, got dict"):
        replace(PRESETS["quick"], camera={"width": 32})


def test_train_worlds_flag(monkeypatch, tmp_path, capsys) -> None:
    """--train-worlds replaces the preset's training worlds (generated:N expanded per seed); an unknown world
    or a bad count is refused in one line before the run folder exists."""
    import xfuzzy.pipeline as pipeline
    from xfuzzy.pipeline.presets import expand_train_worlds

    seen = []

    def fake(out, preset, **kwargs):
        seen.append(preset)
        return {"evaluation": [], "timings_s": {}, "total_s": 0.0, "report": str(out)}

    monkeypatch.setattr(pipeline, "run_demo", fake)
    assert main(["demo", "--train-worlds", "train, generated:3", "--out", str(tmp_path / "a")]) == 0
    (preset,) = seen
    assert preset.train_worlds == ("train", "generated:3")
    assert preset.training_worlds(0) == ("train", "random_100000", "random_100001", "random_100002")
    assert expand_train_worlds(("generated:2", "random_100001", "train"), 0) == (
        "random_100000",
        "random_100001",
        "train",
    )
    for value, said in [
        ("nowhere", "--train-worlds: nowhere: no such world file"),
        ("generated:0", "--train-worlds: expected generated:N with N from 1 to 100, got 'generated:0'"),
        ("generated", "--train-worlds: expected generated:N"),
        (" , ", "--train-worlds: expected world names or generated:N"),
    ]:
        assert main(["demo", "--train-worlds", value, "--out", str(tmp_path / "bad")]) == 2
        assert said in capsys.readouterr().err.strip().splitlines()[-1]
        assert not (tmp_path / "bad").exists()
