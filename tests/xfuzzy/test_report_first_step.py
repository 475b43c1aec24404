"""`xfuzzy explain` on a controller that fails on its first step everywhere still writes a report."""

import json

import numpy as np

from sim2d import load_world
from xfuzzy.bundle import save_bundle
from xfuzzy.cli import main
from xfuzzy.fuzzy.tsk import TSK


def test_explain_when_every_run_fails_at_once(tmp_path, capsys):
    world = load_world("train").to_dict()
    world["name"] = "cramped"
    world["start_poses"] = [{"x": 0.3, "y": 4.0, "heading_deg": 90.0}]  # 0.3 m from the outer wall: collision
    path = tmp_path / "cramped.json"
    path.write_text(json.dumps(world))
    rng = np.random.default_rng(0)
    tsk = TSK(rng.uniform(0, 3, (10, 4)), rng.uniform(0.3, 1.5, (10, 4)), rng.uniform(-3, 3, 10), input_range=(0, 3))
    save_bundle(tsk, tmp_path / "fnn")
    rc = main(["explain", str(tmp_path / "fnn"), "--out", str(tmp_path / "r"), "--world", str(path), "--quiet"])
    assert rc == 0, capsys.readouterr().err
    html = (tmp_path / "r" / "index.html").read_text()
    assert "no decision was recorded" in html and 'id="rules"' in html and 'id="timeline"' not in html
