"""The explorer's JSON API on a running server: what it answers equals the library's own numbers, and
every bad request gets HTTP 400 with one line of JSON (never a traceback)."""

from __future__ import annotations

import dataclasses
import http.client
import json
import socket
from typing import Any
from urllib.parse import urlencode

import numpy as np
import pytest

from sim2d import Camera, SimConfig, load_world
from sim2d.sensors import Sensors
from sim2d.world import Pose
from xfuzzy.control.evaluate import EvalConfig, evaluate
from xfuzzy.control.rollout import RolloutConfig
from xfuzzy.explain.chain import ChainOcclusion, chain_trace
from xfuzzy.explain.maps import sky_rows_from_camera
from xfuzzy.explore.server import ExploreServer, running

from .conftest import POSE


def get(server: ExploreServer, path: str, host: str | None = None, method: str = "GET") -> tuple[int, dict, Any]:
    """(status, headers, parsed JSON body or the raw bytes) of one request to the server."""
    conn = http.client.HTTPConnection("127.0.0.1", server.port, timeout=60)
    try:
        conn.putrequest(method, path, skip_host=True)
        conn.putheader("Host", host or f"127.0.0.1:{server.port}")
        conn.endheaders()
        res = conn.getresponse()
        body = res.read()
        headers = {k.lower(): v for k, v in res.getheaders()}
    finally:
        conn.close()
    if headers.get("content-type") == "application/json":
        return res.status, headers, json.loads(body)
    return res.status, headers, body


def query(pose: tuple[float, float, float], **more: Any) -> str:
    return urlencode({"x": repr(pose[0]), "y": repr(pose[1]), "theta": repr(pose[2]), **more})


def test_the_server_starts_and_stops_on_a_free_local_port(explorers):
    with running(explorers["tsk"]) as server:
        assert server.server_address[0] == "127.0.0.1" and server.port > 0
        assert server.url == f"http://127.0.0.1:{server.port}/"
        status, _, info = get(server, "/api/info")
        assert status == 200 and info["kind"] == "tsk" and info["camera"] is None
    with pytest.raises(OSError), socket.create_connection(("127.0.0.1", server.port), timeout=2):
        pass  # nothing listens there any more


def test_lidar_state_is_the_library_s(servers, explorers):
    status, headers, s = get(servers["tsk"], "/api/state?" + query(POSE))
    assert status == 200 and "default-src 'none'" in headers["content-security-policy"]
    tsk = explorers["tsk"].loaded.controller
    cfg = SimConfig()
    lidar = Sensors(load_world("train").segments, cfg.lidar, cfg.aux).lidar(np.array([POSE])).left
    assert s["lidar"] == lidar[0].tolist() and s["inputs"] == lidar[0].tolist() and s["cnn"] is None
    inf = tsk.infer(lidar)
    assert s["steer"] == pytest.approx(float(inf.output[0]), abs=1e-12)
    assert s["normalised"] == pytest.approx(inf.normalised_firing_strengths[0].tolist(), abs=1e-12)
    assert np.allclose(s["membership"], inf.membership_degrees[0], atol=1e-12, rtol=0)
    read = tsk.clamp_inputs(lidar)
    assert s["read_as"] == read[0].tolist()
    assert s["gradient"] == pytest.approx(tsk.input_gradient(read)[0].tolist(), abs=1e-12)
    # the decision in words: the parts sum to the steering; the surface's grid is the rule base's output
    assert sum(r["contribution"] for r in s["why"]["rules"]) == pytest.approx(s["steer"], abs=1e-12)
    surf = s["surface"]
    grad = np.abs(tsk.input_gradient(read)[0])
    assert {surf["x_name"], surf["y_name"]} == {tsk.input_names[j] for j in np.argsort(-grad, kind="stable")[:2]}
    i, j = 3, 17
    probe = {**surf["fixed"], surf["x_name"]: surf["x"][i], surf["y_name"]: surf["y"][j]}
    expect = float(tsk.output(np.array([probe[n] for n in tsk.input_names])))
    assert surf["steer"][i][j] == pytest.approx(expect, abs=1e-12)
    assert surf["point"] == [s["read_as"][tsk.input_names.index(surf[a])] for a in ("x_name", "y_name")]
    for k, delta in enumerate(s["flip_delta"]):  # a flip lands on the other side of steer = 0
        if delta is not None:
            probe = np.array(s["read_as"])
            probe[k] += delta
            assert np.sign(float(tsk.output(probe))) == -np.sign(s["steer"])


