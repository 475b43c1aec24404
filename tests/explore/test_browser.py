"""The explorer's page in Chromium (playwright, the session's Debian chromium): drag the robot, and the
camera frame, S1..S4 and the steering change and equal the library's at the new pose; play drives the
trajectory ``evaluate`` gives from that start; stop and the step slider go back; no console errors."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from sim2d import Camera, SimConfig, load_world
from sim2d.sensors import Sensors
from sim2d.world import Pose
from xfuzzy.control.evaluate import EvalConfig, evaluate
from xfuzzy.control.rollout import RolloutConfig

SETTLED = "() => window.explore.state && window.explore.fine && window.explore.busy === 0"


@pytest.fixture()
def page(browser):
    # bypass_csp: playwright's wait_for_function evaluates strings, which the page's policy forbids (so the
    # escaping test below holds without the policy's help, too)
    page = browser.new_page(viewport={"width": 1400, "height": 1000}, bypass_csp=True)
    page.set_default_timeout(120_000)  # a hybrid's frame on a loaded 2-core machine: no result waits on time
    errors: list[str] = []
    page.on("console", lambda m: errors.append(m.text) if m.type == "error" else None)
    page.on("pageerror", lambda e: errors.append(str(e)))
    page.errors = errors
    yield page
    page.close()


def shown_pose(page) -> tuple[float, float, float]:
    return tuple(page.evaluate("window.explore.state.pose"))


def drag(page, start: tuple[float, float], end: tuple[float, float]) -> None:
    """Drag in world coordinates (m) on the top view."""
    a = page.evaluate(f"window.explore.toPage({start[0]}, {start[1]})")
    b = page.evaluate(f"window.explore.toPage({end[0]}, {end[1]})")
    page.mouse.move(*a)
    page.mouse.down()
    page.mouse.move(*b, steps=8)
    page.mouse.up()
    page.wait_for_function(SETTLED + " && window.explore.state.pose[0] === window.explore.pose[0]")


def frame_pixels(page) -> np.ndarray:
    data = page.evaluate(
        "(() => { const c = document.getElementById('frame');"
        " return Array.from(c.getContext('2d').getImageData(0, 0, c.width, c.height).data); })()"
    )
    h = page.evaluate("document.getElementById('frame').height")
    return np.array(data, dtype=np.uint8).reshape(h, -1, 4)[..., :3]


def check_panels(page, explorer, pose) -> None:
    """The page's frame, S1..S4 and steering are the library's at ``pose``."""
    tsk = explorer.loaded.controller
    cfg = SimConfig(camera=explorer.loaded.camera)
    lidar = Sensors(load_world("train").segments, cfg.lidar, cfg.aux).lidar(np.array([pose])).left[0]
    for k in range(4):
        assert float(page.inner_text(f"#lidar-{k + 1}").split()[0]) == pytest.approx(lidar[k], abs=5e-4)
    if explorer.is_hybrid:
        frame = Camera(load_world("train"), cfg.camera).render(np.array([pose]))
        assert np.array_equal(frame_pixels(page), frame[0])
        inputs = explorer.loaded.estimator(frame)[0]
        for k in range(4):
            assert float(page.inner_text(f"#cnn-{k + 1}").split()[0]) == pytest.approx(inputs[k], abs=5e-4)
    else:
        inputs = lidar
    steer = float(tsk.output(inputs))
    assert float(page.inner_text("#steer")) == pytest.approx(steer, abs=5e-4)
    assert page.evaluate("window.explore.state.steer") == pytest.approx(steer, abs=1e-12)
    from xfuzzy.explain.why import decision

    assert page.inner_text("#why") == decision(tsk, inputs).sentence()  # the decision in words
    axes = page.evaluate("[window.explore.state.surface.x_name, window.explore.state.surface.y_name]")
    assert page.inner_text("#surface-axes") == f"{axes[0]} (across) and {axes[1]} (up)"


@pytest.mark.parametrize("kind", ["hybrid", "tsk"])
def test_drag_play_stop_and_scrub(page, servers, explorers, kind):
    server, explorer = servers[kind], explorers[kind]
    page.goto(server.url)
    page.wait_for_function(SETTLED)
    assert page.is_hidden("#camera-panel") == (kind == "tsk")
    assert page.inner_text("#label") == explorer.loaded.label
    start = shown_pose(page)
    check_panels(page, explorer, start)
    before = {"steer": page.inner_text("#steer"), "s3": page.inner_text("#lidar-3")}
    frame_before = frame_pixels(page) if kind == "hybrid" else None

    drag(page, start[:2], (start[0] - 0.6, start[1] + 0.5))  # move the robot
    moved = shown_pose(page)
    assert moved[0] == pytest.approx(start[0] - 0.6, abs=0.02) and moved[2] == start[2]
    check_panels(page, explorer, moved)
    assert page.inner_text("#steer") != before["steer"] or page.inner_text("#lidar-3") != before["s3"]
    if kind == "hybrid":
        assert not np.array_equal(frame_pixels(page), frame_before)
        assert page.evaluate("window.explore.occlusion.stride") == 4  # refined after the coarse map

    handle = page.evaluate(
        "(() => { const p = window.explore.pose; const d = 0.22 + 0.35;"
        " return [p[0] + d * Math.cos(p[2]), p[1] + d * Math.sin(p[2])]; })()"
    )
    drag(page, handle, (moved[0] - 0.5, moved[1] + 0.5))  # turn it with the handle
    turned = shown_pose(page)
    assert turned[:2] == moved[:2] and turned[2] == pytest.approx(3 * np.pi / 4, abs=0.05)
    check_panels(page, explorer, turned)

    page.focus("#world")
    page.keyboard.press("ArrowLeft")  # turn 5 degrees
    page.wait_for_function(SETTLED + " && window.explore.state.pose[2] === window.explore.pose[2]")
    keyed = shown_pose(page)
    assert keyed[2] == pytest.approx(turned[2] + np.pi / 36, abs=1e-9)

    drag(page, keyed[:2], (6.3, 3.76))  # back beside the block, then play from there
    play_from = shown_pose(page)
    page.fill("#steps", "60")
    page.click("#play")
    page.wait_for_function("window.explore.trajectory !== null && window.explore.step > 3")
    traj = page.evaluate("window.explore.trajectory")
    world = dataclasses.replace(load_world("train"), start_poses=(Pose(*play_from),))
    config = EvalConfig(max_steps=60, rollout=RolloutConfig(sim=SimConfig(camera=explorer.loaded.camera)))
    _, res = evaluate(explorer.loaded.controller, world, explorer.source(), config)
    n = int(res.steps[0, 0])
    assert traj["start"] == list(play_from) and traj["steps"] == n
    assert np.array_equal(np.array(traj["poses"]), res.poses[: n + 1, 0])

    page.click("#stop")
    stopped = page.evaluate("window.explore.step")
    page.wait_for_timeout(300)
    assert page.evaluate("window.explore.step") == stopped  # it stays where it stopped
    page.fill("#step", "2")
    page.dispatch_event("#step", "input")
    page.wait_for_function(SETTLED + " && window.explore.state.pose[0] === window.explore.pose[0]")
    assert page.inner_text("#step-label") == "2"
    assert shown_pose(page) == tuple(traj["poses"][2])
    check_panels(page, explorer, tuple(traj["poses"][2]))
    assert page.errors == []


def test_bundle_strings_are_shown_as_text_not_html(page, explorers):
    """A world file's names reach the page as text (a hostile name would otherwise run script)."""
    from sim2d import World
    from sim2d.world import WORLDS_DIR
    from xfuzzy.explore.server import running
    from xfuzzy.explore.state import Explorer

    data = __import__("json").loads((WORLDS_DIR / "train.json").read_text())
    data["name"] = "<img src=x onerror='window.__pwned=1'>"
    data["obstacles"][0]["name"] = "<script>window.__pwned2=1</script>"
    with running(Explorer(explorers["tsk"].loaded, World.from_dict(data))) as server:
        page.goto(server.url)
        page.wait_for_function(SETTLED)
        assert page.inner_text("#world-name") == data["name"]
        assert page.evaluate("window.__pwned === undefined && window.__pwned2 === undefined")
        assert page.evaluate("document.querySelectorAll('img').length") == 0
    assert page.errors == []
