"""The report's timeline is explain.timeline.rule_timeline's data, rounded for the page (one timeline)."""

import json
import re

import numpy as np

from sim2d import load_world
from xfuzzy.control.evaluate import EvalConfig, evaluate
from xfuzzy.control.rollout import LidarInput
from xfuzzy.explain.report_data import TIMELINE_FLIP_RESOLUTION, LongestRun, ReportInputs
from xfuzzy.explain.run import build_report
from xfuzzy.explain.timeline import rule_timeline
from xfuzzy.fuzzy.tsk import TSK


def test_report_timeline_is_the_rule_timeline(tmp_path):
    rng = np.random.default_rng(0)
    tsk = TSK(rng.uniform(0, 3, (6, 4)), rng.uniform(0.3, 1.5, (6, 4)), rng.uniform(-2, 2, 6), input_range=(0, 3))
    world = load_world("train")
    run = evaluate(tsk, world, LidarInput(), EvalConfig(max_steps=40))
    inp = ReportInputs("t", tsk, LidarInput(), world, "hand rules", timeline_steps=5, timeline_every=3, run=run)
    index = build_report(inp, tmp_path / "r")
    html = index.read_text()
    shown = json.loads(re.search(r'id="timeline-data"[^>]*>(.*?)</script>', html, re.S).group(1))
    longest = LongestRun.of(run[1])
    picks = np.arange(0, len(longest.steer), 3)[:5]
    tl = rule_timeline(tsk, longest.inputs[picks], steps=picks, flip_resolution=TIMELINE_FLIP_RESOLUTION)
    assert [s["t"] for s in shown] == picks.tolist() and len(shown) >= 2
    for k, step in enumerate(shown):
        np.testing.assert_allclose(step["firing"], tl.normalised_firing_strengths[k], atol=1e-5)
        np.testing.assert_allclose(step["gradient"], tl.sensitivity[k], atol=1e-4)
        np.testing.assert_allclose(step["membership"], tl.membership_degrees[k], rtol=1e-2, atol=1e-300)
        flips = [np.nan if v is None else v for v in step["flip"]]
        np.testing.assert_allclose(flips, tl.flip_delta[k], atol=1e-3)
        assert step["steer"] == round(float(tl.steer[k]), 5)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["r"]  # written atomically: no temporary left