def test_hybrid_state_has_the_frame_and_the_cnn(servers, explorers):
    status, _, s = get(servers["hybrid"], "/api/state?" + query(POSE))
    assert status == 200
    ex = explorers["hybrid"]
    frame = Camera(load_world("train"), ex.loaded.camera).render(np.array([POSE]))
    import base64

    assert base64.b64decode(s["frame"]["rgb"]) == frame[0].tobytes()
    trace = chain_trace(ex.loaded.hybrid.cnn, ex.loaded.controller, frame)
    assert s["cnn"]["distances"] == pytest.approx(trace.distances[0].tolist(), abs=1e-5)
    assert s["cnn"]["probability"] == pytest.approx(trace.in_range_probability[0].tolist(), abs=1e-6)
    assert s["inputs"] == s["cnn"]["distances"]
    assert s["steer"] == pytest.approx(float(ex.loaded.controller.output(np.array(s["inputs"]))), abs=1e-12)
    from xfuzzy.explain.uncertainty import members_readings, steering_band

    band = steering_band(ex.loaded.controller, members_readings(ex.loaded.estimator, frame))
    assert s["cnn"]["band"] == [float(band["low"][0]), float(band["high"][0])]
    assert s["cnn"]["band"][0] <= s["steer"] <= s["cnn"]["band"][1] and s["cnn"]["unsure"] == bool(band["unsure"][0])


@pytest.mark.parametrize("stride", [8, 4])
def test_occlusion_equals_captum_s_chain_occlusion(servers, explorers, stride):
    status, _, o = get(servers["hybrid"], "/api/occlusion?" + query(POSE, stride=stride))
    assert status == 200 and o["stride"] == stride
    ex = explorers["hybrid"]
    camera = Camera(load_world("train"), ex.loaded.camera)
    frame = camera.render(np.array([POSE]))
    occ = ChainOcclusion(ex.loaded.hybrid.cnn, ex.loaded.controller, sky_rows_from_camera(camera))
    want = occ.attribute(frame, stride=stride, window=stride).saliency.maps[0, 0]
    got = np.array([[np.nan if v is None else v for v in row] for row in o["map"]])
    assert np.array_equal(np.isnan(got), np.isnan(want))
    top = np.nanmax(np.abs(want))
    assert top > 0.01  # the map says something
    # equal to float rounding: Captum differences two fp32 forward passes, the explorer propagates the change
    assert np.allclose(got[~np.isnan(got)], want[~np.isnan(want)], rtol=0, atol=1e-4 * top)


@pytest.mark.parametrize("kind", ["tsk", "hybrid"])
def test_play_is_evaluate_from_the_same_start(servers, explorers, kind):
    status, _, t = get(servers[kind], "/api/play?" + query(POSE, steps=60))
    assert status == 200 and t["max_steps"] == 60
    ex = explorers[kind]
    world = dataclasses.replace(load_world("train"), start_poses=(Pose(*POSE),))
    config = EvalConfig(max_steps=60, rollout=RolloutConfig(sim=SimConfig(camera=ex.loaded.camera)))
    summary, res = evaluate(ex.loaded.controller, world, ex.source(), config)
    n = int(res.steps[0, 0])
    assert n > 10 and t["steps"] == n and t["survived"] == summary["runs"][0]["survived"]
    assert np.array_equal(np.array(t["poses"]), res.poses[: n + 1, 0])
    assert np.array_equal(np.array(t["steer"]), res.steer[:n, 0])
    # and each step's state is the decision the rollout took there
    status, _, s = get(servers[kind], "/api/state?" + query(tuple(t["poses"][5])))
    assert s["steer"] == pytest.approx(t["steer"][5], abs=1e-12)


def test_play_equals_the_evaluate_command(servers, bundles, tmp_path):
    from xfuzzy.cli import main

    world = load_world("train").to_dict()
    world["start_poses"] = [{"x": POSE[0], "y": POSE[1], "heading_deg": 90.0}]
    (tmp_path / "w.json").write_text(json.dumps(world))
    out = tmp_path / "eval"
    argv = ["evaluate", str(bundles / "tsk"), "--world", str(tmp_path / "w.json"), "--steps", "80", "--out", str(out)]
    assert main(argv) == 0
    run = json.loads((out / "trajectory.json").read_text())["runs"][0]
    _, _, t = get(servers["tsk"], "/api/play?" + query(POSE, steps=80))
    assert t["steps"] == run["steps"]
    assert np.allclose(t["poses"], run["poses"], atol=1e-5)  # the command rounds to 5 decimals


