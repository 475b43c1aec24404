import json
from pathlib import Path

import numpy as np
import pytest

from sim2d import World
from sim2d.world import WORLDS_DIR
from xfuzzy.control.rollout import LidarInput
from xfuzzy.explain.report_data import ReportInputs
from xfuzzy.explain.run import build_report
from xfuzzy.fuzzy.tsk import TSK


def _hand_controller() -> TSK:
    # keep S1 near 0.8 m: turn left when far, right when close or when a wall is ahead
    m = np.array([[0.4, 1.0, 1.5, 3.0], [1.6, 1.0, 1.5, 3.0], [0.8, 0.9, 0.6, 3.0]])
    s = np.full((3, 4), 1.0)
    s[:, 3] = 5.0
    return TSK(centres=m, widths=s, consequents=np.array([-1.5, 1.2, -2.5]))


@pytest.fixture(scope="module")
def report(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("r") / "report"
    inp = ReportInputs(
        title="test <script>window.__pwned = 1</script> report",
        controller=_hand_controller(),
        source=LidarInput(),
        world=World.from_dict(
            {**json.loads((WORLDS_DIR / "train.json").read_text()), "name": "<img src=x onerror='window.__pwned2=1'>"}
        ),
        label="hand-written <b>rules</b>",
        timeline_steps=12,
    )
    return build_report(inp, out)


def test_report_renders_without_errors_and_the_slider_scrubs(browser, report, tmp_path):
    page = browser.new_page()
    errors: list[str] = []
    page.on("console", lambda m: errors.append(m.text) if m.type == "error" else None)
    page.on("pageerror", lambda e: errors.append(str(e)))
    failed: list[str] = []
    page.on("requestfailed", lambda r: failed.append(r.url))
    page.goto(report.as_uri())
    page.wait_for_load_state("load")
    assert errors == [] and failed == []
    broken = page.evaluate("Array.from(document.images).filter(i => !i.complete || i.naturalWidth === 0).length")
    assert "onerror" in page.inner_text("#world")  # shown as text
    assert page.evaluate("document.images.length") >= 5 and broken == 0
    assert page.evaluate("window.__pwned === undefined")  # the title's <script> was escaped
    assert page.evaluate("window.__pwned2 === undefined")  # so was the world name from the file
    assert page.evaluate("document.querySelectorAll('img[src=x]').length") == 0
    assert "<script>window.__pwned" in page.inner_text("h1")
    first = page.get_attribute("#tl-frame", "src")
    page.fill("#step", "7")
    page.dispatch_event("#step", "input")
    assert page.get_attribute("#tl-frame", "src") != first
    assert page.inner_text("#step-label") == "28"
    shown = page.evaluate("JSON.parse(document.getElementById('timeline-data').textContent)[7]")
    assert page.inner_text("#tl-steer") == f"{shown['steer']:.3f}"
    assert page.inner_text("#frame-label") == "8"
    # the rule rows show raw firing strengths and memberships with significant digits, from the step's data
    row = page.query_selector_all("#tl-rules tr")[1]
    raw = row.query_selector("td.raw").inner_text()
    assert raw and float(raw) == pytest.approx(shown["raw"][0], rel=0.01, abs=1e-300)
    mus = [float(v) for v in row.query_selector("td.mu").inner_text().split(" / ")]
    assert mus == pytest.approx(shown["membership"][0], rel=0.01, abs=1e-300)
    # the decision in words, and each rule's part of the command, which sum to the command shown
    from xfuzzy.explain.why import parse_sentence

    why = page.inner_text("#tl-why")
    assert why == shown["why"] and why.startswith("turns ")
    parts = [float(td.inner_text()) for td in page.query_selector_all("#tl-rules td.part")]
    assert parts == pytest.approx(shown["contribution"], abs=6e-4)
    assert sum(shown["contribution"]) == pytest.approx(shown["steer"], abs=1e-3)
    assert parse_sentence(why) and all(1 <= r <= 3 for r in parse_sentence(why))
    pairs = [f.get_attribute("data-pair") for f in page.query_selector_all("#rules figure[data-pair]")]
    assert len(pairs) == 2 and len(set(pairs)) == 2
    assert "randomising the rule consequents changed the sentence of" in page.inner_text("#sanity-verdict")
    shown_cf = page.query_selector_all("#timeline figure[data-step] img")
    assert len(shown_cf) == 3 and all(i.evaluate("i => i.naturalWidth > 0") for i in shown_cf)
    assert page.query_selector("#interpretability") is not None
    page.screenshot(path=str(tmp_path / "report.png"), full_page=True)
    assert (tmp_path / "report.png").stat().st_size > 10_000


def test_report_folder_is_self_contained(report):
    html = report.read_text()
    assert "http://" not in html and "https://" not in html
    for src in __import__("re").findall(r'src="([^"]+)"', html):
        assert (report.parent / src).exists(), src
