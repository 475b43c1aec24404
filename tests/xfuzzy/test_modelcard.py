"""Model cards from a small real run: a data set, a CNN, a lidar FNN and a hybrid, each evaluated; the card's
numbers must equal the files they come from, and hostile names must not break the Markdown."""

from __future__ import annotations

import json
import re
import shutil
from pathlib import Path

import pytest

from sim2d import CameraConfig, SimConfig, load_world
from xfuzzy.bundle import load_bundle, write_json_atomic
from xfuzzy.control.evaluate import EvalConfig, evaluate, write_evaluation
from xfuzzy.control.hybrid import HybridController
from xfuzzy.control.rollout import LidarInput, RolloutConfig
from xfuzzy.control.train import FNNTrainConfig, train_fnn
from xfuzzy.modelcard import (
    CARD,
    EVALUATIONS,
    bundles_in,
    card_tables,
    failure_place,
    md,
    refresh,
    verify_model_card,
    write_model_card,
    write_run_cards,
)
from xfuzzy.optim import PSOConfig
from xfuzzy.vision import CollectSettings
from xfuzzy.vision.dataset import collect_dataset
from xfuzzy.vision.inference import DistanceEstimator
from xfuzzy.vision.train import train_cnn

WORLDS = ("train", "unseen_l")


CAMERA = CameraConfig(width=32, height=32, fov_deg=100.0)  # not the default aim: the cards must say so
SIM = SimConfig(camera=CAMERA)


def _fnn(steps: int, particles: int = 6, generations: int = 2) -> FNNTrainConfig:
    return FNNTrainConfig(
        pso=PSOConfig(n_particles=particles, n_generations=generations),
        rollout=RolloutConfig(max_steps=steps, n_starts=1, sim=SIM),
        verify_steps=steps,
        verify_candidates=2,
    )


