"""Request parameters are untrusted text: whatever arrives, the validators give a value or a one-line
BadRequest, never another exception (property-based, hypothesis)."""

from __future__ import annotations

import math

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from sim2d import load_world
from xfuzzy.explore.params import MAX_HEADING, BadRequest, integer, parse_query, pose

WORLD = load_world("train")
TEXT = st.text(alphabet=st.characters(codec="utf-8"), max_size=60)


@settings(max_examples=300, deadline=None)
@given(query=TEXT)
def test_any_query_string_parses_or_is_one_line(query):
    try:
        params = parse_query(query, ("x", "y", "theta"), ("x", "y", "theta"))
    except BadRequest as e:
        assert "\n" not in str(e) and str(e)
        return
    try:
        p = pose(params, WORLD)
    except BadRequest as e:
        assert "\n" not in str(e)
        return
    assert np.isfinite(p).all() and abs(p[2]) <= MAX_HEADING
    assert bool(WORLD.inside_bounds(p[None, :2])[0]) and not bool(WORLD.inside_obstacle(p[None, :2])[0])


@settings(max_examples=200, deadline=None)
@given(x=st.one_of(st.floats(), st.text(max_size=20)), y=st.floats(allow_nan=False, allow_infinity=False))
def test_numbers_are_finite_decimals_inside_the_arena(x, y):
    params = {"x": str(x), "y": repr(y), "theta": "0"}
    try:
        p = pose(params, WORLD)
    except BadRequest:
        return
    assert math.isfinite(p[0]) and 0 < p[0] < 8 and 0 < p[1] < 8


@given(text=TEXT)
def test_integers(text):
    try:
        v = integer({"steps": text}, "steps", 1, 2000)
    except BadRequest as e:
        assert "steps" in str(e)
        return
    assert 1 <= v <= 2000 and text.isascii() and text.isdigit()


def test_only_ascii_digits():
    for text in ("\u0663", "1\u0665", "\uff11"):  # Arabic-Indic and full-width digits: int() would take them
        try:
            integer({"steps": text}, "steps", 1, 2000)
        except BadRequest:
            continue
        raise AssertionError(text)
