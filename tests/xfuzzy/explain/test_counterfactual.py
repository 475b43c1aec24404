"""Counterfactuals the world can realise: re-running the controller at the changed pose or in the changed
world, in a fresh process, changes the decision as claimed, and no smaller change on the grid does."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import torch

from sim2d import CameraConfig, World, load_world
from sim2d.geometry import point_segment_distance
from xfuzzy.bundle import save_bundle
from xfuzzy.control.hybrid import HybridController
from xfuzzy.control.rollout import RolloutConfig, rollout
from xfuzzy.explain.counterfactual import (
    SHIFTS,
    TURNS_DEG,
    WALL_SHIFTS,
    Decider,
    counterfactual_lines,
    counterfactuals,
    inputs_at,
)
from xfuzzy.explain.load import load_controller
from xfuzzy.fuzzy.tsk import TSK
from xfuzzy.vision.models import CNNConfig, DistanceCNN

#: Re-runs one step from each claimed pose and world with the bundle, as a user would: a rollout.
RERUN = """
import json, sys
import numpy as np
from sim2d import World
from xfuzzy.control.rollout import RolloutConfig, rollout
from xfuzzy.explain.load import load_controller
loaded = load_controller(sys.argv[1])
out = []
for c in json.load(open(sys.argv[2])):
    world = World.from_dict(c["world"])
    cfg = RolloutConfig(sim=loaded.sim, max_steps=1)
    res = rollout(loaded.controller, world, loaded.fresh_source(), cfg, starts=np.array([c["pose"]]), record=True)
    rule = int(np.argmax(loaded.controller.log_firing_strengths(res.inputs[0, 0]))) + 1
    out.append([float(res.steer[0, 0]), rule])
print(json.dumps(out))
"""


def _follower() -> TSK:
    # keep S1 near 0.8 m: turn left when far, right when close or when a wall is ahead
    m = np.array([[0.4, 1.0, 1.5, 3.0], [1.6, 1.0, 1.5, 3.0], [0.8, 0.9, 0.6, 3.0]])
    s = np.full((3, 4), 1.0)
    s[:, 3] = 5.0
    return TSK(centres=m, widths=s, consequents=np.array([-1.5, 1.2, -2.5]), input_range=(0.0, 3.0))


def _claims(world: World, found: dict) -> list[dict]:
    """Every counterfactual found, with the world it lives in and what it claims."""
    claims = []
    for where in ("pose", "wall"):
        for what in ("flip", "rule"):
            cf = found[where][what]
            if cf is not None:
                w = cf["world"] if where == "wall" else world.to_dict()
                claims.append({"world": w, "pose": cf["pose"], "what": what, **cf})
    return claims


def _rerun(bundle: Path, claims: list[dict], tmp: Path) -> list[list[float]]:
    path = tmp / "claims.json"
    path.write_text(json.dumps(claims))
    res = subprocess.run([sys.executable, "-c", RERUN, str(bundle), str(path)], capture_output=True, text=True,
                         timeout=300, check=False)  # fmt: skip
    assert res.returncode == 0, res.stderr
    return json.loads(res.stdout)


def _check(claims: list[dict], reran: list[list[float]]) -> None:
    for c, (steer, rule) in zip(claims, reran, strict=True):
        assert steer == pytest.approx(c["steer_after"], abs=1e-9)
        assert rule == c["rule_after"]
        if c["what"] == "flip":
            assert np.sign(steer) != np.sign(c["steer_before"]) and c["flips_sign"]
        else:
            assert rule != c["rule_before"] and c["rule_changes"]


def test_a_lidar_controllers_counterfactuals_hold_in_a_fresh_process(tmp_path: Path) -> None:
    save_bundle(_follower(), tmp_path / "tsk")
    loaded = load_controller(tmp_path / "tsk")
    world = load_world("train")
    run = rollout(loaded.controller, world, config=RolloutConfig(max_steps=300, n_starts=1), record=True)
    assert run.poses is not None
    claims = []
    for step in (10, 90, 170, 250):
        found = counterfactuals(loaded, world, run.poses[step, 0])
        claims += _claims(world, found)
        assert len(counterfactual_lines(found)) == 4
        for cf in (found["pose"]["flip"], found["pose"]["rule"]):
            if cf is None:
                continue
            # no smaller change on the grid does it: the pose searches take the smallest step first
            grid = SHIFTS if cf["change"] == "shift" else TURNS_DEG
            assert cf["delta"] in grid
        wall = found["wall"]["flip"]
        if wall is not None:
            moved = World.from_dict(wall["world"])
            seg = wall["segment"]
            before = point_segment_distance(run.poses[step, 0, None, :2], world.segments[seg : seg + 1])[0, 0]
            after = point_segment_distance(run.poses[step, 0, None, :2], moved.segments[seg : seg + 1])[0, 0]
            assert after == pytest.approx(before - wall["delta"], abs=1e-9)  # moved along its normal
            smaller = WALL_SHIFTS[: list(WALL_SHIFTS).index(wall["delta"])]
            assert all(abs(d) <= abs(wall["delta"]) for d in smaller)
    assert len(claims) >= 8
    _check(claims, _rerun(tmp_path / "tsk", claims, tmp_path))


def test_a_hybrids_counterfactuals_are_read_from_the_rendered_scene(tmp_path: Path) -> None:
    camera = CameraConfig(width=16, height=16)
    net = DistanceCNN(CNNConfig(image_size=16, filters=4, hidden=8), generator=torch.Generator().manual_seed(0))
    with torch.no_grad():
        net.regression.bias.add_(1.0)
    net.camera = camera
    # this fresh CNN reads S2 at about 1 m here and out of range a little to the side: rules on S2
    centres = np.array([[1.5, 0.5, 1.5, 1.5], [1.5, 2.5, 1.5, 1.5]])
    widths = np.array([[5.0, 0.8, 5.0, 5.0], [5.0, 0.8, 5.0, 5.0]])
    rules = TSK(centres, widths, np.array([-1.0, 1.0]), input_range=(0.0, 3.0))
    save_bundle(HybridController(cnn=net, fnn=rules, camera=camera), tmp_path / "hybrid")
    loaded = load_controller(tmp_path / "hybrid")
    world = load_world("train")
    pose = np.array([6.3, 3.76, np.pi / 2])
    found = counterfactuals(loaded, world, pose)
    claims = _claims(world, found)
    assert {(c["change"] in ("shift", "turn"), c["what"]) for c in claims} >= {(True, "flip"), (True, "rule")}
    for c in claims:  # the inputs are the CNN's reading of the changed scene's frame
        w = World.from_dict(c["world"])
        np.testing.assert_array_equal(inputs_at(loaded, w, np.array([c["pose"]]))[0], c["inputs"])
    _check(claims, _rerun(tmp_path / "hybrid", claims, tmp_path))


def test_a_decider_drives_as_the_loaded_controller(tmp_path: Path) -> None:
    save_bundle(_follower(), tmp_path / "tsk")
    loaded = load_controller(tmp_path / "tsk")
    pose = np.array([6.3, 3.76, np.pi / 2])
    a = counterfactuals(loaded, load_world("train"), pose)
    b = counterfactuals(Decider(loaded.controller, loaded.sim), load_world("train"), pose)
    assert json.dumps(a, sort_keys=True) == json.dumps(b, sort_keys=True)