@pytest.fixture(scope="module")
def run(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A demo-shaped run folder, every stage tiny (about 15 s on 2 cores)."""
    out = tmp_path_factory.mktemp("card") / "run"
    out.mkdir()
    write_json_atomic(out / "config.json", {"preset": "test", "seed": 0, "world": "train"})
    settings = CollectSettings(robots=8, episode_steps=60, record_every=3)
    collect_dataset("train", 300, out / "dataset", seed=3, settings=settings, camera=CAMERA)
    cnn = train_cnn(out / "dataset", "multitask", out / "cnn_multitask", seed=0, epochs=1, lr=1e-3, progress=False)
    train_fnn(load_world("train"), out / "baseline", config=_fnn(80), seed=0)
    baseline = load_bundle(out / "baseline" / "bundle", kind="tsk")
    net = cnn.model
    probe = HybridController(cnn=net, fnn=baseline, camera=net.camera)
    train_fnn(
        load_world("train"),
        out / "hybrid_multitask",
        config=_fnn(40, particles=4, generations=1),
        source=probe.source(DistanceEstimator(net)),
        seed=0,
        package=lambda tsk: HybridController(cnn=net, fnn=tsk, camera=net.camera, selection="see training.json"),
    )
    hybrid = load_bundle(out / "hybrid_multitask" / "bundle", kind="hybrid")
    controllers = {
        "lidar FNN": (baseline, LidarInput()),
        "hybrid FNN (multitask)": (hybrid.fnn, hybrid.source(DistanceEstimator(hybrid.cnn))),
    }
    for wname in WORLDS:
        w = load_world(wname)
        for label, (tsk, source) in controllers.items():
            summary, roll = evaluate(
                tsk, w, source, EvalConfig(max_steps=120, n_starts=2, held_out=1, rollout=RolloutConfig(sim=SIM))
            )
            summary["label"] = label
            slug = label.replace(" ", "_").replace("(", "").replace(")", "")
            write_evaluation(summary, roll, w, out / "eval" / slug / wname, label)
    return out


def _metrics(run: Path, slug: str, world: str) -> dict:
    return json.loads((run / "eval" / slug / world / "metrics.json").read_text())


def test_every_bundle_of_the_run_gets_a_card_whose_numbers_are_the_files(run):
    cards = write_run_cards(run)
    assert {c.parent.relative_to(run).as_posix() for c in cards} == {
        "cnn_multitask",
        "baseline/bundle",
        "hybrid_multitask/bundle",
    }
    for card in cards:
        assert verify_model_card(card.parent) == [], card
        text = card.read_text()
        for section in (
            "Model details",
            "Intended use",
            "Training data",
            "Training",
            "Evaluation",
            "Known limitations (measured)",
            "Deviations from the paper",
            "How to cite",
        ):
            assert f"\n## {section}\n" in text, (card, section)
        assert "docs/method.md" in text

    # the lidar baseline: one evaluation row per world, numbers read independently from metrics.json
    rows = card_tables((run / "baseline" / "bundle" / CARD).read_text(), "Evaluation")[0]
    assert [(r["controller"], r["world"]) for r in rows] == [("lidar FNN", w) for w in sorted(WORLDS)]
    for r in rows:
        m = _metrics(run, "lidar_FNN", r["world"])
        assert r["survived"] == f"{m['survived']}/{m['starts']}"
        assert r["held out survived"] == f"{m['survived_held_out']}/{m['held_out_starts']}"
        assert r["collisions"] == str(m["collisions"]) and r["lost wall"] == str(m["lost_wall"])
        assert r["mean steps"] == f"{m['mean']['steps']:.1f}"
        assert r["along wall (m)"] == f"{m['mean']['distance_along_wall']:.2f}"
        assert (
            r["wall distance (m)"] == f"{m['mean']['wall_distance_mean']:.3f} +- {m['mean']['wall_distance_std']:.3f}"
        )
    interp = card_tables((run / "baseline" / "bundle" / CARD).read_text(), "Evaluation")[1]
    for r in interp:
        i = _metrics(run, "lidar_FNN", r["world"])["interpretability"]
        assert r["coverage 0.1"] == f"{i['coverage']['0.1']:.3f}" and r["rules used"] == str(i["rules_used"])
        assert r["swings (worst run)"] == f"{i['swing_rate_max']:.4f}"

    # training numbers from training.json
    training = json.loads((run / "baseline" / "training.json").read_text())
    text = (run / "baseline" / "bundle" / CARD).read_text()
    assert f"final s-metric {training['final_s_metric']:.4f}" in text
    assert f"{training['episode_evaluations']} episode evaluations in {training['train_seconds']:.1f} s" in text

    # the hybrid: on-policy CNN accuracy per world, and the CNN's test split from its metrics.json
    htext = (run / "hybrid_multitask" / "bundle" / CARD).read_text()
    tables = card_tables(htext, "Evaluation")
    on_policy = next(t for t in tables if t and "in/out agreement" in t[0])
    for r in on_policy:
        p = _metrics(run, "hybrid_FNN_multitask", r["world"])["on_policy"]
        assert r["steps"] == str(p["steps"])
        assert r["in/out agreement"] == " / ".join(f"{v:.4f}" for v in p["agreement"])
        off_edges = " / ".join("-" if v is None else f"{v:.4f}" for v in p["agreement_off_edge"])
        assert r["agreement off the edges"] == off_edges
    test = json.loads((run / "cnn_multitask" / "metrics.json").read_text())["test"]
    split = next(t for t in tables if t and "sector" in t[0])
    for r in split:
        assert r["in/out accuracy"] == f"{test['label_accuracy'][r['sector']]:.4f}"
        assert r["MAE in range (m)"] == f"{test['mae_in_range'][r['sector']]:.4f}"
    assert "300 frames" in htext  # the data set manifest, found from the CNN's recorded path
    # the CNN's own card carries the same test split
    ctext = (run / "cnn_multitask" / CARD).read_text()
    assert card_tables(ctext, "Evaluation")[-1] == split


def test_failures_are_put_down_to_the_corner_they_happen_at(run):
    write_run_cards(run)
    m = _metrics(run, "lidar_FNN", "unseen_l")
    text = (run / "baseline" / "bundle" / CARD).read_text()
    failed = [r for r in m["runs"] if not r["survived"]]
    if failed:
        assert f"failed {len(failed)}/{len(m['runs'])} starts" in text
        assert "Where the failures happen" in text
    ell = load_world("unseen_l")
    # the L block's concave vertex (4.2, 3.5) is an inner corner of 270 degrees; the outer ones are 90
    assert failure_place(ell, [4.6, 3.9, 0.0]).startswith("inner corner (270 deg, ell)")
    assert failure_place(ell, [6.9, 1.6, 0.0]).startswith("outer corner (90 deg, ell)")
    assert failure_place(ell, [4.5, 1.2, 0.0]) == "straight wall"


def test_refresh_adds_an_evaluation_and_a_report_and_keeps_what_it_had(run, tmp_path):
    bundle = run / "baseline" / "bundle"
    write_model_card(bundle)
    before = json.loads((bundle / EVALUATIONS).read_text())
    w = load_world("unseen_hex")
    summary, roll = evaluate(load_bundle(bundle, kind="tsk"), w, LidarInput(), EvalConfig(max_steps=60, n_starts=1))
    write_evaluation(summary, roll, w, tmp_path / "ev", "lidar FNN")
    report = tmp_path / "report" / "index.html"
    (report.parent / "assets").mkdir(parents=True)
    report.write_text("<html></html>")
    (report.parent / "assets" / "membership.png").write_bytes(b"\x89PNG")
    [card] = refresh(run / "baseline", evaluation=tmp_path / "ev", report=report)
    after = json.loads((bundle / EVALUATIONS).read_text())
    assert len(after) == len(before) + 1 and {e["world"] for e in after} == {*WORLDS, "unseen_hex"}
    text = card.read_text()
    assert "unseen\\_hex" in text and "report/index.html" in text and "assets/membership.png" in text
    assert verify_model_card(bundle) == []
    # a refresh without arguments keeps the evaluation and the report
    (tmp_path / "ev" / "metrics.json").unlink()  # a source that has gone: the recorded copy stays
    write_model_card(bundle)
    assert "unseen\\_hex" in card.read_text() and "report/index.html" in card.read_text()
    assert bundles_in(run) == [run / "cnn_multitask", run / "baseline" / "bundle", run / "hybrid_multitask" / "bundle"]


HOSTILE = "evil|world <script>alert(1)</script> `tick` $x$ *b* [l](javascript:x) ~~s~~ & # h"


def test_hostile_names_are_escaped(run, tmp_path):
    markdown = pytest.importorskip("markdown")  # Python-Markdown: the docs extra (make setup installs it)
    data = load_world("train").to_dict()
    data["name"] = HOSTILE
    data["obstacles"][0]["name"] = "<img src=x onerror=alert(1)>|"
    path = tmp_path / "evil.json"
    path.write_text(json.dumps(data))
    w = load_world(path)
    bundle = tmp_path / "bundle"
    shutil.copytree(run / "baseline" / "bundle", bundle)
    (bundle / EVALUATIONS).unlink()
    summary, roll = evaluate(load_bundle(bundle, kind="tsk"), w, LidarInput(), EvalConfig(max_steps=40, n_starts=2))
    summary["label"] = "lidar FNN | <b>bold</b>"
    write_evaluation(summary, roll, w, tmp_path / "ev", summary["label"])
    card = write_model_card(bundle, [tmp_path / "ev"])
    text = card.read_text()
    html = markdown.markdown(text, extensions=["tables", "fenced_code"])
    for bad in ("<script", "<img", "<b>", 'href="javascript', "<del", "<s>"):
        i = html.find(bad)
        assert i < 0, html[max(0, i - 200) : i + 100]
    assert "<code>tick</code>" not in html and "<em>b</em>" not in html
    rows = card_tables(text, "Evaluation")[0]
    assert (summary["label"], HOSTILE) in {(r["controller"], r["world"]) for r in rows}  # round trip
    for table in card_tables(text, "Evaluation"):  # every row keeps its columns
        assert all(len(r) == len(table[0]) for r in table)
    # the rendered table has as many cells in each row as the header
    for tab in html.split("<table>")[1:]:
        tab = tab.split("</table>")[0]
        heads = len(re.findall(r"<th[ >]", tab))
        for tr in tab.split("<tr>")[2:]:
            assert tr.count("<td") == heads
    assert verify_model_card(bundle) == []
    assert md("a\nb") == "a b"


def test_cli_evaluate_refreshes_the_card_and_explain_writes_its_report_next_to_the_bundle(run, tmp_path, capsys):
    from sim2d.world import WORLDS_DIR
    from xfuzzy.cli import main

    bundle = tmp_path / "fnn"
    shutil.copytree(run / "baseline" / "bundle", bundle)
    (bundle / EVALUATIONS).unlink(missing_ok=True)
    short = json.loads((WORLDS_DIR / "train.json").read_text())
    short["start_poses"] = [{"x": 6.5, "y": 7.4, "heading_deg": 0.0}]  # a collision within about 15 steps
    (tmp_path / "short.json").write_text(json.dumps(short))

    ev = tmp_path / "ev"
    assert main(["evaluate", str(bundle), "--world", "unseen_hex", "--steps", "30", "--out", str(ev), "--quiet"]) == 0
    assert f"updated the model card {bundle / CARD}" in capsys.readouterr().out
    rows = card_tables((bundle / CARD).read_text(), "Evaluation")[0]
    m = json.loads((ev / "metrics.json").read_text())
    assert [(r["world"], r["survived"]) for r in rows] == [("unseen_hex", f"{m['survived']}/{m['starts']}")]
    assert verify_model_card(bundle) == []

    args = ["explain", str(bundle), "--world", str(tmp_path / "short.json"), "--images", "1", "--timeline-steps", "3"]
    assert main([*args, "--quiet"]) == 0
    out = capsys.readouterr().out
    index = bundle / "report" / "index.html"  # no --out: next to the model, inside the bundle
    assert index.is_file() and f"open in a browser: {index.resolve()}" in out
    text = (bundle / CARD).read_text()
    assert "](report/index.html)" in text and "](report/assets/" in text
    assert "unseen\\_hex" in text  # the evaluation is kept
    assert load_bundle(bundle, kind="tsk") is not None  # the bundle still loads with its card and report


def test_card_says_which_worlds_looks_drivers_and_augmentation_the_cnn_saw(run):
    from xfuzzy.modelcard.training import _training, _training_data

    card = write_model_card(run / "cnn_multitask").read_text(encoding="utf-8")
    assert "world train (sha256" in card and "no appearance randomisation" in card
    assert "Colour augmentation** of the CNN's batches: off" in card
    assert "The camera is yawed 45.0 degrees left with a 100.0-degree field of view" in card
    hybrid_card = write_model_card(run / "hybrid_multitask" / "bundle").read_text(encoding="utf-8")
    assert "The camera is yawed 45.0 degrees left with a 100.0-degree field of view" in hybrid_card
    recorded = json.loads((run / "cnn_multitask" / "model.json").read_text(encoding="utf-8"))["inference"]["precision"]
    assert f"**Inference arithmetic**: {recorded} (`inference.precision` in model.json)" in card
    assert f"**Inference arithmetic**: {recorded} (`inference.precision` in cnn/model.json)" in hybrid_card
    manifest = json.loads((run / "dataset" / "manifest.json").read_text(encoding="utf-8"))
    two = {
        **manifest,
        "worlds": [{"name": "train", "sha256": "a" * 64}, {"name": "train_cross", "sha256": "b" * 64}],
        "looks": {"share_drawn": 0.5},
        "drivers": [{"name": "lidar FNN (baseline/bundle)", "identity": "x"}],
    }
    text = "\n".join(_training_data({"kind": "cnn"}, None, two))
    assert "worlds train (sha256 aaaaaaaaaaaa), train\\_cross (sha256 bbbbbbbbbbbb)" in text
    assert "50% of the episodes in a look drawn" in text and "no appearance randomisation" not in text
    assert r"lidar FNN \(baseline/bundle\)" in text
    metrics = json.loads((run / "cnn_multitask" / "metrics.json").read_text(encoding="utf-8"))
    aug = {"probability": 0.8, "gain": [0.75, 1.25], "saturation": [0, 2], "brightness": [0.75, 1.15]}
    metrics["settings"] = {**metrics["settings"], "color_augment": aug, "initialised_from": "c" * 64}
    text = "\n".join(_training(None, None, metrics))
    assert "Colour augmentation** of the CNN's batches: on (share 0.8, channel order" in text
    assert "fine-tuned** from a network with weights sha256 cccccccccccc" in text