BAD = [
    ("/api/state?x=nan&y=1&theta=0", "x: expected a finite decimal number"),
    ("/api/state?x=inf&y=1&theta=0", "x: expected a finite decimal number"),
    ("/api/state?x=1e999&y=1&theta=0", "x: expected a finite number"),
    ("/api/state?x=1_0&y=1&theta=0", "x: expected a finite decimal number"),
    ("/api/state?x=0x1&y=1&theta=0", "x: expected a finite decimal number"),
    ("/api/state?x=&y=1&theta=0", "x: expected a finite decimal number"),
    ("/api/state?x=1" + "0" * 40 + "&y=1&theta=0", "x: longer than"),
    ("/api/state?x=9&y=1&theta=0", "outside the arena"),
    ("/api/state?x=-1e300&y=1&theta=0", "outside the arena"),
    ("/api/state?x=4&y=4&theta=0", "inside the obstacle 'block'"),
    ("/api/state?x=1&y=1&theta=1e300", "theta: expected a heading"),
    ("/api/state?x=1&y=1", "missing parameter theta"),
    ("/api/state?x=1&y=1&theta=0&x=2", "x: given more than once"),
    ("/api/state?x=1&y=1&theta=0&bundle=..%2F..", "unknown parameter 'bundle'"),
    ("/api/state?" + "&".join(f"p{i}=1" for i in range(20)), "too many parameters"),
    ("/api/info?world=unseen_l", "unknown parameter 'world'"),
    ("/api/play?x=1&y=1&theta=0&steps=99999", "steps: expected a whole number in [1, 2000]"),
    ("/api/play?x=1&y=1&theta=0&steps=-3", "steps: expected a whole number"),
    ("/api/play?x=1&y=1&theta=0&steps=2.5", "steps: expected a whole number"),
    ("/api/occlusion?x=1&y=1&theta=0&stride=5", "stride: expected one of 8, 4"),
    ("/api/occlusion?x=1&y=1&theta=0", "missing parameter stride"),
]


@pytest.mark.parametrize("path, said", BAD)
def test_bad_requests_get_a_one_line_error(servers, path, said):
    status, headers, body = get(servers["hybrid"], path)
    assert status == 400 and headers["content-type"] == "application/json"
    assert set(body) == {"error"} and said in body["error"] and "\n" not in body["error"]
    assert "Traceback" not in body["error"]


def test_a_lidar_bundle_has_no_occlusion(servers):
    status, _, body = get(servers["tsk"], "/api/occlusion?" + query(POSE, stride=8))
    assert status == 400 and "no camera" in body["error"]


@pytest.mark.parametrize(
    "path",
    ["/../../etc/passwd", "/static/app.js", "/state.py", "/%2e%2e/state.py", "/app.js/..", "/api", "/favicon.ico"],
)
def test_only_the_whitelisted_files_are_served(servers, path):
    status, _, body = get(servers["tsk"], path)
    assert status == 404 and "no such page" in body["error"]


def test_static_files_other_hosts_and_methods(servers):
    s = servers["tsk"]
    status, headers, body = get(s, "/")
    assert status == 200 and headers["content-type"].startswith("text/html") and b"/app.js" in body
    assert get(s, "/app.js")[0] == 200 and get(s, "/style.css")[0] == 200
    assert get(s, "/api/info", host="attacker.example:80")[0] == 403  # DNS rebinding
    assert get(s, "/api/info", host=f"localhost:{s.port}")[0] == 200
    status, _, body = get(s, "/api/state", method="POST")
    assert status == 405 and "GET only" in body["error"]


def test_an_internal_failure_is_one_line_without_a_traceback(explorers, monkeypatch, capsys):
    def broken(pose: np.ndarray) -> dict:
        raise RuntimeError("secret detail")

    with running(explorers["tsk"]) as server:
        monkeypatch.setattr(server.explorer, "state", broken)
        status, _, body = get(server, "/api/state?" + query(POSE))
    assert status == 500 and body == {"error": "internal error (RuntimeError)"}
    assert "secret detail" in capsys.readouterr().err  # the traceback stays in the terminal
