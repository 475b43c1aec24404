"""Latency of ``xfuzzy explore``: how long after a move of the robot each panel has its data.

A server runs in this process on a free port of 127.0.0.1 (as ``xfuzzy explore`` runs it: one torch
thread), once for a lidar bundle and once for a hybrid bundle with the Table I CNN (64 x 64 camera,
fresh weights scaled by ``--scale`` so that the eq. 9 distances and the occlusion map are not flat)
and a random 10-rule TSK. A drag is ``--moves`` poses along a circle round the block of the training
world; for each move the client times, over HTTP, as the page asks:

- ``state``: every panel but the occlusion map (lidar, camera frame, CNN S1..S4 and in-range
  probability, rules, memberships, steering, d steer / d S, flip distances);
- ``+ coarse map``: then the chain occlusion map at 8-pixel patches (what the page shows first);
- ``+ fine map``: then the map at 4-pixel patches (the report's stride), i.e. every panel final.

The baseline is the library's Captum path for the same fine map (:class:`xfuzzy.explain.chain.ChainOcclusion`,
what ``xfuzzy explain`` runs), timed on the same frames in the same run: the ratio says what the
incremental chain occlusion (:mod:`xfuzzy.explain.chain_incremental`) buys. Play: one ``/api/play``
of ``--play-steps`` steps per bundle. With ``--browser`` the same moves are made on the page in
Chromium (Debian's ``chromium``, driven by playwright): from the move to each panel drawn, as a
student sees it (JSON decoding, tables, canvases included). The load average is printed: on a shared
2-core machine the absolute times move with it, the same-run ratio less.

    python benchmarks/bench_explore.py [--moves 40] [--scale 3] [--play-steps 400] [--threads 1] [--browser]
"""

from __future__ import annotations

import argparse
import http.client
import json
import os
import tempfile
import time
from pathlib import Path
from urllib.parse import urlencode

import numpy as np
import torch

from sim2d import CameraConfig, load_world
from xfuzzy.bundle import save_bundle
from xfuzzy.control.hybrid import HybridController
from xfuzzy.explain.chain import ChainOcclusion
from xfuzzy.explain.load import load_controller
from xfuzzy.explore.server import ExploreServer, running
from xfuzzy.explore.state import Explorer
from xfuzzy.fuzzy.tsk import TSK
from xfuzzy.vision.models import CNNConfig, DistanceCNN

#: The budget the issue sets for every panel after a move, ms.
BUDGET_MS = 200.0


def bundles(root: Path, scale: float) -> dict[str, Path]:
    """A lidar bundle (random rules) and a hybrid one (the Table I CNN, weights scaled, + the same rules)."""
    tsk = TSK.uniform(np.random.default_rng(0), input_range=(0.0, 3.0))
    net = DistanceCNN(CNNConfig(), generator=torch.Generator().manual_seed(0))
    with torch.no_grad():
        for p in net.parameters():
            p.mul_(scale)
        net.regression.bias.add_(1.0)
    net.camera = CameraConfig()
    save_bundle(tsk, root / "tsk")
    save_bundle(HybridController(cnn=net, fnn=tsk, camera=CameraConfig()), root / "hybrid")
    return {"lidar": root / "tsk", "hybrid": root / "hybrid"}


def drag(n: int) -> np.ndarray:
    """n poses (n, 3) on a circle round the block of the training world, heading along it."""
    a = np.linspace(0.0, 2 * np.pi, n, endpoint=False)
    c, r = np.array([4.0, 4.0]), np.array([2.6, 2.2])
    xy = c + r * np.stack([np.cos(a), np.sin(a)], axis=1)
    return np.column_stack([xy, a + np.pi / 2])


def get(server: ExploreServer, path: str, **params: object) -> tuple[float, dict]:
    """(ms until the whole answer arrived, the answer) of one GET."""
    t0 = time.perf_counter()
    conn = http.client.HTTPConnection("127.0.0.1", server.port, timeout=120)
    conn.request("GET", f"{path}?{urlencode({k: repr(v) for k, v in params.items()})}")
    res = conn.getresponse()
    body = res.read()
    conn.close()
    ms = 1000 * (time.perf_counter() - t0)
    data = json.loads(body)
    if res.status != 200:
        raise RuntimeError(f"{path}: {res.status} {data}")
    return ms, data


def moves(server: ExploreServer, poses: np.ndarray, hybrid: bool) -> dict[str, list[float]]:
    """Per move: ms to the state, + the coarse map, + the fine map (cumulative, as the page asks)."""
    out: dict[str, list[float]] = {"state": [], "+ coarse map": [], "+ fine map": []}
    for x, y, theta in poses:
        pose = {"x": float(x), "y": float(y), "theta": float(theta)}
        t, _ = get(server, "/api/state", **pose)
        out["state"].append(t)
        if hybrid:
            coarse, _ = get(server, "/api/occlusion", **pose, stride=8)
            fine, _ = get(server, "/api/occlusion", **pose, stride=4)
            out["+ coarse map"].append(t + coarse)
            out["+ fine map"].append(t + coarse + fine)
    return {k: v for k, v in out.items() if v}


