"""The quick demo end to end (about 2 minutes on 2 cores), then `xfuzzy explain` on its saved bundles."""

import json
import re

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
    for folder in ["dataset", "cnn_multitask", "cnn_regression", "baseline", "hybrid_multitask", "hybrid_regression"]:
        assert (out / folder).is_dir(), folder
    assert load_bundle(out / "hybrid_multitask" / "bundle", kind="hybrid").cnn.cfg.multitask
    assert not load_bundle(out / "hybrid_regression" / "bundle", kind="hybrid").cnn.cfg.multitask
    table = json.loads((out / "eval" / "table.json").read_text())
    assert {(m["label"], m["world"]) for m in table} == {
        (c, w)
        for c in ["lidar FNN", "hybrid FNN (multitask)", "hybrid FNN (regression)"]
        for w in ["train", "unseen_l", "unseen_hex"]
    }
    assert all(m["inputs"].startswith("cnn") for m in table if m["label"].startswith("hybrid"))
    assert all("input_mae_vs_lidar" in m for m in table if m["label"].startswith("hybrid"))
    curves = json.loads((out / "generalisation" / "s_metric.json").read_text())
    assert len(curves) == 2 and all(len(v) == PRESETS["quick"].unseen.generations + 1 for v in curves.values())
    html = (out / "report" / "index.html").read_text()
    for section in ["summary", "world", "cnn", "saliency", "faithfulness", "rules", "firing", "evaluation", "timeline"]:
        assert f'id="{section}"' in html, section
    for src in re.findall(r'src="(assets/[^"]+)"', html):
        assert (out / "report" / src).exists(), src
    assert summary["report"].endswith("index.html")
    assert set(summary["timings_s"]) >= {"collect", "train-cnn multitask", "evaluate", "explain"}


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
