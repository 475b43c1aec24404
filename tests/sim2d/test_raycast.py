import numpy as np
import pymunk
import pytest

from sim2d.physics import build_static_space
from sim2d.raycast import cast_rays
from sim2d.world import available_worlds, load_world


@pytest.mark.parametrize("name", available_worlds())
def test_vectorised_rays_agree_with_pymunk(name):
    world = load_world(name)
    space = build_static_space(world)
    rng = np.random.default_rng(7)
    x0, y0, x1, y1 = world.bounds
    pts = np.column_stack([rng.uniform(x0, x1, 6000), rng.uniform(y0, y1, 6000)])
    pts = pts[world.clearance(pts) > 0.05][:3000]
    ang = rng.uniform(-np.pi, np.pi, len(pts))
    reach = 50.0
    dist, seg = cast_rays(pts, ang, world.segments, max_range=reach)
    ref = np.empty(len(pts))
    for i, (p, a) in enumerate(zip(pts, ang, strict=True)):
        end = (p[0] + reach * np.cos(a), p[1] + reach * np.sin(a))
        q = space.segment_query_first((p[0], p[1]), end, 0.0, pymunk.ShapeFilter())
        ref[i] = np.inf if q is None else q.alpha * reach
    assert len(pts) >= 2000
    assert np.all(np.isfinite(ref))  # closed worlds: every ray hits something
    assert np.max(np.abs(dist - ref)) < 1e-9
    # the segment reported is the one the ray hits
    a, b = world.segments[seg, :2], world.segments[seg, 2:]
    hit = pts + dist[:, None] * np.column_stack([np.cos(ang), np.sin(ang)])
    cross = (b[:, 0] - a[:, 0]) * (hit[:, 1] - a[:, 1]) - (b[:, 1] - a[:, 1]) * (hit[:, 0] - a[:, 0])
    assert np.max(np.abs(cross)) < 1e-8


def test_max_range_and_misses():
    seg = np.array([[2.0, -1.0, 2.0, 1.0]])
    d, k = cast_rays(np.zeros((3, 2)), np.array([0.0, np.pi, 0.0]), seg, max_range=5.0)
    assert d[0] == pytest.approx(2.0) and k[0] == 0
    assert np.isinf(d[1]) and k[1] == -1
    d, k = cast_rays(np.zeros((1, 2)), np.array([0.0]), seg, max_range=1.5)
    assert np.isinf(d[0]) and k[0] == -1
