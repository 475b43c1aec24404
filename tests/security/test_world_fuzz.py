"""Property-based: a mutated world file either loads to a valid world that round-trips (to_dict, save, load,
equal) or is refused with a one-line WorldError naming the file and the field; never a traceback."""

import json
import math
import re
from pathlib import Path

from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from sim2d.world import WORLDS_DIR, World, WorldError, load_world

BASE = json.loads((WORLDS_DIR / "train.json").read_text())
FIELDS = [
    "name",
    "bounds",
    "outer_walls",
    "wall_height",
    "obstacles",
    "floor",
    "sky_color",
    "start_poses",
    "wall_color",
]

junk = st.recursive(
    st.none()
    | st.booleans()
    | st.integers(-(10**12), 10**12)
    | st.floats(allow_nan=True, allow_infinity=True)
    | st.text(max_size=20),
    lambda inner: st.lists(inner, max_size=5) | st.dictionaries(st.text(max_size=8), inner, max_size=5),
    max_leaves=20,
)


_DELETE = object()


def _mutate(data: dict, path: list, value) -> dict:
    d = json.loads(json.dumps(data))
    node = d
    for key in path[:-1]:
        node = node[key]
    if value is _DELETE:
        if isinstance(node, dict):
            node.pop(path[-1], None)
        else:
            del node[path[-1]]
    else:
        node[path[-1]] = value
    return d


#: Fields checked against others: a mutated bounds can put an obstacle or a start pose outside them, a
#: mutated obstacle can cover a start pose, a mutated wall height is every obstacle's default height.
_RELATED = {
    "bounds": {"bounds", "obstacles", "start_poses"},
    "obstacles": {"obstacles", "start_poses"},
    "wall_height": {"wall_height", "obstacles"},
    "outer_walls": {"outer_walls", "start_poses"},
}


def _field_named(msg: str) -> str:
    """The top-level field a WorldError message names (``field 'obstacles[0].polygon'`` -> obstacles)."""
    match = re.search(r": field '([^']+)': ", msg)
    assert match, msg
    return re.split(r"[.\[]", match.group(1))[0]


def _round_trips(world: World, tmp: Path) -> None:
    """A loaded world saved as a file again loads to the same world (World has no ==: compare to_dict)."""
    again = tmp / "again.json"
    again.write_text(json.dumps(world.to_dict()))
    reloaded = load_world(again)
    assert reloaded.to_dict() == world.to_dict()
    assert World.from_dict(world.to_dict()).to_dict() == world.to_dict()


paths = st.sampled_from(
    [[f] for f in FIELDS]
    + [
        ["bounds", 2],
        ["obstacles", 0, "polygon"],
        ["obstacles", 0, "polygon", 1],
        ["obstacles", 0, "height"],
        ["floor", "tile_size"],
        ["floor", "colors"],
        ["floor", "colors", 0, 1],
        ["start_poses", 0],
        ["start_poses", 0, "x"],
        ["start_poses", 0, "heading_deg"],
    ]
)


@settings(max_examples=200, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(path=paths, value=junk | st.just(_DELETE))
def test_any_mutated_field_is_refused_naming_it_or_round_trips(tmp_path_factory, path, value):
    tmp = tmp_path_factory.mktemp("w")
    p = tmp / "world.json"
    p.write_text(json.dumps(_mutate(BASE, path, value)))
    try:
        w = load_world(p)
    except WorldError as e:
        msg = str(e)
        assert msg.startswith(f"{p}: field '") and "\n" not in msg and len(msg) < 400, msg
        assert _field_named(msg) in _RELATED.get(path[0], {path[0]}), (msg, path)
        return
    # accepted: a usable world that round-trips
    assert len(w.segments) > 0 and all(math.isfinite(v) for v in w.bounds) and w.start_poses
    _round_trips(w, tmp)


@settings(max_examples=100, deadline=None)
@given(text=st.text(max_size=200))
def test_arbitrary_text_is_rejected_cleanly(tmp_path_factory, text):
    p = tmp_path_factory.mktemp("w") / "world.json"
    p.write_text(text)
    try:
        load_world(p)
    except WorldError as e:
        assert str(e).startswith(str(p)) and "\n" not in str(e), str(e)


def test_huge_dimensions_and_nan_are_refused():
    for bad in ({"bounds": [0, 0, 1e300, 8]}, {"wall_height": float("nan")}, {"bounds": [0, 0, float("inf"), 8]}):
        d = {**BASE, **bad}
        try:
            World.from_dict(json.loads(json.dumps(d)), "x.json")
        except WorldError as e:
            assert "x.json" in str(e)
        else:
            raise AssertionError(f"accepted {bad}")
    big = {**BASE, "obstacles": [{"polygon": [[1 + i * 1e-4, 1 + (i % 2) * 1e-3] for i in range(20_000)]}]}
    try:
        World.from_dict(big, "big.json")
    except WorldError as e:
        assert "polygon" in str(e)