def captum_ms(explorer: Explorer, poses: np.ndarray) -> list[float]:
    """ms per pose of the library's Captum chain occlusion at 4-pixel patches (the baseline)."""
    assert explorer.loaded.hybrid is not None
    occ = ChainOcclusion(explorer.loaded.hybrid.cnn, explorer.loaded.controller, explorer._sky)
    times = []
    for pose in poses:
        frame = explorer.frame(pose)
        t0 = time.perf_counter()
        occ.attribute(frame, stride=4, window=4)
        times.append(1000 * (time.perf_counter() - t0))
    return times


def browser_moves(server: ExploreServer, poses: np.ndarray) -> dict[str, list[float]]:
    """Per move on the page in Chromium: ms from the move to the state's panels, the coarse map, the fine map."""
    import shutil

    from playwright.sync_api import sync_playwright

    exe = shutil.which("chromium")
    if exe is None:
        raise SystemExit("--browser: Debian's chromium is not installed")
    modes = {"page": ""}
    out: dict[str, list[float]] = {f"{m}: {what}": [] for m in modes for what in ("state", "coarse", "fine")}
    done = "() => window.explore.fine && window.explore.busy === 0 && window.explore.timing.map4"
    with sync_playwright() as p:
        browser = p.chromium.launch(executable_path=exe, args=["--headless", "--no-sandbox", "--disable-gpu"])
        pages = {}
        for mode, suffix in modes.items():
            pages[mode] = browser.new_page(viewport={"width": 1400, "height": 1000}, bypass_csp=True)
            pages[mode].goto(server.url + suffix)
            pages[mode].wait_for_function("() => window.explore.fine && window.explore.busy === 0")
        for pose in poses:
            for mode, page in pages.items():
                page.evaluate("(p) => window.explore.moveTo(p)", [float(v) for v in pose])
                page.wait_for_function(done)
                t = page.evaluate("window.explore.timing")
                for what, mark in (("state", "state"), ("coarse", "map8"), ("fine", "map4")):
                    out[f"{mode}: {what}"].append(t[mark] - t["moved"])
        browser.close()
    return out


def line(name: str, ms: list[float]) -> str:
    v = np.asarray(ms)
    under = float(np.mean(v <= BUDGET_MS))
    return (
        f"  {name:14s} median {np.median(v):7.1f} ms  p90 {np.percentile(v, 90):7.1f}  max {v.max():7.1f}"
        f"  within {BUDGET_MS:.0f} ms: {under:4.0%}"
    )


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--moves", type=int, default=40, help="poses of the drag (default 40)")
    ap.add_argument("--scale", type=float, default=3.0, help="factor on the fresh CNN's weights (default 3)")
    ap.add_argument("--play-steps", type=int, default=400, help="steps of the timed play (default 400)")
    ap.add_argument("--threads", type=int, default=1, help="torch threads (default 1, as xfuzzy explore)")
    ap.add_argument("--browser", action="store_true", help="also time the moves on the page in Chromium")
    args = ap.parse_args()
    torch.set_num_threads(args.threads)
    poses = drag(args.moves)
    world = load_world("train")
    print(f"load average before: {os.getloadavg()[0]:.2f} on {os.cpu_count()} cores; torch threads {args.threads}")
    with tempfile.TemporaryDirectory() as tmp:
        for name, folder in bundles(Path(tmp), args.scale).items():
            explorer = Explorer(load_controller(folder), world)
            with running(explorer) as server:
                get(server, "/api/state", x=1.0, y=1.0, theta=0.0)  # warm: numba, torch first passes
                if explorer.is_hybrid:
                    get(server, "/api/occlusion", x=1.0, y=1.0, theta=0.0, stride=4)
                times = moves(server, poses, explorer.is_hybrid)
                if args.browser and explorer.is_hybrid:
                    times.update(browser_moves(server, poses))
                play_ms, play = get(server, "/api/play", x=6.3, y=3.76, theta=float(np.pi / 2), steps=args.play_steps)
            print(f"{name} bundle ({explorer.loaded.label}), {len(poses)} moves:")
            for key, ms in times.items():
                print(line(key, ms))
            if explorer.is_hybrid:
                base = captum_ms(explorer, poses)
                fine = np.asarray(times["+ fine map"]) - np.asarray(times["+ coarse map"])
                print(line("captum map", base) + "  (baseline: ChainOcclusion, 4 px patches, alone)")
                print(
                    f"  fine map: incremental {np.median(fine):.1f} ms vs captum {np.median(base):.1f} ms"
                    f" (median), {np.median(base) / np.median(fine):.1f}x"
                )
            rate = play["steps"] / (play_ms / 1000) if play["steps"] else 0.0
            print(f"  play: {play['steps']} of {args.play_steps} steps in {play_ms:.0f} ms ({rate:.0f} steps/s)")
    print(f"load average after: {os.getloadavg()[0]:.2f}")


if __name__ == "__main__":
    main()
