"""Property-based: any malformed world file gets a one-line WorldError naming the file, never a traceback."""

import json
import math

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


def _mutate(data: dict, path: list, value) -> dict:
    d = json.loads(json.dumps(data))
    node = d
    for key in path[:-1]:
        node = node[key]
    node[path[-1]] = value
    return d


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


@settings(max_examples=300, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(path=paths, value=junk)
def test_any_mutated_field_is_rejected_cleanly_or_accepted(tmp_path_factory, path, value):
    p = tmp_path_factory.mktemp("w") / "world.json"
    p.write_text(json.dumps(_mutate(BASE, path, value)))
    try:
        w = load_world(p)
    except WorldError as e:
        msg = str(e)
        assert str(p) in msg and "\n" not in msg and len(msg) < 400
        return
    # accepted: it must then be a usable world
    assert len(w.segments) > 0 and all(math.isfinite(v) for v in w.bounds)


@settings(max_examples=100, deadline=None)
@given(text=st.text(max_size=200))
def test_arbitrary_text_is_rejected_cleanly(tmp_path_factory, text):
    p = tmp_path_factory.mktemp("w") / "world.json"
    p.write_text(text)
    try:
        load_world(p)
    except WorldError as e:
        assert "\n" not in str(e)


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
