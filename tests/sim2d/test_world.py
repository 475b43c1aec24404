import json
import math
from pathlib import Path

import numpy as np
import pytest

from sim2d.world import World, WorldError, available_worlds, load_world


def _base() -> dict:
    return json.loads((Path(__file__).parents[2] / "sim2d/worlds/train.json").read_text())


def test_shipped_worlds_load_and_differ():
    names = available_worlds()
    assert {"train", "unseen_l", "unseen_hex"} <= set(names)
    shapes = {n: [len(o.polygon) for o in load_world(n).obstacles] for n in names}
    assert shapes["train"] == [4] and shapes["unseen_l"] == [6] and shapes["unseen_hex"] == [6]


def test_l_world_has_a_concave_corner():
    poly = load_world("unseen_l").obstacles[0].polygon  # CCW after loading
    e1 = poly - np.roll(poly, 1, axis=0)
    e2 = np.roll(poly, -1, axis=0) - poly
    turn = e1[:, 0] * e2[:, 1] - e1[:, 1] * e2[:, 0]
    assert (turn < 0).sum() == 1  # one reflex vertex


def test_load_by_path_and_round_trip(tmp_path):
    w = load_world("unseen_hex")
    p = tmp_path / "copy.json"
    p.write_text(json.dumps(w.to_dict()))
    w2 = load_world(p)
    assert np.array_equal(w.segments, w2.segments)
    assert [(s.x, s.y) for s in w.start_poses] == [(s.x, s.y) for s in w2.start_poses]
    assert all(math.isclose(a.theta, b.theta) for a, b in zip(w.start_poses, w2.start_poses, strict=True))


def test_normals_point_into_free_space():
    for name in available_worlds():
        w = load_world(name)
        mid = (w.segments[:, :2] + w.segments[:, 2:]) / 2
        probe = mid + 0.05 * w.segment_normals
        assert np.all(w.clearance(probe) > 0), name


def test_clockwise_polygon_is_reoriented():
    d = _base()
    d["obstacles"][0]["polygon"] = d["obstacles"][0]["polygon"][::-1]
    w = World.from_dict(d)
    assert np.array_equal(w.segments, load_world("train").segments)


@pytest.mark.parametrize(
    ("mutate", "field"),
    [
        (lambda d: d.pop("floor"), "floor"),
        (lambda d: d.pop("start_poses"), "start_poses"),
        (
            lambda d: d["obstacles"][0].update(polygon=[[3, 3], [5, 5], [5, 3], [3, 5]]),
            "obstacles[0].polygon",
        ),
        (lambda d: d["obstacles"][0].update(polygon=[[3, 3], [4, 4], [5, 5]]), "obstacles[0].polygon"),
        (
            lambda d: d["obstacles"][0].update(polygon=[[3, 3], [3, 3], [5, 5], [3, 5]]),
            "obstacles[0].polygon",
        ),
        (lambda d: d["start_poses"].append({"x": 4.0, "y": 4.0, "heading_deg": 0}), "start_poses[4]"),
        (lambda d: d["start_poses"][0].update(x=0.1), "start_poses[0]"),
        (lambda d: d["start_poses"][0].update(x=float("nan")), "start_poses[0].x"),
        (lambda d: d["start_poses"][0].pop("heading_deg"), "start_poses[0].heading_deg"),
        (lambda d: d.update(bounds=[0, 0, 8]), "bounds"),
        (lambda d: d["floor"].update(colors=[[0, 0, 300], [0, 0, 0]]), "floor.colors[0][2]"),
        (lambda d: d.update(wall_height=-1), "wall_height"),
        (
            lambda d: d["obstacles"].append({"polygon": [[3, 3.5], [4, 3.5], [4, 4], [3, 4]]}),
            "obstacles[1].polygon",
        ),
    ],
)
def test_bad_world_files_name_file_and_field(tmp_path, mutate, field):
    d = _base()
    mutate(d)
    p = tmp_path / "bad.json"
    p.write_text(json.dumps(d))
    with pytest.raises(WorldError) as e:
        load_world(p)
    msg = str(e.value)
    assert str(p) in msg and f"'{field}'" in msg and "\n" not in msg


def test_not_json_and_unknown_name(tmp_path):
    p = tmp_path / "x.json"
    p.write_text("{not json")
    with pytest.raises(WorldError, match="not valid JSON"):
        load_world(p)
    with pytest.raises(WorldError, match="shipped world"):
        load_world("no_such_world")
